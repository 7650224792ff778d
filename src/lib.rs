//! orthoblend: orthogonal per-region blendshapes from facial marker motion capture.
//!
//! Data flows one way through the build: a mocap file becomes a [`mocap::Take`], head motion is
//! removed ([`mocap::stabilize`]), and the [`layout::Layout`] says which markers form which
//! facial region. [`model::Model`] learns the region PCA and its hierarchy, [`build`] deforms
//! the mesh into morph targets and [`gltf`] writes the asset. Back the other way, [`gltf`] reads
//! an (edited) asset, [`edit`] changes weight curves, [`reconstruct`] propagates edits and
//! rebuilds the mocap, and [`diff`] compares two assets by meaning. [`render`] draws previews,
//! contact sheets and weight plots, and [`vat`] bakes vertex animation textures; [`studio`] serves the interactive editor. See
//! `docs/` for the method and the file formats.
#![deny(missing_docs)]

pub mod asset;
pub mod build;
pub mod diff;
pub mod edit;
pub mod error;
pub mod gltf;
pub mod layout;
pub mod limits;
pub mod mesh;
pub mod mocap;
pub mod model;
pub mod output;
pub mod reconstruct;
pub mod render;
pub mod sample;
pub mod studio;
pub mod vat;

pub use error::{Error, Location, Result};
