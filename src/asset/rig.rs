//! A user's blendshape rig driven by the capture: what the file carries so that its weights can
//! be turned back into markers, and the clip that build adds to the rig.

use serde::{Deserialize, Serialize};

use super::HeadTrack;

/// The rig's shapes at the markers, as the build solved them: enough to turn the rig's weights
/// back into marker positions without the rig's vertices (a tool may renumber those).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigModel {
    /// The rig's target names, in target order.
    pub names: Vec<String>,
    /// Per shape, its range `[lo, hi]`.
    pub bounds: Vec<[f64; 2]>,
    /// Shapes the solve held (unobservable or named in `[rig] hold`), with their value.
    pub held: Vec<(String, f64)>,
    /// Where the model's markers sit with every weight at 0, `markers x 3`, in the mesh frame
    /// (mesh units).
    pub origin: Vec<f64>,
    /// Each shape's displacement at each marker, carried back to the capture's scale,
    /// `(markers x 3) x shapes` row-major, mesh units per unit weight.
    pub basis: Vec<f64>,
}

impl RigModel {
    /// The marker positions of `weights` (target order), `markers x 3`, in the mesh frame.
    pub fn markers(&self, weights: &[f64]) -> Vec<f64> {
        let n = self.names.len();
        self.origin
            .iter()
            .zip(self.basis.chunks_exact(n.max(1)))
            .map(|(o, row)| o + row.iter().zip(weights).map(|(b, w)| b * w).sum::<f64>())
            .collect()
    }

    /// Checks the shapes of the arrays against the name count and `markers`.
    pub fn check(&self, markers: usize) -> Result<(), String> {
        let n = self.names.len();
        if self.bounds.len() != n || self.origin.len() != markers * 3 || self.basis.len() != markers * 3 * n {
            return Err(format!(
                "the rig block has {} bounds, {} origin and {} basis values for {n} shapes and {markers} markers",
                self.bounds.len(),
                self.origin.len(),
                self.basis.len()
            ));
        }
        if !self.origin.iter().chain(&self.basis).chain(self.bounds.iter().flatten()).all(|x| x.is_finite()) {
            return Err("the rig block holds a number that is not finite".into());
        }
        Ok(())
    }
}

/// The capture as a clip of the user's rig: what the glTF layer adds to the rig's file.
#[derive(Debug, Clone)]
pub struct RigClip {
    /// The animation's name (the take's).
    pub name: String,
    /// Frame rate (Hz); key `f` is at `f / rate`.
    pub rate: f64,
    /// Shapes per frame (the rig's target count).
    pub shapes: usize,
    /// Weights, `frames x shapes`, as the rig stores them.
    pub weights: Vec<f32>,
    /// The weights reduced to Catmull-Rom keys, written as glTF `CUBICSPLINE` in place of a
    /// key per frame.
    pub curve: Option<crate::model::CatmullRom>,
    /// Head motion in the face node's parent frame (m), when kept.
    pub head: Option<HeadTrack>,
    /// What `extras.orthoblend` carries (the capture's model and [`RigModel`]).
    pub model: super::AssetModel,
}

impl RigClip {
    /// Frames of the clip.
    pub fn frames(&self) -> usize {
        self.weights.len() / self.shapes.max(1)
    }
}
