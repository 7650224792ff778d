//! Key reduction bounded where users see it: with `--tolerance 1mm` every reconstructed marker
//! stays within a millimetre of its unreduced position at every frame, checked here independently
//! of the build's own measure.

use crate::common;

use orthoblend::build::{BuildOptions, Interpolation, Tolerance};

#[test]
fn a_millimetre_tolerance_holds_at_every_frame() {
    let s = common::root().join("samples");
    let layout = orthoblend::layout::Layout::read(&s.join("layout.toml")).unwrap();
    let take = orthoblend::mocap::read(&s.join("take.c3d"), &Default::default()).unwrap().take;
    let mesh = orthoblend::mesh::obj::read(&s.join("face.obj")).unwrap().mesh;
    let opts =
        BuildOptions { interpolation: Interpolation::CatmullRom(Tolerance::Millimetres(1.0)), ..Default::default() };
    let built = orthoblend::build::build(take, &mesh, &layout, &opts).unwrap();
    let asset = &built.asset;
    let curve = asset.clips[0].curve.as_ref().unwrap();
    let report = built.report.keys.as_ref().unwrap();
    assert!(curve.keys() < report.frames, "{} keys", curve.keys());
    let model = &asset.model.model;
    let w = asset.sigma_weights(0);
    let n = w.names.len();
    let mut reduced = vec![0.0; n];
    let mut worst = 0.0f64;
    for f in 0..w.frames {
        curve.eval(f as f64 / asset.clips[0].rate, &mut reduced);
        // The curve is fitted to the weights in sigmas; the asset stores them in the unit range.
        let ranges = asset.model.unit_ranges.as_ref().unwrap();
        let reduced: Vec<f64> = reduced.iter().zip(ranges).map(|(u, r)| (u - 0.5) * 2.0 * r).collect();
        let full: Vec<f64> = w.frame(f).iter().map(|&v| v as f64).collect();
        let (a, b) = (model.shape(&reduced), model.shape(&full));
        for (p, q) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
            worst = worst.max(((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt());
        }
    }
    // The capture is in millimetres.
    assert!(worst <= 1.0 + 1e-4, "a marker strays {worst} mm");
    assert!((worst - report.worst_marker_mm).abs() < 1e-3, "measured {worst}, reported {}", report.worst_marker_mm);
    // Every key after the first was stopped by some curve, and the report names which.
    let limited: usize = report.limited_by.iter().map(|(_, k)| k).sum();
    assert!(limited + 2 >= curve.keys() && limited < curve.keys(), "{limited} of {} keys", curve.keys());
}

#[test]
fn tolerances_are_read_with_their_unit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("k.glb");
    for bad in ["3cm", "-1mm", "fast"] {
        let run = common::build_sample_command(&out)
            .args(["--interpolation", "catmull-rom", &format!("--tolerance={bad}")])
            .assert()
            .code(2);
        let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
        assert!(err.contains("tolerance"), "{bad}: {err}");
    }
}

#[test]
fn smoothing_and_reduction_keep_the_asset_on_the_truth() {
    let s = orthoblend::sample::generate(1).unwrap();
    let mesh = orthoblend::mesh::obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let dense = common::written_quality(&s, &mesh, &BuildOptions::default(), 4);
    let reduced = BuildOptions {
        interpolation: Interpolation::CatmullRom(Tolerance::Millimetres(0.3)),
        smooth: true,
        ..Default::default()
    };
    let built = orthoblend::build::build(s.take.clone(), &mesh, &s.layout, &reduced).unwrap();
    let keys = built.report.keys.as_ref().unwrap();
    let smoothing = built.report.smoothing.as_ref().unwrap();
    let smoothed = common::written_quality(&s, &mesh, &reduced, 4);
    println!(
        "dense asset {:.4} mm mean error; smoothed and reduced to {} of {} keys (worst marker {:.3} mm, smoothing \
         removed {:.3} mm RMS, {:.3} max): {:.4} mm",
        dense.mean,
        keys.keys,
        keys.frames,
        keys.worst_marker_mm,
        smoothing.removed_rms_mm,
        smoothing.removed_max_mm,
        smoothed.mean
    );
    // The targets of docs/performance.md: at most 15% of frames as keys, and the asset no farther
    // from the truth than the dense one plus 0.02 mm.
    assert!(keys.keys * 100 <= keys.frames * 15, "{} keys for {} frames", keys.keys, keys.frames);
    assert!(smoothed.mean <= dense.mean + 0.02, "{} against {}", smoothed.mean, dense.mean);
    assert!(keys.worst_marker_mm <= 0.3 + 1e-6);
    // Smoothing takes out noise, not motion: it moves markers by about the capture's noise.
    let noise_3d = orthoblend::sample::NOISE_MM * 3f64.sqrt();
    assert!(smoothing.removed_rms_mm <= 1.5 * noise_3d, "removed {} mm RMS", smoothing.removed_rms_mm);
}
