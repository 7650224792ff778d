//! Geodesic distance over a mesh: Dijkstra over its edges, so distances go around holes (the
//! open mouth, the eyes) instead of across them.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// The edge graph of a triangle mesh, compressed rows: the neighbours of vertex `v` are
/// `neighbours[offsets[v]..offsets[v + 1]]` at `lengths[...]`.
#[derive(Debug, Clone)]
pub struct Graph {
    offsets: Vec<u32>,
    neighbours: Vec<u32>,
    lengths: Vec<f32>,
}

impl Graph {
    /// The graph of the edges of `triangles` over `positions` (`vertices x 3`).
    pub fn new(positions: &[f32], triangles: &[[u32; 3]]) -> Graph {
        let n = positions.len() / 3;
        let mut edges: Vec<(u32, u32)> = Vec::with_capacity(triangles.len() * 6);
        for t in triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a != b {
                    edges.push((a, b));
                    edges.push((b, a));
                }
            }
        }
        edges.sort_unstable();
        edges.dedup();
        let mut offsets = vec![0u32; n + 1];
        for &(a, _) in &edges {
            offsets[a as usize + 1] += 1;
        }
        for v in 0..n {
            offsets[v + 1] += offsets[v];
        }
        let p = |v: u32| &positions[v as usize * 3..v as usize * 3 + 3];
        let lengths = edges
            .iter()
            .map(|&(a, b)| {
                let (pa, pb) = (p(a), p(b));
                ((pa[0] - pb[0]).powi(2) + (pa[1] - pb[1]).powi(2) + (pa[2] - pb[2]).powi(2)).sqrt()
            })
            .collect();
        Graph { offsets, neighbours: edges.into_iter().map(|(_, b)| b).collect(), lengths }
    }

    /// Number of vertices.
    pub fn vertices(&self) -> usize {
        self.offsets.len() - 1
    }
}

#[derive(PartialEq)]
struct Item(f32, u32);

impl Eq for Item {}

impl PartialOrd for Item {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Item {
    // Smallest distance first (BinaryHeap is a max-heap); ties by vertex for determinism.
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then_with(|| other.1.cmp(&self.1))
    }
}

/// Reusable Dijkstra state (one per thread).
#[derive(Debug, Clone)]
pub struct Search {
    dist: Vec<f32>,
    touched: Vec<u32>,
}

impl Search {
    /// State for graphs of `vertices` vertices.
    pub fn new(vertices: usize) -> Search {
        Search { dist: vec![f32::INFINITY; vertices], touched: Vec::new() }
    }

    /// Settles vertices in order of distance from `seeds` (vertex, starting distance), calling
    /// `visit(vertex, distance)` for each until it returns false or `radius` is passed.
    pub fn run(&mut self, graph: &Graph, seeds: &[(u32, f32)], radius: f32, mut visit: impl FnMut(u32, f32) -> bool) {
        for &v in &self.touched {
            self.dist[v as usize] = f32::INFINITY;
        }
        self.touched.clear();
        let mut heap = BinaryHeap::new();
        for &(v, d) in seeds {
            if d < self.dist[v as usize] {
                self.dist[v as usize] = d;
                self.touched.push(v);
                heap.push(Item(d, v));
            }
        }
        while let Some(Item(d, v)) = heap.pop() {
            if d > self.dist[v as usize] {
                continue;
            }
            if d > radius || !visit(v, d) {
                return;
            }
            let (a, b) = (graph.offsets[v as usize] as usize, graph.offsets[v as usize + 1] as usize);
            for (&u, &len) in graph.neighbours[a..b].iter().zip(&graph.lengths[a..b]) {
                let nd = d + len;
                if nd < self.dist[u as usize] {
                    if self.dist[u as usize].is_infinite() {
                        self.touched.push(u);
                    }
                    self.dist[u as usize] = nd;
                    heap.push(Item(nd, u));
                }
            }
        }
    }
}

impl Graph {
    /// Every edge once per direction, with its length.
    pub fn for_each_edge(&self, mut f: impl FnMut(u32, u32, f32)) {
        for v in 0..self.vertices() {
            let (a, b) = (self.offsets[v] as usize, self.offsets[v + 1] as usize);
            for (&u, &len) in self.neighbours[a..b].iter().zip(&self.lengths[a..b]) {
                f(v as u32, u, len);
            }
        }
    }

    /// The distance from every vertex to the nearest of `seeds` and that seed's index
    /// (`INFINITY` and `u32::MAX` where none is reached); ties are settled in a fixed order.
    pub fn nearest_seed(&self, seeds: &[u32]) -> (Vec<f32>, Vec<u32>) {
        let n = self.vertices();
        let mut dist = vec![f32::INFINITY; n];
        let mut label = vec![u32::MAX; n];
        let mut heap = BinaryHeap::new();
        for (i, &v) in seeds.iter().enumerate() {
            if dist[v as usize] > 0.0 {
                dist[v as usize] = 0.0;
                label[v as usize] = i as u32;
                heap.push(Item(0.0, v));
            }
        }
        while let Some(Item(d, v)) = heap.pop() {
            if d > dist[v as usize] {
                continue;
            }
            let (a, b) = (self.offsets[v as usize] as usize, self.offsets[v as usize + 1] as usize);
            for (&u, &len) in self.neighbours[a..b].iter().zip(&self.lengths[a..b]) {
                let nd = d + len;
                if nd < dist[u as usize] {
                    dist[u as usize] = nd;
                    label[u as usize] = label[v as usize];
                    heap.push(Item(nd, u));
                }
            }
        }
        (dist, label)
    }
}
