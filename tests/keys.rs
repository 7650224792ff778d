//! Key reduction bounded where users see it: with `--tolerance 1mm` every reconstructed marker
//! stays within a millimetre of its unreduced position at every frame, checked here independently
//! of the build's own measure.

mod common;

use orthoblend::build::{BuildOptions, Interpolation, Tolerance};

#[test]
fn a_millimetre_tolerance_holds_at_every_frame() {
    let s = common::root().join("samples");
    let layout = orthoblend::layout::Layout::read(&s.join("layout.toml")).unwrap();
    let take = orthoblend::mocap::read(&s.join("take.c3d"), &Default::default()).unwrap().take;
    let mesh = orthoblend::mesh::obj::read(&s.join("face.obj")).unwrap().mesh;
    let opts =
        BuildOptions { interpolation: Interpolation::CatmullRom(Tolerance::Millimetres(1.0)), ..Default::default() };
    let asset = orthoblend::build::build(take, &mesh, &layout, &opts).unwrap();
    let curve = asset.curve.as_ref().unwrap();
    let report = asset.report.keys.as_ref().unwrap();
    assert!(curve.keys() < report.frames, "{} keys", curve.keys());
    let model = &asset.model.model;
    let w = asset.sigma_weights();
    let n = w.names.len();
    let mut reduced = vec![0.0; n];
    let mut worst = 0.0f64;
    for f in 0..w.frames {
        curve.eval(f as f64 / asset.rate, &mut reduced);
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
    assert!(report.tolerances.iter().all(|(_, t)| *t > 0.0));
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
