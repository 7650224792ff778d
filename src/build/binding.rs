//! The markers on the mesh: what binding is given (each marker's mean position, how much it
//! moves, the rigid head markers) and what the build warns about its result.

use crate::error::Result;
use crate::layout::Layout;
use crate::mesh::{self, Binding, Mesh};
use crate::mocap::stabilize::HeadMotion;
use crate::mocap::Units;
use crate::model::Model;

/// What the warnings are measured against.
#[derive(Debug, Clone, Copy)]
pub(super) struct Context {
    /// Units of the mesh.
    pub mesh_units: Units,
    /// Distance (mesh units) above which a marker's distance from the surface is warned about.
    pub warn_distance: Option<f64>,
}

/// Binds the model's markers, at `shape` (the mean shape, or the actor's neutral when
/// `neutral`), to `mesh` ([`mesh::bind`]) and adds a warning for every marker far from the
/// surface and for a capture-to-mesh fit that does not fit.
pub(super) fn bind_markers(
    model: &Model,
    motion: &HeadMotion,
    mesh: &Mesh,
    layout: &Layout,
    (shape, neutral): (&[[f64; 3]], bool),
    context: Context,
    warnings: &mut Vec<String>,
) -> Result<Binding> {
    let stillness = model.marker_motion();
    // The rigid markers in the stabilized frame are head-motion removal's reference shape, when
    // the layout names them (without [stabilize] every face marker is used, which is not rigid).
    let rigid: Vec<(String, [f64; 3])> = if layout.stabilize.is_empty() {
        Vec::new()
    } else {
        motion
            .labels
            .iter()
            .zip(motion.reference.chunks_exact(3))
            .map(|(l, p)| (l.clone(), [p[0] as f64, p[1] as f64, p[2] as f64]))
            .collect()
    };
    let per_mm = 1.0 / context.mesh_units.factor_to(Units::Millimeters);
    let offsets = |label: &str| layout.offsets.of(label) * per_mm;
    let input = mesh::BindInput {
        labels: &model.markers,
        mean: shape,
        motion: &stillness,
        rigid: &rigid,
        neutral,
        offsets: &offsets,
    };
    let binding = mesh::bind(mesh, input, &layout.bind)?;
    let units = context.mesh_units;
    let limit = context.warn_distance.unwrap_or(0.5 / units.meters() * 0.01);
    for m in binding.markers.iter().filter(|m| m.distance > limit) {
        warnings.push(format!("marker {} is {:.3} {units} from the mesh surface", m.label, m.distance));
    }
    warnings.extend(binding.fit.note.clone());
    if binding.fit.rms_residual > 0.5 * limit {
        warnings.push(format!(
            "the capture-to-mesh fit to the {} markers {} is off by {:.3} {units} RMS ({:.3} at most): \
             check their [bind] vertices",
            binding.fit.source,
            mesh::bind::list_labels(&binding.fit.markers),
            binding.fit.rms_residual,
            binding.fit.max_residual
        ));
    }
    Ok(binding)
}
