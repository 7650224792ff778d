//! The asset's surface, evaluated by our own code from the written file (base + weights x
//! targets, per frame, as a player would), against the sample's ground truth, for both
//! deformations: biharmonic interpolation (the default) must beat the feature-point falloff on the
//! error and on the crease measure, and both keep their numbers (docs/performance.md).

mod common;

use common::Quality;
use gltf::mesh::util::ReadMorphTargets;
use orthoblend::build::{BuildOptions, Deform};

// Measured 0.494, 2.094, 0.580 (biharmonic) and 0.566, 2.628, 1.675 (fpd).
const MEAN_B: f64 = 0.52;
const P95_B: f64 = 2.2;
const CREASE_B: f64 = 0.62;
const MEAN_F: f64 = 0.60;
const P95_F: f64 = 2.75;

/// The written asset's error against the truth over the face vertices (mm), and the mean norm of
/// the Laplacian of the error field (mm/cm^2).
fn written_quality(s: &orthoblend::sample::Sample, mesh: &orthoblend::mesh::Mesh, deform: Deform) -> Quality {
    let out = tempfile::tempdir().unwrap();
    let glb = out.path().join("face.glb");
    let opts = BuildOptions { deform, ..Default::default() };
    let asset = orthoblend::build::build(s.take.clone(), mesh, &s.layout, &opts).unwrap();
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

    let face_vertices: Vec<usize> = common::face_vertices(s).into_iter().filter(|&v| seen[v]).collect();
    assert!(face_vertices.len() > 5000);
    let fields = (0..frames).step_by(12).map(|f| {
        let truth = s.truth.frame(f);
        let w = &weights[f * names.len()..(f + 1) * names.len()];
        // glTF is in metres, the truth in the mesh's centimetres; the error field in mm.
        let mut field = vec![0.0f64; n * 3];
        for v in (0..n).filter(|&v| seen[v]) {
            let mut p = base[v].map(f64::from);
            for (t, &wt) in w.iter().enumerate() {
                for a in 0..3 {
                    p[a] += wt as f64 * targets[t][v][a] as f64;
                }
            }
            for a in 0..3 {
                field[v * 3 + a] = (p[a] - truth[v * 3 + a] as f64 * 0.01) * 1000.0;
            }
        }
        field
    });
    common::quality(mesh, &face_vertices, fields)
}

#[test]
fn the_written_surface_follows_the_truth_and_biharmonic_beats_the_falloff() {
    let s = orthoblend::sample::generate(1).unwrap();
    let mesh = orthoblend::mesh::obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let b = written_quality(&s, &mesh, Deform::Biharmonic);
    let f = written_quality(&s, &mesh, Deform::Fpd);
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
