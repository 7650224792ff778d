//! How close the deformed mesh comes to the sample's true surface: the static mesh deformed by
//! each frame's reconstructed markers against the ground truth, over the face vertices, with two
//! baselines (the undeformed mean face, and the best linear map from markers to vertices fitted
//! on the truth itself, an upper bound). The numbers are in docs/performance.md.

mod common;

use nalgebra::{DMatrix, DVector};
use orthoblend::mesh::{self, obj, Deformation};
use orthoblend::mocap::stabilize;
use orthoblend::model::Model;
use orthoblend::sample;

struct Errors {
    mean: f64,
    p95: f64,
}

fn summary(mut e: Vec<f64>) -> Errors {
    e.sort_by(f64::total_cmp);
    Errors { mean: e.iter().sum::<f64>() / e.len() as f64, p95: e[e.len() * 95 / 100] }
}

#[test]
fn deformation_beats_the_mean_face() {
    let s = sample::generate(1).unwrap();
    let mesh = obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let mut take = s.take.clone();
    let markers = s.layout.resolve(&take).unwrap().stabilize;
    stabilize::stabilize(&mut take, &markers).unwrap();
    let model = Model::fit(&take, &s.layout, None).unwrap();
    let weights = model.project(&take).unwrap().weights;
    let mean = model.mean();
    let mean_pts: Vec<[f64; 3]> = mean.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let binding = mesh::bind(&mesh, &model.markers, &mean_pts, &s.layout.bind).unwrap();
    let feature: Vec<u32> = binding.markers.iter().map(|m| m.vertex).collect();
    let d = Deformation::new(&mesh.positions, &mesh.triangles(), &feature).unwrap();
    let rest: Vec<[f64; 3]> = feature.iter().map(|&v| mesh.position(v as usize).map(f64::from)).collect();
    // The face: vertices the truth moves.
    let mut moving = vec![false; mesh.vertices()];
    for a in &s.truth.actions {
        a.vertices.iter().for_each(|&v| moving[v as usize] = true);
    }
    s.truth.jaw_vertices.iter().for_each(|&v| moving[v as usize] = true);
    let face: Vec<usize> = (0..mesh.vertices()).filter(|&v| moving[v]).collect();
    let rest = &rest;
    let similarity = &binding.similarity;
    let surface = |markers: &[f64]| -> Vec<f32> {
        let dp: Vec<f32> = (0..feature.len())
            .flat_map(|i| {
                let q = similarity.point([markers[i * 3], markers[i * 3 + 1], markers[i * 3 + 2]]);
                (0..3).map(move |a| (q[a] - rest[i][a]) as f32)
            })
            .collect();
        let delta = d.apply(&dp);
        mesh.positions.iter().zip(&delta).map(|(p, d)| p + d).collect()
    };
    let base = surface(&mean);
    let frames: Vec<usize> = (0..take.frames).step_by(6).collect();
    let inputs: Vec<Vec<f64>> = frames
        .iter()
        .map(|&f| {
            let w: Vec<f64> = weights.frame(f).iter().map(|&v| v as f64).collect();
            model.shape(&w).chunks_exact(3).flat_map(|c| binding.similarity.point([c[0], c[1], c[2]])).collect()
        })
        .collect();
    // The upper bound: least squares from the 270 marker coordinates to the face vertices.
    let (n, k) = (frames.len(), inputs[0].len() + 1);
    let x = DMatrix::from_fn(n, k, |r, c| if c + 1 == k { 1.0 } else { inputs[r][c] });
    let xtx = x.transpose() * &x + DMatrix::identity(k, k) * 1e-6;
    let chol = xtx.cholesky().unwrap();
    let truth: Vec<Vec<f32>> = frames.iter().map(|&f| s.truth.frame(f)).collect();
    let (mut ours, mut flat, mut linear) = (Vec::new(), Vec::new(), Vec::new());
    let mut fitted = vec![vec![0.0f64; face.len() * 3]; n];
    for (j, &v) in face.iter().enumerate() {
        for a in 0..3 {
            let y = DVector::from_fn(n, |r, _| truth[r][v * 3 + a] as f64);
            let beta = chol.solve(&(x.transpose() * &y));
            let pred = &x * beta;
            for r in 0..n {
                fitted[r][j * 3 + a] = pred[r];
            }
        }
    }
    for r in 0..n {
        let model_markers: Vec<f64> = {
            let w: Vec<f64> = weights.frame(frames[r]).iter().map(|&v| v as f64).collect();
            model.shape(&w)
        };
        let ours_surface = surface(&model_markers);
        for (j, &v) in face.iter().enumerate() {
            let t = &truth[r][v * 3..v * 3 + 3];
            let dist = |p: &[f64]| 10.0 * ((0..3).map(|a| (p[a] - t[a] as f64).powi(2)).sum::<f64>()).sqrt();
            ours.push(dist(&ours_surface[v * 3..v * 3 + 3].iter().map(|&x| x as f64).collect::<Vec<_>>()));
            flat.push(dist(&base[v * 3..v * 3 + 3].iter().map(|&x| x as f64).collect::<Vec<_>>()));
            linear.push(dist(&fitted[r][j * 3..j * 3 + 3]));
        }
    }
    let (ours, flat, linear) = (summary(ours), summary(flat), summary(linear));
    println!(
        "vertex error over {} face vertices x {} frames (mm): deformation mean {:.3} p95 {:.3}; \
         mean face mean {:.3} p95 {:.3}; best linear map mean {:.3} p95 {:.3}",
        face.len(),
        n,
        ours.mean,
        ours.p95,
        flat.mean,
        flat.p95,
        linear.mean,
        linear.p95
    );
    assert!(linear.mean < ours.mean, "the upper bound is an upper bound");
    assert!(ours.mean < flat.mean && ours.p95 < flat.p95, "deformation must beat the undeformed mean face");
    // Do not regress from the figures in docs/performance.md (1.107 mm mean, 3.557 mm p95).
    assert!(ours.mean < 1.15 && ours.p95 < 3.7, "mean {} p95 {}", ours.mean, ours.p95);
}
