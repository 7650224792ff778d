//! The properties the default deformation must have: biharmonic interpolation follows every
//! marker exactly, is linear, moves the skin rigidly with a rigid translation of the markers,
//! holds far skin and marker-less parts still, does not tear at OBJ seams, and attached parts
//! follow what the layout says.

use crate::common;

use orthoblend::mesh::{obj, Biharmonic, BiharmonicOptions, Deformation};
use orthoblend::sample::{self, Rng};

fn sample_face() -> (sample::Sample, obj::Mesh, Vec<u32>) {
    let s = sample::generate(1).unwrap();
    let mesh = obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let feature: Vec<u32> = s.layout.modelled_markers().iter().map(|m| s.layout.bind[*m] as u32).collect();
    (s, mesh, feature)
}

fn random(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.normal() as f32).collect()
}

#[test]
fn markers_move_exactly_the_map_is_linear_and_far_skin_holds_still() {
    let (s, mesh, feature) = sample_face();
    let b = Biharmonic::new(&mesh.positions, &mesh.triangles(), &feature, &Default::default()).unwrap();
    let d = &b.deformation;
    assert!(b.solved > 1000 && b.held > 1000, "{} solved, {} held", b.solved, b.held);
    let mut rng = Rng::new(3);
    let (x, y) = (random(&mut rng, 270), random(&mut rng, 270));
    let (dx, dy) = (d.apply(&x), d.apply(&y));
    for (i, &v) in feature.iter().enumerate() {
        assert_eq!(&dx[v as usize * 3..v as usize * 3 + 3], &x[i * 3..i * 3 + 3], "marker {i} at vertex {v}");
    }
    let mix: Vec<f32> = x.iter().zip(&y).map(|(a, b)| 1.5 * a - 0.25 * b).collect();
    let dm = d.apply(&mix);
    assert!(dm.iter().zip(dx.iter().zip(&dy)).all(|(m, (a, b))| (m - (1.5 * a - 0.25 * b)).abs() < 1e-4));
    // Skin farther than the radius from every marker (the back of the head) does not move.
    let back: Vec<usize> = (0..mesh.vertices()).filter(|&v| s.mesh.position(v)[2] < -4.0).collect();
    assert!(!back.is_empty());
    assert!(back.iter().all(|&v| d.row(v).is_empty() && dx[v * 3..v * 3 + 3] == [0.0; 3]));
    // Smooth where the falloff folds: the displacement never overshoots the markers by much.
    let peak = x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(dx.iter().all(|v| v.abs() <= 1.5 * peak), "overshoot");
}

#[test]
fn a_rigid_translation_moves_the_skin_rigidly_where_nothing_is_held() {
    let (_, mesh, feature) = sample_face();
    let opts = BiharmonicOptions { radius: Some(1e6) };
    let b = Biharmonic::new(&mesh.positions, &mesh.triangles(), &feature, &opts).unwrap();
    assert_eq!(b.held, 0);
    let d = &b.deformation;
    for v in 0..d.vertices() {
        let sum: f32 = d.row(v).iter().map(|e| e.1).sum();
        assert!((sum - 1.0).abs() < 1e-4, "row {v} sums to {sum}");
    }
    let shift: Vec<f32> = (0..270).map(|i| [0.3, -0.2, 0.5][i % 3]).collect();
    let out = d.apply(&shift);
    for v in 0..d.vertices() {
        for a in 0..3 {
            assert!((out[v * 3 + a] - shift[a]).abs() < 1e-4, "vertex {v}");
        }
    }
}

/// A square sheet of `n x n` vertices split down the middle into two OBJ pieces whose seam
/// vertices are duplicated (as UV seams split them), plus a separate triangle far away.
fn seamed_sheet(n: usize) -> (Vec<f32>, Vec<[u32; 3]>, usize) {
    let half = n / 2;
    let mut positions = Vec::new();
    let index = |positions: &mut Vec<f32>, x: usize, y: usize| {
        positions.extend_from_slice(&[x as f32, y as f32, 0.0]);
        (positions.len() / 3 - 1) as u32
    };
    let mut tris = Vec::new();
    for (x0, x1) in [(0, half), (half, n - 1)] {
        let mut ids = vec![vec![0u32; n]; n];
        for (x, col) in ids.iter_mut().enumerate().take(x1 + 1).skip(x0) {
            for (y, id) in col.iter_mut().enumerate() {
                *id = index(&mut positions, x, y);
            }
        }
        for x in x0..x1 {
            for y in 0..n - 1 {
                tris.push([ids[x][y], ids[x + 1][y], ids[x + 1][y + 1]]);
                tris.push([ids[x][y], ids[x + 1][y + 1], ids[x][y + 1]]);
            }
        }
    }
    let far = positions.len() / 3;
    positions.extend_from_slice(&[100.0, 0.0, 0.0, 101.0, 0.0, 0.0, 100.0, 1.0, 0.0]);
    tris.push([far as u32, far as u32 + 1, far as u32 + 2]);
    (positions, tris, far)
}

#[test]
fn seams_do_not_tear_and_parts_without_markers_stay_still() {
    let n = 21;
    let (positions, tris, far) = seamed_sheet(n);
    let at = |v: usize| [positions[v * 3], positions[v * 3 + 1]];
    let find = |x: f32, y: f32| (0..far).find(|&v| at(v) == [x, y]).unwrap() as u32;
    let markers = [find(3.0, 3.0), find(16.0, 4.0), find(4.0, 16.0), find(15.0, 15.0), find(10.0, 10.0)];
    let b = Biharmonic::new(&positions, &tris, &markers, &BiharmonicOptions { radius: Some(1e6) }).unwrap();
    assert_eq!(b.still_parts, 1, "the far triangle carries no marker");
    let mut rng = Rng::new(5);
    let dp = random(&mut rng, markers.len() * 3);
    let out = b.deformation.apply(&dp);
    for v in far..far + 3 {
        assert_eq!(&out[v * 3..v * 3 + 3], &[0.0; 3], "the marker-less part moved");
    }
    // Every seam vertex and its twin move together, and the field is smooth across the seam.
    let mut twins = 0;
    for v in 0..far {
        for u in v + 1..far {
            if at(u) == at(v) {
                twins += 1;
                assert_eq!(&out[v * 3..v * 3 + 3], &out[u * 3..u * 3 + 3], "seam vertices {v} and {u} tear");
            }
        }
    }
    assert_eq!(twins, n);
    // Unwelded, the two halves would be separate parts and one of them would carry fewer markers;
    // welded, the middle marker reaches both sides.
    let left = find(9.0, 10.0);
    let right = (0..far).rev().find(|&v| at(v) == [11.0, 10.0]).unwrap();
    let l = &out[left as usize * 3..left as usize * 3 + 3];
    let r = &out[right * 3..right * 3 + 3];
    let m = &dp[12..15];
    for a in 0..3 {
        assert!((l[a] - m[a]).abs() < 0.5 * m[a].abs() + 0.3 && (r[a] - m[a]).abs() < 0.5 * m[a].abs() + 0.3);
    }
}

#[test]
fn markers_on_welded_twins_are_refused() {
    let (positions, tris, _) = seamed_sheet(5);
    let at = |v: usize| [positions[v * 3], positions[v * 3 + 1]];
    let twins: Vec<u32> = (0..positions.len() / 3).filter(|&v| at(v) == [2.0, 2.0]).map(|v| v as u32).collect();
    assert_eq!(twins.len(), 2);
    let e = Biharmonic::new(&positions, &tris, &twins, &Default::default()).unwrap_err().to_string();
    assert!(e.contains("same point"), "{e}");
}

#[test]
fn biharmonic_creases_less_than_the_falloff_between_markers() {
    // Sparse markers on the sample face: between them the falloff sags toward zero and folds
    // where radii end; the biharmonic field stays smooth (crease = Laplacian of the field).
    let (_, mesh, feature) = sample_face();
    let tris = mesh.triangles();
    let fpd = Deformation::new(&mesh.positions, &tris, &feature).unwrap();
    let bih = Biharmonic::new(&mesh.positions, &tris, &feature, &Default::default()).unwrap().deformation;
    let lift: Vec<f32> = (0..270).map(|i| if i % 3 == 2 { 0.5 } else { 0.0 }).collect();
    let crease = |d: &Deformation| {
        let f: Vec<f64> = d.apply(&lift).iter().map(|&x| x as f64).collect();
        let l = orthoblend::mesh::biharmonic::laplacian_norms(&mesh.positions, &tris, &f);
        let moved: Vec<usize> = (0..mesh.vertices()).filter(|&v| f[v * 3 + 2].abs() > 0.05).collect();
        moved.iter().map(|&v| l[v]).sum::<f64>() / moved.len() as f64
    };
    let (cf, cb) = (crease(&fpd), crease(&bih));
    assert!(cb < 0.5 * cf, "crease: biharmonic {cb}, falloff {cf}");
}

#[test]
fn attached_parts_follow_the_jaw_or_the_skin_and_other_parts_stay_still() {
    use orthoblend::layout::{Attach, Follow};
    let s = sample::generate(1).unwrap();
    let dir = tempfile::tempdir().unwrap();
    // The sample face with three separate boxes inside the head: "teeth" behind the lower lip,
    // "lashes" just in front of the left eye, and "tongue", left unattached.
    let mut obj = std::fs::read_to_string(common::root().join("samples/face.obj")).unwrap();
    let base = s.mesh.vertices();
    let boxes = [("teeth", [0.0, -5.6, 6.0]), ("lashes", [3.1, 2.9, 7.6]), ("tongue", [0.0, -6.0, 3.0])];
    for (i, (name, c)) in boxes.iter().enumerate() {
        obj.push_str(&format!("o {name}\n"));
        for k in 0..8 {
            let d = |bit: usize| if k >> bit & 1 == 1 { 0.2 } else { -0.2 };
            obj.push_str(&format!("v {} {} {}\n", c[0] + d(0), c[1] + d(1), c[2] + d(2)));
        }
        let o = base + i * 8 + 1;
        for q in [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]] {
            obj.push_str(&format!("f {} {} {} {}\n", o + q[0], o + q[1], o + q[2], o + q[3]));
        }
    }
    let path = dir.path().join("face.obj");
    std::fs::write(&path, obj).unwrap();
    let mesh = obj::read(&path).unwrap().mesh;
    assert_eq!(mesh.part("teeth").unwrap(), (base as u32..base as u32 + 8).collect::<Vec<_>>());
    let jaw: Vec<String> = s.layout.regions.iter().find(|r| r.name == "jaw").unwrap().markers.clone();
    let mut layout = s.layout.clone();
    layout.attach = vec![
        Attach { part: Some("teeth".into()), vertices: vec![], follow: Follow::Markers(jaw.clone()), line: 0 },
        Attach { part: Some("lashes".into()), vertices: vec![], follow: Follow::Skin, line: 0 },
    ];
    let built = orthoblend::build::build(s.take.clone(), &mesh, &layout, &Default::default()).unwrap();
    let asset = &built.asset;
    assert_eq!(built.report.deformation.attached, vec![("teeth".to_string(), 8), ("lashes".to_string(), 8)]);
    let j = asset.names.iter().position(|n| n == "jaw_1").unwrap();
    let t = &asset.target_positions[j];
    let offset = |v: usize| [t[v * 3], t[v * 3 + 1], t[v * 3 + 2]];
    let len = |o: [f32; 3]| (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
    // The teeth move with the jaw, as one nearly rigid piece.
    let teeth: Vec<[f32; 3]> = (base..base + 8).map(offset).collect();
    let mean_jaw: f32 = jaw
        .iter()
        .map(|m| {
            len(asset.marker_targets[j][asset.marker_labels.iter().position(|l| l == m).unwrap() * 3..][..3]
                .try_into()
                .unwrap())
        })
        .sum::<f32>()
        / jaw.len() as f32;
    assert!(teeth.iter().all(|o| len(*o) > 0.2 * mean_jaw), "the teeth do not follow the jaw");
    let spread =
        teeth.iter().map(|o| (0..3).map(|a| (o[a] - teeth[0][a]).abs()).fold(0.0, f32::max)).fold(0.0, f32::max);
    assert!(spread < 0.5 * len(teeth[0]), "the teeth deform: spread {spread}");
    // The lashes take their nearest skin vertex's motion under every blendshape.
    let eye = asset.names.iter().position(|n| n == "left_eye_1").unwrap();
    assert!((base + 8..base + 16).any(|v| len([0, 1, 2].map(|a| asset.target_positions[eye][v * 3 + a])) > 0.0));
    // The unattached tongue stays still under every blendshape.
    for t in &asset.target_positions {
        assert!((base + 16..base + 24).all(|v| t[v * 3..v * 3 + 3] == [0.0; 3]), "the tongue moved");
    }
    // A part the mesh does not have is an error naming it.
    layout.attach[1].part = Some("eyelashes".into());
    let e = orthoblend::build::build(s.take.clone(), &mesh, &layout, &Default::default()).unwrap_err().to_string();
    assert!(e.contains("'eyelashes'"), "{e}");
}

#[test]
fn binding_uses_the_rigid_markers_and_falls_back_to_the_stillest_face_markers() {
    let s = sample::generate(1).unwrap();
    let mesh = obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let build = |layout: &orthoblend::layout::Layout| {
        orthoblend::build::build(s.take.clone(), &mesh, layout, &Default::default()).unwrap().report
    };
    // The sample's four head markers are bound where they really sit: the fit is exact to the
    // noise, in centimetres (the capture's millimetres scaled to the mesh).
    let r = build(&s.layout);
    assert_eq!(r.binding.source, "rigid");
    assert_eq!(r.binding.markers, ["HEAD1", "HEAD2", "HEAD3", "HEAD4"]);
    assert!(r.binding.rms_residual < 0.01, "{}", r.binding.rms_residual);
    assert!((r.scale - 0.1).abs() < 1e-3);
    // Two bound head markers are too few: the stillest half of the face markers.
    let mut two = s.layout.clone();
    two.bind.remove("HEAD3");
    two.bind.remove("HEAD4");
    let r = build(&two);
    assert_eq!(r.binding.source, "stillest");
    assert_eq!(r.binding.markers.len(), 45);
    assert!(
        r.binding.markers.iter().all(|m| !m.starts_with("JAW") && !m.starts_with("LLIP")),
        "{:?}",
        r.binding.markers
    );
    // Head markers bound to the wrong vertices disagree with the mesh: noted, and not used.
    let mut wrong = s.layout.clone();
    let (a, b) = (wrong.bind["HEAD1"], wrong.bind["FH5"]);
    wrong.bind.insert("HEAD1".into(), b);
    wrong.bind.insert("HEAD2".into(), a + 40);
    let r = build(&wrong);
    assert_eq!(r.binding.source, "stillest");
    assert!(r.binding.note.as_deref().is_some_and(|n| n.contains("HEAD1")), "{:?}", r.binding.note);
    assert!(r.warnings.iter().any(|w| w.contains("stillest face markers instead")), "{:?}", r.warnings);
}
