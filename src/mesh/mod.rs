//! The static face mesh: OBJ input, welding and parts, binding markers to it, geodesic distance,
//! and the two deformations (biharmonic interpolation, feature-point falloff).

pub mod align;
pub mod attach;
pub mod biharmonic;
pub mod bind;
pub mod deform;
pub mod geodesic;
pub mod obj;
pub mod register;
pub mod topology;

pub use biharmonic::{Biharmonic, BiharmonicOptions};
pub use bind::{bind, BindFit, BindInput, Binding, BoundMarker, Similarity};
pub use deform::Deformation;
pub use obj::{Corner, Group, Material, Mesh, Named};
pub use topology::vertex_normals;
