//! The user's own blendshape rig driven by the capture: per frame, the rig's weights that best
//! explain the markers, within the rig's range.
//!
//! [`solve`] is the bounded least-squares solver that every frame goes through, and [`frames`]
//! runs it over a take: the rig's shapes at the bound markers ([`RigBasis`]), the missing
//! markers' rows dropped frame by frame, each frame warm-started from the one before.

pub mod frames;
pub mod solve;

pub use frames::{RigBasis, Solved};
pub use solve::{BoxQp, Held, Outcome, Solver};
