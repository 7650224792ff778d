//! The command line: exit codes, one-line errors, inspect and convert on the sample.

use crate::common;

use assert_cmd::Command;

fn orthoblend() -> Command {
    Command::cargo_bin("orthoblend").unwrap()
}

fn sample(name: &str) -> std::path::PathBuf {
    common::root().join("samples").join(name)
}

#[test]
fn every_subcommand_has_help() {
    for sub in [
        "inspect",
        "convert",
        "sample",
        "layout",
        "analyze",
        "build",
        "reconstruct",
        "edit",
        "diff",
        "preview",
        "plot",
        "vat",
    ] {
        orthoblend().args([sub, "--help"]).assert().success();
    }
    for sub in [&["--help"][..], &["--version"]] {
        orthoblend().args(sub).assert().success();
    }
    orthoblend().arg("frobnicate").assert().code(2);
    orthoblend().arg("inspect").assert().code(2);
}

#[test]
fn inspect_reports_the_sample() {
    let out = orthoblend().arg("inspect").arg(sample("take.c3d")).assert().success().get_output().stdout.clone();
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("1200 (from 1) at 120 Hz"), "{text}");
    assert!(text.contains("markers     94"), "{text}");
    let out =
        orthoblend().args(["inspect", "--json"]).arg(sample("take.trc")).assert().success().get_output().stdout.clone();
    let json: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(json["frames"], 1200);
    assert_eq!(json["units"], "mm");
    assert_eq!(json["marker_gaps"].as_array().unwrap().len(), 94);
    assert!(json["gaps"].as_u64().unwrap() > 0);
}

#[test]
fn bad_input_exits_2_with_one_line_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.c3d");
    let junk = dir.path().join("junk.c3d");
    std::fs::write(&junk, b"definitely not a c3d file, but long enough to have a header".repeat(20)).unwrap();
    for path in [missing, junk, dir.path().to_path_buf().join(".")] {
        let out =
            orthoblend().arg("inspect").arg(&path).arg("--format").arg("c3d").assert().code(2).get_output().clone();
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.starts_with("orthoblend: "), "{err}");
    }
}

#[test]
fn a_bad_option_value_is_one_line_and_other_usage_errors_keep_clap_usage() {
    let take = sample("take.c3d");
    for args in [
        vec!["convert".into(), take.clone(), "".into()],
        vec!["preview".into(), sample("face.glb"), "-o".into(), "".into()],
        vec!["vat".into(), sample("face.glb"), "-o".into(), "x.exr".into(), "--rate".into(), "fast".into()],
    ] {
        let out = orthoblend().args(&args).assert().code(2).get_output().clone();
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("orthoblend: "), "{err}");
    }
    let out = orthoblend().arg("bogus").assert().code(2).get_output().clone();
    assert!(String::from_utf8(out.stderr).unwrap().contains("Usage:"));
}

#[test]
fn convert_between_formats_and_stabilize() {
    let dir = tempfile::tempdir().unwrap();
    let trc = dir.path().join("t.trc");
    let csv = dir.path().join("t.csv");
    let c3d = dir.path().join("t.c3d");
    orthoblend().arg("-q").arg("convert").arg(sample("take.c3d")).arg(&trc).assert().success();
    orthoblend().arg("-q").arg("convert").arg(&trc).arg(&csv).assert().success();
    orthoblend().arg("-q").arg("convert").arg(&csv).arg(&c3d).assert().success();
    let read = |p: &std::path::Path| orthoblend::mocap::read(p, &Default::default()).unwrap().take;
    assert_eq!(read(&c3d), read(&sample("take.c3d")), "C3D -> TRC -> CSV -> C3D is lossless");

    let stab = dir.path().join("stab.c3d");
    let out = orthoblend()
        .arg("convert")
        .arg(sample("take.c3d"))
        .arg(&stab)
        .arg("--layout")
        .arg(sample("layout.toml"))
        .arg("--stabilize")
        .assert()
        .success()
        .get_output()
        .clone();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("head motion removed with 4 markers"), "{err}");
    assert!(err.contains("12 frames interpolated"), "{err}");
    // The head markers stand still after stabilization (to about the marker noise).
    let t = read(&stab);
    let head = t.marker("HEAD1").unwrap();
    let (a, b) = (t.position(0, head), t.position(1000, head));
    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    assert!(d < 1.0, "HEAD1 moved {d} mm");

    orthoblend().arg("convert").arg(sample("take.c3d")).arg(&stab).arg("--stabilize").assert().code(2);
    let layout = dir.path().join("bad.toml");
    std::fs::write(&layout, "[[region]]\nname = \"jaw\"\nmarkers = [\"NOPE\"]\ncomponents = 1\n").unwrap();
    let out = orthoblend()
        .arg("convert")
        .arg(sample("take.c3d"))
        .arg(&stab)
        .arg("--layout")
        .arg(&layout)
        .arg("--stabilize")
        .assert()
        .code(2)
        .get_output()
        .clone();
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("bad.toml: line 3: marker 'NOPE' is not in the take"), "{err}");
}

#[test]
fn analyze_reports_the_model_for_people_and_machines() {
    let args = |json: bool| {
        let mut c = orthoblend();
        c.arg("-q").arg("analyze").arg("--mocap").arg(sample("take.c3d")).arg("--layout").arg(sample("layout.toml"));
        if json {
            c.arg("--json");
        }
        String::from_utf8(c.assert().success().get_output().stdout.clone()).unwrap()
    };
    let text = args(false);
    for want in [
        "lower_lip",
        "30 blendshapes",
        "orthogonality error",
        "marker samples filled",
        "better estimator",
        "best shrinkage",
    ] {
        assert!(text.contains(want), "{want} missing from:\n{text}");
    }
    let json: serde_json::Value = serde_json::from_str(&args(true)).unwrap();
    assert_eq!(json["blendshapes"], 30);
    assert_eq!(json["regions"].as_array().unwrap().len(), 10);
    assert!(json["orthogonality_error"].as_f64().unwrap() < 1e-9);
    assert_eq!(json["propagation"]["regions"][0]["region"], "forehead");
    orthoblend().args(["analyze", "--mocap", "nope.c3d", "--layout"]).arg(sample("layout.toml")).assert().code(2);
}

#[test]
fn inspect_summarises_gltf_files() {
    let dir = tempfile::tempdir().unwrap();
    let glb = dir.path().join("face.glb");
    orthoblend()
        .args(["-q", "build", "--mocap"])
        .arg(sample("take.c3d"))
        .arg("--mesh")
        .arg(sample("face.obj"))
        .arg("--layout")
        .arg(sample("layout.toml"))
        .arg("-o")
        .arg(&glb)
        .arg("--report")
        .arg(dir.path().join("report.json"))
        .assert()
        .success();
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("report.json")).unwrap()).unwrap();
    assert_eq!(report["build"]["markers"].as_array().unwrap().len(), 90);
    assert_eq!(report["build"]["regions"].as_array().unwrap().len(), 10);
    assert_eq!(report["build"]["axes"], serde_json::json!(["+X", "-Z", "+Y"]), "capture Z up, mesh Y up");
    assert!(report["written"]["sparse_saved_bytes"].as_u64().unwrap() > 1_000_000);
    let out = orthoblend().args(["inspect", "--json"]).arg(&glb).assert().success().get_output().stdout.clone();
    let r: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(r["nodes"], serde_json::json!(["face", "markers", "head"]));
    assert_eq!(r["meshes"][0]["targets"], 30);
    assert_eq!(r["meshes"][0]["target_names"][29], "jaw_3");
    let take = &r["animations"][0];
    assert_eq!(take["name"], "take");
    // A take's duration is frames / rate in every view: the C3D's and the asset's agree.
    assert!((take["duration"].as_f64().unwrap() - 10.0).abs() < 1e-9, "{take}");
    assert!((take["last_key"].as_f64().unwrap() - 1199.0 / 120.0).abs() < 1e-4);
    assert_eq!(take["frames"], 1200);
    assert_eq!(take["channels"][0]["keys"], 1200);
    assert_eq!(r["model"]["regions"].as_array().unwrap().len(), 10);
    assert_eq!(r["model"]["mesh_units"], "cm");
    assert_eq!(r["model"]["weights"], "unit", "the default range");
    assert_eq!(r["model"]["frames"], 1200);
    let text = String::from_utf8(orthoblend().arg("inspect").arg(&glb).assert().success().get_output().stdout.clone())
        .unwrap();
    assert!(text.contains("30 morph targets") && text.contains("hierarchy: upper_face (10)"), "{text}");
    assert!(text.contains("take: 10.000 s, 1200 frames"), "{text}");
    let c3d = orthoblend().arg("inspect").arg(common::root().join("samples/take.c3d")).assert().success();
    assert!(String::from_utf8_lossy(&c3d.get_output().stdout).contains("at 120 Hz, 10.000 s"));

    // Others' files, as their tools wrote them.
    let Some(gltf) = common::shared("data/gltf") else { return };
    let cube = gltf.join("AnimatedMorphCube/glTF/AnimatedMorphCube.gltf");
    let out = orthoblend().args(["inspect", "--json"]).arg(&cube).assert().success().get_output().stdout.clone();
    let r: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(r["meshes"][0]["targets"], 2);
    assert!(r["model"].is_null());
    let stress = gltf.join("MorphStressTest/glTF/MorphStressTest.gltf");
    let out = orthoblend().args(["inspect", "--json"]).arg(&stress).assert().success().get_output().stdout.clone();
    let r: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(r["animations"].as_array().unwrap().len(), 3);
}

#[test]
fn build_takes_a_neutral_and_refuses_one_past_the_take() {
    let dir = tempfile::tempdir().unwrap();
    let (out, report) = (dir.path().join("face.glb"), dir.path().join("build.json"));
    common::build_sample_command(&out).args(["--neutral", "0..0.25", "--report"]).arg(&report).assert().success();
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let t = &json["build"]["transfer"];
    assert_eq!(t["neutral"]["frames"], serde_json::json!([0, 30]));
    assert_eq!(t["actor_mesh"], true, "the sample face is the actor's: {t}");
    assert_eq!(t["base"], "mean_markers");
    assert!(t["shape_residual_mm"].as_f64().unwrap() < 1.0, "{t}");
    let late = dir.path().join("late.glb");
    let run = common::build_sample_command(&late).args(["--neutral", "12"]).assert().code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).to_string();
    assert!(err.contains("take.c3d") && err.contains("past the end of the take (10.000 s)"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!late.exists(), "nothing written on failure");
    common::build_sample_command(&late).args(["--neutral", "soon"]).assert().code(2);
}

#[test]
fn a_closed_pipe_ends_the_output_quietly() {
    // `orthoblend diff a b | head -1`: the reader goes away before the report is printed.
    let golden = common::root().join("tests/golden/build.glb");
    let dir = tempfile::tempdir().unwrap();
    let edited = dir.path().join("edited.glb");
    orthoblend()
        .arg("-q")
        .arg("edit")
        .arg(&golden)
        .arg("-o")
        .arg(&edited)
        .args(["--offset", "jaw_2=0.5"])
        .assert()
        .success();
    for args in [vec!["diff"], vec!["diff", "--json"]] {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_orthoblend"))
            .args(&args)
            .arg(&golden)
            .arg(&edited)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
    }
}

/// `layout suggest` writes a commented layout that `analyze` reads as it is, from one take or from
/// two cut from the sample; it never writes over a take, and a take it cannot read is one line,
/// exit 2.
#[test]
fn layout_suggest_writes_a_layout_that_analyze_reads() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("suggested.toml");
    orthoblend()
        .args(["-q", "layout", "suggest", "--mocap"])
        .arg(sample("take.c3d"))
        .arg("-o")
        .arg(&out)
        .assert()
        .success();
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.starts_with("# Suggested by `orthoblend layout suggest`") && text.contains("# The head set:"),
        "{text}"
    );
    let layout = orthoblend::layout::Layout::read(&out).unwrap();
    for head in ["HEAD1", "HEAD2", "HEAD3", "HEAD4"] {
        assert!(layout.stabilize.iter().any(|m| m == head), "{:?}", layout.stabilize);
    }
    let components: usize = layout
        .regions
        .iter()
        .map(|r| match r.components {
            orthoblend::layout::Components::Count(k) => k,
            orthoblend::layout::Components::Variance(_) => 0,
        })
        .sum();
    assert!(layout.regions.len() >= 4 && components == 30, "{} regions, {components} components", layout.regions.len());
    assert_eq!(layout.nodes.last().map(|n| n.name.as_str()), Some("face"), "a root over the hierarchy");
    orthoblend()
        .args(["-q", "analyze", "--mocap"])
        .arg(sample("take.c3d"))
        .arg("--layout")
        .arg(&out)
        .assert()
        .success();
    // Two takes of the same markers, and a count of regions asked for.
    let takes = common::cut_sample(dir.path(), &[("a", 0..600), ("b", 600..1200)]);
    let two = dir.path().join("two.toml");
    let run = orthoblend()
        .args(["-q", "layout", "suggest", "--regions", "8", "--mocap"])
        .args(&takes)
        .arg("-o")
        .arg(&two)
        .assert();
    run.success();
    assert_eq!(orthoblend::layout::Layout::read(&two).unwrap().regions.len(), 8);
    // Over its own input: refused, the take untouched.
    let before = std::fs::read(&takes[0]).unwrap();
    let run =
        orthoblend().args(["-q", "layout", "suggest", "--mocap"]).arg(&takes[0]).arg("-o").arg(&takes[0]).assert();
    run.code(2);
    assert_eq!(std::fs::read(&takes[0]).unwrap(), before);
    let missing = dir.path().join("missing.c3d");
    let run = orthoblend()
        .args(["-q", "layout", "suggest", "--mocap"])
        .arg(&missing)
        .arg("-o")
        .arg(dir.path().join("x.toml"))
        .assert();
    let err = String::from_utf8_lossy(&run.get_output().stderr).to_string();
    run.code(2);
    assert!(err.lines().count() == 1 && err.contains("missing.c3d"), "{err}");
}

/// `orthoblend COMMAND... --mocap` the sample's take `--mesh` its face `-o out`, which succeeds;
/// what it said on stderr.
fn on_the_sample_face(command: &[&str], out: &std::path::Path) -> String {
    let mut c = orthoblend();
    c.args(command).arg("--mocap").arg(sample("take.c3d")).arg("--mesh").arg(sample("face.obj"));
    let run = c.arg("-o").arg(out).assert().success();
    String::from_utf8_lossy(&run.get_output().stderr).to_string()
}

/// With the sample's face, the suggestion binds every modelled marker to the vertex the
/// sample's own layout binds it to, with no marker bound by hand; a flat sheet is refused.
#[test]
fn layout_suggest_binds_the_markers_to_the_mesh_with_none_bound() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bound.toml");
    let said = on_the_sample_face(&["layout", "suggest"], &out);
    assert!(said.contains("every marker bound"), "{said}");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("mesh_units = \"cm\" # from the mesh's size") && text.contains("confidence"), "{text}");
    let ours = orthoblend::layout::Layout::read(&out).unwrap();
    let theirs = orthoblend::layout::Layout::read(&sample("layout.toml")).unwrap();
    let modelled = ours.modelled_markers();
    let same = modelled.iter().filter(|m| ours.bind.get(**m) == theirs.bind.get(**m)).count();
    assert_eq!(ours.bind.len(), modelled.len(), "every modelled marker is bound");
    assert!(same * 20 >= modelled.len() * 19, "{same} of {} on the sample's own vertices", modelled.len());
    // A flat sheet is not a face: refused in one line that names it.
    let face = std::fs::read_to_string(sample("face.obj")).unwrap();
    let sheet: String = face
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(v) => {
                let c: Vec<&str> = v.split_whitespace().collect();
                format!("v {} {} 0\n", c[0], c[1])
            }
            None => format!("{l}\n"),
        })
        .collect();
    let flat = dir.path().join("sheet.obj");
    std::fs::write(&flat, sheet).unwrap();
    let run = orthoblend()
        .args(["-q", "layout", "suggest", "--mocap"])
        .arg(sample("take.c3d"))
        .arg("--mesh")
        .arg(&flat)
        .arg("-o")
        .arg(dir.path().join("x.toml"))
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).to_string();
    assert!(err.lines().count() == 1 && err.contains("sheet.obj") && err.contains("do not lie on the mesh"), "{err}");
    assert!(!dir.path().join("x.toml").exists());
}

/// `build` with no layout suggests one, builds with it, writes it beside the asset and says so
/// in one line; built again, it writes the layout again rather than refusing. With a rig too.
#[test]
fn build_without_a_layout_writes_the_suggested_one_beside_the_asset() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("face.glb");
    for _ in 0..2 {
        let said = on_the_sample_face(&["build"], &out);
        let lines: Vec<&str> = said.lines().filter(|l| l.contains("no --layout")).collect();
        assert_eq!(lines.len(), 1, "{said}");
        assert!(lines[0].contains("face.layout.toml"), "{said}");
    }
    let layout = orthoblend::layout::Layout::read(&dir.path().join("face.layout.toml")).unwrap();
    let model = orthoblend::gltf::read_model(&out).unwrap().model;
    assert_eq!(model.layout.regions, layout.regions, "the asset is built with the layout written");
    assert_eq!(model.layout.bind, layout.bind);
    // The picture of it: every region's markers in their own colour.
    let picture = dir.path().join("regions.png");
    orthoblend().args(["-q", "preview", "--regions"]).arg(&out).arg("-o").arg(&picture).assert().success();
    let png = image::open(&picture).unwrap().to_rgb8();
    let coloured = |c: [u8; 3]| png.pixels().filter(|p| p.0 == c).count();
    // The first two regions' colours (the preview's palette), and the one marker colour gone.
    assert!(coloured([31, 119, 180]) > 20 && coloured([255, 127, 14]) > 20, "each region has its colour");
    assert_eq!(coloured([214, 40, 40]), 0, "no marker is drawn in the plain marker colour");
    // On a rig too: its face is bound, in its own units (metres).
    let rigged = dir.path().join("rigged.glb");
    let mut c = orthoblend();
    c.args(["-q", "build", "--mocap"]).arg(sample("take.c3d")).arg("--rig").arg(sample("rig.glb"));
    c.arg("-o").arg(&rigged).assert().success();
    let layout = orthoblend::layout::Layout::read(&dir.path().join("rigged.layout.toml")).unwrap();
    assert_eq!(layout.mesh_units, Some(orthoblend::mocap::Units::Meters));
    assert_eq!(layout.bind.len(), layout.modelled_markers().len());
}
