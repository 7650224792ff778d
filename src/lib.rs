//! orthoblend: orthogonal per-region blendshapes from facial marker motion capture.
//!
//! Data flows one way through the build: a mocap file becomes a [`mocap::Take`], head motion is
//! removed ([`mocap::stabilize`]), and the [`layout::Layout`] says which markers form which
//! facial region. [`model::Model`] learns the region PCA and its hierarchy, [`build`] binds the
//! markers to the [`mesh`], deforms it into morph targets and makes an [`asset::Asset`], and
//! [`gltf`] writes it. Back the other way, [`gltf`] reads an (edited) asset and [`roundtrip`]
//! edits its weight curves, propagates the edit, rebuilds the mocap and compares two assets by
//! meaning. [`render`] draws previews, contact sheets and weight plots and bakes vertex animation
//! textures; [`studio`] serves the interactive editor. See `docs/` for the method and the file
//! formats.
//!
//! Every failure is an [`Error`]: its [`ErrorKind`] says what kind (I/O, format, a limit,
//! unsupported, inconsistent, a layout, a request), and it names its file and its place there (a
//! byte, a line, a JSON path). A glTF file is read only through [`gltf::Source`], which checks
//! it whole first and collects every [`Problem`] it finds.
#![deny(missing_docs)]

pub mod asset;
pub mod build;
pub mod error;
pub mod gltf;
pub mod layout;
pub mod limits;
pub mod mesh;
pub mod mocap;
pub mod model;
pub mod output;
pub mod render;
pub mod rig;
pub mod roundtrip;
pub mod sample;
pub mod studio;
pub mod weights;

pub use error::{CheckReport, Error, ErrorKind, Location, Problem, Result, MAX_PROBLEMS};
