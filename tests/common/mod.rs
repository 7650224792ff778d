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

/// Blender on the PATH (`make test` installs Debian's package when it runs as root), or `None`
/// with a notice. With `ORTHOBLEND_REQUIRE_CLIENTS=1` a missing Blender fails the test.
pub fn blender() -> Option<PathBuf> {
    let found = std::env::var_os("PATH")
        .and_then(|p| std::env::split_paths(&p).map(|d| d.join("blender")).find(|b| b.is_file()));
    if found.is_some() {
        return found;
    }
    if std::env::var("ORTHOBLEND_REQUIRE_CLIENTS").as_deref() == Ok("1") {
        panic!("ORTHOBLEND_REQUIRE_CLIENTS=1 but blender is not installed (make test installs it as root)");
    }
    eprintln!("notice: skipping, blender is not installed (make test installs it when run as root)");
    None
}

/// Builds the sample asset with extra `build` arguments.
pub fn build_sample(out: &std::path::Path, extra: &[&str]) {
    build_sample_command(out).args(extra).assert().success();
}

/// The `orthoblend -q build` command over the sample, writing `out`, for more arguments.
pub fn build_sample_command(out: &std::path::Path) -> assert_cmd::Command {
    let dir = root().join("samples");
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.args(["-q", "build", "--mocap"])
        .arg(dir.join("take.c3d"))
        .arg("--mesh")
        .arg(dir.join("face.obj"))
        .arg("--layout")
        .arg(dir.join("layout.toml"))
        .arg("-o")
        .arg(out);
    c
}

/// Per marker, the largest distance between two takes of the same labels (their units), over
/// the frames `frames` selects.
pub fn marker_errors(
    a: &orthoblend::mocap::Take,
    b: &orthoblend::mocap::Take,
    frames: impl Fn(usize) -> bool,
) -> Vec<f64> {
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.frames, b.frames);
    let m = a.markers();
    let mut out = vec![0f64; m];
    for f in (0..a.frames).filter(|&f| frames(f)) {
        for (i, o) in out.iter_mut().enumerate() {
            let p = &a.positions[(f * m + i) * 3..(f * m + i) * 3 + 3];
            let q = &b.positions[(f * m + i) * 3..(f * m + i) * 3 + 3];
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt() as f64;
            *o = o.max(d);
        }
    }
    out
}

/// RMS and largest marker distance between two takes.
pub fn take_error(a: &orthoblend::mocap::Take, b: &orthoblend::mocap::Take) -> (f64, f64) {
    assert_eq!(a.positions.len(), b.positions.len());
    let (mut sum, mut max) = (0f64, 0f64);
    for (p, q) in a.positions.chunks_exact(3).zip(b.positions.chunks_exact(3)) {
        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)) as f64;
        sum += d;
        max = max.max(d.sqrt());
    }
    ((sum / (a.positions.len() / 3) as f64).sqrt(), max)
}

/// Reconstructs an asset through the library, the model taken from `model` when given.
pub fn reconstruct(path: &std::path::Path, model: Option<&std::path::Path>) -> orthoblend::mocap::Take {
    let model = model.map(|m| orthoblend::gltf::read_model(m).unwrap());
    let imported = orthoblend::gltf::import_with_model(path, None, model).unwrap();
    orthoblend::reconstruct::reconstruct(&imported, None).unwrap().0
}

/// A GLB of `json` and binary chunk `bin`.
pub fn glb(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut text = serde_json::to_vec(json).unwrap();
    while text.len() % 4 != 0 {
        text.push(b' ');
    }
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend(((28 + text.len() + bin.len()) as u32).to_le_bytes());
    out.extend((text.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&text);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

/// The JSON and binary chunk of a GLB.
pub fn glb_parts(bytes: &[u8]) -> (serde_json::Value, Vec<u8>) {
    let n = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
    (serde_json::from_slice(&bytes[20..20 + n]).unwrap(), bytes[20 + n + 8..].to_vec())
}

/// How closely a surface follows the sample's truth over the face: error (mm) and crease (the
/// mean norm of the Laplacian of the error field, mm/cm^2).
pub struct Quality {
    pub mean: f64,
    pub p95: f64,
    pub crease: f64,
}

/// The vertices the sample's truth moves (its actions and the jaw): the face.
pub fn face_vertices(s: &orthoblend::sample::Sample) -> Vec<usize> {
    let mut moving = vec![false; s.mesh.vertices()];
    for a in &s.truth.actions {
        a.vertices.iter().for_each(|&v| moving[v as usize] = true);
    }
    s.truth.jaw_vertices.iter().for_each(|&v| moving[v as usize] = true);
    (0..moving.len()).filter(|&v| moving[v]).collect()
}

/// The [`Quality`] of per-frame error fields (`vertices x 3`, mm) over the `face` vertices.
pub fn quality(mesh: &orthoblend::mesh::Mesh, face: &[usize], fields: impl Iterator<Item = Vec<f64>>) -> Quality {
    let tris = mesh.triangles();
    let (mut errors, mut creases) = (Vec::new(), Vec::new());
    for field in fields {
        let lap = orthoblend::mesh::biharmonic::laplacian_norms(&mesh.positions, &tris, &field);
        for &v in face {
            errors.push((0..3).map(|a| field[v * 3 + a].powi(2)).sum::<f64>().sqrt());
            creases.push(lap[v]);
        }
    }
    errors.sort_by(f64::total_cmp);
    Quality {
        mean: errors.iter().sum::<f64>() / errors.len() as f64,
        p95: errors[errors.len() * 95 / 100],
        crease: creases.iter().sum::<f64>() / creases.len() as f64,
    }
}
