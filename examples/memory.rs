//! Peak memory of reading a paper-scale C3D (`make bench`): the process's high-water mark
//! (VmHWM) against the size of the take's positions array. Runs the read in a fresh process so
//! nothing else counts. Then the peak of building one asset from one 100,000-frame take and from
//! ten of them (gaps that differ from take to take), each build in a fresh process: the takes are
//! read one at a time, so ten should cost little more than one.

use std::process::Command;

const FRAMES: usize = 1_000_000;
const MARKERS: usize = 94;
/// Frames of each take of the session builds.
const TAKE_FRAMES: usize = 100_000;
const TAKES: usize = 10;

fn high_water_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// The session's take `i`, written once.
fn session_take(dir: &std::path::Path, i: usize) -> std::path::PathBuf {
    let path = dir.join(format!("session_{TAKE_FRAMES}_{i}.c3d"));
    if !path.exists() {
        let take = orthoblend::sample::long_take(TAKE_FRAMES, 10 + i as u64).expect("sample");
        orthoblend::mocap::write(&path, &take, Some(orthoblend::mocap::Format::C3d)).expect("write");
    }
    path
}

/// In this process: the asset of the first `count` session takes, and the peak it took.
fn measure_build(dir: &std::path::Path, count: usize) {
    let dir = dir.to_path_buf();
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples");
    let layout = orthoblend::layout::Layout::read(&root.join("layout.toml")).expect("layout");
    let mesh = orthoblend::mesh::obj::read(&root.join("face.obj")).expect("mesh").mesh;
    let files: Vec<_> = (0..count).map(|i| dir.join(format!("session_{TAKE_FRAMES}_{i}.c3d"))).collect();
    let names = (0..count).map(|i| format!("take{i}")).collect();
    let bytes: u64 = files.iter().map(|f| std::fs::metadata(f).map_or(0, |m| m.len())).sum();
    let takes =
        orthoblend::mocap::Takes::new(names, |i| Ok(orthoblend::mocap::c3d::read(&files[i])?.take)).expect("takes");
    let started = std::time::Instant::now();
    // As `orthoblend build` does: a session's clips wait in a scratch file beside the output.
    let output = dir.join(format!("session_{count}.glb"));
    let spill = (count > 1).then(|| dir.clone());
    let opts = orthoblend::build::BuildOptions { spill, ..Default::default() };
    let mut built = orthoblend::build::build_takes(takes, &mesh, &layout, &opts).expect("build");
    let written = orthoblend::output::atomically(|out| built.write_to(out, &output)).expect("write");
    let seconds = started.elapsed().as_secs_f64();
    let peak = high_water_kib() as f64 * 1024.0;
    println!(
        "build of {count} take(s) of {TAKE_FRAMES} frames ({:.0} MB of C3D), written ({:.0} MB): {} clips, peak RSS \
         {:.0} MB, {seconds:.1} s ({:.0} MB of C3D a second)",
        bytes as f64 / 1e6,
        written.bytes as f64 / 1e6,
        built.report.clips.len(),
        peak / 1e6,
        bytes as f64 / 1e6 / seconds
    );
}

fn main() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench");
    if let Some(count) = std::env::args().nth(2).filter(|_| std::env::args().nth(1).as_deref() == Some("--build")) {
        measure_build(&dir, count.parse().expect("take count"));
        return;
    }
    let path = dir.join(format!("long_{FRAMES}x{MARKERS}.c3d"));
    if std::env::args().nth(1).as_deref() == Some("--measure") {
        let before = high_water_kib();
        let r = orthoblend::mocap::c3d::read(&path).expect("read");
        let positions = (r.take.positions.len() * 4) as f64;
        let peak = high_water_kib() as f64 * 1024.0;
        println!(
            "read {}: {} frames x {} markers; positions {:.0} MB; peak RSS {:.0} MB ({:.0} MB before reading) = {:.3} x positions",
            path.display(),
            r.take.frames,
            r.take.markers(),
            positions / 1e6,
            peak / 1e6,
            before as f64 * 1024.0 / 1e6,
            peak / positions
        );
        return;
    }
    if !path.exists() {
        std::fs::create_dir_all(&dir).expect("bench folder");
        let take = orthoblend::sample::long_take(FRAMES, 1).expect("sample");
        orthoblend::mocap::write(&path, &take, Some(orthoblend::mocap::Format::C3d)).expect("write");
    }
    let exe = std::env::current_exe().expect("own path");
    let status = Command::new(&exe).arg("--measure").status().expect("run");
    if !status.success() {
        std::process::exit(status.code().unwrap_or(1));
    }
    for i in 0..TAKES {
        session_take(&dir, i);
    }
    for count in [1, TAKES] {
        let status = Command::new(&exe).args(["--build", &count.to_string()]).status().expect("run");
        if !status.success() {
            std::process::exit(status.code().unwrap_or(1));
        }
    }
}
