//! One actor, many takes: one asset with one face and a clip per take, fitted over all of them.

use crate::common;

use std::path::{Path, PathBuf};

use orthoblend::mocap;

/// The sample take cut into three takes of different lengths, written as C3D files named by the
/// clips they become.
const PARTS: [(&str, std::ops::Range<usize>); 3] = [("smile", 0..420), ("talk", 420..800), ("blink", 800..1200)];

fn sample_take() -> mocap::Take {
    mocap::read(&common::root().join("samples/take.c3d"), &Default::default()).unwrap().take
}

fn cut(dir: &Path) -> Vec<PathBuf> {
    let take = sample_take();
    PARTS
        .iter()
        .map(|(name, range)| {
            let path = dir.join(format!("{name}.c3d"));
            mocap::write(&path, &take.select_frames(&range.clone().collect::<Vec<_>>()), None).unwrap();
            path
        })
        .collect()
}

fn orthoblend() -> assert_cmd::Command {
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.arg("-q");
    c
}

fn build(mocap: &[&Path], out: &Path) -> assert_cmd::assert::Assert {
    common::build_takes_command(mocap, &common::root().join("samples/face.obj"), out).assert()
}

fn reconstruct(asset: &Path, animation: Option<&str>, out: &Path) -> mocap::Take {
    let mut c = orthoblend();
    c.arg("reconstruct").arg(asset).arg("-o").arg(out);
    if let Some(a) = animation {
        c.args(["--animation", a]);
    }
    c.assert().success();
    mocap::read(out, &Default::default()).unwrap().take
}

/// RMS distance (mm) over the modelled markers' valid samples of `a` from `b`.
fn rms_mm(a: &mocap::Take, b: &mocap::Take, labels: &[String]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for l in labels {
        let (i, j) = (a.marker(l).unwrap(), b.marker(l).unwrap());
        for f in (0..a.frames).filter(|&f| a.is_valid(f, i) && b.is_valid(f, j)) {
            let (p, q) = (a.position(f, i), b.position(f, j));
            sum += (0..3).map(|k| ((p[k] - q[k]) as f64).powi(2)).sum::<f64>();
            n += 1;
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

#[test]
fn three_takes_make_one_face_with_a_clip_each_as_close_as_one_build_of_the_whole() {
    let dir = tempfile::tempdir().unwrap();
    let files = cut(dir.path());
    let lib = dir.path().join("lib.glb");
    build(&files.iter().map(PathBuf::as_path).collect::<Vec<_>>(), &lib).success();
    let (json, _) = common::glb_parts(&std::fs::read(&lib).unwrap());
    let names: Vec<&str> = json["animations"].as_array().unwrap().iter().map(|a| a["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["smile", "talk", "blink"]);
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
        let ours = rms_mm(&rec, &part, &model.markers);
        let theirs = rms_mm(&single, &take.select_frames(&frames), &model.markers);
        assert!(ours <= 1.1 * theirs + 0.01, "{name}: {ours:.4} mm from its take, the whole's build {theirs:.4} mm");
        let apart = rms_mm(&rec, &single, &model.markers);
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
    let (json, _) = common::glb_parts(&std::fs::read(&by_folder).unwrap());
    let names: Vec<&str> = json["animations"].as_array().unwrap().iter().map(|a| a["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["blink", "smile", "talk"]);
}
