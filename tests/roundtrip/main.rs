//! The way back: edits, propagation, reconstruction, the studio's server and session.

#[path = "../common/mod.rs"]
mod common;

mod ease;
mod reconstruct;
mod rig;
mod roundtrip;
mod shrinkage;
mod studio;
mod studio_mesh;
mod studio_recovery;
