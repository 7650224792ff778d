//! Peak memory of reading a paper-scale C3D (`make bench`): the process's high-water mark
//! (VmHWM) against the size of the take's positions array. Runs the read in a fresh process so
//! nothing else counts.

use std::process::Command;

const FRAMES: usize = 1_000_000;
const MARKERS: usize = 94;

fn high_water_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

fn main() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench");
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
    let status = Command::new(exe).arg("--measure").status().expect("run");
    std::process::exit(status.code().unwrap_or(1));
}
