//! Speed of the mesh stage (`make bench`; figures in docs/performance.md): binding and the
//! deformation map for the 26,719-vertex ICT-FaceKit head with the 90 face markers of
//! docs/ict-layout.toml, both methods in one run (needs ../shared).

use divan::Bencher;
use orthoblend::layout::Layout;
use orthoblend::mesh::{self, obj, Biharmonic, Deformation, Mesh};
use orthoblend::mocap::stabilize;
use orthoblend::model::Model;
use std::sync::OnceLock;

fn main() {
    divan::main();
}

struct Ict {
    mesh: Mesh,
    layout: Layout,
    model: Model,
    points: Vec<u32>,
}

fn ict() -> Option<&'static Ict> {
    static DATA: OnceLock<Option<Ict>> = OnceLock::new();
    DATA.get_or_init(|| {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let mesh = obj::read(&root.join("../shared/data/meshes/ict-facekit/generic_neutral_mesh.obj")).ok()?.mesh;
        let layout = Layout::read(&root.join("docs/ict-layout.toml")).ok()?;
        let mut take = orthoblend::mocap::read(&root.join("samples/take.c3d"), &Default::default()).ok()?.take;
        let resolved = layout.resolve(&take).ok()?;
        stabilize::stabilize(&mut take, &resolved.stabilize).ok()?;
        let model = Model::fit(&take, &layout, None).ok()?;
        let points = model.markers.iter().filter_map(|m| layout.bind.get(m).map(|&v| v as u32)).collect();
        Some(Ict { mesh, layout, model, points })
    })
    .as_ref()
}

/// Binding as `build` runs it for the mean shape, with the `[bind]` vertices given.
fn bind(d: &Ict, vertices: &std::collections::BTreeMap<String, usize>) -> mesh::Binding {
    let mean: Vec<[f64; 3]> = d.model.mean().chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let motion = vec![1.0; mean.len()];
    let input = mesh::BindInput {
        labels: &d.model.markers,
        mean: &mean,
        motion: &motion,
        rigid: &[],
        neutral: false,
        offsets: &|_| 0.0,
    };
    mesh::bind(&d.mesh, input, vertices).expect("bind")
}

fn skip() {
    eprintln!("notice: ../shared is absent, skipping the ICT benchmark");
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn read_ict_obj() -> Option<usize> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/meshes/ict-facekit/generic_neutral_mesh.obj");
    obj::read(&path).ok().map(|r| r.mesh.vertices())
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn deformation_fpd_ict_90_markers(bencher: Bencher) {
    let Some(d) = ict() else { return skip() };
    let tris = d.mesh.triangles();
    bencher.bench(|| Deformation::new(&d.mesh.positions, &tris, &d.points).expect("weights"));
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn deformation_biharmonic_ict_90_markers(bencher: Bencher) {
    let Some(d) = ict() else { return skip() };
    let tris = d.mesh.triangles();
    bencher.bench(|| Biharmonic::new(&d.mesh.positions, &tris, &d.points, &Default::default()).expect("weights"));
}

/// What `build` spends on the mesh before any target: binding (the similarity fit and the
/// projection of unbound markers) plus the biharmonic map.
#[divan::bench(sample_count = 10, sample_size = 1)]
fn bind_and_biharmonic_ict_90_markers(bencher: Bencher) {
    let Some(d) = ict() else { return skip() };
    bencher.bench(|| {
        let binding = bind(d, &d.layout.bind);
        let points: Vec<u32> = binding.markers.iter().map(|m| m.vertex).collect();
        Biharmonic::new(&d.mesh.positions, &d.mesh.triangles(), &points, &Default::default()).expect("weights")
    });
}

/// Binding with 8 landmarks bound: the other 82 markers placed by non-rigid registration (the
/// surface index, the closest-point and refit loop, the nearest free vertices).
#[divan::bench(sample_count = 10, sample_size = 1)]
fn bind_8_landmarks_register_82_ict(bencher: Bencher) {
    let Some(d) = ict() else { return skip() };
    let keep = ["FH1", "JAW6", "LCHK3", "RCHK3", "LBRW5", "RBRW5", "ULIP4", "JAW13"];
    let mut landmarks = d.layout.bind.clone();
    landmarks.retain(|l, _| keep.contains(&l.as_str()));
    bencher.bench(|| bind(d, &landmarks));
}
