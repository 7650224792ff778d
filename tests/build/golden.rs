//! Golden assets: a small face (a coarse head generated here) built from the first two seconds
//! of the sample take, then edited and propagated. Each result is compared with the asset
//! committed in `tests/golden/` by `orthoblend diff`, so a change in what we export shows up as
//! a named difference. `ORTHOBLEND_BLESS=1 cargo test --test build golden` rewrites the goldens after
//! an intended change (say why in the commit).

use crate::common;

use std::path::{Path, PathBuf};

/// Tolerance of the golden comparisons: metres for geometry, sigmas for weights. Above float
/// noise across CPUs (SIMD paths differ), far below anything visible.
const TOLERANCE: &str = "1e-5";

/// A coarse ellipsoid head facing +Z (the sample's proportions), as OBJ text.
fn coarse_head() -> String {
    let (rows, cols) = (16, 24);
    let (a, b, c) = (7.6, 11.5, 9.8);
    let mut obj = String::from("# coarse head for the golden assets\n");
    for i in 1..rows {
        let theta = std::f64::consts::PI * i as f64 / rows as f64;
        for j in 0..cols {
            let phi = std::f64::consts::TAU * j as f64 / cols as f64;
            obj += &format!(
                "v {:.5} {:.5} {:.5}\n",
                a * theta.sin() * phi.sin(),
                b * theta.cos(),
                c * theta.sin() * phi.cos()
            );
        }
    }
    let (top, bottom) = ((rows - 1) * cols + 1, (rows - 1) * cols + 2);
    obj += &format!("v 0 {b} 0\nv 0 {} 0\n", -b);
    let v = |i: usize, j: usize| (i - 1) * cols + j % cols + 1;
    for j in 0..cols {
        obj += &format!("f {top} {} {}\n", v(1, j + 1), v(1, j));
        obj += &format!("f {bottom} {} {}\n", v(rows - 1, j), v(rows - 1, j + 1));
    }
    for i in 1..rows - 1 {
        for j in 0..cols {
            obj += &format!("f {} {} {}\n", v(i, j), v(i, j + 1), v(i + 1, j + 1));
            obj += &format!("f {} {} {}\n", v(i, j), v(i + 1, j + 1), v(i + 1, j));
        }
    }
    obj
}

fn orthoblend(args: &[&std::ffi::OsStr]) -> assert_cmd::assert::Assert {
    assert_cmd::Command::cargo_bin("orthoblend").unwrap().arg("-q").args(args).assert()
}

/// Compares `asset` with the golden `name` (or rewrites the golden when blessing).
fn check(asset: &Path, name: &str) {
    let golden = common::root().join("tests/golden").join(name);
    if std::env::var("ORTHOBLEND_BLESS").as_deref() == Ok("1") {
        // Blessing passes every golden: never where a pass is what is being checked.
        assert!(std::env::var_os("CI").is_none(), "ORTHOBLEND_BLESS=1 is refused under CI");
        std::fs::copy(asset, &golden).unwrap();
        return;
    }
    let out = assert_cmd::Command::cargo_bin("orthoblend")
        .unwrap()
        .args(["diff", "--tolerance", TOLERANCE])
        .arg(&golden)
        .arg(asset)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{name} differs from its golden (ORTHOBLEND_BLESS=1 rewrites it if intended):\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The blendshapes whose weight curves differ between two assets, per `diff --json`.
fn changed_weights(a: &Path, b: &Path) -> Vec<String> {
    let out = assert_cmd::Command::cargo_bin("orthoblend")
        .unwrap()
        .args(["diff", "--json", "--tolerance", TOLERANCE])
        .arg(a)
        .arg(b)
        .output()
        .unwrap();
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(if report["equal"] == true { 0 } else { 1 }));
    let mut names: Vec<String> = report["differences"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|d| d["what"].as_str())
        .filter(|w| w.contains(" face.weights "))
        .filter_map(|w| w.rsplit('\'').nth(1).map(String::from))
        .collect();
    names.sort();
    names
}

struct Inputs {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

impl Inputs {
    /// Builds the golden inputs into `out` with extra `build` arguments.
    fn build(&self, out: &Path, extra: &[&str]) {
        assert_cmd::Command::cargo_bin("orthoblend")
            .unwrap()
            .args(["-q", "build", "--mocap"])
            .arg(self.path.join("take.c3d"))
            .arg("--mesh")
            .arg(self.path.join("head.obj"))
            .arg("--layout")
            .arg(self.path.join("layout.toml"))
            .arg("-o")
            .arg(out)
            .args(extra)
            .assert()
            .success();
    }
}

/// The golden build's inputs: the coarse head, the sample layout re-bound to it, two seconds
/// of the sample take.
fn inputs() -> Inputs {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().to_path_buf();
    std::fs::write(path.join("head.obj"), coarse_head()).unwrap();
    let mesh = orthoblend::mesh::obj::read(&path.join("head.obj")).unwrap().mesh;
    let layout = common::layout_for(&mesh, 0..mesh.vertices());
    std::fs::write(path.join("layout.toml"), layout.to_toml()).unwrap();
    let mut take = orthoblend::mocap::read(&common::root().join("samples/take.c3d"), &Default::default()).unwrap().take;
    let frames = 240;
    let m = take.markers();
    take.positions.truncate(frames * m * 3);
    take.valid.truncate(frames * m);
    take.frames = frames;
    orthoblend::mocap::write(&path.join("take.c3d"), &take, None).unwrap();
    Inputs { _dir: dir, path }
}

#[test]
fn build_edit_and_propagation_match_their_goldens() {
    let inp = inputs();
    let p = |n: &str| inp.path.join(n);
    let os = |p: &PathBuf| p.as_os_str().to_owned();
    let build = p("build.glb");
    inp.build(&build, &[]);
    check(&build, "build.glb");

    // Frame- and sequence-level edits, in command-line order.
    let edited = p("edited.glb");
    orthoblend(&[
        "edit".as_ref(),
        &os(&build),
        "-o".as_ref(),
        &os(&edited),
        "--scale".as_ref(),
        "left_cheek_*=1.5".as_ref(),
        "--set".as_ref(),
        "jaw_1=2@0.5..1.0".as_ref(),
        "--offset".as_ref(),
        "jaw_1=0.5@0.75..".as_ref(),
        "--key".as_ref(),
        "forehead_1@1.5=-1".as_ref(),
    ])
    .success();
    check(&edited, "edited.glb");
    assert_eq!(
        changed_weights(&build, &edited),
        ["forehead_1", "jaw_1", "left_cheek_1", "left_cheek_2", "left_cheek_3"]
    );
    // The set then the offset: 2.5 where both apply, 2 before the offset starts.
    let imported = orthoblend::gltf::import(&edited, None).unwrap();
    let jaw = imported.names.iter().position(|n| n == "jaw_1").unwrap();
    let mut w = vec![0.0; imported.names.len()];
    imported.weights.eval(0.6, &mut w);
    assert!((w[jaw] - 2.0).abs() < 1e-6, "{}", w[jaw]);
    imported.weights.eval(0.9, &mut w);
    assert!((w[jaw] - 2.5).abs() < 1e-6, "{}", w[jaw]);

    // The jaw edit propagated with the upper lip locked: the lower face follows, the lock holds.
    let propagated = p("propagated.glb");
    orthoblend(&[
        "edit".as_ref(),
        &os(&build),
        "-o".as_ref(),
        &os(&propagated),
        "--set".as_ref(),
        "jaw_1=2@0.5..1.0".as_ref(),
        "--propagate".as_ref(),
        "--constrain".as_ref(),
        "upper_lip".as_ref(),
    ])
    .success();
    check(&propagated, "propagated.glb");
    let changed = changed_weights(&build, &propagated);
    assert!(
        changed.contains(&"jaw_1".to_string()) && changed.iter().any(|n| n.starts_with("lower_lip")),
        "{changed:?}"
    );
    assert!(!changed.iter().any(|n| n.starts_with("upper_lip")), "{changed:?}");

    // Propagating on re-import gives the same asset as propagating in `edit`.
    let jaw_only = p("jaw_only.glb");
    orthoblend(&[
        "edit".as_ref(),
        &os(&build),
        "-o".as_ref(),
        &os(&jaw_only),
        "--set".as_ref(),
        "jaw_1=2@0.5..1.0".as_ref(),
    ])
    .success();
    let rewritten = p("reimported.glb");
    orthoblend(&[
        "reconstruct".as_ref(),
        &os(&jaw_only),
        "-o".as_ref(),
        &os(&p("propagated.trc")),
        "--propagate".as_ref(),
        "--reference".as_ref(),
        &os(&build),
        "--constrain".as_ref(),
        "upper_lip".as_ref(),
        "--write-glb".as_ref(),
        &os(&rewritten),
    ])
    .success();
    assert_eq!(changed_weights(&propagated, &rewritten), Vec::<String>::new());
}

#[test]
fn diff_reports_what_changed_and_exits_by_it() {
    let inp = inputs();
    let golden = common::root().join("tests/golden/build.glb");
    let edited = inp.path.join("x.glb");
    orthoblend(&[
        "edit".as_ref(),
        golden.as_os_str(),
        "-o".as_ref(),
        edited.as_os_str(),
        "--offset".as_ref(),
        "jaw_2=0.01".as_ref(),
    ])
    .success();
    let same = orthoblend(&["diff".as_ref(), golden.as_os_str(), golden.as_os_str()]).code(0);
    assert!(String::from_utf8_lossy(&same.get_output().stdout).contains("equal"));
    let diff = orthoblend(&["diff".as_ref(), golden.as_os_str(), edited.as_os_str()]).code(1);
    let text = String::from_utf8_lossy(&diff.get_output().stdout).into_owned();
    assert!(text.contains("'jaw_2': differs by 0.01") && text.contains("different"), "{text}");
    // Every numeric line names its unit, as does the JSON: the edit is in sigmas, not the unit
    // range the file stores.
    assert!(text.contains("'jaw_2': differs by 0.010000 sigma at"), "{text}");
    let json = orthoblend(&["diff".as_ref(), "--json".as_ref(), golden.as_os_str(), edited.as_os_str()]).code(1);
    let report: serde_json::Value = serde_json::from_slice(&json.get_output().stdout).unwrap();
    let differences = report["differences"].as_array().unwrap();
    let jaw = differences.iter().find(|d| d["what"].as_str().unwrap().ends_with("'jaw_2'")).unwrap();
    assert_eq!(jaw["unit"], "sigma", "{jaw}");
    assert!((jaw["amount"].as_f64().unwrap() - 0.01).abs() < 1e-5, "{jaw}");
    for d in differences.iter().filter(|d| !d["amount"].is_null()) {
        let unit = d["unit"].as_str().unwrap_or_default();
        assert!(!unit.is_empty() && d["detail"].as_str().unwrap().contains(unit), "{d}");
    }
    // Within a looser tolerance the offset no longer counts.
    orthoblend(&["diff".as_ref(), "--tolerance".as_ref(), "0.02".as_ref(), golden.as_os_str(), edited.as_os_str()])
        .code(0);
    orthoblend(&["diff".as_ref(), golden.as_os_str(), inp.path.join("missing.glb").as_os_str()]).code(2);
}

#[test]
fn unit_range_assets_edit_and_reconstruct_in_sigmas() {
    let inp = inputs();
    let p = |n: &str| inp.path.join(n);
    let os = |p: &PathBuf| p.as_os_str().to_owned();
    let mut takes = Vec::new();
    for range in ["sigma", "unit"] {
        let built = p(&format!("{range}.glb"));
        let edited = p(&format!("{range}_edited.glb"));
        inp.build(&built, &["--weights", range]);
        orthoblend(&[
            "edit".as_ref(),
            &os(&built),
            "-o".as_ref(),
            &os(&edited),
            "--set".as_ref(),
            "jaw_1=2@0.5..1.0".as_ref(),
            "--propagate".as_ref(),
        ])
        .success();
        // The edit is in sigmas whatever the asset stores.
        let imported = orthoblend::gltf::import(&edited, None).unwrap();
        let jaw = imported.names.iter().position(|n| n == "jaw_1").unwrap();
        let mut w = vec![0.0; imported.names.len()];
        imported.weights.eval(0.75, &mut w);
        assert!((w[jaw] - 2.0).abs() < 1e-5, "{range}: {}", w[jaw]);
        takes.push(orthoblend::roundtrip::reconstruct::reconstruct(&imported, None).unwrap().0);
    }
    // Both ranges give the same mocap back, to float precision.
    let (_, max) = common::take_error(&takes[0], &takes[1]);
    assert!(max < 1e-3, "sigma and unit assets differ by {max} mm");
}
