//! The asset's surface, evaluated by our own code from the written file (base + weights x
//! targets, per frame, as a player would), against the sample's ground truth, for both
//! deformations: biharmonic interpolation (the default) must beat the feature-point falloff on the
//! error and on the crease measure, and both keep their numbers (docs/performance.md).

use crate::common;

use orthoblend::build::{BuildOptions, Deform};

// Measured 0.494, 2.094, 0.580 (biharmonic) and 0.566, 2.628, 1.675 (fpd).
const MEAN_B: f64 = 0.52;
const P95_B: f64 = 2.2;
const CREASE_B: f64 = 0.62;
const MEAN_F: f64 = 0.60;
const P95_F: f64 = 2.75;

#[test]
fn the_written_surface_follows_the_truth_and_biharmonic_beats_the_falloff() {
    let s = orthoblend::sample::generate(1).unwrap();
    let mesh = orthoblend::mesh::obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let b = common::written_quality(&s, &mesh, &BuildOptions { deform: Deform::Biharmonic, ..Default::default() }, 12);
    let f = common::written_quality(&s, &mesh, &BuildOptions { deform: Deform::Fpd, ..Default::default() }, 12);
    println!(
        "written asset vs truth over the face (mm; crease in mm/cm^2): biharmonic mean {:.3} p95 {:.3} crease {:.3}; \
         fpd mean {:.3} p95 {:.3} crease {:.3}",
        b.mean, b.p95, b.crease, f.mean, f.p95, f.crease
    );
    assert!(b.mean < f.mean && b.p95 < f.p95, "biharmonic must follow the truth better than the falloff");
    assert!(b.crease < f.crease, "biharmonic must crease less than the falloff");
    // Do not regress from the figures in docs/performance.md.
    assert!(b.mean < MEAN_B && b.p95 < P95_B && b.crease < CREASE_B, "biharmonic regressed");
    assert!(f.mean < MEAN_F && f.p95 < P95_F, "fpd regressed");
}
