//! New takes against an asset built before (`build --model`): the asset's face, targets and
//! clips kept byte for byte, the new take added as a clip of the same model.

use super::takes::{animation_names, orthoblend, reconstruct};
use crate::common;

use std::path::{Path, PathBuf};

use orthoblend::mocap;

/// The sample cut into four takes: three build the asset, the fourth is the new take.
const FOUR: [(&str, std::ops::Range<usize>); 4] =
    [("smile", 0..300), ("talk", 300..600), ("blink", 600..900), ("frown", 900..1200)];

fn cut_four(dir: &Path) -> Vec<PathBuf> {
    common::cut_sample(dir, &FOUR)
}

/// The sample cut into four takes in `dir`, and `dir/lib.glb` built of the first two.
fn two_of_four(dir: &Path) -> (Vec<PathBuf>, PathBuf) {
    let files = cut_four(dir);
    let lib = dir.join("lib.glb");
    common::build_takes_command(&[&files[0], &files[1]], &common::root().join("samples/face.obj"), &lib)
        .assert()
        .success();
    (files, lib)
}

fn add(asset: &Path, mocap: &Path, out: &Path, extra: &[&str]) -> assert_cmd::assert::Assert {
    let mut c = orthoblend();
    c.args(["build", "--model"]).arg(asset).arg("--mocap").arg(mocap).arg("-o").arg(out).args(extra);
    c.assert()
}

/// Each accessor's JSON (without its views' numbers) and the bytes of the views it reads.
fn accessor_data(glb: &Path, index: usize) -> (serde_json::Value, Vec<Vec<u8>>) {
    let (json, bin) = common::glb_parts(&std::fs::read(glb).unwrap());
    let mut acc = json["accessors"][index].clone();
    let mut bytes = Vec::new();
    for ptr in ["/bufferView", "/sparse/indices/bufferView", "/sparse/values/bufferView"] {
        if let Some(v) = acc.pointer_mut(ptr) {
            let view = &json["bufferViews"][v.as_u64().unwrap() as usize];
            let (off, len) = (view["byteOffset"].as_u64().unwrap_or(0) as usize, view["byteLength"].as_u64().unwrap());
            bytes.push(bin[off..off + len as usize].to_vec());
            *v = serde_json::Value::Null;
        }
    }
    (acc, bytes)
}

/// Every mesh's accessors in order (indices, attributes, targets), and every animation's by name:
/// what `build --model` must keep byte for byte.
fn kept_data(glb: &Path, animations: &[&str]) -> Vec<(String, serde_json::Value, Vec<Vec<u8>>)> {
    let (json, _) = common::glb_parts(&std::fs::read(glb).unwrap());
    let mut refs: Vec<(String, u64)> = Vec::new();
    for (m, mesh) in json["meshes"].as_array().unwrap().iter().enumerate() {
        for (p, prim) in mesh["primitives"].as_array().unwrap().iter().enumerate() {
            refs.extend(prim["indices"].as_u64().map(|i| (format!("mesh {m} prim {p} indices"), i)));
            for (k, v) in prim["attributes"].as_object().unwrap() {
                refs.push((format!("mesh {m} prim {p} {k}"), v.as_u64().unwrap()));
            }
            for (t, target) in prim["targets"].as_array().unwrap().iter().enumerate() {
                for (k, v) in target.as_object().unwrap() {
                    refs.push((format!("mesh {m} prim {p} target {t} {k}"), v.as_u64().unwrap()));
                }
            }
        }
    }
    for a in json["animations"].as_array().unwrap() {
        let name = a["name"].as_str().unwrap();
        if animations.contains(&name) {
            for (s, sampler) in a["samplers"].as_array().unwrap().iter().enumerate() {
                for part in ["input", "output"] {
                    refs.push((format!("animation {name} sampler {s} {part}"), sampler[part].as_u64().unwrap()));
                }
            }
        }
    }
    refs.into_iter()
        .map(|(what, i)| {
            let (acc, bytes) = accessor_data(glb, i as usize);
            (what, acc, bytes)
        })
        .collect()
}

#[test]
fn a_new_take_joins_the_asset_as_a_clip_and_leaves_its_face_and_clips_as_they_were() {
    let dir = tempfile::tempdir().unwrap();
    let files = cut_four(dir.path());
    let lib = dir.path().join("lib.glb");
    common::build_takes_command(&[&files[0], &files[1], &files[2]], &common::root().join("samples/face.obj"), &lib)
        .assert()
        .success();
    let lib2 = dir.path().join("lib2.glb");
    add(&lib, &files[3], &lib2, &[]).success();
    assert_eq!(animation_names(&lib2), ["smile", "talk", "blink", "frown"]);
    let before = kept_data(&lib, &["smile", "talk", "blink"]);
    let after = kept_data(&lib2, &["smile", "talk", "blink"]);
    assert_eq!(before.len(), after.len());
    for (b, a) in before.iter().zip(&after) {
        assert_eq!(b.0, a.0);
        assert!(b.1 == a.1 && b.2 == a.2, "{} changed", b.0);
    }
    let (json, _) = common::glb_parts(&std::fs::read(&lib2).unwrap());
    let clips: Vec<(String, u64)> = json["extras"]["orthoblend"]["clips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c["name"].as_str().unwrap().to_string(), c["frames"].as_u64().unwrap()))
        .collect();
    let expect: Vec<(String, u64)> = FOUR.iter().map(|(n, r)| (n.to_string(), r.len() as u64)).collect();
    assert_eq!(clips, expect);

    // The new clip comes back as its take, within 0.15 mm of where a build of the whole capture
    // puts it (0.14 mm: the model of three takes has not seen the fourth's expressions).
    let whole = dir.path().join("whole.glb");
    common::build_takes_command(
        &[&common::root().join("samples/take.c3d")],
        &common::root().join("samples/face.obj"),
        &whole,
    )
    .assert()
    .success();
    let model = orthoblend::gltf::read_model(&lib2).unwrap().model;
    let frames: Vec<usize> = FOUR[3].1.clone().collect();
    let single = reconstruct(&whole, None, &dir.path().join("whole.c3d")).select_frames(&frames);
    let back = reconstruct(&lib2, Some("frown"), &dir.path().join("frown_back.c3d"));
    assert_eq!((back.frames, back.rate), (300, 120.0));
    let part = mocap::read(&files[3], &Default::default()).unwrap().take;
    let (ours, theirs) =
        (common::valid_rms(&back, &part, &model.markers), common::valid_rms(&single, &part, &model.markers));
    assert!(ours <= theirs + 0.15, "{ours:.4} mm from its take, the whole's build {theirs:.4} mm");
    let apart = common::valid_rms(&back, &single, &model.markers);
    assert!(apart < 0.15, "{apart:.4} mm from the single build's reconstruction");
}

#[test]
fn a_clip_of_the_same_name_is_refused_unless_replaced_and_the_replaced_one_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let (files, lib) = two_of_four(dir.path());
    // A new "talk": the frames of the fourth take, under the second's name.
    let again = dir.path().join("again");
    std::fs::create_dir(&again).unwrap();
    let talk = again.join("talk.c3d");
    std::fs::copy(&files[3], &talk).unwrap();
    let out = dir.path().join("out.glb");
    let refused = add(&lib, &talk, &out, &[]).code(2);
    let message = String::from_utf8_lossy(&refused.get_output().stderr).into_owned();
    assert!(message.contains("'talk'") && message.contains("--replace"), "{message}");
    assert_eq!(message.lines().count(), 1, "{message}");
    assert!(!out.exists(), "nothing is written on a refusal");

    add(&lib, &talk, &out, &["--replace"]).success();
    assert_eq!(animation_names(&out), ["smile", "talk"]);
    let kept = |p: &Path| kept_data(p, &["smile"]);
    assert!(kept(&lib) == kept(&out), "the face and the other clip are kept");
    let (a, _) = common::glb_parts(&std::fs::read(&lib).unwrap());
    let (b, _) = common::glb_parts(&std::fs::read(&out).unwrap());
    for list in ["accessors", "bufferViews"] {
        assert_eq!(a[list].as_array().unwrap().len(), b[list].as_array().unwrap().len(), "{list}: none left behind");
    }
    let back = reconstruct(&out, Some("talk"), &dir.path().join("talk_back.c3d"));
    let part = mocap::read(&talk, &Default::default()).unwrap().take;
    assert_eq!(back.frames, part.frames);
    let model = orthoblend::gltf::read_model(&out).unwrap().model;
    assert!(common::valid_rms(&back, &part, &model.markers) < 1.0, "the replaced clip is the new take");
}

#[test]
fn analyze_against_an_asset_shows_what_its_model_costs_a_new_take() {
    let dir = tempfile::tempdir().unwrap();
    let files = cut_four(dir.path());
    let face = common::root().join("samples/face.obj");
    let (one, three) = (dir.path().join("one.glb"), dir.path().join("three.glb"));
    common::build_takes_command(&[&files[0]], &face, &one).assert().success();
    common::build_takes_command(&[&files[0], &files[1], &files[2]], &face, &three).assert().success();
    let analyze = |asset: &Path| -> serde_json::Value {
        let mut c = orthoblend();
        c.args(["analyze", "--json", "--model"]).arg(asset).arg("--mocap").arg(&files[3]);
        serde_json::from_slice(&c.assert().success().get_output().stdout).unwrap()
    };
    // The mean over the regions of what the shared model costs the new take against its own.
    let cost = |r: &serde_json::Value| -> f64 {
        let t = &r["takes"][0];
        assert_eq!((t["name"].as_str(), t["frames"].as_u64()), (Some("frown"), Some(300)));
        let of = |k: &str| t[k].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect::<Vec<_>>();
        let (shared, own) = (of("region_rmse"), of("own_rmse"));
        assert_eq!(shared.len(), r["regions"].as_array().unwrap().len());
        for (s, o) in shared.iter().zip(&own) {
            assert!(*s >= 0.95 * o, "a take's own model fits it best: {s} against {o}");
        }
        assert!(t["propagation"]["test_frames"].as_u64().unwrap() > 100);
        shared.iter().zip(&own).map(|(s, o)| s / o).sum::<f64>() / own.len() as f64
    };
    let (r1, r3) = (analyze(&one), analyze(&three));
    assert_eq!((r1["model_frames"].as_u64(), r3["model_frames"].as_u64()), (Some(300), Some(900)));
    let (c1, c3) = (cost(&r1), cost(&r3));
    assert!(c3 < c1, "a model of three takes fits a new one better than a model of one: {c3:.3} against {c1:.3}");

    let mut both = orthoblend();
    both.args(["analyze", "--model"]).arg(&three).arg("--mocap").arg(&files[3]);
    both.arg("--layout").arg(common::root().join("samples/layout.toml")).assert().code(2);
}

#[test]
fn plot_and_preview_show_the_clip_they_are_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let (files, lib) = two_of_four(dir.path());
    // The second take again, as a clip of its own: the same model gives it the same weights.
    std::fs::create_dir(dir.path().join("more")).unwrap();
    let again = dir.path().join("more/again.c3d");
    std::fs::copy(&files[1], &again).unwrap();
    let lib2 = dir.path().join("lib2.glb");
    add(&lib, &again, &lib2, &[]).success();
    let picture = |command: &str, clip: &str, extra: &[&str]| -> Vec<u8> {
        let out = dir.path().join(format!("{command}_{clip}.png"));
        let mut c = orthoblend();
        c.arg(command).arg(&lib2).args(["--animation", clip]).args(extra).arg("-o").arg(&out);
        c.assert().success();
        std::fs::read(out).unwrap()
    };
    let at = ["--time", "1.5", "--size", "256x256"];
    let talk = picture("preview", "talk", &at);
    assert_eq!(talk, picture("preview", "again", &at), "one take, one face, whichever clip it is");
    assert_ne!(talk, picture("preview", "smile", &at));
    assert_ne!(picture("plot", "talk", &[]), picture("plot", "smile", &[]));
    // A clip the file lacks, or a moment past the clip's end, is refused naming what there is.
    let refused = |args: &[&str]| -> String {
        let mut c = orthoblend();
        c.arg(args[0]).arg(&lib2).args(&args[1..]).arg("-o").arg(dir.path().join("refused.png"));
        String::from_utf8_lossy(&c.assert().code(2).get_output().stderr).into_owned()
    };
    let message = refused(&["plot", "--animation", "frown"]);
    assert!(message.contains("'frown'") && message.contains("smile, talk, again"), "{message}");
    let message = refused(&["preview", "--animation", "talk", "--time", "2.6"]);
    assert!(message.contains("2.492"), "{message}");
    assert!(!dir.path().join("refused.png").exists());
}

#[test]
fn a_saved_model_builds_a_fresh_asset_on_another_mesh_with_the_same_blendshapes() {
    let dir = tempfile::tempdir().unwrap();
    let (files, lib) = two_of_four(dir.path());
    let samples = common::root().join("samples");
    let build = |mesh: &str, mocap: &[&Path], out: &Path, extra: &[&str]| {
        let mut c = orthoblend();
        c.args(["build", "--model"]).arg(&lib).arg("--mesh").arg(samples.join(mesh)).arg("--mocap").args(mocap);
        c.arg("-o").arg(out).args(extra);
        c.assert()
    };
    // The model's own takes on its own face: the asset it came from, byte for byte.
    let same = dir.path().join("same.glb");
    build("face.obj", &[&files[0], &files[1]], &same, &[]).success();
    assert_eq!(std::fs::read(&same).unwrap(), std::fs::read(&lib).unwrap());

    // A new take on another face: the model's blendshapes, and the weights a clip of the
    // model's own asset gets for it.
    let character = dir.path().join("character.glb");
    build("character.obj", &[&files[3]], &character, &["--neutral", "0"]).success();
    let added = dir.path().join("added.glb");
    add(&lib, &files[3], &added, &[]).success();
    let (a, b) =
        (orthoblend::gltf::import(&character, None).unwrap(), orthoblend::gltf::import(&added, Some("frown")).unwrap());
    assert_eq!(a.names, b.names);
    assert_eq!(a.model.model, b.model.model, "one model");
    assert_eq!(a.weights.values.len(), b.weights.values.len());
    let worst = a.weights.values.iter().zip(&b.weights.values).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
    assert!(worst < 1e-5, "the same take, the same weights: {worst} sigma apart");

    // A layout whose regions are not the model's is refused, naming them.
    let layout = std::fs::read_to_string(samples.join("layout.toml")).unwrap().replace("\"jaw\"", "\"chin\"");
    let other = dir.path().join("other.toml");
    std::fs::write(&other, layout).unwrap();
    let out = dir.path().join("refused.glb");
    let refused = build("face.obj", &[&files[3]], &out, &["--layout", other.to_str().unwrap()]).code(2);
    let message = String::from_utf8_lossy(&refused.get_output().stderr).into_owned();
    assert!(message.contains("chin") && message.contains("regions"), "{message}");
    // Without --mesh, what makes a face is refused: the asset's face is kept.
    let mut c = orthoblend();
    c.args(["build", "--model"]).arg(&lib).arg("--mocap").arg(&files[3]).arg("--layout").arg(&other);
    let refused = c.arg("-o").arg(&out).assert().code(2);
    assert!(String::from_utf8_lossy(&refused.get_output().stderr).contains("--layout"));
    assert!(!out.exists());
}
