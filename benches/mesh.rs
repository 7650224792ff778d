//! Speed of the mesh stage (`make bench`; figures in docs/performance.md): deformation weights
//! for the 26,719-vertex ICT-FaceKit head with 90 feature points (needs ../shared).

use divan::Bencher;
use orthoblend::mesh::{obj, Deformation, Mesh};
use std::sync::OnceLock;

fn main() {
    divan::main();
}

fn ict() -> Option<&'static (Mesh, Vec<u32>)> {
    static MESH: OnceLock<Option<(Mesh, Vec<u32>)>> = OnceLock::new();
    MESH.get_or_init(|| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/data/meshes/ict-facekit/generic_neutral_mesh.obj");
        let mesh = obj::read(&path).ok()?.mesh;
        // 90 feature points spread over the narrow face area (vertices 0-6705).
        let points = (0..90u32).map(|i| i * 6705 / 90).collect();
        Some((mesh, points))
    })
    .as_ref()
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn read_ict_obj() -> Option<usize> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/meshes/ict-facekit/generic_neutral_mesh.obj");
    obj::read(&path).ok().map(|r| r.mesh.vertices())
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn deformation_weights_ict_90_markers(bencher: Bencher) {
    let Some((mesh, points)) = ict() else {
        eprintln!("notice: ../shared is absent, skipping the ICT benchmark");
        return;
    };
    let tris = mesh.triangles();
    bencher.bench(|| Deformation::new(&mesh.positions, &tris, points).expect("weights"));
}
