//! Files our C3D writer produces are read the same by ezc3d, py-c3d and our own reader.

use crate::common;

use orthoblend::mocap::{c3d, Take, Units};
use std::process::Command;

/// A take with gaps, non-trivial labels and `frames` frames.
fn take(frames: usize, markers: usize, units: Units) -> Take {
    let labels = (0..markers).map(|i| format!("Face:M{i:03}")).collect();
    let mut t = Take::empty(labels, 120.0, units, frames);
    for f in 0..frames {
        for m in 0..markers {
            let i = f * markers + m;
            let a = f as f32 * 0.013 + m as f32;
            t.positions[i * 3..i * 3 + 3].copy_from_slice(&[a.sin() * 80.0, a.cos() * 60.0 + m as f32, 1500.0 + a]);
            t.valid[i] = (f * 7 + m * 13) % 97 != 0;
        }
    }
    t.normalize_gaps();
    t
}

/// Writes `t` and reads it back with our reader (always), then with the reference readers when
/// the test environment has them.
fn check_with_reference_readers(t: &Take, name: &str) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    orthoblend::mocap::write(&path, t, Some(orthoblend::mocap::Format::C3d)).unwrap();
    assert_eq!(c3d::read(&path).unwrap().take, *t, "our reader gives back what we wrote");
    let Some(python) = common::reference_python() else { return };
    let out = Command::new(python)
        .arg(common::root().join("tests/c3d_readers.py"))
        .arg(&path)
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for reader in ["ezc3d", "pyc3d"] {
        let s = &summary[reader];
        assert_eq!(s["frames"], t.frames, "{reader} frames");
        assert_eq!(s["points"], t.markers(), "{reader} points");
        let labels: Vec<&str> = s["labels"].as_array().unwrap().iter().map(|l| l.as_str().unwrap()).collect();
        assert_eq!(labels, t.labels, "{reader} labels");
        assert_eq!(s["rate"].as_f64().unwrap(), t.rate, "{reader} rate");
        assert_eq!(s["units"].as_str().unwrap(), t.units.as_str(), "{reader} units");
        let raw = std::fs::read(dir.path().join(format!("{reader}.f32"))).unwrap();
        let xyz: Vec<f32> = raw.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        assert_eq!(xyz.len(), t.positions.len());
        for (i, (p, &v)) in xyz.chunks_exact(3).zip(&t.valid).enumerate() {
            if v {
                assert_eq!(p, &t.positions[i * 3..i * 3 + 3], "{reader}: sample {i}");
            } else {
                assert!(p.iter().all(|c| c.is_nan()), "{reader}: sample {i} should be a gap, is {p:?}");
            }
        }
    }
}

#[test]
fn reference_readers_read_what_we_write() {
    check_with_reference_readers(&take(500, 12, Units::Millimeters), "short.c3d");
}

#[test]
fn reference_readers_read_more_than_65535_frames() {
    check_with_reference_readers(&take(70_001, 3, Units::Meters), "long.c3d");
}

#[test]
fn labels_past_255_markers_go_to_labels2() {
    let t = take(4, 300, Units::Millimeters);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("many.c3d");
    orthoblend::mocap::write(&path, &t, Some(orthoblend::mocap::Format::C3d)).unwrap();
    assert_eq!(c3d::read(&path).unwrap().take, t);
}

/// `convert` of a vendor's C3D into C3D keeps what it does not change: ezc3d reads the same
/// analog samples, events and parameters (all but the ones the point writer sets) from our
/// output as from the input, and the same points.
#[test]
fn c3d_rewrites_keep_analog_data_events_and_parameters() {
    let Some(dir) = common::shared("data/c3d") else { return };
    let Some(python) = common::reference_python() else { return };
    let out = tempfile::tempdir().unwrap();
    for file in [
        "ezc3d-testfiles/Vicon.c3d",
        "c3d-org/sample_00/Motion Analysis Corporation/Walk1.c3d",
        "c3d-org/sample_00/Motion Analysis Corporation/Sample_Jump2.c3d",
        "c3d-org/sample_00/Vicon Motion Systems/pyCGM2 lower limb CGM24 Walking01.c3d",
        "c3d-org/sample_23/Vicon_analysis.c3d",
        "c3d-org/sample_32/vicon_zerowire.c3d",
    ] {
        let input = dir.join(file);
        let rewritten = out.path().join("rewritten.c3d");
        let run = assert_cmd::Command::cargo_bin("orthoblend")
            .unwrap()
            .arg("convert")
            .arg(&input)
            .arg(&rewritten)
            .assert()
            .success();
        let said = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
        assert!(said.contains("kept the input's") && said.contains("analog channels"), "{file}: {said}");
        let script = common::root().join("tests/c3d_carry.py");
        let cmp = Command::new(&python).arg(script).arg(&input).arg(&rewritten).output().unwrap();
        assert!(cmp.status.success(), "{file}: {}", String::from_utf8_lossy(&cmp.stderr));
        let report: serde_json::Value = serde_json::from_slice(&cmp.stdout).unwrap();
        assert_eq!(report["mismatches"], serde_json::json!([]), "{file}");
        assert!(report["analog_samples"].as_u64().unwrap() > 0 && report["parameters"].as_u64().unwrap() > 10);

        // --drop-analog writes the points alone, and says what it left out.
        let points = out.path().join("points.c3d");
        let run = assert_cmd::Command::cargo_bin("orthoblend")
            .unwrap()
            .arg("convert")
            .arg(&input)
            .arg(&points)
            .arg("--drop-analog")
            .assert()
            .success();
        let said = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
        assert!(said.contains("left out the input's") && said.contains("--drop-analog"), "{file}: {said}");
        let r = c3d::read(&points).unwrap();
        assert_eq!(r.extras.analog_words, 0, "{file}");
        assert_eq!(r.take, c3d::read(&rewritten).unwrap().take, "{file}: the same points either way");
    }
}

/// `convert --units m` of a capture with force plates: the points and the plates' corners and
/// origins (lengths in the points' unit) are rescaled together; everything else is carried.
#[test]
fn a_unit_conversion_rescales_the_force_plates_with_the_points() {
    let Some(dir) = common::shared("data/c3d") else { return };
    let Some(python) = common::reference_python() else { return };
    let out = tempfile::tempdir().unwrap();
    for file in ["c3d-org/sample_00/Motion Analysis Corporation/Walk1.c3d", "c3d-org/sample_23/Vicon_analysis.c3d"] {
        let input = dir.join(file);
        let metres = out.path().join("metres.c3d");
        assert_cmd::Command::cargo_bin("orthoblend")
            .unwrap()
            .args(["-q", "convert"])
            .arg(&input)
            .arg(&metres)
            .args(["--units", "m"])
            .assert()
            .success();
        let script = common::root().join("tests/c3d_carry.py");
        let cmp =
            Command::new(&python).arg(script).arg(&input).arg(&metres).args(["--scale", "0.001"]).output().unwrap();
        assert!(cmp.status.success(), "{file}: {}", String::from_utf8_lossy(&cmp.stderr));
        let report: serde_json::Value = serde_json::from_slice(&cmp.stdout).unwrap();
        assert_eq!(report["mismatches"], serde_json::json!([]), "{file}");
    }
}

/// `reconstruct --capture` writes the reconstruction with the original capture's analog
/// samples, events and parameters; a capture of other frames is refused.
#[test]
fn reconstruct_carries_the_original_captures_analog_data() {
    let Some(python) = common::reference_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let script = common::root().join("tests/c3d_carry.py");
    let capture = dir.path().join("capture.c3d");
    let added = Command::new(&python)
        .arg(&script)
        .arg("--add-analog")
        .arg(common::root().join("samples/take.c3d"))
        .arg(&capture)
        .output()
        .unwrap();
    assert!(added.status.success(), "{}", String::from_utf8_lossy(&added.stderr));
    let samples = common::root().join("samples");
    let glb = dir.path().join("face.glb");
    let bin = || assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    common::build_command(&capture, &samples.join("face.obj"), &glb).assert().success();
    let rec = dir.path().join("rec.c3d");
    bin().arg("reconstruct").arg(&glb).arg("-o").arg(&rec).arg("--capture").arg(&capture).assert().success();
    let cmp = Command::new(&python).arg(&script).arg(&capture).arg(&rec).arg("--no-points").output().unwrap();
    let report: serde_json::Value = serde_json::from_slice(&cmp.stdout).unwrap();
    assert_eq!(report["mismatches"], serde_json::json!([]));
    assert_eq!(report["analog_samples"], 3 * 4 * 1200);
    let other = bin()
        .arg("reconstruct")
        .arg(&glb)
        .arg("-o")
        .arg(&rec)
        .arg("--rate")
        .arg("60")
        .arg("--capture")
        .arg(&capture)
        .assert()
        .code(2);
    let said = String::from_utf8_lossy(&other.get_output().stderr).into_owned();
    assert!(said.contains("belong to 1200 frames at 120 Hz"), "{said}");
}
