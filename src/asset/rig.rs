//! A user's blendshape rig driven by the capture: what the file carries so that its weights can
//! be turned back into markers, and the clip that build adds to the rig.

use serde::{Deserialize, Serialize};

use super::HeadTrack;
use crate::error::Problems;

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

    /// Every disagreement of the arrays with the name count and `markers`, at JSON paths under
    /// `at`.
    pub(crate) fn problems(&self, markers: usize, at: &str, out: &mut Problems) {
        let n = self.names.len();
        let mut size = |key: &str, found: usize, expected: usize, why: String| {
            if found != expected {
                out.push(format!("{at}.{key}"), format!("{found} values"), Some(format!("{expected} ({why})")));
            }
        };
        size("bounds", self.bounds.len(), n, "one per shape".into());
        size("origin", self.origin.len(), markers * 3, format!("{markers} markers x 3"));
        size("basis", self.basis.len(), markers * 3 * n, format!("{markers} markers x 3 x {n} shapes"));
        let arrays = [("origin", &self.origin), ("basis", &self.basis)];
        for (key, values) in arrays {
            if let Some(i) = values.iter().position(|x| !x.is_finite()) {
                out.push(format!("{at}.{key}[{i}]"), values[i].to_string(), Some("a finite number".into()));
            }
        }
        if let Some(i) = self.bounds.iter().position(|[lo, hi]| !(lo.is_finite() && hi.is_finite() && lo <= hi)) {
            let [lo, hi] = self.bounds[i];
            out.push(format!("{at}.bounds[{i}]"), format!("[{lo}, {hi}]"), Some("finite, low <= high".into()));
        }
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
