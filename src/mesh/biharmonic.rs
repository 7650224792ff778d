//! Biharmonic interpolation of the marker displacements (Botsch and Kobbelt 2004, "An intuitive
//! framework for real-time freeform modeling"; Jacobson et al. 2011): the skin's displacement
//! field `d` minimises the discrete thin-plate energy `dᵀ Lᵀ M⁻¹ L d` (cotangent Laplacian `L`,
//! lumped barycentric mass `M`), with every marker's vertex a hard constraint and skin farther
//! than a geodesic radius from every marker held still (the back of the head and the neck, which
//! head-motion removal already holds still).
//!
//! With `A = Lᵀ M⁻¹ L` split into unknown (`u`) and marker (`k`) vertices, the field is
//! `d_u = -A_uu⁻¹ A_uk d_k`: one fixed linear map from the marker displacements to every vertex,
//! so morph targets built with it are exactly linear in the weights. It interpolates (a marker's
//! vertex moves exactly with its marker), it is smooth across the markers instead of sagging
//! between them, and where no held skin is near, its rows sum to 1, so a rigid translation of the
//! markers moves the skin rigidly.
//!
//! The system is solved on the welded mesh (OBJ seams do not tear), per connected part that
//! carries markers; a part without markers gets no weights and stays still. `A_uu` is factored
//! once by faer's sparse Cholesky (AMD ordering, supernodal) and solved for every marker column,
//! sequentially inside each fixed block of columns, so the weights are the same bits on any
//! number of threads.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, LltRef};
use faer::sparse::{SparseColMat, Triplet};
use faer::{Conj, Mat, Par, Side};
use rayon::prelude::*;

use super::deform::Deformation;
use super::geodesic::Graph;
use super::topology::{parts, Welded};
use crate::error::{Error, Result};

/// Default hold radius, in multiples of the typical geodesic distance between neighbouring
/// markers (measured on the sample and the ICT head: docs/performance.md).
pub const DEFAULT_RADIUS_SPACINGS: f32 = 6.0;

/// Settings of the biharmonic deformation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BiharmonicOptions {
    /// Skin farther than this geodesic distance (mesh units) from every marker holds still;
    /// `None`: [`DEFAULT_RADIUS_SPACINGS`] times the median marker spacing.
    pub radius: Option<f32>,
}

/// A biharmonic deformation and what it was solved over.
#[derive(Debug, Clone, PartialEq)]
pub struct Biharmonic {
    /// The weights, `vertices x markers`.
    pub deformation: Deformation,
    /// The hold radius used (mesh units).
    pub radius: f32,
    /// The median geodesic distance from a marker to its nearest neighbouring marker (mesh units).
    pub spacing: f32,
    /// Welded vertices solved for.
    pub solved: usize,
    /// Welded vertices held still on parts that carry markers.
    pub held: usize,
    /// Connected parts of the welded mesh without any marker (they stay still).
    pub still_parts: usize,
}

/// The cotangent weights of the welded mesh's edges, as rows (`neighbours`, `weights`), the
/// diagonal, and the barycentric mass of each vertex.
struct Laplacian {
    offsets: Vec<u32>,
    neighbours: Vec<u32>,
    weights: Vec<f64>,
    diagonal: Vec<f64>,
    mass: Vec<f64>,
}

impl Laplacian {
    fn new(positions: &[f32], triangles: &[[u32; 3]]) -> Laplacian {
        let n = positions.len() / 3;
        let p = |v: u32| {
            let i = v as usize * 3;
            [positions[i] as f64, positions[i + 1] as f64, positions[i + 2] as f64]
        };
        let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
        };
        let mut edges: Vec<(u32, u32, f64)> = Vec::with_capacity(triangles.len() * 6);
        let mut mass = vec![0.0f64; n];
        for t in triangles {
            let q = t.map(p);
            let c = cross(sub(q[1], q[0]), sub(q[2], q[0]));
            let twice_area = dot(c, c).sqrt();
            let scale = dot(sub(q[1], q[0]), sub(q[1], q[0])).max(dot(sub(q[2], q[0]), sub(q[2], q[0])));
            if twice_area.is_nan() || twice_area <= 1e-12 * scale {
                continue;
            }
            for k in 0..3 {
                let (a, b, o) = (t[(k + 1) % 3], t[(k + 2) % 3], k);
                let (ea, eb) = (sub(q[(k + 1) % 3], q[o]), sub(q[(k + 2) % 3], q[o]));
                let w = 0.5 * dot(ea, eb) / twice_area;
                edges.push((a, b, w));
                edges.push((b, a, w));
                mass[t[k] as usize] += twice_area / 6.0;
            }
        }
        edges.sort_by_key(|e| (e.0, e.1));
        let mut offsets = vec![0u32; n + 1];
        let mut neighbours = Vec::with_capacity(edges.len() / 2);
        let mut weights: Vec<f64> = Vec::with_capacity(edges.len() / 2);
        let mut diagonal = vec![0.0f64; n];
        let mut last = (u32::MAX, u32::MAX);
        for (a, b, w) in edges {
            diagonal[a as usize] += w;
            if (a, b) == last {
                if let Some(x) = weights.last_mut() {
                    *x += w;
                }
            } else {
                neighbours.push(b);
                weights.push(w);
                offsets[a as usize + 1] += 1;
                last = (a, b);
            }
        }
        for v in 0..n {
            offsets[v + 1] += offsets[v];
        }
        Laplacian { offsets, neighbours, weights, diagonal, mass }
    }

    /// Row `v` of `L` (positive semi-definite: diagonal `sum w`, off-diagonal `-w`), with `v` first.
    fn row(&self, v: usize) -> impl Iterator<Item = (u32, f64)> + '_ {
        let (a, b) = (self.offsets[v] as usize, self.offsets[v + 1] as usize);
        std::iter::once((v as u32, self.diagonal[v]))
            .chain(self.neighbours[a..b].iter().zip(&self.weights[a..b]).map(|(&u, &w)| (u, -w)))
    }
}

/// What a welded vertex is in the system.
#[derive(Clone, Copy, PartialEq)]
enum Role {
    /// Held still (out of reach, or on a part without markers).
    Held,
    /// Marker `k`'s vertex.
    Marker(u32),
    /// Unknown number `i`.
    Solved(u32),
}

/// Columns solved together: fixed, so the result does not depend on the thread count.
const BLOCK: usize = 8;

impl Biharmonic {
    /// Solves for the deformation of markers at `vertices` (OBJ vertices, one per marker) over
    /// `positions` (`vertices x 3`) and `triangles`.
    pub fn new(positions: &[f32], triangles: &[[u32; 3]], vertices: &[u32], opts: &BiharmonicOptions) -> Result<Self> {
        let n = positions.len() / 3;
        let welded = Welded::new(positions, triangles);
        let wn = welded.vertices();
        let mut role = vec![Role::Held; wn];
        let mut owner = vec![u32::MAX; wn];
        for (k, &v) in vertices.iter().enumerate() {
            let w = *welded
                .of
                .get(v as usize)
                .ok_or_else(|| Error::Invalid(format!("feature point {k} is at vertex {v}, past the {n} vertices")))?;
            if owner[w as usize] != u32::MAX {
                return Err(Error::Invalid(format!(
                    "markers {} and {k} are bound to the same point of the mesh (vertex {v} and vertex {})",
                    owner[w as usize], vertices[owner[w as usize] as usize]
                )));
            }
            owner[w as usize] = k as u32;
            role[w as usize] = Role::Marker(k as u32);
        }
        let (part, part_count) = parts(wn, &welded.triangles);
        let mut marked = vec![false; part_count];
        for (w, &o) in owner.iter().enumerate() {
            if o != u32::MAX {
                marked[part[w] as usize] = true;
            }
        }
        let still_parts = marked.iter().filter(|&&m| !m).count();

        // Geodesic distance to the nearest marker, and which marker that is (one multi-source
        // search); neighbouring markers meet across the edges between their territories.
        let graph = Graph::new(&welded.positions, &welded.triangles);
        let seeds: Vec<u32> = vertices.iter().map(|&v| welded.of[v as usize]).collect();
        let (nearest, territory) = graph.nearest_seed(&seeds);
        let mut spacing_of = vec![f32::INFINITY; vertices.len()];
        graph.for_each_edge(|a, b, len| {
            let (ta, tb) = (territory[a as usize], territory[b as usize]);
            if ta != tb && ta != u32::MAX && tb != u32::MAX {
                let d = nearest[a as usize] + len + nearest[b as usize];
                spacing_of[ta as usize] = spacing_of[ta as usize].min(d);
                spacing_of[tb as usize] = spacing_of[tb as usize].min(d);
            }
        });
        let mut finite: Vec<f32> = spacing_of.iter().copied().filter(|s| s.is_finite()).collect();
        finite.sort_by(f32::total_cmp);
        let spacing = finite.get(finite.len() / 2).copied().unwrap_or(f32::INFINITY);
        let radius = match opts.radius {
            Some(r) if r > 0.0 && r.is_finite() => r,
            Some(r) => return Err(Error::Invalid(format!("the deformation radius must be positive, got {r}"))),
            None => DEFAULT_RADIUS_SPACINGS * spacing,
        };

        let lap = Laplacian::new(&welded.positions, &welded.triangles);
        let mut solved = 0u32;
        for w in 0..wn {
            if role[w] == Role::Held && marked[part[w] as usize] && nearest[w] <= radius && lap.diagonal[w] > 0.0 {
                role[w] = Role::Solved(solved);
                solved += 1;
            }
        }
        let nu = solved as usize;
        let nk = vertices.len();
        let held = (0..wn).filter(|&w| role[w] == Role::Held && marked[part[w] as usize]).count();
        // Vertices of zero area keep a tiny mass, so M⁻¹ stays finite.
        let mean_mass = lap.mass.iter().sum::<f64>() / wn.max(1) as f64;
        let floor = (mean_mass * 1e-9).max(f64::MIN_POSITIVE);

        // A_uu (lower triangle) and -A_uk, from A = sum_m L[:, m] L[m, :] / M_m.
        let mut triplets: Vec<Triplet<usize, usize, f64>> = Vec::new();
        let mut rhs = vec![0.0f64; nu * nk];
        for m in 0..wn {
            let inv = 1.0 / lap.mass[m].max(floor);
            for (i, li) in lap.row(m) {
                let Role::Solved(r) = role[i as usize] else { continue };
                for (j, lj) in lap.row(m) {
                    match role[j as usize] {
                        Role::Solved(c) if c <= r => triplets.push(Triplet::new(r as usize, c as usize, li * lj * inv)),
                        Role::Marker(k) => rhs[k as usize * nu + r as usize] -= li * lj * inv,
                        _ => {}
                    }
                }
            }
        }
        let weights = if nu == 0 { Vec::new() } else { solve(nu, &triplets, rhs)? };

        // Rows per OBJ vertex: its welded vertex's row.
        let mut offsets = Vec::with_capacity(n + 1);
        let mut entries = Vec::new();
        offsets.push(0u32);
        for &w in &welded.of {
            match role[w as usize] {
                Role::Marker(k) => entries.push((k, 1.0)),
                Role::Solved(r) => {
                    for k in 0..nk {
                        let x = weights[k * nu + r as usize] as f32;
                        if x != 0.0 {
                            entries.push((k as u32, x));
                        }
                    }
                }
                Role::Held => {}
            }
            offsets.push(entries.len() as u32);
        }
        let deformation = Deformation { markers: nk, offsets, entries, radii: vec![radius; nk] };
        Ok(Biharmonic { deformation, radius, spacing, solved: nu, held, still_parts })
    }
}

/// Solves `A X = B` for `B` given column-major (`n x k`), `A` symmetric positive definite given by
/// its lower triangle.
fn solve(n: usize, lower: &[Triplet<usize, usize, f64>], mut b: Vec<f64>) -> Result<Vec<f64>> {
    let singular = |what: String| Error::Invalid(format!("the biharmonic system cannot be solved: {what}"));
    let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, lower).map_err(|e| singular(format!("{e:?}")))?;
    let symbolic = factorize_symbolic_cholesky(a.symbolic(), Side::Lower, Default::default(), Default::default())
        .map_err(|e| singular(format!("{e:?}")))?;
    let mut values = vec![0.0f64; symbolic.len_val()];
    let mut buffer = MemBuffer::try_new(symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()))
        .map_err(|_| singular("out of memory".into()))?;
    symbolic
        .factorize_numeric_llt(
            &mut values,
            a.as_ref(),
            Side::Lower,
            Default::default(),
            Par::Seq,
            MemStack::new(&mut buffer),
            Default::default(),
        )
        .map_err(|e| singular(format!("{e:?} (a part of the mesh with markers is degenerate)")))?;
    let llt = LltRef::<usize, f64>::new(&symbolic, &values);
    let scratch = symbolic.solve_in_place_scratch::<f64>(BLOCK, Par::Seq);
    b.par_chunks_mut(n * BLOCK).try_for_each(|block| -> Result<()> {
        let cols = block.len() / n;
        let mut x = Mat::<f64>::from_fn(n, cols, |i, j| block[j * n + i]);
        let mut buffer = MemBuffer::try_new(scratch).map_err(|_| singular("out of memory".into()))?;
        llt.solve_in_place_with_conj(Conj::No, x.as_mut(), Par::Seq, MemStack::new(&mut buffer));
        for j in 0..cols {
            for i in 0..n {
                block[j * n + i] = x[(i, j)];
            }
        }
        Ok(())
    })?;
    Ok(b)
}

/// The norm at each vertex of the discrete Laplace-Beltrami operator `M⁻¹ L` applied to `field`
/// (`vertices x 3`, per OBJ vertex), over the welded mesh: a crease in a displacement or error
/// field shows as a peak, a smooth field stays near zero.
pub fn laplacian_norms(positions: &[f32], triangles: &[[u32; 3]], field: &[f64]) -> Vec<f64> {
    let welded = Welded::new(positions, triangles);
    let lap = Laplacian::new(&welded.positions, &welded.triangles);
    let wn = welded.vertices();
    let mut value = vec![[0.0f64; 3]; wn];
    let mut seen = vec![false; wn];
    for (v, &w) in welded.of.iter().enumerate() {
        if !seen[w as usize] {
            seen[w as usize] = true;
            value[w as usize] = [field[v * 3], field[v * 3 + 1], field[v * 3 + 2]];
        }
    }
    let norms: Vec<f64> = (0..wn)
        .map(|v| {
            if lap.mass[v] <= 0.0 {
                return 0.0;
            }
            let mut acc = [0.0f64; 3];
            for (u, l) in lap.row(v) {
                (0..3).for_each(|a| acc[a] += l * value[u as usize][a]);
            }
            (acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]).sqrt() / lap.mass[v]
        })
        .collect();
    welded.of.iter().map(|&w| norms[w as usize]).collect()
}
