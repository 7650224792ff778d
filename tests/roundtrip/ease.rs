//! Eased range edits: `edit --offset/--scale/--set PATTERN=V@T0..T1 --ease SECONDS` (or `~SECONDS`
//! after one range) blends the change in and out, so the face does not snap at the range's ends.

use crate::common;

use std::path::Path;

fn edit(dir: &Path, input: &str, args: &[&str], out: &str) {
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_orthoblend"))
        .args(["-q", "edit", input, "-o", out])
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
}

/// Channel `name` of an asset's weights (sigmas) at `times`.
fn curve(asset: &Path, name: &str, times: &[f64]) -> Vec<f64> {
    let imported = orthoblend::gltf::import(asset, None).unwrap();
    let c = imported.names.iter().position(|n| n == name).unwrap();
    let mut v = vec![0.0; imported.weights.width];
    times
        .iter()
        .map(|&t| {
            imported.weights.eval(t, &mut v);
            v[c]
        })
        .collect()
}

#[test]
fn an_eased_offset_has_no_step_and_reaches_its_full_change_inside_the_range() {
    let dir = tempfile::tempdir().unwrap();
    common::build_sample(&dir.path().join("face.glb"), &[]);
    edit(dir.path(), "face.glb", &["--offset", "jaw_1=1.69@2..3"], "hard.glb");
    edit(dir.path(), "face.glb", &["--offset", "jaw_1=1.69@2..3", "--ease", "0.25"], "eased.glb");
    edit(dir.path(), "face.glb", &["--offset", "jaw_1=1.69@2..3~0.25"], "suffix.glb");
    let read = |n: &str| std::fs::read(dir.path().join(n)).unwrap();
    assert_eq!(read("eased.glb"), read("suffix.glb"), "--ease is every range's own ~SECONDS");
    // The frames around the range, at the capture's 120 Hz.
    let times: Vec<f64> = (216..=384).map(|f| f as f64 / 120.0).collect();
    let original = curve(&dir.path().join("face.glb"), "jaw_1", &times);
    let step = |name: &str| -> (f64, Vec<f64>) {
        let c = curve(&dir.path().join(name), "jaw_1", &times);
        let change: Vec<f64> = c.iter().zip(&original).map(|(a, b)| a - b).collect();
        (change.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max), change)
    };
    let (hard, _) = step("hard.glb");
    let (eased, change) = step("eased.glb");
    assert!(hard > 1.6, "the hard edit steps by {hard} sigma");
    assert!(eased < 0.1, "the eased edit changes by {eased} sigma between frames at most");
    // No change at the ends; all of it between the blends (2.25 s to 2.75 s).
    let at = |t: f64| change[(t * 120.0).round() as usize - 216];
    assert!(at(2.0).abs() < 1e-5 && at(3.0).abs() < 1e-5, "{} {}", at(2.0), at(3.0));
    for t in [2.25, 2.5, 2.75] {
        assert!((at(t) - 1.69).abs() < 1e-4, "at {t}: {}", at(t));
    }
}

#[test]
fn catmull_rom_curves_get_keys_where_the_blends_start_and_end() {
    let dir = tempfile::tempdir().unwrap();
    common::build_sample(&dir.path().join("keys.glb"), &["--interpolation", "catmull-rom", "--tolerance", "1"]);
    edit(dir.path(), "keys.glb", &["--offset", "jaw_*=1@2..3", "--ease", "0.25"], "eased.glb");
    let keys = |n: &str| orthoblend::gltf::import(&dir.path().join(n), None).unwrap().weights.times;
    let (before, after) = (keys("keys.glb"), keys("eased.glb"));
    for t in [2.0f32, 2.25, 2.75, 3.0] {
        assert!(after.iter().any(|&k| (k - t).abs() < 1e-6), "no key at {t} s: {after:?}");
    }
    assert!(after.len() <= before.len() + 4);
    // The change along the curve: none at the range's ends, all of it between the blends, and
    // no jump anywhere.
    let times: Vec<f64> = (0..=400).map(|i| 1.5 + i as f64 * 0.005).collect();
    let (a, b) =
        (curve(&dir.path().join("keys.glb"), "jaw_1", &times), curve(&dir.path().join("eased.glb"), "jaw_1", &times));
    let change: Vec<f64> = b.iter().zip(&a).map(|(x, y)| x - y).collect();
    for (t, c) in times.iter().zip(&change) {
        let want = if (2.25..=2.75).contains(t) {
            Some(1.0)
        } else if !(2.0..=3.0).contains(t) {
            Some(0.0)
        } else {
            None
        };
        if let Some(w) = want {
            assert!((c - w).abs() < 1e-4, "at {t}: {c} for {w}");
        }
    }
    let jump = change.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f64::max);
    assert!(jump < 0.05, "the change moves by {jump} sigma in 5 ms");
}
