//! Files our C3D writer produces are read the same by ezc3d, py-c3d and our own reader.

mod common;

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

fn check_with_reference_readers(t: &Take, name: &str) {
    let Some(python) = common::reference_python() else { return };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    orthoblend::mocap::write(&path, t, Some(orthoblend::mocap::Format::C3d)).unwrap();
    assert_eq!(c3d::read(&path).unwrap().take, *t, "our reader gives back what we wrote");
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
