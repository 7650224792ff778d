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

/// The most entries the assembled `A_uu` may have: this many per unknown, plus
/// [`ENTRIES_FLOOR`]. Row `m` of `L` adds an entry for every pair of unknowns on it, so a vertex
/// on `t` triangles adds about `t² / 2`: a mesh whose vertices each sit on a few dozen triangles
/// needs about 28 per unknown (on the ICT-FaceKit head and the sample face), while a vertex on tens of thousands of
/// triangles (a fan, a face of that many corners) would need gigabytes. Such a mesh is refused
/// before anything is allocated.
pub const ENTRIES_PER_UNKNOWN: f64 = 64.0;

/// Entries allowed on any mesh, whatever its size: a pole on 2,800 triangles.
pub const ENTRIES_FLOOR: f64 = 4_194_304.0;

/// The most values the Cholesky factor may have: this many per unknown, plus [`FACTOR_FLOOR`].
/// A surface's factor grows as `n log n` (91 per unknown on the sample face, 101 on the ICT-FaceKit head);
/// triangles that tie distant skin together make it dense, `n² / 2`, and it is refused before the
/// values are allocated.
pub const FACTOR_PER_UNKNOWN: f64 = 400.0;

/// Factor values allowed on any mesh, whatever its size (a dense block of 5,800 unknowns).
pub const FACTOR_FLOOR: f64 = 16_777_216.0;

/// Bytes per assembled entry of `A_uu`: the triplet, then its place in the compressed matrix.
const ENTRY_BYTES: f64 = 48.0;

/// Bytes per value of the Cholesky factor: the value, its row index and the numeric scratch.
const FACTOR_BYTES: f64 = 16.0;

impl Biharmonic {
    /// Solves for the deformation of markers at `vertices` (OBJ vertices, one per marker) over
    /// `positions` (`vertices x 3`) and `triangles`.
    pub fn new(positions: &[f32], triangles: &[[u32; 3]], vertices: &[u32], opts: &BiharmonicOptions) -> Result<Self> {
        let welded = Welded::new(positions, triangles);
        let wn = welded.vertices();
        let mut role = marker_roles(&welded, vertices)?;
        let (part, part_count) = parts(wn, &welded.triangles);
        let mut marked = vec![false; part_count];
        for (w, r) in role.iter().enumerate() {
            if matches!(r, Role::Marker(_)) {
                marked[part[w] as usize] = true;
            }
        }
        let still_parts = marked.iter().filter(|&&m| !m).count();

        let graph = Graph::new(&welded.positions, &welded.triangles);
        let seeds: Vec<u32> = vertices.iter().map(|&v| welded.of[v as usize]).collect();
        let (nearest, spacing) = nearest_and_spacing(&graph, &seeds);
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
        let held = (0..wn).filter(|&w| role[w] == Role::Held && marked[part[w] as usize]).count();
        check_entries(&lap, &role, &welded)?;
        let (triplets, rhs) = assemble(&lap, &role, nu, vertices.len());
        let weights = if nu == 0 { Vec::new() } else { solve(nu, triplets, rhs)? };

        let deformation = rows(&welded.of, &role, &weights, nu, vertices.len(), radius);
        Ok(Biharmonic { deformation, radius, spacing, solved: nu, held, still_parts })
    }
}

/// Each welded vertex's role with the markers placed (the rest held until chosen as unknowns);
/// two markers on one welded vertex are refused.
fn marker_roles(welded: &Welded, vertices: &[u32]) -> Result<Vec<Role>> {
    let n = welded.of.len();
    let mut role = vec![Role::Held; welded.vertices()];
    let mut owner = vec![u32::MAX; welded.vertices()];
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
    Ok(role)
}

/// The geodesic distance from each vertex to its nearest marker (one multi-source search), and
/// the median distance from a marker to its nearest neighbouring marker: neighbouring markers
/// meet across the edges between their territories.
fn nearest_and_spacing(graph: &Graph, seeds: &[u32]) -> (Vec<f32>, f32) {
    let (nearest, territory) = graph.nearest_seed(seeds);
    let mut spacing_of = vec![f32::INFINITY; seeds.len()];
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
    (nearest, spacing)
}

/// Refuses a system with more entries than [`ENTRIES_PER_UNKNOWN`] allows, before any is
/// allocated: row `m` of `L` adds one for every pair of unknowns on it, so a vertex with `s`
/// unknown neighbours adds `s (s + 1) / 2`. The message names the vertex that adds most (its
/// first vertex of the caller's numbering) and how many triangles it is on.
fn check_entries(lap: &Laplacian, role: &[Role], welded: &Welded) -> Result<()> {
    let mut total = 0.0f64;
    let (mut worst, mut worst_entries) = (0usize, 0.0f64);
    for m in 0..role.len() {
        let s = lap.row(m).filter(|&(i, _)| matches!(role[i as usize], Role::Solved(_))).count() as f64;
        let entries = s * (s + 1.0) / 2.0;
        total += entries;
        if entries > worst_entries {
            (worst, worst_entries) = (m, entries);
        }
    }
    let unknowns = role.iter().filter(|r| matches!(r, Role::Solved(_))).count() as f64;
    let most = ENTRIES_PER_UNKNOWN * unknowns + ENTRIES_FLOOR;
    if total <= most {
        return Ok(());
    }
    let triangles = welded.triangles.iter().filter(|t| t.contains(&(worst as u32))).count();
    let vertex = welded.of.iter().position(|&w| w as usize == worst).unwrap_or(worst);
    Err(Error::Invalid(format!(
        "vertex {vertex} of the mesh is on {triangles} triangles: the biharmonic deformation would \
         need {} for its system, {} at most on a mesh of this size; mend the mesh there, or build \
         with --deform fpd",
        crate::limits::human(total * ENTRY_BYTES),
        crate::limits::human(most * ENTRY_BYTES)
    )))
}

/// `A_uu`'s lower triangle and `-A_uk` (column-major, `unknowns x markers`), from
/// `A = sum_m L[:, m] L[m, :] / M_m`.
fn assemble(lap: &Laplacian, role: &[Role], nu: usize, nk: usize) -> (Vec<Triplet<usize, usize, f64>>, Vec<f64>) {
    // Vertices of zero area keep a tiny mass, so M⁻¹ stays finite.
    let mean_mass = lap.mass.iter().sum::<f64>() / role.len().max(1) as f64;
    let floor = (mean_mass * 1e-9).max(f64::MIN_POSITIVE);
    let mut triplets: Vec<Triplet<usize, usize, f64>> = Vec::new();
    let mut rhs = vec![0.0f64; nu * nk];
    for m in 0..role.len() {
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
    (triplets, rhs)
}

/// The deformation's rows per OBJ vertex (`of`: its welded vertex): a marker's vertex follows its
/// marker, an unknown its solved weights (`weights`: column-major, `nu x nk`), a held one nothing.
fn rows(of: &[u32], role: &[Role], weights: &[f64], nu: usize, nk: usize, radius: f32) -> Deformation {
    let mut offsets = Vec::with_capacity(of.len() + 1);
    let mut entries = Vec::new();
    offsets.push(0u32);
    for &w in of {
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
    Deformation { markers: nk, offsets, entries, radii: vec![radius; nk] }
}

/// Solves `A X = B` for `B` given column-major (`n x k`), `A` symmetric positive definite given by
/// its lower triangle.
fn solve(n: usize, lower: Vec<Triplet<usize, usize, f64>>, mut b: Vec<f64>) -> Result<Vec<f64>> {
    let singular = |what: String| Error::Invalid(format!("the biharmonic system cannot be solved: {what}"));
    let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &lower).map_err(|e| singular(format!("{e:?}")))?;
    drop(lower);
    let symbolic = factorize_symbolic_cholesky(a.symbolic(), Side::Lower, Default::default(), Default::default())
        .map_err(|e| singular(format!("{e:?}")))?;
    let (values, most) = (symbolic.len_val() as f64, FACTOR_PER_UNKNOWN * n as f64 + FACTOR_FLOOR);
    if values > most {
        return Err(Error::Invalid(format!(
            "the biharmonic deformation's factor would need {}, {} at most on a mesh of this size: the \
             mesh's triangles tie distant vertices together; mend the mesh, or build with --deform fpd",
            crate::limits::human(values * FACTOR_BYTES),
            crate::limits::human(most * FACTOR_BYTES)
        )));
    }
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
