//! Real glTF clients judge the assets we write: the Khronos glTF-Validator.

use crate::common;

use std::process::Command;

fn build_sample(out: &std::path::Path) {
    common::build_sample(out, &[]);
}

fn build_sample_with(out: &std::path::Path, extra: &[&str]) {
    common::build_sample(out, extra);
}

#[test]
fn the_khronos_validator_finds_no_errors_or_warnings() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    for (name, extra) in [
        ("face.glb", &[][..]),
        ("face.gltf", &[][..]),
        ("keys.glb", &["--interpolation", "catmull-rom", "--tolerance", "1"][..]),
    ] {
        let out = dir.path().join(name);
        build_sample_with(&out, extra);
        let run = Command::new("node").arg(clients.join("validate.mjs")).arg(&out).output().unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        let issues = &report["issues"];
        assert_eq!(issues["numErrors"], 0, "{name}: {issues:#}");
        assert_eq!(issues["numWarnings"], 0, "{name}: {issues:#}");
        for m in issues["messages"].as_array().unwrap() {
            assert_eq!(m["code"], "UNUSED_OBJECT", "{name}: {m}");
        }
        assert_eq!(report["info"]["animationCount"], 1);
        assert_eq!(report["info"]["hasMorphTargets"], true);
        assert_eq!(report["info"]["drawCallCount"], 2, "the face and the marker points");
    }
}

/// The sample's asset as the library builds it, for comparing with what a client reads.
fn sample_asset(opts: &orthoblend::build::BuildOptions) -> orthoblend::asset::Asset {
    let s = common::root().join("samples");
    let layout = orthoblend::layout::Layout::read(&s.join("layout.toml")).unwrap();
    let take = orthoblend::mocap::read(&s.join("take.c3d"), &Default::default()).unwrap().take;
    let mesh = orthoblend::mesh::obj::read(&s.join("face.obj")).unwrap().mesh;
    orthoblend::build::build(take, &mesh, &layout, opts).unwrap().asset
}

/// The engines' players the weights are checked in: three.js and Babylon.js, each in plain Node.
pub(crate) const PLAYERS: [&str; 2] = ["three_weights.mjs", "babylon_weights.mjs"];

/// What a player (one of [`PLAYERS`]) reads from `glb` playing the clip `take`: each morphed
/// mesh's target names and influences at `times`.
pub(crate) fn client_weights(
    clients: &std::path::Path,
    player: &str,
    glb: &std::path::Path,
    times: &[f64],
) -> serde_json::Value {
    clip_weights(clients, player, (glb, "take"), times)
}

/// As [`client_weights`], playing the clip `clip`.
fn clip_weights(
    clients: &std::path::Path,
    player: &str,
    (glb, clip): (&std::path::Path, &str),
    times: &[f64],
) -> serde_json::Value {
    let run = Command::new("node")
        .arg(clients.join(player))
        .arg(glb)
        .arg(clip)
        .args(times.iter().map(|t| format!("{t}")))
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    serde_json::from_slice(&run.stdout).unwrap()
}

#[test]
fn every_clip_of_a_session_validates_and_plays_by_name_in_three_js_and_babylon() {
    let Some(clients) = common::clients() else { return };
    let s = common::root().join("samples");
    let layout = orthoblend::layout::Layout::read(&s.join("layout.toml")).unwrap();
    let take = orthoblend::mocap::read(&s.join("take.c3d"), &Default::default()).unwrap().take;
    let mesh = orthoblend::mesh::obj::read(&s.join("face.obj")).unwrap().mesh;
    let parts = [("smile", 0..420), ("talk", 420..800), ("blink", 800..1200)];
    let names = parts.iter().map(|p| p.0.to_string()).collect();
    let takes =
        orthoblend::mocap::Takes::new(names, |i| Ok(take.select_frames(&parts[i].1.clone().collect::<Vec<_>>())))
            .unwrap();
    let asset = orthoblend::build::build_takes(takes, &mesh, &layout, &Default::default()).unwrap().asset;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("session.glb");
    orthoblend::gltf::write(&asset, &out).unwrap();
    let run = Command::new("node").arg(clients.join("validate.mjs")).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    assert_eq!(report["issues"]["numErrors"], 0, "{:#}", report["issues"]);
    assert_eq!(report["issues"]["numWarnings"], 0, "{:#}", report["issues"]);
    assert_eq!(report["info"]["animationCount"], 3);
    for clip in &asset.clips {
        let w = &clip.weights;
        // Not the last frame: a looping player is back at the first at the clip's end.
        let frames = [0, 1, w.frames / 2, w.frames - 2];
        // On the keys as the file stores them (f32 times), each player shows that frame.
        let times: Vec<f64> = frames.iter().map(|&f| (f as f64 / clip.rate) as f32 as f64).collect();
        for player in PLAYERS {
            let r = clip_weights(&clients, player, (&out, &clip.name), &times);
            let inf = r["meshes"]["face"]["influences"].as_array().unwrap();
            for (row, &f) in inf.iter().zip(&frames) {
                for (j, got) in row.as_array().unwrap().iter().enumerate() {
                    let (got, ours) = (got.as_f64().unwrap(), w.frame(f)[j] as f64);
                    assert!(
                        (got - ours).abs() < 1e-5,
                        "{player} {} frame {f} {}: {got}, ours {ours}",
                        clip.name,
                        w.names[j]
                    );
                }
            }
        }
    }
}

#[test]
fn a_take_added_to_an_asset_validates_and_plays_by_name_in_three_js_and_babylon() {
    let Some(clients) = common::clients() else { return };
    let s = common::root().join("samples");
    let layout = orthoblend::layout::Layout::read(&s.join("layout.toml")).unwrap();
    let take = orthoblend::mocap::read(&s.join("take.c3d"), &Default::default()).unwrap().take;
    let mesh = orthoblend::mesh::obj::read(&s.join("face.obj")).unwrap().mesh;
    let part = |r: std::ops::Range<usize>| take.select_frames(&r.collect::<Vec<_>>());
    let (first, second) = (part(0..600), part(600..1200));
    let takes = orthoblend::mocap::Takes::new(vec!["first".into()], |_| Ok(first.clone())).unwrap();
    let asset = orthoblend::build::build_takes(takes, &mesh, &layout, &Default::default()).unwrap().asset;
    let dir = tempfile::tempdir().unwrap();
    let (lib, out) = (dir.path().join("lib.glb"), dir.path().join("lib2.glb"));
    orthoblend::gltf::write(&asset, &lib).unwrap();
    let imported = orthoblend::gltf::import(&lib, None).unwrap();
    let mut takes = orthoblend::mocap::Takes::new(vec!["second".into()], |_| Ok(second.clone())).unwrap();
    let added = orthoblend::build::extend(&imported.model, &mut takes, &Default::default()).unwrap();
    orthoblend::gltf::add_clips(&imported, &added.clips, false, &out).unwrap();
    // Added, and added again in place of itself: both files as clean as the asset.
    let replaced = dir.path().join("lib3.glb");
    let again = orthoblend::gltf::import(&out, None).unwrap();
    orthoblend::gltf::add_clips(&again, &added.clips, true, &replaced).unwrap();
    for file in [&out, &replaced] {
        let run = Command::new("node").arg(clients.join("validate.mjs")).arg(file).output().unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
        assert_eq!(report["issues"]["numErrors"], 0, "{:#}", report["issues"]);
        assert_eq!(report["issues"]["numWarnings"], 0, "{:#}", report["issues"]);
        for m in report["issues"]["messages"].as_array().unwrap() {
            assert_eq!(m["code"], "UNUSED_OBJECT", "{m}");
        }
        assert_eq!(report["info"]["animationCount"], 2);
    }
    // The new clip as the file stores it: unit-range weights in the asset's own ranges.
    let clip = &added.clips[0];
    let ranges = imported.model.unit_ranges.clone().unwrap();
    let w = &clip.weights;
    let frames = [0, 1, w.frames / 2, w.frames - 2];
    let times: Vec<f64> = frames.iter().map(|&f| (f as f64 / clip.rate) as f32 as f64).collect();
    for player in PLAYERS {
        let r = clip_weights(&clients, player, (&out, "second"), &times);
        let inf = r["meshes"]["face"]["influences"].as_array().unwrap();
        for (row, &f) in inf.iter().zip(&frames) {
            for (j, got) in row.as_array().unwrap().iter().enumerate() {
                let ours = orthoblend::asset::UnitRange(ranges[j]).encode(w.frame(f)[j] as f64) as f32 as f64;
                let got = got.as_f64().unwrap();
                assert!((got - ours).abs() < 1e-5, "{player} frame {f} {}: {got}, ours {ours}", w.names[j]);
            }
        }
    }
}

#[test]
fn three_js_and_babylon_play_our_weights() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("face.glb");
    build_sample(&out);
    // Our own weights, for comparison.
    let asset = sample_asset(&Default::default());
    let w = &asset.clips[0].weights;
    let n = w.names.len();
    // Times on frames and between them (LINEAR interpolation).
    let frames = [0usize, 1, 117, 600, 1198];
    let mut times: Vec<f64> = frames.iter().map(|&f| f as f64 / asset.clips[0].rate).collect();
    times.push(250.5 / asset.clips[0].rate);
    for (player, mesh) in PLAYERS.iter().flat_map(|p| ["face", "markers"].map(|m| (*p, m))) {
        let r = client_weights(&clients, player, &out, &times);
        let m = &r["meshes"][mesh];
        let names: Vec<&str> = m["names"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        assert_eq!(names, w.names, "{mesh}: target names");
        let inf = m["influences"].as_array().unwrap();
        // The keys as the file stores them: f32 times.
        let keys: Vec<f64> = (0..w.frames).map(|f| (f as f64 / asset.clips[0].rate) as f32 as f64).collect();
        for (i, &t) in times.iter().enumerate() {
            let f0 = keys.partition_point(|&k| k <= t).saturating_sub(1).min(w.frames - 2);
            let s = ((t - keys[f0]) / (keys[f0 + 1] - keys[f0])).clamp(0.0, 1.0);
            let got_row = inf[i].as_array().unwrap();
            assert_eq!(got_row.len(), n);
            for (j, got) in got_row.iter().enumerate() {
                let a = w.frame(f0)[j] as f64;
                let b = w.frame(f0 + 1)[j] as f64;
                let expect = a + s * (b - a);
                let got = got.as_f64().unwrap();
                assert!((got - expect).abs() < 1e-5, "{player} {mesh} t={t} {}: {got}, ours {expect}", w.names[j]);
            }
        }
    }
}

#[test]
fn three_js_and_babylon_play_our_catmull_rom_keys() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("keys.glb");
    build_sample_with(&out, &["--interpolation", "catmull-rom", "--tolerance", "1"]);
    let asset = sample_asset(&orthoblend::build::BuildOptions {
        interpolation: orthoblend::build::Interpolation::CatmullRom(orthoblend::build::Tolerance::Sigma(1.0)),
        ..Default::default()
    });
    let curve = asset.clips[0].curve.as_ref().unwrap();
    assert!(curve.keys() < asset.clips[0].weights.frames, "the keys are reduced");
    let spline = curve.to_cubic_spline();
    let times: Vec<f64> = [0.0, 0.123, 1.0, 2.5042, 7.77, 9.98].to_vec();
    let mut ours = vec![0.0; spline.width];
    for player in PLAYERS {
        let r = client_weights(&clients, player, &out, &times);
        let inf = r["meshes"]["face"]["influences"].as_array().unwrap();
        for (i, &t) in times.iter().enumerate() {
            spline.eval(t, &mut ours);
            for (j, got) in inf[i].as_array().unwrap().iter().enumerate() {
                let got = got.as_f64().unwrap();
                assert!((got - ours[j]).abs() < 1e-5, "{player} t={t} {}: {got}, ours {}", asset.names[j], ours[j]);
            }
        }
    }
}

/// A 1x1 PNG.
const PNG: &[u8] = &[
    0x89, 0x50, 0x4E, 0x47, 0x0D, 0x0A, 0x1A, 0x0A, 0x00, 0x00, 0x00, 0x0D, 0x49, 0x48, 0x44, 0x52, 0x00, 0x00, 0x00,
    0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x02, 0x00, 0x00, 0x00, 0x90, 0x77, 0x53, 0xDE, 0x00, 0x00, 0x00, 0x0C, 0x49,
    0x44, 0x41, 0x54, 0x08, 0xD7, 0x63, 0xF8, 0xCF, 0xC0, 0x00, 0x00, 0x03, 0x01, 0x01, 0x00, 0x18, 0xDD, 0x8D, 0xB0,
    0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82,
];

#[test]
fn mtl_textures_are_embedded_and_the_validator_has_nothing_to_say() {
    let Some(clients) = common::clients() else { return };
    let dir = tempfile::tempdir().unwrap();
    let samples = common::root().join("samples");
    std::fs::copy(samples.join("face.obj"), dir.path().join("face.obj")).unwrap();
    let mtl = std::fs::read_to_string(samples.join("face.mtl")).unwrap() + "map_Kd skin.png\n";
    std::fs::write(dir.path().join("face.mtl"), mtl).unwrap();
    std::fs::write(dir.path().join("skin.png"), PNG).unwrap();
    let out = dir.path().join("textured.glb");
    let build = || {
        let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
        c.args(["build", "--mocap"])
            .arg(samples.join("take.c3d"))
            .arg("--mesh")
            .arg(dir.path().join("face.obj"))
            .arg("--layout")
            .arg(samples.join("layout.toml"))
            .arg("-o")
            .arg(&out);
        c
    };
    build().assert().success();
    let run = Command::new("node").arg(clients.join("validate.mjs")).arg(&out).output().unwrap();
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let issues = &report["issues"];
    assert_eq!(issues["numErrors"], 0, "{issues:#}");
    assert_eq!(issues["numWarnings"], 0, "{issues:#}");
    // With a texture the UVs are used; the one object nothing refers to is the model's arrays.
    let infos: Vec<&str> =
        issues["messages"].as_array().unwrap().iter().map(|m| m["pointer"].as_str().unwrap()).collect();
    let (json, _) = common::glb_parts(&std::fs::read(&out).unwrap());
    assert_eq!(infos.len(), 1, "{issues:#}");
    assert_eq!(json.pointer(infos[0]).unwrap()["name"], "orthoblend.model", "{issues:#}");
    assert_eq!(report["info"]["hasTextures"], true);

    // A texture that is not there is left out with a warning, not an error.
    std::fs::remove_file(dir.path().join("skin.png")).unwrap();
    let run = build().assert().success().get_output().clone();
    let err = String::from_utf8(run.stderr).unwrap();
    assert!(err.contains("skin.png") && err.contains("left out"), "{err}");
}

/// A vendor's 38-marker capture (made from a shared Live Link Face performance on the ICT rig)
/// builds onto the MediaPipe face with no layout at all, and the asset validates.
#[test]
fn a_capture_with_no_layout_builds_onto_the_mediapipe_face_and_validates() {
    let Some(clients) = common::clients() else { return };
    let (Some(take), Some(rig), Some(face)) = (
        common::shared("data/performances/live-link-face/facial.csv"),
        common::shared("data/rigs/ict-facekit-arkit.glb"),
        common::shared("data/meshes/mediapipe/canonical_face_model.obj"),
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let markers = dir.path().join("vendor.toml");
    std::fs::write(&markers, common::vendor_layout().to_toml()).unwrap();
    let mut play = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    play.args(["-q", "sample", "--from-weights"]).arg(&take).arg("--rig").arg(&rig).arg("--layout").arg(&markers);
    play.arg("--out").arg(dir.path()).assert().success();
    let out = dir.path().join("face.glb");
    let mut build = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    build.args(["build", "--mocap"]).arg(dir.path().join("facial.c3d")).arg("--mesh").arg(&face);
    let run = build.arg("-o").arg(&out).assert().success();
    let said = String::from_utf8_lossy(&run.get_output().stderr).to_string();
    assert!(said.contains("no --layout") && said.contains("a head set of 6 markers"), "{said}");
    let run = Command::new("node").arg(clients.join("validate.mjs")).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let report: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let issues = &report["issues"];
    assert_eq!((issues["numErrors"].as_u64(), issues["numWarnings"].as_u64()), (Some(0), Some(0)), "{issues:#}");
    assert_eq!(report["info"]["hasMorphTargets"], true);
}
