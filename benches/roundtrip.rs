//! Speed of the way back (`make bench`; figures in docs/performance.md): `reconstruct` of a
//! 972,000-frame LINEAR asset to C3D, and propagating an edit over 12,000 frames (100 s at
//! 120 Hz). Assets are built from the sample take repeated, on the sample face, into
//! target/bench; the C3D goes to /dev/shm when there is one, to measure the code, not the disk.

use divan::Bencher;
use orthoblend::build::{build, BuildOptions};
use orthoblend::gltf::{import, Imported};
use orthoblend::roundtrip::reconstruct::{self, PropagateOptions};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn main() {
    divan::main();
}

fn bench_dir() -> PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench");
    let _ = std::fs::create_dir_all(&d);
    d
}

fn scratch() -> PathBuf {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() {
        shm.to_path_buf()
    } else {
        bench_dir()
    }
}

/// The sample take repeated to `frames` frames, built on the sample face and written.
fn asset(frames: usize, name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples");
    let out = bench_dir().join(name);
    let layout = orthoblend::layout::Layout::read(&root.join("layout.toml")).expect("layout");
    let mesh = orthoblend::mesh::obj::read(&root.join("face.obj")).expect("mesh").mesh;
    let take = orthoblend::sample::long_take(frames, 1).expect("take");
    let built = build(take, &mesh, &layout, &BuildOptions::default()).expect("build").asset;
    orthoblend::gltf::write(&built, &out).expect("write");
    out
}

fn paper_scale() -> &'static Path {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| asset(972_000, "roundtrip_972k.glb"))
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn reconstruct_command_972k_to_c3d(bencher: Bencher) {
    let path = paper_scale();
    let out = scratch().join("orthoblend_bench_972k.c3d");
    bencher.bench(|| {
        let imported = import(path, None).expect("import");
        let (take, _) = reconstruct::reconstruct(&imported, None).expect("reconstruct");
        orthoblend::mocap::write(&out, &take, None).expect("write");
    });
    let _ = std::fs::remove_file(out);
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn import_972k(bencher: Bencher) {
    let path = paper_scale();
    bencher.bench(|| import(path, None).expect("import"));
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn reconstruct_972k_in_memory(bencher: Bencher) {
    let imported = import(paper_scale(), None).expect("import");
    bencher.bench(|| reconstruct::reconstruct(&imported, None).expect("reconstruct"));
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn write_c3d_972k(bencher: Bencher) {
    let imported = import(paper_scale(), None).expect("import");
    let (take, _) = reconstruct::reconstruct(&imported, None).expect("reconstruct");
    let out = scratch().join("orthoblend_bench_972k_w.c3d");
    bencher.bench(|| orthoblend::mocap::write(&out, &take, None).expect("write"));
    let _ = std::fs::remove_file(out);
}

/// A 12,000-frame asset and the same with `jaw_1` raised by one sigma over the whole take.
fn edit_pair() -> &'static (Imported, Imported) {
    static P: OnceLock<(Imported, Imported)> = OnceLock::new();
    P.get_or_init(|| {
        let original = asset(12_000, "roundtrip_12k.glb");
        let imported = import(&original, None).expect("import");
        let op = orthoblend::roundtrip::edit::Op::parse("offset", "jaw_1=1").expect("op");
        let (track, _) = orthoblend::roundtrip::edit::edit(&imported, &[op], None).expect("edit");
        let edited = bench_dir().join("roundtrip_12k_edited.glb");
        orthoblend::gltf::write_weights(&imported, &track, &edited).expect("write");
        (import(&edited, None).expect("import"), imported)
    })
}

#[divan::bench(args = ["projection", "conditional"], sample_count = 10, sample_size = 1)]
fn propagate_12000_frames(bencher: Bencher, estimator: &str) {
    let (edited, original) = edit_pair();
    let rate = edited.model.model.rate;
    let frames = reconstruct::frame_count(edited, rate).expect("frames");
    let (after, before) = (reconstruct::sample(edited, rate, frames), reconstruct::sample(original, rate, frames));
    let opts = PropagateOptions {
        constrain: vec!["upper_lip".into()],
        estimate: estimator.parse::<orthoblend::model::Estimator>().expect("estimator").into(),
        ..Default::default()
    };
    bencher.bench(|| reconstruct::propagate(edited, &before, &after, &opts).expect("propagate"));
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn reconstruct_propagated_12000_frames(bencher: Bencher) {
    let (edited, original) = edit_pair();
    let opts = PropagateOptions { constrain: vec!["upper_lip".into()], ..Default::default() };
    bencher.bench(|| reconstruct::reconstruct_propagated(edited, original, None, &opts).expect("propagate"));
}
