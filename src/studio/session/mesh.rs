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
        f32s(&mut out, &p.positions(&p.mean_weights()));
        let targets = self.per_sigma(&p.targets, v);
        targets.iter().for_each(|d| f32s(&mut out, d));
        i32s(&mut out, &mut p.triangles.iter().flatten().map(|&i| i as i32));
        i32s(&mut out, &mut p.weld().iter().map(|&i| i as i32));
        i32s(&mut out, &mut self.vertex_regions(&targets).into_iter());
        if let Some(m) = &p.markers {
            f32s(&mut out, &p.marker_positions(&p.mean_weights()).unwrap_or_default());
            self.per_sigma(&m.targets, m.base.len() / 3).iter().for_each(|d| f32s(&mut out, d));
            let model = &self.imported.model.model;
            let region_of = |label: &str| -> i32 {
                model
                    .markers
                    .iter()
                    .position(|l| l == label)
                    .and_then(|j| model.offsets.iter().rposition(|&o| o <= j * 3))
                    .map_or(-1, |r| r as i32)
            };
            i32s(&mut out, &mut m.labels.iter().map(|l| region_of(l)));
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
