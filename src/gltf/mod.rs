//! glTF 2.0 in and out: the asset written (gltf-json), any glTF file read back through our own
//! accessor decoding, an edited file rewritten with new weights or with new clips added, and a
//! user's rig read and written back with the capture as a clip. Every file is read through
//! [`Source`], which checks it whole first ([`check`] lists every problem of a file).

mod buffer;
mod check;
mod clips;
mod inspect;
mod load;
pub mod model;
mod posed;
pub(crate) mod read;
mod rewrite;
mod rig;
mod write;

pub use check::check;
pub use clips::{add_clips, add_clips_to, ClipsReport};
pub use inspect::{inspect, AnimationReport, ChannelReport, GltfReport, MeshReport, ModelSummary, RigSummary};
#[cfg(feature = "server")]
pub(crate) use load::percent_decode;
pub use load::Source;
pub use posed::{Points, Posed};
pub use read::{import, import_reference, import_with_model, read_model, Imported, Matching};
pub use rewrite::{write_weights, write_weights_to};
pub use rig::{load_rig, write_rig, write_rig_mesh_to, write_rig_to, Rig, RigMesh};
pub use write::{write, write_clips_to, write_to, WriteReport};
