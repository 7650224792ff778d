//! Feature-point based mesh deformation (Kshirsagar, Garchery and Magnenat-Thalmann 2000,
//! "Feature point based mesh deformation applied to MPEG-4 facial animation").
//!
//! Each feature point (a marker's vertex on the mesh) reaches the surface around it up to a
//! geodesic radius `r_i`: the distance to its nearest other feature point. A vertex at geodesic
//! distance `d < r_i` gets the raw weight `w_i = sin(pi/2 (1 - d / r_i))` (the sine of the
//! inverted proportional distance). Its displacement is `sum_i w_i dP_i / max(1, sum_i w_i)`:
//! normalised where feature points overlap, so that a uniform motion moves the surface uniformly,
//! and fading to zero at the edge of reach. So the deformation is linear in the marker
//! displacements, a vertex at a feature point moves exactly with its marker (no other feature
//! point reaches it), vertices no feature point reaches do not move, and it is continuous. The
//! distances are geodesic, so motion does not jump across the open mouth or an eye opening.
//!
//! Radii tied to the nearest feature point leave gaps between sparse markers, where the surface
//! would lag behind; a second, filling layer with the same falloff over `FILL_REACH` radii takes
//! the share the first leaves, `(1 - min(1, sum_i w_i)) sum_i u_i dP_i / max(1, sum_i u_i)`, where
//! `u_i` also fades out smoothly where the vertex is `FILL_RATIO` times further from feature point
//! `i` than from its nearest one (so the filling layer does not carry the upper lip around the
//! corner of the mouth onto the lower lip). At a feature point the first layer sums to 1, so the
//! point still moves exactly with its marker.
//!
//! The weights are a sparse `vertices x markers` matrix, computed once; every morph target is a
//! product with it.

use rayon::prelude::*;

use super::geodesic::{Graph, Search};
use crate::error::{Error, Result};

/// Deformation weights, rows by vertex: a vertex moves by the weighted sum of the marker
/// displacements (both methods produce this).
#[derive(Debug, Clone, PartialEq)]
pub struct Deformation {
    /// Number of feature points (markers).
    pub markers: usize,
    /// Row starts: vertex `v`'s weights are `entries[offsets[v]..offsets[v + 1]]`.
    pub offsets: Vec<u32>,
    /// `(marker, weight)` pairs, by vertex, then by marker.
    pub entries: Vec<(u32, f32)>,
    /// Geodesic reach of each feature point (mesh units): its falloff radius (feature-point
    /// deformation), or the hold radius (biharmonic).
    pub radii: Vec<f32>,
}

/// How far beyond its radius a feature point's second, filling layer reaches (in radii).
pub const FILL_REACH: f32 = 2.0;
/// The filling layer of a feature point fades out where the vertex is this many times further
/// from it than from its nearest feature point (so no marker reaches past the markers of the
/// other side of the mouth).
pub const FILL_RATIO: f32 = 2.0;

impl Deformation {
    /// Computes the weights for feature points at `vertices` (one per marker, all distinct).
    pub fn new(positions: &[f32], triangles: &[[u32; 3]], vertices: &[u32]) -> Result<Deformation> {
        Self::with_fill(positions, triangles, vertices, FILL_REACH)
    }

    /// As [`Deformation::new`], with the filling layer reaching `fill` radii (0: none).
    pub fn with_fill(positions: &[f32], triangles: &[[u32; 3]], vertices: &[u32], fill: f32) -> Result<Deformation> {
        let graph = Graph::new(positions, triangles);
        let n = graph.vertices();
        let mut owner = vec![u32::MAX; n];
        for (i, &v) in vertices.iter().enumerate() {
            let slot = owner
                .get_mut(v as usize)
                .ok_or_else(|| Error::Invalid(format!("feature point {i} is at vertex {v}, past the {n} vertices")))?;
            if *slot != u32::MAX {
                return Err(Error::Invalid(format!("markers {} and {i} are bound to the same vertex {v}", *slot)));
            }
            *slot = i as u32;
        }
        // Per feature point: its radius (the distance to the nearest other feature point) and the
        // vertices within `max(1, fill)` radii, with their distances.
        let reach: Vec<(f32, Vec<(u32, f32)>)> = vertices
            .par_iter()
            .enumerate()
            .map_init(
                || Search::new(n),
                |search, (i, &v)| {
                    let mut found = Vec::new();
                    let mut radius = f32::INFINITY;
                    let outer = fill.max(1.0);
                    search.run(&graph, &[(v, 0.0)], f32::INFINITY, |u, d| {
                        if radius.is_infinite() && owner[u as usize] != u32::MAX && owner[u as usize] != i as u32 {
                            radius = d;
                        }
                        if d >= outer * radius {
                            return false;
                        }
                        found.push((u, d));
                        true
                    });
                    (radius, found)
                },
            )
            .collect();
        // A feature point alone on its piece of mesh reaches as far as a typical one does.
        let mut finite: Vec<f32> = reach.iter().map(|r| r.0).filter(|r| r.is_finite()).collect();
        finite.sort_by(f32::total_cmp);
        let typical = finite.get(finite.len() / 2).copied().unwrap_or(1.0);
        let radii: Vec<f32> = reach.iter().map(|r| if r.0.is_finite() { r.0 } else { typical }).collect();
        let falloff = |d: f32, r: f32| (std::f32::consts::FRAC_PI_2 * (1.0 - d / r)).sin();
        // Distance from every vertex to its nearest feature point (one multi-source search).
        let mut nearest = vec![f32::INFINITY; n];
        if fill > 0.0 {
            let seeds: Vec<(u32, f32)> = vertices.iter().map(|&v| (v, 0.0)).collect();
            Search::new(n).run(&graph, &seeds, f32::INFINITY, |u, d| {
                nearest[u as usize] = d;
                true
            });
        }
        let relative = |d: f32, u: u32| {
            let t = ((d / nearest[u as usize].max(f32::MIN_POSITIVE) - 1.0) / (FILL_RATIO - 1.0)).clamp(0.0, 1.0);
            1.0 - t * t * (3.0 - 2.0 * t)
        };
        // Per vertex: the near layer (radius r) and the filling layer (radius fill * r).
        let mut near: Vec<Vec<(u32, f32)>> = vec![Vec::new(); n];
        let mut far: Vec<Vec<(u32, f32)>> = vec![Vec::new(); n];
        for (i, (_, found)) in reach.iter().enumerate() {
            let r = radii[i];
            for &(u, d) in found {
                if d < r {
                    near[u as usize].push((i as u32, falloff(d, r)));
                }
                if fill > 0.0 && d < fill * r {
                    let w = falloff(d, fill * r) * relative(d, u);
                    if w > 0.0 {
                        far[u as usize].push((i as u32, w));
                    }
                }
            }
        }
        let mut offsets = Vec::with_capacity(n + 1);
        let mut entries = Vec::new();
        offsets.push(0u32);
        for (near, far) in near.into_iter().zip(far) {
            let s: f32 = near.iter().map(|e| e.1).sum();
            let u: f32 = far.iter().map(|e| e.1).sum();
            let rest = 1.0 - s.min(1.0);
            let mut row: Vec<(u32, f32)> = near.iter().map(|&(m, w)| (m, w / s.max(1.0))).collect();
            if rest > 0.0 {
                row.extend(far.iter().map(|&(m, w)| (m, rest * w / u.max(1.0))));
            }
            row.sort_by_key(|e| e.0);
            let mut merged: Vec<(u32, f32)> = Vec::with_capacity(row.len());
            for (m, w) in row {
                match merged.last_mut() {
                    Some(last) if last.0 == m => last.1 += w,
                    _ => merged.push((m, w)),
                }
            }
            entries.extend(merged.into_iter().filter(|e| e.1 > 0.0));
            offsets.push(entries.len() as u32);
        }
        Ok(Deformation { markers: vertices.len(), offsets, entries, radii })
    }

    /// Number of mesh vertices.
    pub fn vertices(&self) -> usize {
        self.offsets.len() - 1
    }

    /// The weights of vertex `v`.
    pub fn row(&self, v: usize) -> &[(u32, f32)] {
        &self.entries[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    /// Vertex displacements (`vertices x 3`) for marker displacements (`markers x 3`).
    pub fn apply(&self, markers: &[f32]) -> Vec<f32> {
        debug_assert_eq!(markers.len(), self.markers * 3);
        let mut out = vec![0.0f32; self.vertices() * 3];
        out.par_chunks_mut(3).enumerate().for_each(|(v, o)| {
            for &(m, w) in self.row(v) {
                for a in 0..3 {
                    o[a] += w * markers[m as usize * 3 + a];
                }
            }
        });
        out
    }
}
