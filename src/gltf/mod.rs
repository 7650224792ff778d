//! glTF 2.0 output (gltf-json): the asset's nodes, meshes, morph targets, animation and model.

mod inspect;
mod read;
mod write;

pub use inspect::{inspect, AnimationReport, ChannelReport, GltfReport, MeshReport, ModelSummary};
pub use read::{import, Imported, Interpolation, Track};
pub use write::{write, WriteReport};
