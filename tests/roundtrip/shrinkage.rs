//! The conditional estimator's shrinkage: chosen by `build` on held-out frames, stored with the
//! model, used by `edit` and `reconstruct` unless `--shrinkage` says otherwise.

use assert_cmd::Command;
use std::path::Path;

use crate::common;

fn orthoblend(dir: &Path) -> Command {
    let mut c = Command::cargo_bin("orthoblend").unwrap();
    c.current_dir(dir).arg("-q");
    c
}

/// `edit face.glb -o OUT --set jaw_1=1.5@0.2..1 --propagate --estimator conditional` and `extra`.
fn edit(dir: &Path, out: &str, extra: &[&str]) -> Vec<u8> {
    let args =
        ["edit", "face.glb", "-o", out, "--set", "jaw_1=1.5@0.2..1", "--propagate", "--estimator", "conditional"];
    orthoblend(dir).args(args).args(extra).assert().success();
    std::fs::read(dir.join(out)).unwrap()
}

#[test]
fn build_stores_the_shrinkage_that_propagates_best_on_held_out_frames_and_edit_uses_it() {
    let dir = tempfile::tempdir().unwrap();
    // A session whose first take is short (1.25 s): the model of it alone, tested on the
    // second, wants its correlations shrunk.
    let parts = common::cut_sample(dir.path(), &[("short", 0..150), ("next", 150..300)]);
    let parts: Vec<&Path> = parts.iter().map(|p| p.as_path()).collect();
    let (face, report) = (dir.path().join("face.glb"), dir.path().join("report.json"));
    let mesh = common::root().join("samples/face.obj");
    common::build_takes_command(&parts, &mesh, &face).arg("--report").arg(&report).assert().success();
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let choice = &report["build"]["shrinkage"];
    let rmse: Vec<f64> = choice["rmse"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let tried: Vec<f64> = choice["tried"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let best = choice["best"].as_f64().unwrap();
    let at_best = rmse[tried.iter().position(|&t| t == best).unwrap()];
    assert!(rmse.iter().all(|&r| r >= at_best), "{choice}");
    assert!(best > 0.0 && at_best < rmse[0], "{choice}");
    let stored = orthoblend::gltf::read_model(&face).unwrap().model.shrinkage;
    assert_eq!(stored, best);
    // No --shrinkage is the asset's; another gives another edit.
    let own = edit(dir.path(), "own.glb", &[]);
    assert_eq!(own, edit(dir.path(), "given.glb", &["--shrinkage", &best.to_string()]));
    assert_ne!(own, edit(dir.path(), "none.glb", &["--shrinkage", "0"]));
}

#[test]
fn a_shrinkage_out_of_range_or_for_projection_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    common::build_sample(&dir.path().join("face.glb"), &[]);
    let base = ["edit", "face.glb", "-o", "x.glb", "--set", "jaw_1=1@2..3", "--propagate"];
    for (extra, says) in [
        (&["--estimator", "conditional", "--shrinkage", "1.5"][..], "from 0 to 1"),
        (&["--shrinkage", "0.3"][..], "--estimator conditional"),
        (&["--estimator", "conditional", "--shrinkage", "x"][..], "not a number"),
    ] {
        let out = orthoblend(dir.path()).args(base).args(extra).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says) && err.lines().count() == 1, "{extra:?}: {err}");
        assert!(!dir.path().join("x.glb").exists());
    }
}
