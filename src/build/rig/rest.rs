//! The rig's rest face and the expression the fitting shape carries ([`super::super::expression`]
//! in the rig's own shapes): the actor's neutral, or the take's mean, is the rig's rest face plus
//! some expression within the rig's range.

use super::super::expression::{self, Fitted, Space};
use super::shapes::Shapes;
use crate::error::Result;
use crate::layout::Layout;
use crate::mesh::Binding;
use crate::mocap::Units;
use crate::rig::RigFace;

/// Whether the rig is the actor's face, and what decided it.
pub(super) struct Decided {
    pub actor: bool,
    /// The shape residual (the capture's mm): after the fitted expression, or the plain fit's
    /// with too few bound markers for the rig's shapes.
    pub shape_mm: f64,
    /// On the actor's rig, the fitted shape's expression ([`largest`]).
    pub expression: Vec<(String, f64)>,
}

/// Decides whether `rig` is the actor's face from `shape` (the neutral, or the take's mean) and
/// the binding; on the actor's face the binding's similarity becomes the one fitted with the
/// expression taken out.
pub(super) fn decide(
    shape: &[[f64; 3]],
    binding: &mut Binding,
    rig: &RigFace,
    layout: &Layout,
    units: Units,
) -> Result<Decided> {
    let vertices: Vec<usize> = binding.markers.iter().map(|b| b.vertex as usize).collect();
    let rig_mm = binding.similarity.scale / units.meters();
    let fitted = fit(shape, binding, rig, &Shapes::new(rig, &vertices, &layout.rig, rig_mm)?, rig_mm)?;
    let plain_mm = binding.fit.rms_residual * 1000.0 / rig_mm;
    let (actor, shape_mm, weights) = expression::decide(fitted, plain_mm, &mut binding.similarity);
    let expression = largest(&rig.names, &weights);
    Ok(Decided { actor, shape_mm, expression })
}

/// Fits `shape` (the capture's marker shape, stabilized, one point per marker of `binding`) as
/// the rig's rest face plus an expression within the rig's range over the bound markers, the
/// similarity corrected from the binding's; returns every rig shape's weight (held shapes at
/// their values); `None` when too few markers are bound for the shapes they see. The fitted
/// shape is a mean or one frame, dense with small weights, so the sparsity term stays off.
/// `rig_mm` is the rig's millimetres per millimetre of the capture that `shapes` was made with.
fn fit(shape: &[[f64; 3]], binding: &Binding, rig: &RigFace, shapes: &Shapes, rig_mm: f64) -> Result<Option<Fitted>> {
    let (basis, held) = shapes.basis();
    let bound: Vec<bool> = binding.markers.iter().map(|b| b.bound).collect();
    let mut all_held = vec![0.0; rig.names.len()];
    held.iter().for_each(|&(j, v)| all_held[j] = v);
    let fixed = shapes.displacement(&all_held);
    // Where each marker sits with the held shapes at their values and the others at 0.
    let target: Vec<[f64; 3]> = binding
        .markers
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let p = rig.mesh.position(b.vertex as usize);
            [0, 1, 2].map(|a| p[a] as f64 + b.lift[a] + fixed[k * 3 + a] * rig_mm / 1000.0)
        })
        .collect();
    let columns = |_: &crate::mesh::Similarity| basis.b.clone();
    let space = Space { columns: &columns, lo: basis.lo.clone(), hi: basis.hi.clone(), ridge: basis.lambda };
    let fitted = expression::fit((shape, &target, &bound), binding.similarity, &space, 1000.0 / rig_mm)?;
    Ok(fitted.map(|f| Fitted { weights: shapes.full_weights(&f.weights, &held, 1), ..f }))
}

/// Weights above [`SHOWN`], largest first, with their shapes' names.
pub(super) fn largest(names: &[String], weights: &[f64]) -> Vec<(String, f64)> {
    let mut out: Vec<(String, f64)> =
        names.iter().zip(weights).filter(|(_, &w)| w > SHOWN).map(|(n, &w)| (n.clone(), w)).collect();
    out.sort_by(|a, b| b.1.total_cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    out
}

/// The smallest weight of a fitted expression that the report lists.
const SHOWN: f64 = 0.01;
