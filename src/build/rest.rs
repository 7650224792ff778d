//! The mesh's rest face and the expression the fitting shape carries, in the capture's own
//! blendshapes ([`super::expression`]): on the actor's own head, the neutral (never quite
//! neutral on a real face) and the take's mean are the mesh's face plus an expression of the
//! model, which a different face is not.

use super::expression::{self, Fitted, Space};
use crate::error::Result;
use crate::mesh::{Binding, Mesh, Similarity};
use crate::model::Model;

/// How far an expression weight may go (sigmas of the capture): past the take's own range, not
/// so far that an identity is explained as an expression.
const REACH: f64 = 4.0;

/// Ridge on the expression's weights (mm² per sigma²): settles the blendshapes the bound markers
/// barely see without pulling the others off.
const RIDGE: f64 = 0.01;

/// Fits `shape` (model order, the capture's stabilized marker shape) onto the bound vertices of
/// `mesh` as the mesh's face plus an expression of the model's blendshapes, the similarity
/// corrected from the binding's; `None` when too few markers are bound for the blendshapes the
/// bound markers see. `to_mm` is millimetres per mesh unit.
pub(super) fn fit(
    model: &Model,
    binding: &Binding,
    mesh: &Mesh,
    shape: &[[f64; 3]],
    to_mm: f64,
) -> Result<Option<Fitted>> {
    let bound: Vec<bool> = binding.markers.iter().map(|b| b.bound).collect();
    let shapes = model.blendshapes();
    let (d, n) = (model.dims(), model.blendshape_names().len());
    let m = binding.markers.len();
    let target: Vec<[f64; 3]> = binding
        .markers
        .iter()
        .map(|b| {
            let p = mesh.position(b.vertex as usize);
            [0, 1, 2].map(|a| p[a] as f64 + b.lift[a])
        })
        .collect();
    let columns = |s: &Similarity| -> Vec<f64> {
        let mut b = vec![0.0; m * 3 * n];
        for j in 0..n {
            for k in 0..m {
                let v = s.vector([0, 1, 2].map(|a| shapes[j * d + k * 3 + a]));
                (0..3).for_each(|a| b[(k * 3 + a) * n + j] = v[a] * to_mm);
            }
        }
        b
    };
    let space = Space { columns: &columns, lo: vec![-REACH; n], hi: vec![REACH; n], ridge: RIDGE };
    expression::fit((shape, &target, &bound), binding.similarity, &space, to_mm)
}

/// The expression's blendshapes of at least a tenth of a sigma, largest first, in sigmas.
pub(super) fn largest(model: &Model, weights: &[f64]) -> Vec<(String, f64)> {
    let mut out: Vec<(String, f64)> = model
        .blendshape_names()
        .into_iter()
        .zip(weights)
        .filter(|(_, w)| w.abs() >= 0.1)
        .map(|(n, &w)| (n, w))
        .collect();
    out.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()).then_with(|| a.0.cmp(&b.0)));
    out
}
