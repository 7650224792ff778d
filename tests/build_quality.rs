//! The asset's surface, evaluated by our own code from the written file (base + weights x
//! targets, per frame, as a player would), against the sample's ground truth: it must equal the
//! mesh-space deformation (tests/deform_quality.rs) and keep its numbers (docs/performance.md).

mod common;

use gltf::mesh::util::ReadMorphTargets;
use std::collections::HashMap;

#[test]
fn the_written_surface_matches_the_truth_as_well_as_the_deformation_does() {
    let dir = common::root().join("samples");
    let out = tempfile::tempdir().unwrap();
    let glb = out.path().join("face.glb");
    let s = orthoblend::sample::generate(1).unwrap();
    let mesh = orthoblend::mesh::obj::read(&dir.join("face.obj")).unwrap().mesh;
    let asset = orthoblend::build::build(s.take.clone(), &mesh, &s.layout, &Default::default()).unwrap();
    orthoblend::gltf::write(&asset, &glb).unwrap();

    let bytes = std::fs::read(&glb).unwrap();
    let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
    let blob = gltf.blob.as_deref().unwrap();
    let get = |_: gltf::Buffer| Some(blob);
    let doc = &gltf.document;
    let face = doc.meshes().find(|m| m.name() == Some("face")).unwrap();
    let names: Vec<String> = serde_json::from_str::<serde_json::Value>(face.extras().as_ref().unwrap().get()).unwrap()
        ["targetNames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(names.len(), 30);
    // Per OBJ vertex: base position and target deltas, from the file (sparse accessors included).
    let n = mesh.vertices();
    let mut base = vec![[0.0f32; 3]; n];
    let mut targets = vec![vec![[0.0f32; 3]; n]; names.len()];
    let mut seen = vec![false; n];
    for p in face.primitives() {
        let obj = p.attributes().find(|(s, _)| s.to_string() == "_OBJ_VERTEX").unwrap().1;
        let obj: Vec<usize> = gltf::accessor::Iter::<f32>::new(obj, get).unwrap().map(|v| v as usize).collect();
        let r = p.reader(get);
        for (i, pos) in r.read_positions().unwrap().enumerate() {
            base[obj[i]] = pos;
            seen[obj[i]] = true;
        }
        let morphs: ReadMorphTargets<_> = r.read_morph_targets();
        for (t, (pos, _, _)) in morphs.enumerate() {
            for (i, d) in pos.unwrap().enumerate() {
                targets[t][obj[i]] = d;
            }
        }
    }
    // The weights of node "face" at every key.
    let anim = doc.animations().find(|a| a.name() == Some("take")).unwrap();
    let face_node = doc.nodes().find(|x| x.name() == Some("face")).unwrap().index();
    let channel = anim
        .channels()
        .find(|c| {
            c.target().node().index() == face_node
                && c.target().property() == gltf::animation::Property::MorphTargetWeights
        })
        .unwrap();
    let weights: Vec<f32> = match channel.reader(get).read_outputs().unwrap() {
        gltf::animation::util::ReadOutputs::MorphTargetWeights(gltf::animation::util::MorphTargetWeights::F32(w)) => {
            w.collect()
        }
        _ => panic!("weights are not f32"),
    };
    let frames = weights.len() / names.len();
    assert_eq!(frames, s.take.frames);

    let mut moving: HashMap<usize, ()> = HashMap::new();
    for a in &s.truth.actions {
        a.vertices.iter().for_each(|&v| {
            moving.insert(v as usize, ());
        });
    }
    s.truth.jaw_vertices.iter().for_each(|&v| {
        moving.insert(v as usize, ());
    });
    let face_vertices: Vec<usize> = (0..n).filter(|v| moving.contains_key(v) && seen[*v]).collect();
    let mut errors = Vec::new();
    for f in (0..frames).step_by(6) {
        let truth = s.truth.frame(f);
        let w = &weights[f * names.len()..(f + 1) * names.len()];
        for &v in &face_vertices {
            let mut p = base[v].map(f64::from);
            for (t, &wt) in w.iter().enumerate() {
                for a in 0..3 {
                    p[a] += wt as f64 * targets[t][v][a] as f64;
                }
            }
            // glTF is in metres, the truth in the mesh's centimetres.
            let e: f64 = (0..3).map(|a| (p[a] - truth[v * 3 + a] as f64 * 0.01).powi(2)).sum::<f64>().sqrt();
            errors.push(e * 1000.0);
        }
    }
    errors.sort_by(f64::total_cmp);
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    let p95 = errors[errors.len() * 95 / 100];
    println!("glTF surface vs truth over {} face vertices: mean {mean:.3} mm, p95 {p95:.3} mm", face_vertices.len());
    // The same numbers as the mesh-space deformation (1.107 mm, 3.557 mm), to f32 rounding.
    assert!((mean - 1.107).abs() < 0.01 && (p95 - 3.557).abs() < 0.02, "mean {mean} p95 {p95}");
}
