//! `build --rig` on the sample's own rig: the solved weights against the take's known ones, the
//! face they make against the dense truth, bounds, held shapes, and the rig kept as it was.

use orthoblend::build::{build_rig, RigBuilt, RigOptions};
use orthoblend::gltf::{load_rig, Rig};
use orthoblend::sample::{self, Sample};

use crate::common;

fn sample_rig(dir: &std::path::Path, s: &Sample) -> Rig {
    let path = dir.join("rig.glb");
    let mut out = orthoblend::output::Outputs::new();
    orthoblend::gltf::write_rig_mesh_to(&mut out, &path, &sample::rig(&s.mesh, &s.truth)).unwrap();
    out.commit().unwrap();
    load_rig(&path, None).unwrap()
}

fn solve(s: &Sample, rig: &Rig, smooth: bool) -> RigBuilt {
    let opts = RigOptions { name: "take".into(), smooth, ..Default::default() };
    build_rig(s.take.clone(), &rig.face, &s.layout, &opts).unwrap()
}

/// Mean and 95th percentile (mm) of the rig face's distance from the truth over the face's
/// vertices, every 4th frame, and the mean norm of the face's second difference in time (mm)
/// against the truth's.
fn dense_error(s: &Sample, rig: &Rig, built: &RigBuilt) -> (f64, f64, f64) {
    let face = common::face_vertices(s);
    let n = built.clip.shapes;
    let pose = |f: usize| -> Vec<f64> {
        let w = &built.clip.weights[f * n..(f + 1) * n];
        let mut p: Vec<f64> = rig.face.mesh.positions.iter().map(|&x| x as f64).collect();
        for (d, &w) in rig.face.deltas.iter().zip(w) {
            p.iter_mut().zip(d).for_each(|(p, d)| *p += w as f64 * *d as f64);
        }
        p
    };
    let truth = |f: usize| -> Vec<f64> { s.truth.frame(f).iter().map(|&x| x as f64 * 0.01).collect() };
    let mut errors = Vec::new();
    for f in (0..s.take.frames).step_by(4) {
        let (p, t) = (pose(f), truth(f));
        errors.extend(
            face.iter().map(|&v| (0..3).map(|a| (p[v * 3 + a] - t[v * 3 + a]).powi(2)).sum::<f64>().sqrt() * 1000.0),
        );
    }
    errors.sort_by(f64::total_cmp);
    let jitter = |frame: &dyn Fn(usize) -> Vec<f64>| {
        let mut sum = 0.0;
        let mut count = 0;
        for f in (1..s.take.frames - 1).step_by(10) {
            let (a, b, c) = (frame(f - 1), frame(f), frame(f + 1));
            for &v in &face {
                sum += (0..3).map(|k| (a[v * 3 + k] - 2.0 * b[v * 3 + k] + c[v * 3 + k]).powi(2)).sum::<f64>().sqrt();
                count += 1;
            }
        }
        sum / count as f64 * 1000.0
    };
    let ratio = jitter(&pose) / jitter(&truth);
    (errors.iter().sum::<f64>() / errors.len() as f64, errors[errors.len() * 95 / 100], ratio)
}

#[test]
fn the_sample_rig_follows_the_take_within_its_bounds() {
    let s = sample::generate(1).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let rig = sample_rig(dir.path(), &s);
    let (raw, smooth) = (solve(&s, &rig, false), solve(&s, &rig, true));
    let (mean, p95, jitter) = dense_error(&s, &rig, &raw);
    let (mean_s, p95_s, jitter_s) = dense_error(&s, &rig, &smooth);
    eprintln!("sample rig: unsmoothed {mean:.3} mm mean, {p95:.3} p95, jitter {jitter:.2}x; smoothed {mean_s:.3}, {p95_s:.3}, {jitter_s:.2}x");
    // The jaw's rotation is no linear shape: its chord at 0.3 rad is what bounds the p95.
    assert!(mean <= 0.25 && p95 <= 1.1, "unsmoothed {mean:.3} mm mean, {p95:.3} p95");
    assert!(mean_s <= 0.17 && p95_s <= 1.0 && jitter_s <= 1.5, "smoothed {mean_s:.3} {p95_s:.3} {jitter_s:.2}x");
    let n = raw.clip.shapes;
    let names = &rig.face.names;
    let mut err = vec![0.0; n];
    for f in 0..s.take.frames {
        let truth = sample::rig_weights(&s.truth, f);
        for j in 0..n {
            err[j] += (raw.clip.weights[f * n + j] as f64 - truth[j]).abs() / s.take.frames as f64;
        }
    }
    for (name, e) in names.iter().zip(&err) {
        assert!(*e <= 0.12, "{name}: mean weight error {e:.3}");
    }
    assert!(err.iter().sum::<f64>() / n as f64 <= 0.05, "{err:?}");
    let (left, right) =
        (names.iter().position(|x| x == "jaw_left").unwrap(), names.iter().position(|x| x == "jaw_right").unwrap());
    for built in [&raw, &smooth] {
        assert!(built.clip.weights.iter().all(|&w| (0.0..=1.0).contains(&w)), "every weight within [0, 1]");
        for f in 0..s.take.frames {
            let w = &built.clip.weights[f * n..(f + 1) * n];
            assert!(
                w[left] <= 1e-6 || w[right] <= 1e-6,
                "frame {f}: jaw_left {} and jaw_right {} together",
                w[left],
                w[right]
            );
        }
    }
    assert!(raw.report.held.is_empty() && raw.report.unconverged == 0, "{:?}", raw.report.held);
    // The sample's layout gives face.obj's centimetres; the rig is glTF, in metres, and the report
    // says the layout's units were not used for it.
    let units = raw.report.warnings.iter().any(|w| w.contains("mesh_units = \"cm\" is for OBJ meshes"));
    assert!(units, "{:?}", raw.report.warnings);
}

#[test]
fn shapes_the_markers_cannot_see_or_the_layout_names_are_held() {
    let s = sample::generate(1).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut rig = sample_rig(dir.path(), &s);
    // A shape that moves only skin far from every marker (the back of the head), at default 0.5.
    let bound: Vec<usize> = s.layout.bind.values().copied().collect();
    let far: Vec<usize> = (0..rig.face.mesh.vertices())
        .filter(|&v| {
            let p = rig.face.mesh.position(v);
            bound.iter().all(|&b| {
                let q = rig.face.mesh.position(b);
                (0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f32>().sqrt() > 0.02
            })
        })
        .collect();
    let mut unseen = vec![0f32; rig.face.mesh.vertices() * 3];
    far.iter().for_each(|&v| unseen[v * 3 + 2] = -0.01);
    rig.face.names.push("back_of_head".into());
    rig.face.deltas.push(unseen);
    rig.face.default_weights.push(0.5);
    let mut layout = s.layout.clone();
    layout.rig.hold.insert("pucker".into(), 0.25);
    layout.rig.sparsity_mm = Some(0.0);
    let opts = RigOptions { name: "take".into(), ..Default::default() };
    let built = build_rig(s.take.clone(), &rig.face, &layout, &opts).unwrap();
    // The report says which terms the solve used: the layout's, and the defaults for the rest.
    let terms = built.report.terms;
    assert_eq!([terms.ridge, terms.observable_mm, terms.sparsity_mm], [0.01, 0.5, 0.0]);
    let held: Vec<(&str, f64, &str)> = built.report.held.iter().map(|h| (h.name.as_str(), h.value, h.reason)).collect();
    assert_eq!(held, [("back_of_head", 0.5, "unobservable"), ("pucker", 0.25, "layout")]);
    let n = rig.face.names.len();
    let (back, pucker) = (n - 1, rig.face.names.iter().position(|x| x == "pucker").unwrap());
    for f in 0..s.take.frames {
        let w = &built.clip.weights[f * n..(f + 1) * n];
        assert!(w[back] == 0.5 && w[pucker] == 0.25, "frame {f}: {} {}", w[back], w[pucker]);
    }
    // A [rig] entry that names no shape of the rig is refused with its line.
    layout.rig.lines.insert("pucer".into(), 80);
    let e = build_rig(s.take.clone(), &rig.face, &layout, &opts).unwrap_err().to_string();
    assert!(e.contains("line 80") && e.contains("no shape 'pucer'"), "{e}");
}

/// Every accessor a mesh's targets use, as (JSON without its view, the bytes of its views).
fn target_data(json: &serde_json::Value, bin: &[u8], mesh: usize) -> Vec<(serde_json::Value, Vec<u8>)> {
    let view_bytes = |v: &serde_json::Value| -> Vec<u8> {
        let view = &json["bufferViews"][v.as_u64().unwrap() as usize];
        let off = view["byteOffset"].as_u64().unwrap_or(0) as usize;
        bin[off..off + view["byteLength"].as_u64().unwrap() as usize].to_vec()
    };
    let mut out = Vec::new();
    for prim in json["meshes"][mesh]["primitives"].as_array().unwrap() {
        for t in prim["targets"].as_array().unwrap() {
            for (_, a) in t.as_object().unwrap() {
                let mut acc = json["accessors"][a.as_u64().unwrap() as usize].clone();
                let mut bytes = Vec::new();
                for ptr in ["/bufferView", "/sparse/indices/bufferView", "/sparse/values/bufferView"] {
                    if let Some(v) = acc.pointer_mut(ptr) {
                        bytes.extend(view_bytes(v));
                        *v = serde_json::Value::Null;
                    }
                }
                out.push((acc, bytes));
            }
        }
    }
    out
}

#[test]
fn build_rig_writes_the_rig_animated_with_its_targets_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let samples = common::root().join("samples");
    let out = dir.path().join("rigged.glb");
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.args(["-q", "build", "--mocap"]).arg(samples.join("take.c3d")).arg("--rig").arg(samples.join("rig.glb"));
    c.arg("--layout").arg(samples.join("layout.toml")).arg("-o").arg(&out).arg("--smooth");
    c.arg("--report").arg(dir.path().join("report.json")).assert().success();
    let (before, bin_before) = common::glb_parts(&std::fs::read(samples.join("rig.glb")).unwrap());
    let (after, bin_after) = common::glb_parts(&std::fs::read(&out).unwrap());
    assert_eq!(target_data(&before, &bin_before, 0), target_data(&after, &bin_after, 0), "the targets are the rig's");
    for key in ["extras", "weights", "name"] {
        assert_eq!(before["meshes"][0][key], after["meshes"][0][key], "mesh {key}");
    }
    assert_eq!(before["materials"], after["materials"]);
    let anims = after["animations"].as_array().unwrap();
    assert_eq!(anims.len(), 1);
    assert_eq!(anims[0]["name"], "take");
    let head = after["nodes"].as_array().unwrap().iter().position(|n| n["name"] == "head").unwrap();
    assert_eq!(after["nodes"][head]["children"], serde_json::json!([0]), "head is the face's parent");
    assert_eq!(after["scenes"][0]["nodes"], serde_json::json!([head]));
    let paths: Vec<(u64, &str)> = anims[0]["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c["target"]["node"].as_u64().unwrap(), c["target"]["path"].as_str().unwrap()))
        .collect();
    assert_eq!(paths, [(0, "weights"), (head as u64, "rotation"), (head as u64, "translation")]);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("report.json")).unwrap()).unwrap();
    assert_eq!(report["rig"]["frames"], 1200);
    assert!(report["rig"]["residual"]["mean_mm"].as_f64().unwrap() < 0.6, "{}", report["rig"]["residual"]);
    // The posed face plays the clip: at 5 s the smile is on, as the sample's take has it.
    let posed = orthoblend::gltf::Posed::load(&out, Some("take")).unwrap();
    let w = posed.weights_at(5.0);
    let smile = posed.names.iter().position(|n| n == "smile_left").unwrap();
    assert!(w[smile] > 0.8, "smile_left at 5 s: {}", w[smile]);
    // A [rig] entry naming a shape the rig lacks is bad input: exit 2, the line named, no file.
    let layout = dir.path().join("layout.toml");
    let text = std::fs::read_to_string(samples.join("layout.toml")).unwrap();
    std::fs::write(&layout, text.replace("\"jaw_right\"]]", "\"jaw_rihgt\"]]")).unwrap();
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.args(["-q", "build", "--mocap"]).arg(samples.join("take.c3d")).arg("--rig").arg(samples.join("rig.glb"));
    let run = c.arg("--layout").arg(&layout).arg("-o").arg(dir.path().join("x.glb")).assert().code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).to_string();
    assert!(err.contains("layout.toml") && err.contains("line ") && err.contains("no shape 'jaw_rihgt'"), "{err}");
    assert!(!dir.path().join("x.glb").exists());
}

/// The sample rig with its JSON changed by `change`, written to `path`.
fn edited_rig(path: &std::path::Path, change: impl FnOnce(&mut serde_json::Value)) {
    let (mut json, bin) = common::glb_parts(&std::fs::read(common::root().join("samples/rig.glb")).unwrap());
    change(&mut json);
    std::fs::write(path, common::glb(&json, &bin)).unwrap();
}

fn build_rig_cmd(rig: &std::path::Path, out: &std::path::Path) -> assert_cmd::Command {
    let samples = common::root().join("samples");
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.args(["-q", "build", "--mocap"]).arg(samples.join("take.c3d")).arg("--rig").arg(rig);
    c.arg("--layout").arg(samples.join("layout.toml")).arg("-o").arg(out);
    c
}

#[test]
fn a_rig_under_a_transformed_node_moves_with_the_head_in_its_own_frame() {
    let dir = tempfile::tempdir().unwrap();
    // The face node turned, scaled and moved, under a parent of its own, as exporters write rigs.
    let rig = dir.path().join("moved.glb");
    edited_rig(&rig, |j| {
        j["nodes"][0]["translation"] = serde_json::json!([0.1, 1.6, -0.2]);
        j["nodes"][0]["rotation"] = serde_json::json!([0.0, 0.3826834, 0.0, 0.9238795]);
        j["nodes"][0]["scale"] = serde_json::json!([2.0, 2.0, 2.0]);
        j["nodes"].as_array_mut().unwrap().push(serde_json::json!({ "name": "character", "children": [0] }));
        j["scenes"][0]["nodes"] = serde_json::json!([1]);
    });
    let (plain, moved) = (dir.path().join("plain.glb"), dir.path().join("moved_out.glb"));
    let keys = ["--interpolation", "catmull-rom", "--tolerance", "0.1mm", "--report"];
    let reports = [dir.path().join("plain.json"), dir.path().join("moved.json")];
    build_rig_cmd(&common::root().join("samples/rig.glb"), &plain).args(keys).arg(&reports[0]).assert().success();
    build_rig_cmd(&rig, &moved).args(keys).arg(&reports[1]).assert().success();
    // The report speaks the capture's millimetres, whatever the node's scale of 2.
    let [a, b] = reports.map(|r| serde_json::from_slice::<serde_json::Value>(&std::fs::read(r).unwrap()).unwrap());
    let same = |x: &serde_json::Value, y: &serde_json::Value| {
        let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
        (x - y).abs() <= 1e-4 * x.abs().max(1e-3)
    };
    for key in ["mean_mm", "p95_mm", "max_mm"] {
        assert!(same(&a["rig"]["residual"][key], &b["rig"]["residual"][key]), "{key}: {} {}", a["rig"], b["rig"]);
    }
    // The shape residual is a few um here, its last digits the f32 vertices' rounding.
    let shape = [&a, &b].map(|r| r["rig"]["shape_residual_mm"].as_f64().unwrap());
    assert!((shape[0] - shape[1]).abs() < 1e-4, "shape residual {shape:?} mm");
    let (va, vb) = (a["rig"]["visibility"].as_array().unwrap(), b["rig"]["visibility"].as_array().unwrap());
    assert!(va.iter().zip(vb).all(|(x, y)| same(&x[1], &y[1])), "{va:?} {vb:?}");
    assert_eq!(a["rig"]["keys"]["keys"], b["rig"]["keys"]["keys"], "the same keys for the same tolerance");
    let (json, _) = common::glb_parts(&std::fs::read(&moved).unwrap());
    let head = json["nodes"].as_array().unwrap().iter().position(|n| n["name"] == "head").unwrap();
    assert_eq!(json["nodes"][1]["children"], serde_json::json!([head]), "head goes between the face and its parent");
    assert_eq!(json["nodes"][0]["scale"], serde_json::json!([2.0, 2.0, 2.0]), "the face node keeps its transform");
    // The capture comes back the same through both: the solve happened in the rig's own frame.
    let (a, b) = (common::reconstruct(&plain, None), common::reconstruct(&moved, None));
    let (rms, max) = common::take_error(&a, &b);
    // To the f32 weights' rounding: the layout's ridge and thresholds are in the capture's
    // millimetres, which the node's scale of 2 does not change (taken in the rig's, they made
    // the two differ by up to 1.6 um).
    assert!(rms < 1e-3 && max < 1e-3, "{rms} mm RMS, {max} mm at most");
}

#[test]
fn the_rig_mesh_is_chosen_by_name_and_a_head_node_of_its_own_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let rig = common::root().join("samples/rig.glb");
    build_rig_cmd(&rig, &dir.path().join("a.glb")).args(["--rig-mesh", "face"]).assert().success();
    let run = build_rig_cmd(&rig, &dir.path().join("b.glb")).args(["--rig-mesh", "body"]).assert().code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).to_string();
    assert!(err.contains("no mesh named 'body'") && err.contains("'face'"), "{err}");
    let named = dir.path().join("named.glb");
    edited_rig(&named, |j| j["nodes"].as_array_mut().unwrap().push(serde_json::json!({ "name": "head" })));
    let run = build_rig_cmd(&named, &dir.path().join("c.glb")).assert().code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).to_string();
    assert!(err.contains("already has a node named 'head'") && err.contains("--head-motion remove"), "{err}");
    build_rig_cmd(&named, &dir.path().join("d.glb")).args(["--head-motion", "remove"]).assert().success();
    // What does not apply to a rig is a usage error, exit 2, and says why.
    let sigma = ["--interpolation", "catmull-rom", "--tolerance", "0.01sigma"];
    for extra in [&sigma[2..], &["--preview", "sheet.png"][..]] {
        let run = build_rig_cmd(&rig, &dir.path().join("e.glb")).args(extra).args(&sigma[..2]).assert().code(2);
        let err = String::from_utf8_lossy(&run.get_output().stderr).to_string();
        assert!(err.contains(extra[0]), "{err}");
    }
    assert!(!dir.path().join("c.glb").exists());
}

#[test]
fn reduced_rig_keys_keep_the_markers_within_the_tolerance_and_the_weights_within_their_range() {
    let dir = tempfile::tempdir().unwrap();
    let rig = common::root().join("samples/rig.glb");
    let (every, reduced, report) =
        (dir.path().join("every.glb"), dir.path().join("keys.glb"), dir.path().join("r.json"));
    build_rig_cmd(&rig, &every).arg("--smooth").assert().success();
    let keys = ["--smooth", "--interpolation", "catmull-rom", "--tolerance", "0.1mm", "--report"];
    build_rig_cmd(&rig, &reduced).args(keys).arg(&report).assert().success();
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let (k, frames) = (r["rig"]["keys"]["keys"].as_u64().unwrap(), r["rig"]["keys"]["frames"].as_u64().unwrap());
    assert!(k * 3 < frames, "{k} keys for {frames} frames");
    assert!(r["rig"]["keys"]["worst_marker_mm"].as_f64().unwrap() <= 0.1 + 1e-9, "{:#}", r["rig"]["keys"]);
    // The markers the reduced keys make, at every frame, against the key per frame's.
    let (a, b) = (common::reconstruct(&every, None), common::reconstruct(&reduced, None));
    let (_, max) = common::take_error(&a, &b);
    assert!(max <= 0.1 + 2e-3, "a marker moves {max} mm");
    // Inside every shape's range between the frames too, where a player samples them.
    let posed = orthoblend::gltf::Posed::load(&reduced, Some("take")).unwrap();
    let model = orthoblend::gltf::read_model(&reduced).unwrap();
    let bounds = &model.rig.as_ref().unwrap().bounds;
    for i in 0..frames * 7 {
        let t = i as f64 / (120.0 * 7.0);
        for (w, [lo, hi]) in posed.weights_at(t).iter().zip(bounds) {
            assert!((*lo - 1e-6..=*hi + 1e-6).contains(&(*w as f64)), "{w} at {t} s outside [{lo}, {hi}]");
        }
    }
    let (json, _) = common::glb_parts(&std::fs::read(&reduced).unwrap());
    let weights = &json["animations"][0]["samplers"][0];
    assert_eq!(weights["interpolation"], "CUBICSPLINE");
}
