//! One actor, many takes: one asset with one face and a clip per take, fitted over all of them.

use crate::common;

use std::path::{Path, PathBuf};

use orthoblend::mocap;

/// The sample take cut into three takes of different lengths, written as C3D files named by the
/// clips they become.
pub(super) const PARTS: [(&str, std::ops::Range<usize>); 3] =
    [("smile", 0..420), ("talk", 420..800), ("blink", 800..1200)];

pub(super) fn sample_take() -> mocap::Take {
    mocap::read(&common::root().join("samples/take.c3d"), &Default::default()).unwrap().take
}

pub(super) fn cut(dir: &Path) -> Vec<PathBuf> {
    common::cut_sample(dir, &PARTS)
}

pub(super) fn orthoblend() -> assert_cmd::Command {
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.arg("-q");
    c
}

pub(super) fn build(mocap: &[&Path], out: &Path) -> assert_cmd::assert::Assert {
    common::build_takes_command(mocap, &common::root().join("samples/face.obj"), out).assert()
}

pub(super) fn reconstruct(asset: &Path, animation: Option<&str>, out: &Path) -> mocap::Take {
    let mut c = orthoblend();
    c.arg("reconstruct").arg(asset).arg("-o").arg(out);
    if let Some(a) = animation {
        c.args(["--animation", a]);
    }
    c.assert().success();
    mocap::read(out, &Default::default()).unwrap().take
}

/// The names of an asset's animations, in the file's order.
pub(super) fn animation_names(asset: &Path) -> Vec<String> {
    let (json, _) = common::glb_parts(&std::fs::read(asset).unwrap());
    json["animations"].as_array().unwrap().iter().map(|a| a["name"].as_str().unwrap().to_string()).collect()
}

#[test]
fn three_takes_make_one_face_with_a_clip_each_as_close_as_one_build_of_the_whole() {
    let dir = tempfile::tempdir().unwrap();
    let files = cut(dir.path());
    let lib = dir.path().join("lib.glb");
    build(&files.iter().map(PathBuf::as_path).collect::<Vec<_>>(), &lib).success();
    assert_eq!(animation_names(&lib), ["smile", "talk", "blink"]);
    let (json, _) = common::glb_parts(&std::fs::read(&lib).unwrap());
    let faces = json["meshes"].as_array().unwrap().iter().filter(|m| m["name"] == "face").count();
    assert_eq!(faces, 1, "one face for every clip");
    let clips = json["extras"]["orthoblend"]["clips"].as_array().unwrap();
    let frames: Vec<u64> = clips.iter().map(|c| c["frames"].as_u64().unwrap()).collect();
    assert_eq!(frames, [420, 380, 400]);
    // `inspect` gives every clip its take's frames and duration.
    let inspect = orthoblend().args(["inspect", "--json"]).arg(&lib).assert().success();
    let report: serde_json::Value = serde_json::from_slice(&inspect.get_output().stdout).unwrap();
    let listed: Vec<(String, u64, f64)> = report["animations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| (a["name"].as_str().unwrap().into(), a["frames"].as_u64().unwrap(), a["duration"].as_f64().unwrap()))
        .collect();
    let expect: Vec<(String, u64, f64)> =
        PARTS.iter().map(|(n, r)| (n.to_string(), r.len() as u64, r.len() as f64 / 120.0)).collect();
    assert_eq!(listed, expect);

    // An edit of a clip is compared with the same clip of the original, when it has one.
    assert_eq!(orthoblend::gltf::import_reference(&lib, "talk", None).unwrap().animation, "talk");

    // The whole capture built as one take: each clip must reconstruct its frames as closely.
    let whole = dir.path().join("whole.glb");
    build(&[&common::root().join("samples/take.c3d")], &whole).success();
    let take = sample_take();
    let model = orthoblend::gltf::read_model(&lib).unwrap().model;
    let whole_rec = reconstruct(&whole, None, &dir.path().join("whole.c3d"));
    assert_eq!(orthoblend::gltf::import_reference(&whole, "talk", None).unwrap().animation, "take");
    for ((name, range), file) in PARTS.iter().zip(&files) {
        let part = mocap::read(file, &Default::default()).unwrap().take;
        let rec = reconstruct(&lib, Some(name), &dir.path().join(format!("{name}_back.c3d")));
        assert_eq!((rec.frames, rec.rate), (range.len(), 120.0), "{name}");
        let frames: Vec<usize> = range.clone().collect();
        let single = whole_rec.select_frames(&frames);
        let ours = common::valid_rms(&rec, &part, &model.markers);
        let theirs = common::valid_rms(&single, &take.select_frames(&frames), &model.markers);
        assert!(ours <= 1.1 * theirs + 0.01, "{name}: {ours:.4} mm from its take, the whole's build {theirs:.4} mm");
        let apart = common::valid_rms(&rec, &single, &model.markers);
        assert!(apart < 0.1, "{name}: {apart:.4} mm from the single build's reconstruction");
    }
}

#[test]
fn takes_are_refused_by_name_when_two_share_a_name_or_one_lacks_a_modelled_marker() {
    let dir = tempfile::tempdir().unwrap();
    let files = cut(dir.path());
    let other = dir.path().join("other");
    std::fs::create_dir(&other).unwrap();
    let twin = other.join("talk.c3d");
    std::fs::copy(&files[1], &twin).unwrap();
    let out = dir.path().join("lib.glb");
    let clash = build(&[&files[1], &twin], &out).code(2);
    let message = String::from_utf8_lossy(&clash.get_output().stderr).into_owned();
    assert!(message.contains("'talk'") && message.lines().count() == 1, "{message}");

    // A take without a marker the layout models, however short, is named with the marker.
    let take = sample_take();
    let model = orthoblend::gltf::read_model(&common::root().join("tests/golden/build.glb")).unwrap().model;
    let keep: Vec<usize> = (0..take.markers()).filter(|&i| take.labels[i] != model.markers[3]).collect();
    let lacking = dir.path().join("lacking.c3d");
    mocap::write(&lacking, &take.select(&keep), None).unwrap();
    let refused = build(&[&files[0], &lacking], &out).code(2);
    let message = String::from_utf8_lossy(&refused.get_output().stderr).into_owned();
    assert!(message.contains("lacking") && message.contains(&model.markers[3]), "{message}");
    assert!(!out.exists(), "nothing is written on a refusal");
}

#[test]
fn a_folder_or_a_list_of_takes_builds_the_same_asset_as_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    std::fs::create_dir(&takes).unwrap();
    let files = cut(&takes);
    let by_files = dir.path().join("files.glb");
    build(&files.iter().map(PathBuf::as_path).collect::<Vec<_>>(), &by_files).success();
    let list = dir.path().join("session.txt");
    std::fs::write(&list, "# the session's takes\ntakes/smile.c3d\ntakes/talk.c3d\ntakes/blink.c3d\n").unwrap();
    let by_list = dir.path().join("list.glb");
    build(&[&list], &by_list).success();
    assert_eq!(std::fs::read(&by_files).unwrap(), std::fs::read(&by_list).unwrap());
    // A folder lists its takes by name: blink, smile, talk.
    let by_folder = dir.path().join("folder.glb");
    build(&[&takes], &by_folder).success();
    assert_eq!(animation_names(&by_folder), ["blink", "smile", "talk"]);
}

#[test]
fn an_edit_of_one_clip_leaves_the_face_and_every_other_clip_as_they_were() {
    let dir = tempfile::tempdir().unwrap();
    let files = cut(dir.path());
    let lib = dir.path().join("lib.glb");
    build(&files.iter().map(PathBuf::as_path).collect::<Vec<_>>(), &lib).success();
    let edited = dir.path().join("edited.glb");
    orthoblend()
        .arg("edit")
        .arg(&lib)
        .args(["--animation", "talk", "--offset", "jaw_*=1"])
        .arg("-o")
        .arg(&edited)
        .assert()
        .success();
    let diff = orthoblend().arg("diff").arg(&lib).arg(&edited).arg("--json").assert().code(1);
    let report: serde_json::Value = serde_json::from_slice(&diff.get_output().stdout).unwrap();
    let differences = report["differences"].as_array().unwrap();
    assert!(!differences.is_empty());
    for d in differences {
        let what = d["what"].as_str().unwrap();
        assert!(what.starts_with("animation 'talk'"), "only the edited clip changes: {d}");
    }
    // The edited clip comes back with its jaw moved by one sigma, at its own length.
    let back = reconstruct(&edited, Some("talk"), &dir.path().join("talk.c3d"));
    let before = reconstruct(&lib, Some("talk"), &dir.path().join("talk_before.c3d"));
    assert_eq!(back.frames, PARTS[1].1.len());
    let model = orthoblend::gltf::read_model(&lib).unwrap().model;
    assert!(common::valid_rms(&back, &before, &model.markers) > 0.1, "the edit moves the markers");
}

#[test]
fn analyze_over_the_takes_reports_each_takes_fit_and_tests_propagation_on_the_last() {
    let dir = tempfile::tempdir().unwrap();
    let files = cut(dir.path());
    let layout = common::root().join("samples/layout.toml");
    let analyze = |mocap: &[&Path]| -> serde_json::Value {
        let run =
            orthoblend().arg("analyze").arg("--mocap").args(mocap).arg("--layout").arg(&layout).arg("--json").assert();
        serde_json::from_slice(&run.success().get_output().stdout).unwrap()
    };
    let session = analyze(&files.iter().map(PathBuf::as_path).collect::<Vec<_>>());
    let whole = analyze(&[&common::root().join("samples/take.c3d")]);
    let takes = session["takes"].as_array().unwrap();
    let listed: Vec<(&str, u64)> =
        takes.iter().map(|t| (t["name"].as_str().unwrap(), t["frames"].as_u64().unwrap())).collect();
    assert_eq!(listed, [("smile", 420), ("talk", 380), ("blink", 400)]);
    assert!(whole.get("takes").is_none(), "one take has no per-take list");
    assert_eq!(session["frames"], 1200);
    // The last take is the new one: tested against the model of the other two.
    let p = &session["propagation"];
    assert_eq!((p["train_frames"].as_u64(), p["test_frames"].as_u64().unwrap() > 100), (Some(800), true));
    // One model over the three takes is the model of the whole take: the same variance explained,
    // and each region's RMSE over the takes that of the whole.
    for (a, b) in session["regions"].as_array().unwrap().iter().zip(whole["regions"].as_array().unwrap()) {
        let (ea, eb) = (a["explained"].as_array().unwrap(), b["explained"].as_array().unwrap());
        for (x, y) in ea.iter().zip(eb) {
            assert!((x.as_f64().unwrap() - y.as_f64().unwrap()).abs() < 1e-4, "{}: {ea:?} against {eb:?}", a["name"]);
        }
        let (ra, rb) = (a["rmse"].as_f64().unwrap(), b["rmse"].as_f64().unwrap());
        assert!((ra - rb).abs() < 0.02 * rb, "{}: {ra} against {rb}", a["name"]);
        // Each take's own RMSE of the region, around the pooled one.
        let i = session["regions"].as_array().unwrap().iter().position(|r| r["name"] == a["name"]).unwrap();
        for t in takes {
            let own = t["region_rmse"][i].as_f64().unwrap();
            assert!(own > 0.5 * ra && own < 2.0 * ra, "{} in {}: {own} against {ra}", a["name"], t["name"]);
        }
    }
}
