//! The blendshape model: region PCA, projection, propagation, key reduction.

#[path = "../common/mod.rs"]
mod common;

mod keys;
mod model;
