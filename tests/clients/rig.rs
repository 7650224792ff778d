//! The user's rig driven by the capture, as clients read it: the Khronos validator finds nothing
//! new in it, three.js and Babylon.js play the clip by the rig's own shape names, and Blender
//! imports it and brings an edit back.

use std::path::Path;
use std::process::Command;

use crate::common;

/// `build --rig` of the sample's take on `rig` with `layout`, written to `out`.
fn build_rig(rig: &Path, layout: &Path, out: &Path) {
    build_rig_with(rig, layout, out, &[]);
}

fn build_rig_with(rig: &Path, layout: &Path, out: &Path, extra: &[&str]) {
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.args(["-q", "build", "--mocap"]).arg(common::root().join("samples/take.c3d")).arg("--rig").arg(rig);
    c.arg("--layout").arg(layout).arg("-o").arg(out).args(extra).assert().success();
}

/// Reduced keys: CUBICSPLINE weights beside the head's LINEAR keys.
const KEYS: [&str; 4] = ["--interpolation", "catmull-rom", "--tolerance", "0.1mm"];

/// The validator's issue codes for `file`, after checking it has no errors or warnings.
fn validate(clients: &Path, file: &Path) -> Vec<String> {
    let run = Command::new("node").arg(clients.join("validate.mjs")).arg(file).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let issues = &report["issues"];
    assert_eq!((issues["numErrors"].as_u64(), issues["numWarnings"].as_u64()), (Some(0), Some(0)), "{issues:#}");
    issues["messages"].as_array().unwrap().iter().map(|m| m["code"].as_str().unwrap().to_string()).collect()
}

#[test]
fn the_validator_finds_nothing_new_in_an_animated_rig() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let samples = common::root().join("samples");
    assert!(validate(&clients, &samples.join("rig.glb")).is_empty(), "the sample rig is clean");
    let out = dir.path().join("rigged.glb");
    build_rig(&samples.join("rig.glb"), &samples.join("layout.toml"), &out);
    // The one info: the model's accessor, which only orthoblend reads.
    assert_eq!(validate(&clients, &out), ["UNUSED_OBJECT"]);
    build_rig_with(&samples.join("rig.glb"), &samples.join("layout.toml"), &out, &KEYS);
    assert_eq!(validate(&clients, &out), ["UNUSED_OBJECT"], "with reduced keys");
    let Some(ict) = common::shared("data/rigs/ict-facekit-arkit.glb") else { return };
    let before = validate(&clients, &ict);
    let out = dir.path().join("ict.glb");
    build_rig(&ict, &common::root().join("docs/ict-layout.toml"), &out);
    let mut after = validate(&clients, &out);
    after.retain(|c| c != "UNUSED_OBJECT");
    assert_eq!(after, before, "nothing new on the ICT rig");
}

#[test]
fn three_js_and_babylon_play_the_rig_by_its_shape_names() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let samples = common::root().join("samples");
    let times = [0.0, 2.0, 5.0, 5.0 + 0.5 / 120.0, 7.7731, 9.99];
    let builds = [false, true].map(|keys| {
        let out = dir.path().join(format!("rigged_{keys}.glb"));
        let extra: &[&str] = if keys { &KEYS } else { &[] };
        build_rig_with(&samples.join("rig.glb"), &samples.join("layout.toml"), &out, extra);
        let posed = orthoblend::gltf::Posed::load(&out, Some("take")).unwrap();
        (keys, out, posed)
    });
    for (player, (keys, out, posed)) in crate::clients::PLAYERS.iter().flat_map(|p| builds.iter().map(move |b| (*p, b)))
    {
        let got = crate::clients::client_weights(&clients, player, out, &times);
        let face = &got["meshes"]["face"];
        let names: Vec<String> = face["names"].as_array().unwrap().iter().map(|n| n.as_str().unwrap().into()).collect();
        assert_eq!(names, posed.names, "{player} names the targets as the rig does");
        for (t, influences) in times.iter().zip(face["influences"].as_array().unwrap()) {
            let ours = posed.weights_at(*t);
            for (name, (a, b)) in names.iter().zip(influences.as_array().unwrap().iter().zip(&ours)) {
                assert!(
                    (a.as_f64().unwrap() - *b as f64).abs() < 1e-5,
                    "{player} ({keys}): {name} at {t}: {a}, ours {b}"
                );
            }
        }
    }
}

#[test]
fn blender_imports_the_rig_clip_and_an_edit_comes_back() {
    let Some(bl) = common::blender() else { return };
    let dir = tempfile::tempdir().unwrap();
    let samples = common::root().join("samples");
    let rigged = dir.path().join("rigged.glb");
    build_rig(&samples.join("rig.glb"), &samples.join("layout.toml"), &rigged);
    let reference = common::reconstruct(&rigged, None);
    // Keys kept: the rig's 15 shape keys by name, each with its f-curve, inside the sliders.
    let plain = dir.path().join("plain.glb");
    let report = crate::tool_roundtrips::blender(&bl, &rigged, &plain, "keys", &[]);
    let shapes = report["shapes"].as_object().unwrap();
    let rig = orthoblend::gltf::load_rig(&samples.join("rig.glb"), None).unwrap();
    let mut names: Vec<&String> = shapes.keys().collect();
    let mut expected: Vec<&String> = rig.face.names.iter().collect();
    names.sort();
    expected.sort();
    assert_eq!(names, expected, "Blender's shape keys are the rig's shapes");
    assert!(shapes.values().all(|s| s["outside"] == 0), "a rig's weights stay inside Blender's sliders");
    assert!(shapes.values().any(|s| s["max"].as_f64().unwrap() > 0.5), "the f-curves carry the clip");
    // Blender drops the root's extras: the model comes from the asset as built.
    let (_, max) = common::take_error(&reference, &common::reconstruct(&plain, Some(&rigged)));
    assert!(max < 1e-3, "unedited round trip through Blender: {max} mm");
    // jaw_open raised by 0.2 from 2 s to 3 s moves the markers then and only then.
    let edited = dir.path().join("edited.glb");
    crate::tool_roundtrips::blender(&bl, &rigged, &edited, "keys", &["jaw_open", "2", "3", "0.2"]);
    let take = common::reconstruct(&edited, Some(&rigged));
    let rate = take.rate;
    let inside = common::marker_errors(&reference, &take, |f| (2.0..=3.0).contains(&(f as f64 / rate)));
    let outside = common::marker_errors(&reference, &take, |f| !(1.99..=3.01).contains(&(f as f64 / rate)));
    assert!(inside.iter().fold(0.0, |a: f64, &b| a.max(b)) > 1.0, "the edit opens the jaw: {inside:?}");
    assert!(outside.iter().all(|&e| e < 1e-3), "nothing moves outside the edit: {outside:?}");
}
