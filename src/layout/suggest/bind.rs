//! The suggestion's markers on the user's mesh, with no marker bound by hand: the capture placed
//! on the mesh by its axes and ICP ([`crate::mesh::align`]), the pose of the take that lies
//! closest to the surface (the mesh is at rest, most frames are not), and every marker given the
//! free vertex nearest its closest surface point.
//!
//! The non-rigid registration that places unbound markers beside bound ones is not used: with no
//! marker bound, nothing holds the markers from sliding along the skin, and on the ICT head they
//! slid by centimetres where the fit alone leaves them within a millimetre.

use nalgebra::Vector3;
use serde::Serialize;

use super::Suggestion;
use crate::error::{Error, Result};
use crate::mesh::align::{self, Alignment};
use crate::mesh::register::SurfaceIndex;
use crate::mesh::{Mesh, Similarity};
use crate::mocap::Units;

/// One marker's suggested vertex.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlacedMarker {
    /// The marker.
    pub label: String,
    /// Its vertex on the mesh.
    pub vertex: usize,
    /// Distance (mm) of the marker, placed on the mesh by the fit, from the surface.
    pub distance: f64,
    /// From 1 (the marker lies on the surface as closely as the fit's typical marker) toward 0
    /// (it lies several times farther off): which vertices to check first.
    pub confidence: f64,
}

/// Where the suggestion put the markers on a mesh, and the evidence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SuggestedBinding {
    /// The capture-to-mesh fit.
    pub alignment: Alignment,
    /// The frame of the first take whose marker shape lies closest to the surface, or `None`
    /// when the take's mean shape lies closer (or no frame saw every marker); each region then
    /// took its own closest frame.
    pub frame: Option<usize>,
    /// The mesh's units, and whether they were guessed from its size.
    pub mesh_units: (Units, bool),
    /// One per modelled marker, in the model's order.
    pub markers: Vec<PlacedMarker>,
}

/// One marker shape of the take, in the model's order.
type Pose = Vec<[f64; 3]>;

/// Poses closest to the surface under the mean's fit that are each fitted.
const FITTED: usize = 8;

/// Poses of the first take kept for binding at most, evenly spaced.
pub(super) const POSES: usize = 256;

/// The units a face mesh is in, from its size: the one that makes its largest extent between 8
/// and 60 cm (a face mask to a whole head with its neck).
pub fn units_from_size(mesh: &Mesh) -> Option<Units> {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in mesh.positions.chunks_exact(3) {
        (0..3).for_each(|a| (lo[a], hi[a]) = (lo[a].min(p[a]), hi[a].max(p[a])));
    }
    let extent = (0..3).map(|a| (hi[a] - lo[a]) as f64).fold(0.0, f64::max);
    [Units::Millimeters, Units::Centimeters, Units::Meters]
        .into_iter()
        .find(|u| (0.08..=0.6).contains(&(extent * u.meters())))
}

/// RMS distance of `points` from the surface.
fn surface_rms(index: &SurfaceIndex, points: impl Iterator<Item = Vector3<f64>>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for p in points {
        sum += index.closest(p).map_or(0.0, |(_, d)| d * d);
        n += 1;
    }
    (sum / n.max(1) as f64).sqrt()
}

/// The confidence of a marker `distance` from the surface when the fit's typical one is `rms`.
fn confidence(distance: f64, rms: f64) -> f64 {
    let x = distance / (3.0 * rms.max(f64::MIN_POSITIVE));
    (-0.5 * x * x).exp()
}

impl Suggestion {
    /// Binds the suggestion's markers to `mesh` (in `units`, or guessed from its size) and puts
    /// the binding in its layout: `[bind]` and `mesh_units`.
    pub fn bind(&mut self, mesh: &Mesh, units: Option<Units>) -> Result<&SuggestedBinding> {
        let guessed = units.is_none();
        let mesh_units = units.or_else(|| units_from_size(mesh)).ok_or_else(|| {
            Error::Invalid("the mesh is not the size of a face in mm, cm or m: give its units".into())
        })?;
        let capture = self.layout.mocap_units.unwrap_or_default();
        let scale = capture.factor_to(mesh_units);
        let index = SurfaceIndex::new(&mesh.positions, &mesh.triangles());
        let model = &self.model;
        let mean: Vec<[f64; 3]> = model.mean().chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let motion = model.marker_motion();
        let coarse = align::align(mesh, &index, &mean, &motion, scale)?;
        let (frame, similarity, pose) = self.rest_pose(&index, &mean, coarse.similarity)?;
        // Each region at its own rest: the regions move apart (the lips while the brows are
        // still), so each takes the pose in which its markers lie closest to the surface.
        let pose = self.regions_at_rest(&index, &similarity, pose);
        let (similarity, rms) = align::refine(&index, &pose, similarity);
        let alignment = Alignment { similarity, rms, ..coarse };
        let points: Vec<Vector3<f64>> = pose.iter().map(|p| Vector3::from(similarity.point(*p))).collect();
        let to_mm = mesh_units.factor_to(Units::Millimeters);
        let mut taken = std::collections::HashSet::new();
        let mut markers = Vec::with_capacity(points.len());
        for (m, p) in points.iter().enumerate() {
            let (surface, off) = index.closest(*p).unwrap_or((*p, 0.0));
            let near = |v: usize| (Vector3::from(mesh.position(v).map(f64::from)) - surface).norm();
            let vertex = (0..mesh.vertices())
                .filter(|v| !taken.contains(v))
                .min_by(|&a, &b| near(a).total_cmp(&near(b)))
                .ok_or_else(|| Error::Invalid("the mesh has fewer vertices than the capture has markers".into()))?;
            taken.insert(vertex);
            markers.push(PlacedMarker {
                label: model.markers[m].clone(),
                vertex,
                distance: off * to_mm,
                confidence: confidence(off, rms),
            });
        }
        self.layout.mesh_units = Some(mesh_units);
        self.layout.bind = markers.iter().map(|m| (m.label.clone(), m.vertex)).collect();
        Ok(self.binding.insert(SuggestedBinding { alignment, frame, mesh_units: (mesh_units, guessed), markers }))
    }

    /// The pose closest to the mesh's rest, the one that lies closest to its surface, with its
    /// fit and its frame (`None`: the mean). The poses share the stabilized frame, so the
    /// mean's fit `start` ranks them, and the few closest are each fitted.
    fn rest_pose(
        &self,
        index: &SurfaceIndex,
        mean: &Pose,
        start: Similarity,
    ) -> Result<(Option<usize>, Similarity, Pose)> {
        let lies = |pose: &[[f64; 3]]| surface_rms(index, pose.iter().map(|p| Vector3::from(start.point(*p))));
        let mut ranked: Vec<(f64, Option<usize>, &Pose)> =
            self.poses.iter().map(|(f, pose)| (lies(pose), Some(*f), pose)).collect();
        ranked.push((lies(mean), None, mean));
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
        let fitted = ranked.iter().take(FITTED).map(|&(_, frame, pose)| {
            let (s, rms) = align::refine(index, pose, start);
            (rms, frame, s, pose)
        });
        let (_, frame, similarity, pose) = fitted
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .ok_or_else(|| Error::Invalid("no pose of the take to bind".into()))?;
        Ok((frame, similarity, pose.clone()))
    }

    /// `pose` with each region's markers taken from the pose of [`Suggestion::poses`] in which
    /// they lie closest to the surface under `similarity`.
    fn regions_at_rest(&self, index: &SurfaceIndex, similarity: &Similarity, mut pose: Vec<[f64; 3]>) -> Vec<[f64; 3]> {
        let model = &self.model;
        let offsets = &model.offsets;
        for r in 0..model.regions.len() {
            let markers = offsets[r] / 3..offsets[r + 1] / 3;
            let rms =
                |p: &[[f64; 3]]| surface_rms(index, markers.clone().map(|m| Vector3::from(similarity.point(p[m]))));
            let mut best = rms(&pose);
            let mut from = None;
            for (_, other) in &self.poses {
                let r = rms(other);
                if r < best {
                    (best, from) = (r, Some(other));
                }
            }
            if let Some(other) = from {
                pose[markers.clone()].copy_from_slice(&other[markers]);
            }
        }
        pose
    }
}
