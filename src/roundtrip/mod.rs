//! The way back from an asset: [`edit`] changes its weight curves (optionally propagating the
//! change through the model's hierarchy), [`reconstruct`] rebuilds the mocap from its weights,
//! and [`diff`] compares two assets by meaning. All three read an asset through the glTF layer
//! and depend on [`crate::asset`], never on the build stage.

pub mod diff;
pub mod edit;
pub mod reconstruct;
