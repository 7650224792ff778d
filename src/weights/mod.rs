//! Takes of blendshape weights: a capture that is already a rig's weights rather than marker
//! positions, as an iPhone's ARKit face tracking writes it (Epic's Live Link Face app, 52 named
//! weights a frame with head and eye angles).
//!
//! [`live_link`] reads the app's CSV; [`names`] matches the take's shape names to a rig's across
//! the naming conventions (`EyeBlinkLeft`, `eyeBlinkLeft`, `eyeBlink_L`).

pub mod live_link;
pub mod names;

pub use names::{match_names, Matched, NameMatch};

/// A take of named weights on a uniform frame grid.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightTake {
    /// The shapes' names as the file gives them.
    pub names: Vec<String>,
    /// Frames per second of the grid the rows were placed on.
    pub rate: f64,
    /// `frames x names` weights; a frame without a face holds NaN.
    pub weights: Vec<f32>,
    /// Per frame, whether the tracker saw the face (a row with weights fell on it).
    pub seen: Vec<bool>,
    /// Per frame, head yaw, pitch and roll (radians, as the app writes them); zeros where the
    /// file has none.
    pub head: Vec<[f32; 3]>,
    /// Per frame, the left and then the right eye's yaw, pitch and roll (radians).
    pub eyes: Vec<[f32; 6]>,
    /// Seconds of the first row's timecode since midnight, where the file has a timecode.
    pub start: Option<f64>,
    /// The timecode's frames per second (the `FF` field's rate), where the file has a timecode.
    pub timecode_rate: Option<f64>,
}

impl WeightTake {
    /// Number of frames on the grid.
    pub fn frames(&self) -> usize {
        self.seen.len()
    }

    /// Frame `f`'s weights, in [`WeightTake::names`] order.
    pub fn frame(&self, f: usize) -> &[f32] {
        let n = self.names.len();
        &self.weights[f * n..(f + 1) * n]
    }

    /// Frames the tracker lost (no weights).
    pub fn lost(&self) -> usize {
        self.seen.iter().filter(|s| !**s).count()
    }

    /// The frame whose weights sum least: the quietest face of the take, the closest it comes to
    /// a neutral expression; `None` when no frame was seen.
    pub fn quietest(&self) -> Option<usize> {
        (0..self.frames())
            .filter(|&f| self.seen[f])
            .map(|f| (f, self.frame(f).iter().map(|&w| w as f64).sum::<f64>()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(f, _)| f)
    }

    /// The weights with every lost frame filled: linear between the seen frames around it, held
    /// from the nearest one at either end. `None` when no frame was seen.
    pub fn filled(&self) -> Option<Vec<f32>> {
        if !self.seen.contains(&true) {
            return None;
        }
        let mut out = self.weights.clone();
        crate::mocap::straight::fill(&mut out, self.names.len(), |f| self.seen[f]);
        Some(out)
    }
}
