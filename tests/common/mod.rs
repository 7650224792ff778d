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

/// The sample's layout with its markers re-bound to vertices of another face mesh: the sample's
/// marker positions (x, y) are mapped onto the bounding box of the front-facing vertices among
/// `candidates`, and each takes the nearest free front vertex. For building the sample take on
/// the ICT-FaceKit and MediaPipe faces.
pub fn layout_for(mesh: &orthoblend::mesh::Mesh, candidates: std::ops::Range<usize>) -> orthoblend::layout::Layout {
    let s = orthoblend::sample::generate(1).unwrap();
    let normals = orthoblend::build::vertex_normals(&mesh.positions, &mesh.triangles());
    let front: Vec<usize> = candidates.filter(|&v| normals[v * 3 + 2] > 0.3).collect();
    let bbox = |pts: &mut dyn Iterator<Item = [f64; 2]>| {
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for p in pts {
            b = [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])];
        }
        b
    };
    let labels: Vec<String> = s.layout.bind.keys().cloned().collect();
    let src: Vec<[f64; 3]> = labels.iter().map(|l| s.mesh.position(s.layout.bind[l])).collect();
    let face_src: Vec<[f64; 2]> = src.iter().filter(|p| p[2] > 0.0).map(|p| [p[0], p[1]]).collect();
    let sb = bbox(&mut face_src.iter().copied());
    let tb = bbox(&mut front.iter().map(|&v| {
        let p = mesh.position(v);
        [p[0] as f64, p[1] as f64]
    }));
    let mut taken = std::collections::HashSet::new();
    let mut layout = s.layout.clone();
    for (label, p) in labels.iter().zip(&src) {
        let x = tb[0] + (p[0] - sb[0]) / (sb[2] - sb[0]) * (tb[2] - tb[0]);
        let y = tb[1] + (p[1] - sb[1]) / (sb[3] - sb[1]) * (tb[3] - tb[1]);
        let v = *front
            .iter()
            .filter(|v| !taken.contains(*v))
            .min_by(|&&a, &&b| {
                let d = |v: usize| {
                    let q = mesh.position(v);
                    (q[0] as f64 - x).powi(2) + (q[1] as f64 - y).powi(2)
                };
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        taken.insert(v);
        layout.bind.insert(label.clone(), v);
    }
    layout
}
