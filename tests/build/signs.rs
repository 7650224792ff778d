//! Blendshape signs: every build turns its blendshapes so that + moves the most-moving marker
//! down or out (`orthoblend::asset::motion::expected`), on the sample's face and on the
//! ICT-FaceKit head, so + opens the jaw on both.

use crate::common;

use orthoblend::asset::motion::{describe, expected, shape_motions};
use orthoblend::asset::Asset;

fn check_rule(asset: &Asset, face: &str) {
    let m = &asset.model;
    for motion in shape_motions(&m.model, &m.similarity) {
        assert!(expected(&motion), "{face}: {} breaks the rule: {}", motion.name, describe(&motion));
    }
}

fn jaw_opens(asset: &Asset, face: &str) {
    let m = &asset.model;
    let jaw = shape_motions(&m.model, &m.similarity).into_iter().find(|x| x.name == "jaw_1").unwrap();
    assert!(jaw.mm[1] < -1.0, "{face}: + of jaw_1 does not open the mouth: {}", describe(&jaw));
}

#[test]
fn plus_moves_down_or_out_on_the_sample_and_the_ict_head() {
    let s = orthoblend::sample::generate(1).unwrap();
    let mesh = orthoblend::mesh::obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let sample = orthoblend::build::build(s.take.clone(), &mesh, &s.layout, &Default::default()).unwrap().asset;
    check_rule(&sample, "the sample");
    jaw_opens(&sample, "the sample");
    let Some(obj) = common::shared("data/meshes/ict-facekit/generic_neutral_mesh.obj") else { return };
    let ict_mesh = orthoblend::mesh::obj::read(&obj).unwrap().mesh;
    let layout = common::layout_for(&ict_mesh, 0..6706);
    let ict = orthoblend::build::build(s.take, &ict_mesh, &layout, &Default::default()).unwrap().asset;
    check_rule(&ict, "the ICT head");
    jaw_opens(&ict, "the ICT head");
    // The same capture means the same blendshapes, with the same signs, on both faces.
    for (a, b) in sample.model.model.regions.iter().zip(&ict.model.model.regions) {
        let same = a.basis.iter().zip(&b.basis).all(|(x, y)| (x - y).abs() < 1e-9);
        assert!(same, "{}: the two faces turned its blendshapes differently", a.name);
    }
}
