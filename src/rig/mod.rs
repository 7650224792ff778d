//! The user's own blendshape rig driven by the capture: per frame, the rig's weights that best
//! explain the markers, within the rig's range.
//!
//! [`RigFace`] is the rig as the solve sees it (its welded vertices and each shape's deltas),
//! [`solve`] is the bounded least-squares solver that every frame goes through, and [`frames`]
//! runs it over a take: the rig's shapes at the bound markers ([`RigBasis`]), the missing
//! markers' rows dropped frame by frame, each frame warm-started from the one before, and a
//! sparsity term that keeps the shapes a frame does not use at 0 rather than in the noise.

mod core;
mod factor;
pub mod frames;
pub mod solve;

pub use frames::{RigBasis, Solved};
pub use solve::{BoxQp, Held, Outcome, Solver};

use crate::mesh::Mesh;

/// A blendshape rig's face, welded: vertices that share a rest position are one, numbered in
/// order of first appearance, as the layout's `[bind]` numbers them.
#[derive(Debug, Clone)]
pub struct RigFace {
    /// Shape names, in the rig's target order.
    pub names: Vec<String>,
    /// The rest face (metres) with its triangles, for binding the markers.
    pub mesh: Mesh,
    /// Per shape, `vertices x 3` position deltas (metres) at weight 1.
    pub deltas: Vec<Vec<f32>>,
    /// The rig's default weights (its rest pose).
    pub default_weights: Vec<f32>,
}

impl RigFace {
    /// Shape `shape`'s delta at welded vertex `v`.
    pub fn delta(&self, shape: usize, v: usize) -> [f32; 3] {
        let d = &self.deltas[shape];
        [d[v * 3], d[v * 3 + 1], d[v * 3 + 2]]
    }
}
