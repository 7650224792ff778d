//! glTF 2.0 output (gltf-json): the asset's nodes, meshes, morph targets, animation and model.

mod write;

pub use write::{write, WriteReport};
