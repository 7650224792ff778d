//! Mesh topology for the deformation: welding vertices that share a position (OBJ splits them at
//! UV and normal seams, and a deformation must not tear there) and the connected parts of a mesh
//! (skin, eyeballs, teeth and tongue are separate parts of a real head).

use std::collections::HashMap;

/// The welded mesh: every OBJ vertex mapped to one vertex per distinct position.
#[derive(Debug, Clone, PartialEq)]
pub struct Welded {
    /// Welded index of each OBJ vertex.
    pub of: Vec<u32>,
    /// `welded x 3` positions.
    pub positions: Vec<f32>,
    /// Triangles over welded indices, without those that welding made degenerate.
    pub triangles: Vec<[u32; 3]>,
}

impl Welded {
    /// Welds the vertices of `positions` (`vertices x 3`) that share a position exactly; the welded
    /// vertices keep the order of their first OBJ vertex.
    pub fn new(positions: &[f32], triangles: &[[u32; 3]]) -> Welded {
        let mut first: HashMap<[u32; 3], u32> = HashMap::with_capacity(positions.len() / 3);
        let mut of = Vec::with_capacity(positions.len() / 3);
        let mut welded = Vec::with_capacity(positions.len());
        for p in positions.chunks_exact(3) {
            // +0.0 and -0.0 are one position.
            let key = [p[0] + 0.0, p[1] + 0.0, p[2] + 0.0].map(f32::to_bits);
            let next = first.len() as u32;
            let w = *first.entry(key).or_insert_with(|| {
                welded.extend_from_slice(p);
                next
            });
            of.push(w);
        }
        let triangles = triangles
            .iter()
            .map(|t| t.map(|v| of[v as usize]))
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        Welded { of, positions: welded, triangles }
    }

    /// Number of welded vertices.
    pub fn vertices(&self) -> usize {
        self.positions.len() / 3
    }
}

/// The connected part of each of `vertices` vertices over `triangles`, numbered from 0 in order of
/// each part's first vertex; a vertex in no triangle is a part of its own.
pub fn parts(vertices: usize, triangles: &[[u32; 3]]) -> (Vec<u32>, usize) {
    let mut parent: Vec<u32> = (0..vertices as u32).collect();
    fn root(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            let up = parent[parent[v as usize] as usize];
            parent[v as usize] = up;
            v = up;
        }
        v
    }
    for t in triangles {
        for k in 0..2 {
            let (a, b) = (root(&mut parent, t[k]), root(&mut parent, t[k + 1]));
            if a != b {
                let (lo, hi) = (a.min(b), a.max(b));
                parent[hi as usize] = lo;
            }
        }
    }
    let mut id = vec![u32::MAX; vertices];
    let mut count = 0u32;
    let mut out = vec![0u32; vertices];
    for v in 0..vertices as u32 {
        let r = root(&mut parent, v) as usize;
        if id[r] == u32::MAX {
            id[r] = count;
            count += 1;
        }
        out[v as usize] = id[r];
    }
    (out, count as usize)
}

/// Area-weighted vertex normals of a triangle mesh (`vertices x 3` positions).
pub fn vertex_normals(positions: &[f32], triangles: &[[u32; 3]]) -> Vec<f32> {
    let mut n = vec![0.0f64; positions.len()];
    let p = |v: u32| {
        nalgebra::Vector3::new(
            positions[v as usize * 3] as f64,
            positions[v as usize * 3 + 1] as f64,
            positions[v as usize * 3 + 2] as f64,
        )
    };
    for t in triangles {
        let c = (p(t[1]) - p(t[0])).cross(&(p(t[2]) - p(t[0])));
        for &v in t {
            for a in 0..3 {
                n[v as usize * 3 + a] += c[a];
            }
        }
    }
    n.chunks_exact(3)
        .flat_map(|c| {
            let l = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            if l > 0.0 {
                [(c[0] / l) as f32, (c[1] / l) as f32, (c[2] / l) as f32]
            } else {
                [0.0, 0.0, 1.0]
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welding_joins_seams_and_parts_are_found() {
        // Two triangles sharing an edge through duplicated vertices (a UV seam), and a third
        // triangle apart.
        let positions = [
            0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, // 0 1 2
            1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, // 3 (= 1) 4 (= 2) 5
            5.0, 0.0, 0.0, 6.0, 0.0, 0.0, 5.0, 1.0, -0.0, // 6 7 8
        ];
        let tris = [[0, 1, 2], [3, 5, 4], [6, 7, 8]];
        let w = Welded::new(&positions, &tris);
        assert_eq!(w.of, vec![0, 1, 2, 1, 2, 3, 4, 5, 6]);
        assert_eq!(w.vertices(), 7);
        let (part, n) = parts(w.vertices(), &w.triangles);
        assert_eq!(n, 2);
        assert_eq!(part, vec![0, 0, 0, 0, 1, 1, 1]);
        let (raw, n) = parts(9, &tris);
        assert_eq!(n, 3, "unwelded, the seam splits the sheet");
        assert_eq!(raw[3], raw[5]);
    }
}
