//! Outputs never replace an input, a command with several outputs writes all or none, and a
//! write that fails part way leaves the destination as it was, with no temporary behind.

use crate::common;

use assert_cmd::Command;
use std::path::{Path, PathBuf};

fn orthoblend(dir: &Path) -> Command {
    let mut c = Command::cargo_bin("orthoblend").unwrap();
    c.current_dir(dir).arg("-q");
    c
}

/// A folder with the sample take, mesh and layout, and the sample built as `face.glb`.
fn scene() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let samples = common::root().join("samples");
    for f in ["take.c3d", "face.obj", "face.mtl", "layout.toml"] {
        std::fs::copy(samples.join(f), dir.path().join(f)).unwrap();
    }
    orthoblend(dir.path())
        .args(["build", "--mocap", "take.c3d", "--mesh", "face.obj", "--layout", "layout.toml", "-o", "face.glb"])
        .assert()
        .success();
    dir
}

/// Every file in `dir` with its content.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            let bytes = std::fs::read(&p).unwrap_or_default();
            (p, bytes)
        })
        .collect();
    v.sort();
    v
}

fn refused(dir: &Path, args: &[&str]) -> String {
    let before = snapshot(dir);
    let out = orthoblend(dir).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains("refusing to write over it"), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: one line: {err}");
    assert!(snapshot(dir) == before, "{args:?} changed the folder");
    err
}

#[test]
fn an_output_that_is_an_input_is_refused_and_nothing_is_written() {
    let s = scene();
    let d = s.path();
    let build = ["build", "--mocap", "take.c3d", "--mesh", "face.obj", "--layout", "layout.toml", "-o"];
    refused(d, &["preview", "face.glb", "-o", "face.glb"]);
    refused(d, &["vat", "face.glb", "-o", "face.glb"]);
    refused(d, &["plot", "face.glb", "-o", "face.glb"]);
    refused(d, &[&build[..], &["take.c3d"]].concat());
    // All or none: the asset itself would be fine, but nothing is written.
    refused(d, &[&build[..], &["new.glb", "--report", "layout.toml"]].concat());
    refused(d, &[&build[..], &["new.glb", "--preview", "face.obj"]].concat());
    refused(d, &[&build[..], &["new.glb", "--preview", "face.mtl"]].concat());
    refused(d, &["reconstruct", "face.glb", "-o", "face.glb", "--output-format", "c3d"]);
    refused(d, &["convert", "take.c3d", "take.c3d"]);
    refused(d, &["convert", "take.c3d", "./take.c3d"]);
    let e = refused(d, &["edit", "face.glb", "-o", "face.glb", "--set", "jaw_1=1"]);
    assert!(e.contains("--in-place"), "the refusal names the in-place flag: {e}");
}

#[cfg(unix)]
#[test]
fn links_to_an_input_are_the_input() {
    let s = scene();
    let d = s.path();
    std::os::unix::fs::symlink("take.c3d", d.join("soft.c3d")).unwrap();
    std::fs::hard_link(d.join("take.c3d"), d.join("hard.c3d")).unwrap();
    for out in ["soft.c3d", "hard.c3d"] {
        let e = refused(d, &["convert", "take.c3d", out]);
        assert!(e.contains("the same file as take.c3d"), "{e}");
    }
    // Writing to a link that is not an input replaces the file it points to, keeping the link.
    std::os::unix::fs::symlink("elsewhere.trc", d.join("link.trc")).unwrap();
    std::fs::write(d.join("elsewhere.trc"), "old").unwrap();
    orthoblend(d).args(["convert", "take.c3d", "link.trc"]).assert().success();
    assert!(std::fs::symlink_metadata(d.join("link.trc")).unwrap().file_type().is_symlink());
    assert!(std::fs::read_to_string(d.join("elsewhere.trc")).unwrap().starts_with("PathFileType"));
}

#[test]
fn edit_in_place_replaces_the_input_atomically() {
    let s = scene();
    let d = s.path();
    orthoblend(d).args(["edit", "face.glb", "-o", "edited.glb", "--set", "jaw_1=1.5"]).assert().success();
    orthoblend(d).args(["edit", "face.glb", "--in-place", "--set", "jaw_1=1.5"]).assert().success();
    orthoblend(d).args(["diff", "face.glb", "edited.glb"]).assert().success();
    let names: Vec<String> =
        std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(!names.iter().any(|n| n.contains("orthoblend-tmp")), "a temporary is left: {names:?}");
}

#[test]
fn the_sidecar_and_the_texture_cannot_share_a_name() {
    let s = scene();
    let d = s.path();
    let before = snapshot(d);
    let out = orthoblend(d).args(["vat", "face.glb", "-o", "face.json"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("two outputs of this command would be this file"));
    assert!(snapshot(d) == before);
}

/// A write that fails part way (here past a file-size limit, as on a full disk) leaves the
/// previous output in place and no temporary file.
#[cfg(unix)]
#[test]
fn a_failed_write_keeps_the_previous_output() {
    let s = scene();
    let d = s.path();
    let exe = assert_cmd::cargo::cargo_bin("orthoblend");
    let limited = |args: &[&str]| {
        // 512 KiB: the sample's TRC, asset and texture are larger.
        std::process::Command::new("bash")
            .current_dir(d)
            .arg("-c")
            .arg("ulimit -f 512; exec \"$0\" -q \"$@\"")
            .arg(&exe)
            .args(args)
            .output()
            .unwrap()
    };
    std::fs::write(d.join("take.trc"), "previous trc").unwrap();
    std::fs::write(d.join("edited.glb"), "previous glb").unwrap();
    std::fs::write(d.join("tex.exr"), "previous exr").unwrap();
    let before = snapshot(d);
    for args in [
        &["convert", "take.c3d", "take.trc"][..],
        &["edit", "face.glb", "-o", "edited.glb", "--set", "jaw_1=1"],
        &["vat", "face.glb", "-o", "tex.exr", "--normals"],
        &["build", "--mocap", "take.c3d", "--mesh", "face.obj", "--layout", "layout.toml", "-o", "edited.glb"],
    ] {
        let out = limited(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded past the limit");
        assert!(out.status.code().is_some(), "{args:?} was killed by a signal");
        assert!(err.contains("File too large") || err.contains("too large"), "{args:?}: {err}");
        assert!(snapshot(d) == before, "{args:?} changed the folder: {err}");
    }
}
