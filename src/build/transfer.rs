//! Carrying the capture's motion onto the mesh: which face the targets move from (the base), and
//! how each marker's displacement is scaled onto a face of other proportions.
//!
//! The mesh is the actor's when the bound markers sit on their vertices after the
//! expression-free similarity; then the base is the mesh deformed to the mean marker shape, which
//! corrects the mesh to the capture. On any other face that would press the actor's face shape
//! into the character, so the base is the mesh itself plus, with a neutral, the transferred mean
//! expression `mean - neutral`.

use serde::Serialize;

use super::neutral::NeutralReport;
use crate::layout::TransferScale;
use crate::mesh::bind::rms_spread as spread;
use crate::mesh::{Binding, Mesh, Similarity};
use crate::mocap::Units;
use crate::model::Model;

/// The shape residual (mm RMS) up to which the mesh is taken for the actor's own face. Measured
/// (docs/method.md, "A character is not the actor"): the actor's own heads fit to 0.0-0.5 mm,
/// other faces at 1.6 mm and more; a mesh wrongly taken for another face loses little (it keeps its
/// own shape), one wrongly taken for the actor's takes the actor's shape, so the line sits low.
pub const ACTOR_RESIDUAL_MM: f64 = 1.0;

/// The face the targets move from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Base {
    /// The mesh deformed so the bound markers sit at the mean marker shape (the actor's mesh).
    MeanMarkers,
    /// The mesh plus the transferred mean expression, `mean - neutral`.
    Neutral,
    /// The mesh as it is, taken as the take's mean face (another face, and no neutral given).
    Mesh,
}

/// How the capture was carried onto the mesh.
#[derive(Debug, Clone, Serialize)]
pub struct TransferReport {
    /// RMS distance (mm) of the bound markers from their vertices once the fitted shape (the
    /// neutral, or the take's mean) has its expression in the capture's blendshapes taken out:
    /// how far the mesh is from the actor's face. With too few bound markers for that, the
    /// distance of the markers the similarity was fitted to (the stillest or rigid ones).
    pub shape_residual_mm: f64,
    /// The largest distance of the markers the similarity was fitted to (mm), as fitted.
    pub shape_residual_max_mm: f64,
    /// Whether the mesh was taken for the actor's own face ([`ACTOR_RESIDUAL_MM`]).
    pub actor_mesh: bool,
    /// On the actor's own head, the expression the fitted shape carries: its blendshapes of a
    /// tenth of a sigma or more, largest first (sigmas). A real actor's neutral is never quite
    /// neutral; this leftover is kept out of the similarity.
    pub fitted_expression: Vec<(String, f64)>,
    /// Without a neutral, when the layout leaves markers to place: the frame they were placed
    /// from, the one whose bound markers sit closest to their vertices.
    pub placed_from: Option<super::quiet::PlacedFrom>,
    /// The face the targets move from.
    pub base: Base,
    /// The neutral used, when one was given.
    pub neutral: Option<NeutralReport>,
    /// How displacements were scaled.
    pub scale: TransferScale,
    /// Per region, the factor on top of the similarity's scale (1 with `similarity`).
    pub region_scales: Vec<(String, f64)>,
}

/// Per region, the ratio of its bound vertices' spread on the mesh to its markers' spread in
/// `shape` mapped by the similarity; 1 where fewer than 3 of its markers are bound.
pub(super) fn region_scales(model: &Model, binding: &Binding, shape: &[[f64; 3]], mesh: &Mesh) -> Vec<f64> {
    let s = binding.similarity;
    model
        .regions
        .iter()
        .enumerate()
        .map(|(i, _)| {
            let markers = model.offsets[i] / 3..model.offsets[i + 1] / 3;
            let bound: Vec<usize> = markers.filter(|&m| binding.markers[m].bound).collect();
            if bound.len() < 3 {
                return 1.0;
            }
            let on_mesh: Vec<[f64; 3]> =
                bound.iter().map(|&m| mesh.position(binding.markers[m].vertex as usize).map(f64::from)).collect();
            let captured: Vec<[f64; 3]> = bound.iter().map(|&m| s.point(shape[m])).collect();
            let (a, b) = (spread(&on_mesh), spread(&captured));
            if a > 0.0 && b > 0.0 {
                a / b
            } else {
                1.0
            }
        })
        .collect()
}

/// Per marker (model order), the factor on the similarity's scale: its region's.
pub(super) fn marker_scales(model: &Model, region_scales: &[f64]) -> Vec<f64> {
    let mut out = vec![1.0; model.markers.len()];
    for (i, &r) in region_scales.iter().enumerate() {
        out[model.offsets[i] / 3..model.offsets[i + 1] / 3].fill(r);
    }
    out
}

/// A capture displacement of marker `m` carried into the mesh frame (mesh units).
pub(super) fn carry(s: &Similarity, scales: &[f64], m: usize, d: [f64; 3]) -> [f64; 3] {
    s.vector(d).map(|x| x * scales[m])
}

/// Per marker (model order), the offset (mesh units) of its vertex from the static mesh to the
/// base face.
pub(super) fn base_offsets(
    base: Base,
    binding: &Binding,
    mesh: &Mesh,
    mean: &[[f64; 3]],
    neutral: Option<&[[f64; 3]]>,
    scales: &[f64],
) -> Vec<f32> {
    let s = binding.similarity;
    let mut out = Vec::with_capacity(mean.len() * 3);
    for (m, (b, p)) in binding.markers.iter().zip(mean).enumerate() {
        let offset = match (base, neutral) {
            (Base::MeanMarkers, _) => {
                // The marker goes to its mean position; its vertex stays its offset below it.
                let (q, r) = (s.point(*p), mesh.position(b.vertex as usize).map(f64::from));
                [0, 1, 2].map(|a| q[a] - (r[a] + b.lift[a]))
            }
            (Base::Neutral, Some(n)) => carry(&s, scales, m, [p[0] - n[m][0], p[1] - n[m][1], p[2] - n[m][2]]),
            (Base::Neutral, None) | (Base::Mesh, _) => [0.0; 3],
        };
        out.extend(offset.map(|x| x as f32));
    }
    out
}

/// Millimetres per mesh unit.
pub(super) fn mm(units: Units) -> f64 {
    units.factor_to(Units::Millimeters)
}
