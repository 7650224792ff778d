//! Speed of the mocap stage at paper scale (`make bench`; figures in docs/performance.md).
//!
//! A 1,000,000-frame x 94-marker float C3D (1.5 GB) is written once to `target/bench/` and read
//! from the page cache; stabilization runs on the same take.

use divan::counter::{BytesCount, ItemsCount};
use divan::Bencher;
use orthoblend::mocap::{c3d, stabilize, Take};
use std::path::PathBuf;
use std::sync::OnceLock;

const FRAMES: usize = 1_000_000;
const MARKERS: usize = 94;

fn main() {
    divan::main();
}

fn take() -> &'static Take {
    static TAKE: OnceLock<Take> = OnceLock::new();
    TAKE.get_or_init(|| orthoblend::sample::long_take(FRAMES, 1).expect("sample"))
}

fn c3d_file() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench");
    let path = dir.join(format!("long_{FRAMES}x{MARKERS}.c3d"));
    if !path.exists() {
        std::fs::create_dir_all(&dir).expect("bench folder");
        orthoblend::mocap::write(&path, take(), Some(orthoblend::mocap::Format::C3d)).expect("write the bench take");
    }
    path
}

#[divan::bench(sample_count = 7, sample_size = 1)]
fn read_c3d_1m_frames(bencher: Bencher) {
    let path = c3d_file();
    let bytes = std::fs::metadata(&path).expect("bench file").len();
    let _warm = std::fs::read(&path).map(|b| b.len());
    bencher.counter(BytesCount::new(bytes)).bench(|| c3d::read(&path).expect("read"));
}

#[divan::bench(sample_count = 7, sample_size = 1)]
fn stabilize_1m_frames(bencher: Bencher) {
    let t = take();
    let markers: Vec<usize> = (MARKERS - 4..MARKERS).collect();
    bencher
        .counter(ItemsCount::new(FRAMES))
        .with_inputs(|| t.clone())
        .bench_local_refs(|t| stabilize::stabilize(t, &markers).expect("stabilize"));
}

#[divan::bench(sample_count = 7, sample_size = 1)]
fn estimate_head_motion_1m_frames(bencher: Bencher) {
    let t = take();
    let markers: Vec<usize> = (MARKERS - 4..MARKERS).collect();
    bencher.counter(ItemsCount::new(FRAMES)).bench(|| stabilize::estimate(t, &markers).expect("estimate"));
}

#[divan::bench(sample_count = 3, sample_size = 1)]
fn write_c3d_1m_frames(bencher: Bencher) {
    let t = take();
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench/written.c3d");
    bencher
        .counter(ItemsCount::new(FRAMES))
        .bench(|| orthoblend::mocap::write(&path, t, Some(orthoblend::mocap::Format::C3d)).expect("write"));
}
