//! glTF 2.0 output (gltf-json): the asset's nodes, meshes, morph targets, animation and model.

mod inspect;
mod read;
mod write;

pub use inspect::{inspect, AnimationReport, ChannelReport, GltfReport, MeshReport, ModelSummary};
pub use read::{import, import_with_model, read_model, Imported, Interpolation, Track};
pub use write::{write, WriteReport};
