//! Other tools on our files: the Khronos validator, three.js, Babylon.js, glTF-Transform, gltfpack, Blender and Chromium (the slow tests, in one binary).

#[path = "../common/mod.rs"]
mod common;

mod blender_decimate;
mod clients;
mod rig;
mod studio_browser;
mod tool_roundtrips;
