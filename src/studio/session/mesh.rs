//! The face as the page draws it: the posed mesh, its targets per sigma, the markers and the
//! head motion in one array of words, and the region each vertex belongs to for picking.

use super::{groups, Session};
use crate::asset::TargetMap;

impl Session {
    /// The mesh, its targets per sigma, the markers and the head motion, as one little-endian
    /// array of 32-bit words (see [`Session::mesh_layout`] for the parts).
    pub fn mesh(&self) -> Vec<u8> {
        let p = &self.posed;
        let v = p.vertices();
        let mut out: Vec<u8> = Vec::new();
        let f32s = |out: &mut Vec<u8>, x: &[f32]| out.extend(x.iter().flat_map(|x| x.to_le_bytes()));
        let i32s = |out: &mut Vec<u8>, x: &mut dyn Iterator<Item = i32>| out.extend(x.flat_map(|x| x.to_le_bytes()));
        let mean = p.positions(&p.mean_weights());
        f32s(&mut out, &mean);
        let targets = self.per_sigma(&p.targets, v);
        targets.iter().for_each(|d| f32s(&mut out, d));
        i32s(&mut out, &mut p.triangles.iter().flatten().map(|&i| i as i32));
        i32s(&mut out, &mut p.weld().iter().map(|&i| i as i32));
        let markers = p.markers.as_ref().map(|m| {
            let at = p.marker_positions(&p.mean_weights()).unwrap_or_default();
            (m, at, m.labels.iter().map(|l| self.marker_region(l)).collect::<Vec<i32>>())
        });
        // Orthoblend's regions are where their markers are; a rig's groups, where they move.
        let regions = match &markers {
            Some((_, at, of)) if self.imported.model.rig.is_none() && !at.is_empty() => near_markers(&mean, at, of),
            _ => self.vertex_regions(&targets),
        };
        i32s(&mut out, &mut regions.into_iter());
        if let Some((m, at, of)) = &markers {
            f32s(&mut out, at);
            self.per_sigma(&m.targets, m.base.len() / 3).iter().for_each(|d| f32s(&mut out, d));
            i32s(&mut out, &mut of.iter().copied());
        }
        let head: Vec<f32> = (0..self.frames)
            .flat_map(|f| {
                let m = p.head_matrix(Some(f as f64 / self.rate));
                m.as_slice().iter().map(|&x| x as f32).collect::<Vec<_>>()
            })
            .collect();
        f32s(&mut out, &head);
        out
    }

    /// Morph target deltas (the posed mesh's, for `points` points) for one sigma of each of the
    /// asset's targets, in the order of the weight arrays; zero for a target the mesh lacks.
    fn per_sigma(&self, deltas: &[Vec<f32>], points: usize) -> Vec<Vec<f32>> {
        let p = &self.posed;
        TargetMap::new(&p.names, &self.imported.names)
            .of_target
            .iter()
            .map(|j| match *j {
                // Stored weight = stored(0) + sigma * slope.
                Some(j) => {
                    let slope = p.stored(j, 1.0) - p.stored(j, 0.0);
                    deltas[j].iter().map(|x| x * slope).collect()
                }
                None => vec![0.0; points * 3],
            })
            .collect()
    }

    /// The parts of [`Session::mesh`], in order, with their lengths in words.
    pub fn mesh_layout(&self) -> Vec<(&'static str, usize)> {
        let p = &self.posed;
        let (v, t) = (p.vertices(), self.imported.names.len());
        let m = p.markers.as_ref().map_or(0, |m| m.base.len() / 3);
        let mut parts = vec![
            ("mean", v * 3),
            ("targets", t * v * 3),
            ("triangles", p.triangles.len() * 3),
            ("weld", v),
            ("vertex_regions", v),
        ];
        if m > 0 {
            parts.extend([("marker_mean", m * 3), ("marker_targets", t * m * 3), ("marker_regions", m)]);
        }
        parts.push(("head", self.frames * 16));
        parts
    }

    /// The model region of the marker `label`, -1 for a marker no region has.
    fn marker_region(&self, label: &str) -> i32 {
        let model = &self.imported.model.model;
        model
            .markers
            .iter()
            .position(|l| l == label)
            .and_then(|j| model.offsets.iter().rposition(|&o| o <= j * 3))
            .map_or(-1, |r| r as i32)
    }

    /// Per vertex, the region whose blendshapes move it most (`targets` per sigma; -1: none moves
    /// it noticeably): what a click on the face selects.
    fn vertex_regions(&self, targets: &[Vec<f32>]) -> Vec<i32> {
        let v = self.posed.vertices();
        let mut best = vec![(0f32, -1i32); v];
        for (r, region) in groups::regions(&self.imported).iter().enumerate() {
            let mut score = vec![0f32; v];
            for t in region.blendshapes.iter().filter_map(|b| b.1) {
                for (s, d) in score.iter_mut().zip(targets[t].chunks_exact(3)) {
                    *s += d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                }
            }
            for (b, s) in best.iter_mut().zip(score) {
                if s > b.0 {
                    *b = (s, r as i32);
                }
            }
        }
        let most = best.iter().map(|b| b.0).fold(0f32, f32::max);
        // A vertex moved by less than 5% of the largest motion belongs to no region.
        best.iter().map(|&(s, r)| if s > most * 0.05f32.powi(2) { r } else { -1 }).collect()
    }
}

/// Per vertex, the region of the nearest marker when one is near (within 1.5 times the
/// markers' median spacing), else -1: the tint shows where each region's markers are (not
/// every vertex its blendshapes reach, such as the collar under the jaw), and a click there
/// picks the region.
fn near_markers(vertices: &[f32], markers: &[f32], regions: &[i32]) -> Vec<i32> {
    let points: Vec<&[f32]> = markers.chunks_exact(3).collect();
    let d2 = |a: &[f32], b: &[f32]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f32>();
    let nearest = |v: &[f32], skip: Option<usize>| {
        points
            .iter()
            .enumerate()
            .filter(|(j, _)| Some(*j) != skip)
            .map(|(j, q)| (d2(v, q), j))
            .fold((f32::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a })
    };
    let mut spacing: Vec<f32> = points.iter().enumerate().map(|(i, p)| nearest(p, Some(i)).0).collect();
    spacing.sort_by(f32::total_cmp);
    let reach = 1.5f32.powi(2) * spacing.get(spacing.len() / 2).copied().unwrap_or(0.0);
    vertices
        .chunks_exact(3)
        .map(|v| match nearest(v, None) {
            (d, j) if d <= reach => regions.get(j).copied().unwrap_or(-1),
            _ => -1,
        })
        .collect()
}
