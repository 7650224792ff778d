//! Speed and memory of `build` at paper scale (`make bench`; figures in docs/performance.md):
//! 972,000 frames of the sample's 94 markers on the 26,719-vertex ICT-FaceKit head (needs
//! ../shared), and the sample take on the sample face.

use divan::Bencher;
use orthoblend::build::{build, BuildOptions};
use orthoblend::layout::Layout;
use orthoblend::mesh::{obj, Mesh};
use orthoblend::mocap::Take;
use std::sync::OnceLock;

const FRAMES: usize = 972_000;

fn main() {
    divan::main();
}

fn ict() -> Option<&'static (Take, Mesh, Layout)> {
    static DATA: OnceLock<Option<(Take, Mesh, Layout)>> = OnceLock::new();
    DATA.get_or_init(|| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/data/meshes/ict-facekit/generic_neutral_mesh.obj");
        let mesh = obj::read(&path).ok()?.mesh;
        let sample = orthoblend::sample::generate(1).ok()?;
        let layout = orthoblend::sample::rebind(&sample, &mesh, 0..6706);
        let take = orthoblend::sample::long_take(FRAMES, 1).ok()?;
        Some((take, mesh, layout))
    })
    .as_ref()
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn build_paper_scale_ict(bencher: Bencher) {
    let Some((take, mesh, layout)) = ict() else { return };
    bencher
        .with_inputs(|| take.clone())
        .bench_values(|take| build(take, mesh, layout, &BuildOptions::default()).expect("build"));
}

/// The same with the feature-point falloff, to compare the deformations in one run.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn build_paper_scale_ict_fpd(bencher: Bencher) {
    let Some((take, mesh, layout)) = ict() else { return };
    let opts = BuildOptions { deform: orthoblend::build::Deform::Fpd, ..Default::default() };
    bencher.with_inputs(|| take.clone()).bench_values(|take| build(take, mesh, layout, &opts).expect("build"));
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn write_glb_paper_scale_ict(bencher: Bencher) {
    let Some((take, mesh, layout)) = ict() else { return };
    let asset = build(take.clone(), mesh, layout, &BuildOptions::default()).expect("build").asset;
    let out = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench/ict.glb");
    let _ = std::fs::create_dir_all(out.parent().expect("folder"));
    bencher.bench(|| orthoblend::gltf::write(&asset, &out).expect("write"));
}
