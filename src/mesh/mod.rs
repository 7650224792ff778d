//! The static face mesh: OBJ input, binding markers to it, geodesic distance, and feature-point
//! deformation.

pub mod bind;
pub mod deform;
pub mod geodesic;
pub mod obj;

pub use bind::{bind, Binding, BoundMarker, Similarity};
pub use deform::Deformation;
pub use obj::{Corner, Group, Material, Mesh};
