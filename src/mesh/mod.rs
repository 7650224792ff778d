//! The static face mesh: OBJ input, geodesic distance, and feature-point deformation.

pub mod deform;
pub mod geodesic;
pub mod obj;

pub use deform::Deformation;
pub use obj::{Corner, Group, Material, Mesh};
