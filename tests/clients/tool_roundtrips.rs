//! Round trips through the tools animators and pipelines put between `build` and
//! `reconstruct`: glTF-Transform, gltfpack and Blender. Each output must give back the take
//! within the error the tool's own resampling or quantization causes, measured here and stated
//! in docs/roundtrip.md.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn tool(clients: &Path, name: &str) -> PathBuf {
    clients.join("node_modules/.bin").join(name)
}

fn run(cmd: &mut Command) {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Marker indices of a region of the model an asset carries.
fn region_markers(asset: &Path, region: &str) -> Vec<usize> {
    let m = orthoblend::gltf::read_model(asset).unwrap().model;
    let i = m.region(region).unwrap();
    (m.offsets[i] / 3..m.offsets[i + 1] / 3).collect()
}

#[test]
fn gltf_transform_outputs_reconstruct_the_take() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("face.glb");
    common::build_sample(&original, &[]);
    let reference = common::reconstruct(&original, None);
    // (transform, largest marker error allowed in mm, whether `diff` finds the assets equal).
    // `resample` drops keys that it finds linear within its own tolerance: 0.12 mm measured.
    for (transform, max_mm, same) in [
        ("resample", 0.25, false),
        ("quantize", 1e-3, true),
        ("sparse", 1e-3, true),
        ("dedup", 1e-3, true),
        ("prune", 1e-3, true),
    ] {
        let out = dir.path().join(format!("{transform}.glb"));
        run(Command::new(tool(&clients, "gltf-transform")).arg(transform).arg(&original).arg(&out));
        // prune (also run by quantize) drops the model's arrays, which nothing else refers to:
        // those outputs read with --model.
        let dropped = matches!(transform, "quantize" | "prune");
        assert_eq!(orthoblend::gltf::read_model(&out).is_err(), dropped, "{transform}");
        let take = common::reconstruct(&out, dropped.then_some(original.as_path()));
        let (rms, max) = common::take_error(&reference, &take);
        assert!(max <= max_mm, "{transform}: max {max} mm (rms {rms})");
        // Quantized positions are within 0.1 mm of the originals, so the assets mean the same.
        let report = orthoblend::roundtrip::diff::diff(&original, &out, 1e-4).unwrap();
        let real: Vec<_> = report.differences.iter().filter(|d| !(dropped && d.what == "model")).collect();
        assert_eq!(real.is_empty(), same, "{transform}: {real:#?}");
    }
}

#[test]
fn gltfpack_outputs_reconstruct_a_unit_range_take() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("unit.glb");
    common::build_sample(&original, &[]);
    let reference = common::reconstruct(&original, None);
    // gltfpack resamples to 30 Hz and stores weights in 8 bits; -noq keeps float geometry only.
    for args in [&[][..], &["-noq"][..]] {
        let out = dir.path().join("packed.glb");
        run(Command::new(tool(&clients, "gltfpack")).args(args).arg("-i").arg(&original).arg("-o").arg(&out));
        // gltfpack drops the root's extras, so the model comes from the original.
        let take = common::reconstruct(&out, Some(&original));
        let (rms, max) = common::take_error(&reference, &take);
        assert!(rms < 0.3 && max < 3.0, "gltfpack {args:?}: rms {rms} mm, max {max} mm");
    }
    // With -af 0 (no resampling) only the 8-bit weights remain: 0.13 mm measured.
    let out = dir.path().join("keys.glb");
    run(Command::new(tool(&clients, "gltfpack")).args(["-af", "0", "-i"]).arg(&original).arg("-o").arg(&out));
    let (_, max) = common::take_error(&reference, &common::reconstruct(&out, Some(&original)));
    assert!(max < 0.25, "8-bit weights: max {max} mm");
}

#[test]
fn gltfpack_clamping_of_sigma_weights_is_reported() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("sigma.glb");
    common::build_sample(&original, &["--weights", "sigma"]);
    let out = dir.path().join("packed.glb");
    run(Command::new(tool(&clients, "gltfpack")).arg("-i").arg(&original).arg("-o").arg(&out));
    let model = orthoblend::gltf::read_model(&original).unwrap();
    let imported = orthoblend::gltf::import_with_model(&out, None, Some(model)).unwrap();
    assert!(imported.warnings.iter().any(|w| w.contains("--weights unit")), "{:?}", imported.warnings);
    // And diff says what changed: the weights, not the geometry.
    let report = orthoblend::roundtrip::diff::diff(&original, &out, 1e-3).unwrap();
    assert!(!report.equal);
    assert!(report.differences.iter().any(|d| d.what.contains("face.weights")), "{:#?}", report.differences);
}

#[test]
fn meshopt_compressed_files_are_refused_naming_the_extension() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("face.glb");
    common::build_sample(&original, &[]);
    let out = dir.path().join("meshopt.glb");
    run(Command::new(tool(&clients, "gltf-transform")).arg("meshopt").arg(&original).arg(&out));
    let run = assert_cmd::Command::cargo_bin("orthoblend")
        .unwrap()
        .arg("reconstruct")
        .arg(&out)
        .arg("-o")
        .arg(dir.path().join("x.trc"))
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
    assert!(err.contains("EXT_meshopt_compression"), "{err}");
}

/// Runs our Blender script; returns what it reported.
pub(crate) fn blender(blender: &Path, input: &Path, output: &Path, sampling: &str, edit: &[&str]) -> serde_json::Value {
    let script = common::root().join("tests/clients/blender_edit.py");
    let what = if edit.is_empty() {
        "no edit".to_string()
    } else {
        format!("{} set to {} from {} s to {} s", edit[0], edit[3], edit[1], edit[2])
    };
    common::progress(&format!(
        "Blender imports {}, {what}, exports with {sampling} ({} s or so)",
        input.file_name().unwrap_or_default().to_string_lossy(),
        if sampling == "keys" { 5 } else { 10 }
    ));
    let out = Command::new(blender)
        .args(["-b", "--factory-startup", "--python"])
        .arg(&script)
        .arg("--")
        .arg(input)
        .arg(output)
        .arg(sampling)
        .args(edit)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().find_map(|l| l.strip_prefix("orthoblend-blender "));
    assert!(
        out.status.success() && line.is_some() && output.exists(),
        "blender: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(line.unwrap_or("{}")).unwrap()
}

#[test]
fn a_blender_edit_shows_in_its_region_and_nowhere_else() {
    let Some(bl) = common::blender() else { return };
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("unit.glb");
    common::build_sample(&original, &[]);
    let reference = common::reconstruct(&original, None);
    let jaw = region_markers(&original, "jaw");
    let rate = orthoblend::gltf::read_model(&original).unwrap().model.rate;
    let in_edit = |f: usize| (2.0..=3.0).contains(&(f as f64 / rate));

    // Keys kept: the unedited round trip is exact, and the edit (+0.1 of jaw_1's unit range,
    // 2 s to 3 s) moves the jaw's markers in that time and nothing else.
    let plain = dir.path().join("plain.glb");
    let report = blender(&bl, &original, &plain, "keys", &[]);
    let shapes = report["shapes"].as_object().unwrap();
    assert_eq!(shapes.len(), 30);
    assert!(shapes.values().all(|s| s["outside"] == 0), "unit weights stay inside Blender's sliders");
    // Blender drops the root's extras, so the model comes from the original.
    let (_, max) = common::take_error(&reference, &common::reconstruct(&plain, Some(&original)));
    assert!(max < 1e-3, "unedited round trip: {max} mm");
    let edited = dir.path().join("edited.glb");
    blender(&bl, &original, &edited, "keys", &["jaw_1", "2", "3", "0.1"]);
    let take = common::reconstruct(&edited, Some(&original));
    let inside = common::marker_errors(&reference, &take, in_edit);
    let outside = common::marker_errors(&reference, &take, |f| !in_edit(f));
    for (i, e) in inside.iter().enumerate() {
        if jaw.contains(&i) {
            assert!(*e > 0.1, "jaw marker {} moved only {e} mm", take.labels[i]);
        } else {
            assert!(*e < 1e-3, "marker {} moved {e} mm", take.labels[i]);
        }
    }
    assert!(outside.iter().all(|e| *e < 1e-3), "outside the edited time: {outside:?}");

    // Blender's default export bakes every scene frame (24 fps): the round trip is then within
    // the resampling error, and the edit still touches only the jaw.
    let plain = dir.path().join("plain_sampled.glb");
    blender(&bl, &original, &plain, "sampled", &[]);
    let base = common::reconstruct(&plain, Some(&original));
    let (rms, max) = common::take_error(&reference, &base);
    assert!(rms < 0.5 && max < 5.0, "24 fps resampling: rms {rms} mm, max {max} mm");
    let edited = dir.path().join("edited_sampled.glb");
    blender(&bl, &original, &edited, "sampled", &["jaw_1", "2", "3", "0.1"]);
    let moved = common::marker_errors(&base, &common::reconstruct(&edited, Some(&original)), |_| true);
    for (i, e) in moved.iter().enumerate() {
        assert_eq!(jaw.contains(&i), *e > 1e-3, "marker {}: {e} mm", base.labels[i]);
    }
}

/// Clip `clip` of `asset` back as mocap, the model from `model` (Blender drops the root's extras).
fn reconstruct_clip(asset: &Path, clip: &str, model: &Path) -> orthoblend::mocap::Take {
    let model = orthoblend::gltf::read_model(model).unwrap();
    let imported = orthoblend::gltf::import_with_model(asset, Some(clip), Some(model)).unwrap();
    orthoblend::roundtrip::reconstruct::reconstruct(&imported, None).unwrap().0
}

#[test]
fn every_clip_goes_through_blender_as_an_action_and_comes_back_by_name() {
    let Some(bl) = common::blender() else { return };
    let dir = tempfile::tempdir().unwrap();
    let clips = ["smile", "talk", "blink"];
    let parts = common::cut_sample(dir.path(), &[("smile", 0..400), ("talk", 400..800), ("blink", 800..1200)]);
    let lib = dir.path().join("lib.glb");
    let parts: Vec<&Path> = parts.iter().map(PathBuf::as_path).collect();
    common::build_takes_command(&parts, &common::root().join("samples/face.obj"), &lib).assert().success();
    // Blender makes an action per clip and object, on an NLA track named by the clip.
    let plain = dir.path().join("plain.glb");
    let report = blender(&bl, &lib, &plain, "keys", &[]);
    let mut sorted = clips.map(String::from).to_vec();
    sorted.sort();
    for object in ["face", "markers", "head"] {
        let tracks: Vec<String> = serde_json::from_value(report["tracks"][object].clone()).unwrap();
        assert_eq!(tracks, sorted, "{object}'s tracks");
        for clip in clips {
            assert!(report["actions"].as_array().unwrap().iter().any(|a| a == &format!("{clip}_{object}")), "{report}");
        }
    }
    // Exported, every clip is an animation again, and comes back as its take.
    let (json, _) = common::glb_parts(&std::fs::read(&plain).unwrap());
    let mut names: Vec<&str> =
        json["animations"].as_array().unwrap().iter().map(|a| a["name"].as_str().unwrap()).collect();
    names.sort();
    assert_eq!(names, sorted);
    for clip in clips {
        let (ours, theirs) = (reconstruct_clip(&lib, clip, &lib), reconstruct_clip(&plain, clip, &lib));
        assert_eq!(ours.frames, theirs.frames, "{clip}");
        let (_, max) = common::take_error(&ours, &theirs);
        assert!(max < 1e-3, "{clip}: unedited round trip {max} mm");
    }
    // An edit of one clip's action in Blender moves that clip's jaw and nothing of the others.
    let edited = dir.path().join("edited.glb");
    blender(&bl, &lib, &edited, "keys", &["talk:jaw_1", "1", "2", "0.1"]);
    for clip in clips {
        let (_, max) = common::take_error(&reconstruct_clip(&lib, clip, &lib), &reconstruct_clip(&edited, clip, &lib));
        assert_eq!(max > 0.1, clip == "talk", "{clip}: {max} mm");
    }
}

#[test]
fn blender_clamps_sigma_weights_outside_its_sliders() {
    let Some(bl) = common::blender() else { return };
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("sigma.glb");
    common::build_sample(&original, &["--weights", "sigma"]);
    let out = dir.path().join("out.glb");
    let report = blender(&bl, &original, &out, "keys", &[]);
    // Blender widens a slider only from the first key, so most sigma weights fall outside and
    // show clamped; this is why `--weights unit` exists. The exported curves are unchanged.
    let outside: u64 = report["shapes"].as_object().unwrap().values().map(|s| s["outside"].as_u64().unwrap()).sum();
    assert!(outside > 1000, "{outside}");
    let ex = &report["clamped_example"];
    assert!((ex["curve"].as_f64().unwrap() - ex["slider_value"].as_f64().unwrap()).abs() > 1e-3, "{ex}");
    let (_, max) =
        common::take_error(&common::reconstruct(&original, None), &common::reconstruct(&out, Some(&original)));
    assert!(max < 1e-3, "{max} mm");
}

#[test]
fn edited_files_stay_valid_whatever_tool_wrote_them() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let original = dir.path().join("face.glb");
    common::build_sample(&original, &[]);
    let mut inputs = vec![original.clone()];
    for transform in ["quantize", "sparse"] {
        let out = dir.path().join(format!("{transform}.glb"));
        run(Command::new(tool(&clients, "gltf-transform")).arg(transform).arg(&original).arg(&out));
        inputs.push(out);
    }
    for (i, input) in inputs.iter().enumerate() {
        for ext in ["glb", "gltf"] {
            let out = dir.path().join(format!("edited_{i}.{ext}"));
            assert_cmd::Command::cargo_bin("orthoblend")
                .unwrap()
                .args(["-q", "edit"])
                .arg(input)
                .arg("-o")
                .arg(&out)
                .args(["--set", "jaw_1=1@1..2", "--key", "forehead_1@0.5=2"])
                .arg("--model")
                .arg(&original)
                .assert()
                .success();
            let v = Command::new("node").arg(clients.join("validate.mjs")).arg(&out).output().unwrap();
            let report: serde_json::Value = serde_json::from_slice(&v.stdout).unwrap();
            assert_eq!(report["issues"]["numErrors"], 0, "{}: {:#}", out.display(), report["issues"]);
            assert_eq!(report["issues"]["numWarnings"], 0, "{}: {:#}", out.display(), report["issues"]);
            // The edit is there, and only the edit.
            let d = orthoblend::roundtrip::diff::diff(input, &out, 1e-4).unwrap();
            let mut what: Vec<&str> = d.differences.iter().map(|x| x.what.as_str()).collect();
            what.sort();
            // glTF-Transform's quantize prunes the model's unreferenced arrays; the edit, given
            // --model, writes them back.
            if orthoblend::gltf::read_model(input).is_err() {
                assert!(d.differences.iter().any(|x| x.what == "model" && x.detail == "only in B"), "{what:?}");
                what.retain(|w| *w != "model");
                assert!(orthoblend::gltf::read_model(&out).is_ok(), "the edited file carries the model again");
            }
            assert_eq!(
                what,
                [
                    "animation 'take' face.weights 'forehead_1'",
                    "animation 'take' face.weights 'jaw_1'",
                    "animation 'take' markers.weights 'forehead_1'",
                    "animation 'take' markers.weights 'jaw_1'"
                ],
                "{}",
                out.display()
            );
        }
    }
}

/// The sample face with a marker-less part of its own material (a box inside the head), so its
/// primitive's morph targets are all zero: accessors without data.
fn build_with_a_still_part(dir: &Path) -> PathBuf {
    let samples = common::root().join("samples");
    let mut obj = std::fs::read_to_string(samples.join("face.obj")).unwrap();
    let base = obj.lines().filter(|l| l.starts_with("v ")).count();
    obj.push_str("o still\nusemtl still\n");
    for k in 0..8 {
        let d = |bit: usize| if k >> bit & 1 == 1 { 0.5 } else { -0.5 };
        obj.push_str(&format!("v {} {} {}\n", d(0), d(1) - 2.0, d(2)));
    }
    for q in [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]] {
        obj.push_str(&format!("f {} {} {} {}\n", base + 1 + q[0], base + 1 + q[1], base + 1 + q[2], base + 1 + q[3]));
    }
    let mesh = dir.join("face.obj");
    std::fs::write(&mesh, obj).unwrap();
    std::fs::copy(samples.join("face.mtl"), dir.join("face.mtl")).unwrap();
    let out = dir.join("still.glb");
    common::build_command(&samples.join("take.c3d"), &mesh, &out).assert().success();
    out
}

#[test]
fn zero_targets_without_data_pass_every_client() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let original = build_with_a_still_part(dir.path());
    let (json, _) = common::glb_parts(&std::fs::read(&original).unwrap());
    let still = &json["meshes"][0]["primitives"][1]["targets"];
    assert_eq!(still.as_array().unwrap().len(), 30);
    for t in still.as_array().unwrap() {
        for attr in ["POSITION", "NORMAL"] {
            let a = &json["accessors"][t[attr].as_u64().unwrap() as usize];
            assert!(a.get("bufferView").is_none() && a.get("sparse").is_none(), "{attr}: {a}");
        }
    }
    // The validator.
    let v = Command::new("node").arg(clients.join("validate.mjs")).arg(&original).output().unwrap();
    let report: serde_json::Value = serde_json::from_slice(&v.stdout).unwrap();
    assert_eq!(report["issues"]["numErrors"], 0, "{:#}", report["issues"]);
    assert_eq!(report["issues"]["numWarnings"], 0, "{:#}", report["issues"]);
    // three.js plays it.
    let three = Command::new("node")
        .arg(clients.join("three_weights.mjs"))
        .arg(&original)
        .args(["take", "0", "2.5"])
        .output()
        .unwrap();
    assert!(three.status.success(), "three.js: {}", String::from_utf8_lossy(&three.stderr));
    let reference = common::reconstruct(&original, None);
    // glTF-Transform and gltfpack read it and their outputs give back the take.
    for transform in ["dedup", "prune", "quantize", "sparse"] {
        let out = dir.path().join(format!("{transform}.glb"));
        run(Command::new(tool(&clients, "gltf-transform")).arg(transform).arg(&original).arg(&out));
        let (_, max) = common::take_error(&reference, &common::reconstruct(&out, Some(&original)));
        assert!(max < 1e-3, "glTF-Transform {transform}: {max} mm");
    }
    let out = dir.path().join("packed.glb");
    run(Command::new(tool(&clients, "gltfpack")).args(["-af", "0", "-i"]).arg(&original).arg("-o").arg(&out));
    let (_, max) = common::take_error(&reference, &common::reconstruct(&out, Some(&original)));
    assert!(max < 0.25, "gltfpack: {max} mm");
    // Blender imports it and exports it with the keys kept.
    if let Some(bl) = common::blender() {
        let out = dir.path().join("blender.glb");
        blender(&bl, &original, &out, "keys", &[]);
        let (_, max) = common::take_error(&reference, &common::reconstruct(&out, Some(&original)));
        assert!(max < 1e-2, "Blender: {max} mm");
    }
}
