//! The commands end to end at paper scale, as a user runs them (`make bench`; figures in
//! docs/performance.md): wall time and peak RSS of whole `orthoblend` processes on a
//! 972,000-frame take of 94 markers whose gaps do not repeat (`orthoblend sample --frames`),
//! with the file in the page cache and the outputs written to /dev/shm; and `layout suggest`
//! on a 100,000-frame take of the same markers, alone and binding to the sample face.
//!
//! `ORTHOBLEND_BASELINE=/path/to/orthoblend` runs that binary too, alternating with this one in
//! the same run, to measure a change before and after. `BENCH_RUNS` sets the runs per command (5).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const FRAMES: usize = 972_000;
/// Frames of the take `layout suggest` is timed on.
const SUGGEST_FRAMES: usize = 100_000;

/// Wall time (s) and peak resident set (MB) of one process.
#[allow(clippy::zombie_processes, reason = "wait4 reaps the child, for its resource usage")]
fn measure(exe: &Path, args: &[String]) -> (f64, f64) {
    let start = Instant::now();
    let child = Command::new(exe)
        .args(args)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("running {}: {e}", exe.display()));
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value of that plain C struct.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: wait4 writes into the two valid pointers we own; the pid is our running child.
    let pid = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    let wall = start.elapsed().as_secs_f64();
    assert!(pid > 0 && libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, "{} {args:?} failed", exe.display());
    (wall, usage.ru_maxrss as f64 * 1024.0 / 1e6)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("target/bench/paper");
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_orthoblend"));
    let runs: usize = std::env::var("BENCH_RUNS").ok().and_then(|s| s.parse().ok()).unwrap_or(5);
    let s = |p: &Path| p.display().to_string();

    // The input, regenerated every time so it always matches the generator.
    let t = Instant::now();
    let status = Command::new(&exe)
        .args(["-q", "sample", "--frames", &FRAMES.to_string(), "--seed", "1", "-o", &s(&dir)])
        .stdout(std::process::Stdio::null())
        .status()
        .expect("sample");
    assert!(status.success(), "orthoblend sample --frames failed");
    let take = dir.join("take.c3d");
    // Flush the new file to disk so that no writeback runs during the measurements.
    std::fs::File::open(&take).and_then(|f| f.sync_all()).expect("sync the take");
    let size = std::fs::metadata(&take).map(|m| m.len()).unwrap_or(0);
    eprintln!(
        "input: {} ({:.2} GB), generated in {:.1} s",
        take.display(),
        size as f64 / 1e9,
        t.elapsed().as_secs_f64()
    );

    // The ICT-FaceKit head when ../shared is there, else the sample face.
    let ict = root.join("../shared/data/meshes/ict-facekit/generic_neutral_mesh.obj");
    let (mesh, layout) = match orthoblend::mesh::obj::read(&ict) {
        Ok(read) => {
            let sample = orthoblend::sample::generate(1).expect("sample");
            let layout = orthoblend::sample::rebind(&sample, &read.mesh, 0..6706);
            let path = dir.join("ict.toml");
            orthoblend::output::atomically(|out| out.write(&path, layout.to_toml().as_bytes())).expect("layout");
            (ict, path)
        }
        Err(_) => {
            eprintln!("note: ../shared is absent; `build` uses the sample face instead of the ICT head");
            (dir.join("face.obj"), dir.join("layout.toml"))
        }
    };
    // Outputs go to memory when it can hold them (/dev/shm), so the code is measured, not the disk.
    let shm = Path::new("/dev/shm");
    let out = if shm.is_dir() { shm.join("orthoblend-bench") } else { dir.clone() };
    std::fs::create_dir_all(&out).expect("output folder");
    let glb = out.join("face.glb");
    let mut commands: Vec<(&str, Vec<String>)> = vec![
        ("read", vec!["-q".into(), "inspect".into(), s(&take)]),
        (
            "analyze",
            vec![
                "-q".into(),
                "analyze".into(),
                "--mocap".into(),
                s(&take),
                "--layout".into(),
                s(&dir.join("layout.toml")),
                "--json".into(),
            ],
        ),
        (
            "build",
            vec![
                "-q".into(),
                "build".into(),
                "--mocap".into(),
                s(&take),
                "--mesh".into(),
                s(&mesh),
                "--layout".into(),
                s(&layout),
                "-o".into(),
                s(&glb),
            ],
        ),
        (
            "reconstruct",
            vec!["-q".into(), "reconstruct".into(), s(&glb), "-o".into(), s(&out.join("reconstructed.c3d"))],
        ),
    ];
    // `layout suggest` is asked for at 100,000 frames: its own take, with the sample face.
    let small = root.join("target/bench/suggest");
    let status = Command::new(&exe)
        .args(["-q", "sample", "--frames", &SUGGEST_FRAMES.to_string(), "--seed", "2", "-o", &s(&small)])
        .stdout(std::process::Stdio::null())
        .status()
        .expect("sample");
    assert!(status.success(), "orthoblend sample --frames failed");
    let suggest = |mesh: bool| {
        let mut args: Vec<String> = vec!["-q".into(), "layout".into(), "suggest".into(), "--mocap".into()];
        args.push(s(&small.join("take.c3d")));
        if mesh {
            args.extend(["--mesh".into(), s(&small.join("face.obj"))]);
        }
        args.extend(["-o".into(), s(&out.join("suggested.toml"))]);
        args
    };
    commands.push(("layout suggest (100k frames)", suggest(false)));
    commands.push(("layout suggest --mesh (100k frames)", suggest(true)));
    let mut binaries = vec![("this build", exe.clone())];
    if let Ok(base) = std::env::var("ORTHOBLEND_BASELINE") {
        binaries.insert(0, ("baseline", PathBuf::from(base)));
    }
    println!("| command | binary | wall (median of {runs}) | peak RSS (median) |");
    println!("| --- | --- | ---: | ---: |");
    for (name, args) in &commands {
        let mut times = vec![Vec::new(); binaries.len()];
        let mut peaks = vec![Vec::new(); binaries.len()];
        for _ in 0..runs {
            for (b, (_, bin)) in binaries.iter().enumerate() {
                let (wall, peak) = measure(bin, args);
                times[b].push(wall);
                peaks[b].push(peak);
            }
        }
        for (b, (label, _)) in binaries.iter().enumerate() {
            println!("| `{name}` | {label} | {:.2} s | {:.0} MB |", median(times[b].clone()), median(peaks[b].clone()));
        }
    }
}
