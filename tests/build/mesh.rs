//! Mesh input and feature-point deformation: OBJ reading on the sample and real meshes, and the
//! properties the deformation must have.

use crate::common;

use orthoblend::mesh::{obj, Deformation};
use orthoblend::sample::{self, Rng};

#[test]
fn sample_obj_reads_in_its_own_vertex_order() {
    let s = sample::generate(1).unwrap();
    let r = obj::read(&common::root().join("samples/face.obj")).unwrap();
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    let m = r.mesh;
    assert_eq!(m.vertices(), s.mesh.vertices());
    for v in [0, 1000, m.vertices() - 1] {
        let (a, b) = (m.position(v), s.mesh.position(v));
        assert!((0..3).all(|k| (a[k] as f64 - b[k]).abs() < 1e-4), "vertex {v}");
    }
    assert_eq!(m.groups.len(), 1);
    assert_eq!(m.groups[0].material.as_deref(), Some("skin"));
    assert_eq!(m.materials[0].base_color, [0.8, 0.62, 0.52, 1.0]);
    // Quads become two triangles; the UV seam gives UV indices that differ from vertex indices.
    let quads = s.mesh.face_sizes.iter().filter(|&&n| n == 4).count();
    let tris = s.mesh.face_sizes.len() - quads;
    assert_eq!(m.groups[0].corners.len(), 3 * (tris + 2 * quads));
    assert!(m.groups[0].corners.iter().any(|c| c.vt != c.v));
}

#[test]
fn real_meshes_read_with_their_groups() {
    let Some(dir) = common::shared("data/meshes") else { return };
    let ict = obj::read(&dir.join("ict-facekit/generic_neutral_mesh.obj")).unwrap();
    assert_eq!(ict.mesh.vertices(), 26_719);
    assert_eq!(ict.mesh.groups.len(), 12);
    assert_eq!(ict.mesh.groups[0].material.as_deref(), Some("M_Face"));
    assert!(ict.warnings.iter().any(|w| w.contains("ICTFaceModelMaterial.mtl")), "{:?}", ict.warnings);
    let mp = obj::read(&dir.join("mediapipe/canonical_face_model.obj")).unwrap().mesh;
    assert_eq!(mp.vertices(), 468);
    assert_eq!(mp.triangles().len(), 898);
    assert!(mp.groups.iter().flat_map(|g| &g.corners).all(|c| c.vt != u32::MAX));
    assert!(mp.groups.iter().flat_map(|g| &g.corners).any(|c| c.vt != c.v), "split UV indices");
}

#[test]
fn bad_obj_files_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str); 4] = [
        ("", "empty"),
        ("v 0 0 0\nv 1 0 0\nf 1 2 3\n", "line 3: vertex index 3 is out of range"),
        ("v 0 0 0\nv 1 0\n", "line 2"),
        ("hello\n", "no vertices"),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let p = dir.path().join(format!("bad{i}.obj"));
        std::fs::write(&p, text).unwrap();
        let e = obj::read(&p).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains(&format!("bad{i}.obj")), "{e}");
    }
}

/// The sample face with the deformation of its 90 face markers.
fn face() -> (sample::Sample, Deformation, Vec<u32>) {
    let s = sample::generate(1).unwrap();
    let faces: Vec<u32> = s.layout.modelled_markers().iter().map(|m| s.layout.bind[*m] as u32).collect();
    let tris = obj::read(&common::root().join("samples/face.obj")).unwrap().mesh.triangles();
    let d = Deformation::new(&s.mesh.positions, &tris, &faces).unwrap();
    (s, d, faces)
}

fn random(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.normal() as f32).collect()
}

#[test]
fn feature_points_move_exactly_and_the_map_is_linear() {
    let (_, d, faces) = face();
    let mut rng = Rng::new(9);
    let (a, b) = (random(&mut rng, 270), random(&mut rng, 270));
    let (da, db) = (d.apply(&a), d.apply(&b));
    for (i, &v) in faces.iter().enumerate() {
        for k in 0..3 {
            assert!((da[v as usize * 3 + k] - a[i * 3 + k]).abs() < 1e-6, "marker {i} vertex {v}");
        }
    }
    let mix: Vec<f32> = a.iter().zip(&b).map(|(x, y)| 2.0 * x - 0.5 * y).collect();
    let dm = d.apply(&mix);
    for i in 0..dm.len() {
        assert!((dm[i] - (2.0 * da[i] - 0.5 * db[i])).abs() < 1e-5);
    }
    // A uniform motion moves the face uniformly where feature points overlap, never further.
    let uniform: Vec<f32> = (0..270).map(|i| [1.0, 0.0, 0.0][i % 3]).collect();
    let du = d.apply(&uniform);
    let full: Vec<usize> =
        (0..d.vertices()).filter(|&v| d.row(v).iter().map(|e| e.1).sum::<f32>() > 1.0 - 1e-6).collect();
    assert!(full.len() > 500, "{} vertices move fully with a uniform motion", full.len());
    assert!(full.iter().all(|&v| (du[v * 3] - 1.0).abs() < 1e-5 && du[v * 3 + 1] == 0.0));
    assert!(du.iter().all(|&x| x <= 1.0 + 1e-5));
}

#[test]
fn vertices_out_of_reach_stay_still_and_there_are_no_cracks() {
    let (s, d, _) = face();
    let mut rng = Rng::new(10);
    let dp = random(&mut rng, 270);
    let out = d.apply(&dp);
    let back: Vec<usize> = (0..d.vertices()).filter(|&v| s.mesh.position(v)[2] < -4.0).collect();
    assert!(!back.is_empty());
    for &v in &back {
        assert!(d.row(v).is_empty(), "back-of-head vertex {v} is reached");
        assert_eq!(&out[v * 3..v * 3 + 3], &[0.0; 3]);
    }
    // Continuity: across every edge the displacement changes by at most the sine falloff's slope
    // (pi/2 per radius, twice for the normalisation) times the largest marker motion.
    let max_dp = dp.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    let r_min = d.radii.iter().cloned().fold(f32::INFINITY, f32::min);
    let tris = obj::read(&common::root().join("samples/face.obj")).unwrap().mesh.triangles();
    for t in tris {
        for k in 0..3 {
            let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
            let (pa, pb) = (s.mesh.position(a), s.mesh.position(b));
            let len = ((0..3).map(|i| (pa[i] - pb[i]).powi(2)).sum::<f64>()).sqrt() as f32;
            for i in 0..3 {
                let jump = (out[a * 3 + i] - out[b * 3 + i]).abs();
                assert!(jump <= 3.2 * len / r_min * max_dp * 3.0 + 1e-5, "edge {a}-{b}: jump {jump}, length {len}");
            }
        }
    }
}

#[test]
fn upper_lip_motion_leaves_the_lower_lip_still_across_the_open_mouth() {
    let (s, d, _) = face();
    let upper = s.layout.regions.iter().find(|r| r.name == "upper_lip").unwrap();
    let names = s.layout.modelled_markers();
    let mut dp = vec![0.0f32; 270];
    for m in &upper.markers {
        let i = names.iter().position(|n| n == m).unwrap();
        dp[i * 3 + 1] = -3.0;
    }
    let out = d.apply(&dp);
    let (mut lower, mut moved_upper) = (0, 0);
    for v in 0..d.vertices() {
        let [x, y] = s.mesh.face_xy[v];
        let near_mouth = x.abs() < 2.0 && s.mesh.position(v)[2] > 3.0;
        if near_mouth && y < -5.15 && y > -6.2 {
            lower += 1;
            assert_eq!(&out[v * 3..v * 3 + 3], &[0.0; 3], "lower-lip vertex {v} at {x:.2}, {y:.2} moved");
        }
        if near_mouth && y > -5.15 && y < -4.6 && out[v * 3 + 1] < -1.0 {
            moved_upper += 1;
        }
    }
    assert!(lower > 20 && moved_upper > 20, "{lower} lower-lip vertices, {moved_upper} upper-lip ones moved");
}

#[test]
fn build_works_on_the_ict_and_mediapipe_faces() {
    let Some(dir) = common::shared("data/meshes") else { return };
    let take = orthoblend::mocap::read(&common::root().join("samples/take.c3d"), &Default::default()).unwrap().take;
    for (file, range, groups) in
        [("ict-facekit/generic_neutral_mesh.obj", 0..6706, 12), ("mediapipe/canonical_face_model.obj", 0..468, 1)]
    {
        let mesh = obj::read(&dir.join(file)).unwrap().mesh;
        let layout = common::layout_for(&mesh, range);
        let asset = orthoblend::build::build(take.clone(), &mesh, &layout, &Default::default()).unwrap().asset;
        assert_eq!(asset.primitives.len(), groups, "{file}");
        assert_eq!(asset.names.len(), 30);
        let moved = |t: &[f32]| (0..mesh.vertices()).filter(|&v| t[v * 3..v * 3 + 3].iter().any(|x| *x != 0.0)).count();
        let jaw = asset.names.iter().position(|n| n == "jaw_1").unwrap();
        assert!(moved(&asset.target_positions[jaw]) > 5, "{file}: jaw_1 moves nothing");
        if file.starts_with("ict") {
            // Teeth (17039-21450) and eyeballs (21451-24590) are out of every marker's reach.
            for t in &asset.target_positions {
                assert!((17039..24591).all(|v| t[v * 3..v * 3 + 3] == [0.0; 3]), "{file}: teeth or eyes move");
            }
        }
        let out = tempfile::tempdir().unwrap();
        orthoblend::gltf::write(&asset, &out.path().join("face.glb")).unwrap();
    }
}

#[test]
fn unbound_markers_are_projected_onto_the_surface() {
    let s = sample::generate(1).unwrap();
    let mesh = obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let mut layout = s.layout.clone();
    let dropped: Vec<String> = ["FH3", "LCHK5", "RCHK5", "JAW8", "LBRW3", "REYE2"].map(String::from).to_vec();
    for m in &dropped {
        layout.bind.remove(m);
    }
    let built = orthoblend::build::build(s.take.clone(), &mesh, &layout, &Default::default()).unwrap();
    for m in &dropped {
        let b = built.report.markers.iter().find(|x| &x.label == m).unwrap();
        assert!(!b.bound, "{m}");
        // The sample's markers sit on the surface: the projection lands within a few millimetres
        // of the vertex the marker really sits on.
        assert!(b.distance < 0.3, "{m} is {} cm from the surface", b.distance);
        let (p, q) = (mesh.position(b.vertex as usize), mesh.position(s.layout.bind[m]));
        let d = ((0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f32>()).sqrt();
        assert!(d < 0.6, "{m}: projected to vertex {} , {d} cm from its true vertex", b.vertex);
    }
    // Unbound markers never share a vertex, even when they are projected to the same place.
    let mut crowded = s.layout.clone();
    for m in ["ULIP3", "ULIP4", "ULIP5", "LLIP4", "LLIP5"] {
        crowded.bind.remove(m);
    }
    let a = orthoblend::build::build(s.take.clone(), &mesh, &crowded, &Default::default()).unwrap();
    let mut vertices: Vec<u32> = a.report.markers.iter().map(|m| m.vertex).collect();
    vertices.sort_unstable();
    vertices.dedup();
    assert_eq!(vertices.len(), 90);
    // Fewer than 4 bound markers cannot fix the similarity.
    layout.bind.retain(|k, _| k.starts_with("FH1"));
    let e = orthoblend::build::build(s.take.clone(), &mesh, &layout, &Default::default()).unwrap_err().to_string();
    assert!(e.contains("at least 4"), "{e}");
}

#[test]
fn the_ict_worked_example_moves_the_lower_teeth_with_the_jaw_and_holds_the_rest_still() {
    let Some(path) = common::shared("data/meshes/ict-facekit/generic_neutral_mesh.obj") else { return };
    let mesh = obj::read(&path).unwrap().mesh;
    let layout = orthoblend::layout::Layout::read(&common::root().join("docs/ict-layout.toml")).unwrap();
    let take = orthoblend::mocap::read(&common::root().join("samples/take.c3d"), &Default::default()).unwrap().take;
    // Sigma weights: the stored weights times the targets are the displacements.
    let opts = orthoblend::build::BuildOptions { weights: orthoblend::build::WeightRange::Sigma, ..Default::default() };
    let built = orthoblend::build::build(take, &mesh, &layout, &opts).unwrap();
    let (asset, r) = (&built.asset, &built.report);
    assert_eq!(r.deformation.attached, vec![("vertices 19247-21450".to_string(), 2204)]);
    // The ICT head is not the sample's face: the layout names the take's neutral first frame, so the
    // similarity is fitted to every bound marker there and the head keeps its own shape.
    assert_eq!(r.binding.source, "neutral");
    assert!(!r.transfer.actor_mesh && r.transfer.base == orthoblend::build::Base::Neutral, "{:?}", r.transfer);
    // Upper teeth (17039-19246), eyeballs (21451-24590): still under every blendshape.
    for t in &asset.target_positions {
        assert!(
            (17039..19247).chain(21451..24591).all(|v| t[v * 3..v * 3 + 3] == [0.0; 3]),
            "upper teeth or eyes move"
        );
    }
    // Per frame, the lower teeth's mean displacement follows the jaw markers' mean displacement.
    let jaw: Vec<usize> =
        asset.marker_labels.iter().enumerate().filter(|(_, l)| l.starts_with("JAW")).map(|(i, _)| i).collect();
    let n = asset.names.len();
    let (mut dot, mut tt, mut jj) = (0.0f64, 0.0f64, 0.0f64);
    for f in 0..asset.clips[0].weights.frames {
        let w = &asset.clips[0].weights.values[f * n..(f + 1) * n];
        let mean = |rows: &mut dyn Iterator<Item = usize>, of: &dyn Fn(usize, usize) -> f32| {
            let (mut m, mut c) = ([0.0f64; 3], 0.0);
            for v in rows {
                for (a, m) in m.iter_mut().enumerate() {
                    *m += (0..n).map(|t| w[t] as f64 * of(t, v * 3 + a) as f64).sum::<f64>();
                }
                c += 1.0;
            }
            m.map(|x| x / c)
        };
        let teeth = mean(&mut (19247..21451).step_by(37), &|t, i| asset.target_positions[t][i]);
        let markers = mean(&mut jaw.iter().copied(), &|t, i| asset.marker_targets[t][i]);
        for a in 0..3 {
            dot += teeth[a] * markers[a];
            tt += teeth[a] * teeth[a];
            jj += markers[a] * markers[a];
        }
    }
    let (correlation, ratio) = (dot / (tt * jj).sqrt(), (tt / jj).sqrt());
    assert!(correlation > 0.9 && (0.4..1.6).contains(&ratio), "correlation {correlation}, ratio {ratio}");
}
