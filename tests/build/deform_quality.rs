//! The deformation alone against the sample's ground truth: the static mesh deformed by each
//! frame's *true* marker displacements (no model, no noise, no binding), over the face vertices,
//! for both methods. Biharmonic interpolation must beat the feature-point falloff on the error and
//! on the crease measure (the Laplacian of the error field). The numbers are in
//! docs/performance.md.

use crate::common;

use common::Quality;
use orthoblend::mesh::{obj, Biharmonic, Deformation};
use orthoblend::sample;

fn quality(s: &sample::Sample, mesh: &obj::Mesh, d: &Deformation, feature: &[u32], face: &[usize]) -> Quality {
    let fields = (0..s.take.frames).step_by(12).map(|f| {
        let truth = s.truth.frame(f);
        let dp: Vec<f32> = feature
            .iter()
            .flat_map(|&v| (v as usize * 3..v as usize * 3 + 3).map(|i| truth[i] - mesh.positions[i]))
            .collect();
        let delta = d.apply(&dp);
        (0..mesh.positions.len())
            .map(|i| (mesh.positions[i] + delta[i]) as f64 * 10.0 - truth[i] as f64 * 10.0)
            .collect()
    });
    common::quality(mesh, face, fields)
}

#[test]
fn biharmonic_interpolation_beats_the_falloff_on_the_true_markers() {
    let s = sample::generate(1).unwrap();
    let mesh = obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let feature: Vec<u32> = s.layout.modelled_markers().iter().map(|m| s.layout.bind[*m] as u32).collect();
    let tris = mesh.triangles();
    let face = common::face_vertices(&s);

    let fpd = Deformation::new(&mesh.positions, &tris, &feature).unwrap();
    let bih = Biharmonic::new(&mesh.positions, &tris, &feature, &Default::default()).unwrap().deformation;
    let (f, b) = (quality(&s, &mesh, &fpd, &feature, &face), quality(&s, &mesh, &bih, &feature, &face));
    println!(
        "true markers, {} face vertices (mm; crease in mm/cm^2): fpd mean {:.3} p95 {:.3} crease {:.3}; \
         biharmonic mean {:.3} p95 {:.3} crease {:.3}",
        face.len(),
        f.mean,
        f.p95,
        f.crease,
        b.mean,
        b.p95,
        b.crease
    );
    assert!(b.mean < f.mean && b.p95 < f.p95, "biharmonic must follow the truth better");
    assert!(b.crease < f.crease, "biharmonic must crease less");
    // Do not regress from the figures in docs/performance.md.
    assert!(b.mean < 0.40 && b.p95 < 2.2 && b.crease < 0.60, "mean {} p95 {} crease {}", b.mean, b.p95, b.crease);
}
