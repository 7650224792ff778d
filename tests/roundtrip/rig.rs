//! The way back from the user's rig: a rig asset (as `build --rig` writes it, or edited) back
//! to marker mocap through the rig's own shapes at the markers, in the capture's frame with its
//! head motion; `edit` and the studio on the rig's weights by name, within each shape's range;
//! propagation refused.

use std::path::Path;

use crate::common;

fn orthoblend() -> assert_cmd::Command {
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.arg("-q");
    c
}

/// `build --rig` of the sample's take on the sample's rig, to `out`.
fn rigged(out: &Path) {
    let s = common::root().join("samples");
    orthoblend()
        .args(["build", "--mocap"])
        .arg(s.join("take.c3d"))
        .arg("--rig")
        .arg(s.join("rig.glb"))
        .arg("--layout")
        .arg(s.join("layout.toml"))
        .arg("-o")
        .arg(out)
        .assert()
        .success();
}

/// Mean distance (mm) of `take`'s face markers from the truth's, over its valid samples.
fn from_truth(take: &orthoblend::mocap::Take, truth: &orthoblend::sample::Truth) -> f64 {
    let m = take.markers();
    let face = truth.markers.len() - 4;
    let (mut sum, mut count) = (0.0, 0);
    for f in 0..take.frames {
        let t = truth.markers_in_capture(f);
        for k in (0..face).filter(|&k| take.valid[f * m + k]) {
            let p = &take.positions[(f * m + k) * 3..(f * m + k) * 3 + 3];
            sum += (0..3).map(|a| (p[a] - t[k * 3 + a]) as f64).map(|d| d * d).sum::<f64>().sqrt();
            count += 1;
        }
    }
    sum / count as f64
}

#[test]
fn a_rig_asset_reconstructs_the_capture_through_its_shapes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rigged.glb");
    rigged(&out);
    let back = dir.path().join("back.c3d");
    orthoblend().arg("reconstruct").arg(&out).arg("-o").arg(&back).assert().success();
    let take = orthoblend::mocap::read(&back, &Default::default()).unwrap().take;
    let original = orthoblend::mocap::read(&common::root().join("samples/take.c3d"), &Default::default()).unwrap().take;
    assert_eq!(
        (take.labels.clone(), take.frames, take.rate),
        (original.labels.clone(), original.frames, original.rate)
    );
    let truth = orthoblend::sample::Truth::read(&common::root().join("samples/truth.bin")).unwrap();
    // The capture's noise is 0.15 mm a coordinate (0.26 mm a marker); the rig's jaw_open is a
    // chord of the jaw's rotation.
    let (ours, capture) = (from_truth(&take, &truth), from_truth(&original, &truth));
    eprintln!("rig reconstruction {ours:.3} mm from the truth's markers, the capture {capture:.3} mm");
    assert!(ours < 0.45, "{ours:.3} mm from the truth");

    // An edit by the rig's own names comes back: the jaw opens at 2-3 s and nowhere else.
    let edited = dir.path().join("edited.glb");
    orthoblend()
        .arg("edit")
        .arg(&out)
        .arg("-o")
        .arg(&edited)
        .args(["--set", "jaw_open=0.6@2.0..3.0"])
        .assert()
        .success();
    let posed = orthoblend::gltf::Posed::load(&edited, None).unwrap();
    let j = posed.names.iter().position(|n| n == "jaw_open").unwrap();
    assert!((posed.weights_at(2.5)[j] - 0.6).abs() < 1e-6);
    let back2 = dir.path().join("edited.c3d");
    orthoblend().arg("reconstruct").arg(&edited).arg("-o").arg(&back2).assert().success();
    let take2 = orthoblend::mocap::read(&back2, &Default::default()).unwrap().take;
    let m = take.markers();
    let moved = |f: usize| {
        (0..m)
            .map(|k| {
                let i = (f * m + k) * 3;
                (0..3)
                    .map(|a| (take2.positions[i + a] - take.positions[i + a]) as f64)
                    .map(|d| d * d)
                    .sum::<f64>()
                    .sqrt()
            })
            .fold(0.0, f64::max)
    };
    assert!(moved(300) > 2.0 && moved(100) < 1e-3 && moved(500) < 1e-3, "{} {} {}", moved(300), moved(100), moved(500));

    // Propagation is for orthoblend's own blendshapes: refused as bad input.
    let run = orthoblend()
        .arg("reconstruct")
        .arg(&edited)
        .arg("-o")
        .arg(dir.path().join("p.c3d"))
        .arg("--propagate")
        .arg("--reference")
        .arg(&out)
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).to_string();
    assert!(err.contains("propagation applies to orthoblend's own blendshapes"), "{err}");
    let p = dir.path().join("p.glb");
    let mut edit = orthoblend();
    edit.arg("edit").arg(&out).arg("-o").arg(&p).args(["--set", "jaw_open=0.6@2..3", "--propagate"]);
    let err = String::from_utf8_lossy(&edit.assert().code(2).get_output().stderr).to_string();
    assert!(err.contains("propagation applies to orthoblend's own blendshapes") && !p.exists(), "{err}");
}

#[test]
fn the_studio_edits_a_rig_by_its_shapes_within_their_ranges_and_saves_what_edit_writes() {
    use orthoblend::studio::{OpSpec, Open, Session, Settings};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rigged.glb");
    rigged(&out);
    let mut s = Session::open(&out, &Open::default()).unwrap();
    let info = s.info();
    let rig = orthoblend::gltf::read_model(&out).unwrap().rig.unwrap();
    assert_eq!((info.unit, info.propagation), ("weight", false));
    assert_eq!(info.names, rig.names);
    assert_eq!(info.ranges, rig.bounds, "each slider spans its shape's range");
    // Every shape in one group; a group's pattern names exactly its shapes.
    let mut listed: Vec<&str> = info.regions.iter().flat_map(|r| r.blendshapes.iter().map(|b| b.0.as_str())).collect();
    listed.sort();
    let mut names: Vec<&str> = rig.names.iter().map(String::as_str).collect();
    names.sort();
    assert_eq!(listed, names);
    for r in &info.regions {
        let Some(p) = &r.pattern else { continue };
        let matched: Vec<&str> =
            rig.names.iter().filter(|n| orthoblend::roundtrip::edit::glob(p, n)).map(String::as_str).collect();
        assert_eq!(matched, r.blendshapes.iter().map(|b| b.0.as_str()).collect::<Vec<_>>(), "{}", r.name);
    }
    let jaw = info.regions.iter().find(|r| r.name == "jaw").unwrap();
    assert_eq!(jaw.pattern.as_deref(), Some("jaw*"));
    assert!(!jaw.markers.is_empty(), "the jaw's shapes own the markers they move most");
    // Nothing propagates through a rig's shapes.
    let propagate = Settings { propagate: true, ..Default::default() };
    let err = s.set(propagate).unwrap_err().to_string();
    assert!(err.contains("propagation applies to orthoblend's own blendshapes"), "{err}");
    // A drag past the end of the range stops at it.
    let op = |kind: &str, spec: &str| OpSpec { kind: kind.into(), spec: spec.into() };
    s.apply(&op("set", "jaw_open=1.5@2..3"), None).unwrap();
    s.apply(&op("offset", "brow*=0.2@5..6"), None).unwrap();
    assert!(s.view().report.clamped > 0, "{:?}", s.view().report);
    let j = info.names.iter().position(|n| n == "jaw_open").unwrap();
    let (w, n, rate) = (s.weights(), info.names.len(), info.rate);
    for f in (2.0 * rate) as usize..=(3.0 * rate) as usize {
        assert_eq!(w[f * n + j], 1.0, "jaw_open at frame {f}");
    }
    assert!(w.iter().zip(info.ranges.iter().cycle()).all(|(v, [lo, hi])| (*lo..=*hi).contains(&(*v as f64))));
    // What the studio saves is what `orthoblend edit` writes given its command.
    let (studio, cli) = (dir.path().join("studio.glb"), dir.path().join("cli.glb"));
    s.save(&studio, false).unwrap();
    orthoblend().arg("edit").arg(&out).arg("-o").arg(&cli).args(s.command()).assert().success();
    assert_eq!(std::fs::read(&studio).unwrap(), std::fs::read(&cli).unwrap());
}

#[test]
fn a_rig_asset_built_on_a_saved_model_shares_its_head_frame_and_rest() {
    let dir = tempfile::tempdir().unwrap();
    let parts = common::cut_sample(dir.path(), &[("first", 0..600), ("second", 600..1200)]);
    let s = common::root().join("samples");
    let rig = |mocap: &Path, out: &str, extra: &[&std::ffi::OsStr]| {
        let mut c = orthoblend();
        c.args(["build", "--mocap"]).arg(mocap).arg("--rig").arg(s.join("rig.glb")).args(extra);
        c.arg("-o").arg(dir.path().join(out)).assert().success();
    };
    let layout = s.join("layout.toml");
    let first = dir.path().join("first.glb");
    rig(&parts[0], "first.glb", &["--layout".as_ref(), layout.as_os_str()]);
    // The saved model brings its layout: no --layout.
    rig(&parts[1], "second.glb", &["--model".as_ref(), first.as_os_str()]);
    rig(&parts[1], "alone.glb", &["--layout".as_ref(), layout.as_os_str()]);
    let model = |n: &str| orthoblend::gltf::read_model(&dir.path().join(n)).unwrap();
    let (a, b) = (model("first.glb"), model("second.glb"));
    assert_eq!(
        b.model, a.model,
        "the second take is measured with the first's model: its markers, rest and head frame"
    );
    assert!(b.rig.is_some() && b.frames == Some(600));
    assert_ne!(model("alone.glb").model, a.model, "a build of the take alone fits its own");
    // The way back: the second take, through the rig, as near as a build of it alone.
    let take = orthoblend::mocap::read(&parts[1], &Default::default()).unwrap().take;
    let back = |n: &str| common::reconstruct(&dir.path().join(n), None);
    let onto = common::valid_rms(&back("second.glb"), &take, &take.labels);
    let alone = common::valid_rms(&back("alone.glb"), &take, &take.labels);
    assert!(onto < 1.2 * alone + 0.05, "on the saved model {onto} against {alone} alone (capture units)");
}
