//! Readers, writers and the command line: C3D, TRC, CSV, glTF accessors, refused inputs, atomic outputs, the fuzz corpus, the sample.

#[path = "../common/mod.rs"]
mod common;
#[path = "../fuzz_targets/mod.rs"]
mod fuzz_targets;

mod accessors;
mod assets;
mod bad_input;
mod c3d_conformance;
mod c3d_writer;
mod cli;
mod fuzz_corpus;
mod khronos;
mod outputs;
mod readme;
mod sample;
