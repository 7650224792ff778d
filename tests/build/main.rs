//! The build: binding, deformation, transfer to other faces, the assets against their truth, goldens, determinism, pictures.

#[path = "../common/mod.rs"]
mod common;

mod biharmonic;
mod build_quality;
mod deform_quality;
mod determinism;
mod golden;
mod mesh;
mod model;
mod real;
mod render;
mod rig;
mod rig_ict;
mod signs;
mod spill;
mod suggest;
mod takes;
mod transfer;
