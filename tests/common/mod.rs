//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The project's `../shared` folder of third-party test data, or `None` (with a printed notice)
/// when it is absent. With `ORTHOBLEND_REQUIRE_SHARED=1` an absent folder fails the test.
pub fn shared(what: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared");
    let p = dir.join(what);
    if p.exists() {
        return Some(p);
    }
    if std::env::var("ORTHOBLEND_REQUIRE_SHARED").as_deref() == Ok("1") {
        panic!("ORTHOBLEND_REQUIRE_SHARED=1 but {} is missing", p.display());
    }
    eprintln!("notice: skipping, {} is absent", p.display());
    None
}

/// The project root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Python of the test venv with the reference C3D readers (`make test` creates it), or `None`
/// with a notice. With `ORTHOBLEND_REQUIRE_CLIENTS=1` a missing venv fails the test.
pub fn reference_python() -> Option<PathBuf> {
    let p = root().join("tests/venv/bin/python");
    if p.exists() {
        return Some(p);
    }
    if std::env::var("ORTHOBLEND_REQUIRE_CLIENTS").as_deref() == Ok("1") {
        panic!("ORTHOBLEND_REQUIRE_CLIENTS=1 but {} is missing (run make test)", p.display());
    }
    eprintln!("notice: skipping, {} is absent (make test creates it)", p.display());
    None
}

/// The test suite's own glTF clients (`tests/clients`, installed by `make test` with npm), or
/// `None` with a notice. With `ORTHOBLEND_REQUIRE_CLIENTS=1` missing clients fail the test.
pub fn clients() -> Option<PathBuf> {
    let dir = root().join("tests/clients");
    if dir.join("node_modules/gltf-validator").exists() {
        return Some(dir);
    }
    if std::env::var("ORTHOBLEND_REQUIRE_CLIENTS").as_deref() == Ok("1") {
        panic!("ORTHOBLEND_REQUIRE_CLIENTS=1 but {} has no node_modules (run make test)", dir.display());
    }
    eprintln!("notice: skipping, the glTF clients in {} are not installed (make test installs them)", dir.display());
    None
}

/// The sample's layout re-bound to another face mesh (see `sample::rebind`).
pub fn layout_for(mesh: &orthoblend::mesh::Mesh, candidates: std::ops::Range<usize>) -> orthoblend::layout::Layout {
    let s = orthoblend::sample::generate(1).unwrap();
    orthoblend::sample::rebind(&s, mesh, candidates)
}
