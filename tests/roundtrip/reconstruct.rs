//! Build then reconstruct: the asset gives back the capture up to the model's truncation error.

use crate::common;

use orthoblend::mocap::{self, stabilize};

#[test]
fn build_then_reconstruct_gives_back_the_model_reconstruction() {
    let dir = common::root().join("samples");
    let s = orthoblend::sample::generate(1).unwrap();
    let mesh = orthoblend::mesh::obj::read(&dir.join("face.obj")).unwrap().mesh;
    lossless_up_to_truncation(&s, &mesh, &s.layout);
}

#[test]
fn build_over_the_ict_head_then_reconstruct_is_lossless_up_to_truncation() {
    // The ICT head has its own units, axes and scale: the head motion's mapping back is tested.
    let Some(path) = common::shared("data/meshes/ict-facekit/generic_neutral_mesh.obj") else { return };
    let mesh = orthoblend::mesh::obj::read(&path).unwrap().mesh;
    let s = orthoblend::sample::generate(1).unwrap();
    let layout = common::layout_for(&mesh, 0..6706);
    lossless_up_to_truncation(&s, &mesh, &layout);
}

fn lossless_up_to_truncation(
    s: &orthoblend::sample::Sample,
    mesh: &orthoblend::mesh::Mesh,
    layout: &orthoblend::layout::Layout,
) {
    let asset = orthoblend::build::build(s.take.clone(), mesh, layout, &Default::default()).unwrap().asset;
    let out = tempfile::tempdir().unwrap();
    for name in ["face.glb", "face.gltf"] {
        let path = out.path().join(name);
        orthoblend::gltf::write(&asset, &path).unwrap();
        let imported = orthoblend::gltf::import(&path, None).unwrap();
        assert_eq!(imported.animation, "take");
        let (rec, report) = orthoblend::roundtrip::reconstruct::reconstruct(&imported, None).unwrap();
        assert!(report.matching.missing.is_empty() && report.matching.extra.is_empty() && report.head_motion);
        assert_eq!((rec.frames, rec.rate, rec.units), (s.take.frames, s.take.rate, s.take.units));

        // The model's own reconstruction of the original take, with the head motion put back.
        let mut stab = s.take.clone();
        let resolved = layout.resolve(&stab).unwrap();
        let motion = stabilize::stabilize(&mut stab, &resolved.stabilize).unwrap();
        let model = &asset.model.model;
        let expect = model.reconstruct(&asset.sigma_weights(0)).unwrap();
        // The reconstruction holds the 90 modelled markers; add the head markers' reference.
        let heads: Vec<usize> = (0..rec.markers()).filter(|&i| !model.markers.contains(&rec.labels[i])).collect();
        assert_eq!(heads.len(), 4);
        let mut full = mocap::Take::empty(rec.labels.clone(), rec.rate, rec.units, rec.frames);
        let reference = &model.stabilization.as_ref().unwrap().reference;
        for f in 0..rec.frames {
            for j in 0..rec.markers() {
                let p = if j < model.markers.len() {
                    expect.position(f, j)
                } else {
                    let h = motion.labels.iter().position(|l| *l == rec.labels[j]).unwrap();
                    [reference[h * 3], reference[h * 3 + 1], reference[h * 3 + 2]]
                };
                full.positions[(f * rec.markers() + j) * 3..][..3].copy_from_slice(&p);
            }
        }
        full.valid.fill(true);
        stabilize::apply(&mut full, &motion).unwrap();
        let worst = rec.positions.iter().zip(&full.positions).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-3, "{name}: {worst} mm from the model's reconstruction");

        // Against the capture itself: the truncation error, nothing more.
        let (mut sq, mut n) = (0.0f64, 0usize);
        for f in 0..rec.frames {
            for j in 0..rec.markers() {
                let k = s.take.marker(&rec.labels[j]).unwrap();
                if s.take.is_valid(f, k) {
                    let (a, b) = (rec.position(f, j), s.take.position(f, k));
                    sq += (0..3).map(|c| ((a[c] - b[c]) as f64).powi(2)).sum::<f64>();
                    n += 1;
                }
            }
        }
        let rmse = (sq / n as f64).sqrt();
        assert!(rmse < 0.6, "{name}: {rmse} mm from the capture");
    }
}

/// Standard base64, for writing a data URI in the test.
fn base64(bytes: &[u8]) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for i in 0..4 {
            s.push(if i <= c.len() { A[(n >> (18 - 6 * i) & 63) as usize] as char } else { '=' });
        }
    }
    s
}

#[test]
fn reconstruct_reads_embedded_buffers_and_takes_the_model_from_the_original() {
    let dir = common::root().join("samples");
    let out = tempfile::tempdir().unwrap();
    let (glb, gltf) = (out.path().join("face.glb"), out.path().join("face.gltf"));
    let run =
        |args: &[&std::ffi::OsStr]| assert_cmd::Command::cargo_bin("orthoblend").unwrap().arg("-q").args(args).assert();
    for target in [&glb, &gltf] {
        run(&[
            "build".as_ref(),
            "--mocap".as_ref(),
            dir.join("take.c3d").as_os_str(),
            "--mesh".as_ref(),
            dir.join("face.obj").as_os_str(),
            "--layout".as_ref(),
            dir.join("layout.toml").as_os_str(),
            "-o".as_ref(),
            target.as_os_str(),
        ])
        .success();
    }
    // What a DCC tool might write: buffers embedded as data URIs and our extras dropped.
    let mut json: serde_json::Value = serde_json::from_slice(&std::fs::read(&gltf).unwrap()).unwrap();
    let bin = std::fs::read(out.path().join("face.bin")).unwrap();
    json["buffers"][0]["uri"] = format!("data:application/octet-stream;base64,{}", base64(&bin)).into();
    json.as_object_mut().unwrap().remove("extras");
    let edited = out.path().join("embedded.gltf");
    std::fs::write(&edited, serde_json::to_vec(&json).unwrap()).unwrap();
    let (a, b) = (out.path().join("a.c3d"), out.path().join("b.c3d"));
    run(&["reconstruct".as_ref(), glb.as_os_str(), "-o".as_ref(), a.as_os_str()]).success();
    let e = assert_cmd::Command::cargo_bin("orthoblend")
        .unwrap()
        .args(["reconstruct".as_ref(), edited.as_os_str(), "-o".as_ref(), b.as_os_str()])
        .assert()
        .code(2)
        .get_output()
        .stderr
        .clone();
    assert!(String::from_utf8_lossy(&e).contains("--model"), "{}", String::from_utf8_lossy(&e));
    run(&[
        "reconstruct".as_ref(),
        edited.as_os_str(),
        "-o".as_ref(),
        b.as_os_str(),
        "--model".as_ref(),
        glb.as_os_str(),
    ])
    .success();
    let read = |p: &std::path::Path| mocap::read(p, &Default::default()).unwrap().take;
    assert_eq!(read(&a), read(&b));
}

#[test]
fn another_rate_samples_the_same_curves() {
    let golden = common::root().join("tests/golden/build.glb");
    let imported = orthoblend::gltf::import(&golden, None).unwrap();
    let (full, r) = orthoblend::roundtrip::reconstruct::reconstruct(&imported, None).unwrap();
    assert_eq!((r.frames, r.rate), (240, 120.0));
    let (half, r) = orthoblend::roundtrip::reconstruct::reconstruct(&imported, Some(60.0)).unwrap();
    // 239 frame intervals at 120 Hz are 119.5 at 60 Hz: 120 frames, each on a key of the asset.
    assert_eq!((r.frames, r.rate, half.rate), (120, 60.0, 60.0));
    let m = full.markers();
    for f in 0..half.frames {
        assert_eq!(half.frame(f), full.frame(2 * f), "frame {f}");
    }
    assert_eq!(half.positions.len(), 120 * m * 3);
}

/// The golden asset with two more animations: `idle` (head rotation only) first, and `slow`
/// (the take at half speed) last.
fn with_more_animations(dir: &std::path::Path) -> std::path::PathBuf {
    let (mut json, mut bin) = common::glb_parts(&std::fs::read(common::root().join("tests/golden/build.glb")).unwrap());
    let take = json["animations"][0].clone();
    let input = take["samplers"][0]["input"].as_u64().unwrap() as usize;
    let src = orthoblend::gltf::Source::open(&common::root().join("tests/golden/build.glb")).unwrap();
    let times = src.read(&src.doc.accessors().nth(input).unwrap()).unwrap();
    let slow_times: Vec<f32> = times.iter().map(|t| t * 2.0).collect();
    let offset = bin.len();
    bin.extend(slow_times.iter().flat_map(|t| t.to_le_bytes()));
    let views = json["bufferViews"].as_array_mut().unwrap();
    views.push(serde_json::json!({ "buffer": 0, "byteOffset": offset, "byteLength": slow_times.len() * 4 }));
    let view = views.len() - 1;
    let accessors = json["accessors"].as_array_mut().unwrap();
    accessors.push(serde_json::json!({ "bufferView": view, "componentType": 5126, "count": slow_times.len(),
        "type": "SCALAR", "min": [slow_times[0]], "max": [slow_times[slow_times.len() - 1]] }));
    let slow_input = accessors.len() - 1;
    let mut slow = take.clone();
    slow["name"] = "slow".into();
    for s in slow["samplers"].as_array_mut().unwrap() {
        s["input"] = slow_input.into();
    }
    let rotation = take["channels"].as_array().unwrap().iter().find(|c| c["target"]["path"] == "rotation").unwrap();
    let idle = serde_json::json!({ "name": "idle",
        "channels": [{ "sampler": 0, "target": rotation["target"] }],
        "samplers": [take["samplers"][rotation["sampler"].as_u64().unwrap() as usize]] });
    json["animations"] = serde_json::json!([idle, take, slow]);
    json["buffers"][0]["byteLength"] = bin.len().into();
    let path = dir.join("three.glb");
    std::fs::write(&path, common::glb(&json, &bin)).unwrap();
    path
}

#[test]
fn the_animation_is_picked_by_name_and_by_default_the_one_that_drives_the_face() {
    let dir = tempfile::tempdir().unwrap();
    let path = with_more_animations(dir.path());
    let default = orthoblend::gltf::import(&path, None).unwrap();
    assert_eq!(default.animation, "take");
    assert_eq!(default.animations, ["idle", "take", "slow"]);
    let (take, _) = orthoblend::roundtrip::reconstruct::reconstruct(&default, None).unwrap();
    let slow = orthoblend::gltf::import(&path, Some("slow")).unwrap();
    let (slow, _) = orthoblend::roundtrip::reconstruct::reconstruct(&slow, None).unwrap();
    // At half speed, frame 2f of `slow` is frame f of `take`.
    for f in 0..take.frames / 2 {
        assert_eq!(slow.frame(2 * f), take.frame(f), "frame {f}");
    }
    let err = orthoblend::gltf::import(&path, Some("idle")).err().unwrap().to_string();
    assert!(err.contains("does not drive the face's weights"), "{err}");
}
