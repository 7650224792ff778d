//! `build --rig` on the ICT-FaceKit ARKit rig (`../shared/data/rigs`) with a synthetic
//! performance whose weights are known: markers at the layout's vertices of the posed rig,
//! moved by head motion, with noise and gaps that do not repeat. The dense error is measured
//! over ICT's narrow face area against the rig posed with the true weights, on the actor's own
//! rig and, through a neutral, on another ICT identity's.

use orthoblend::build::{build_rig, RigBuilt, RigOptions, RigTolerance};
use orthoblend::layout::{Layout, Neutral};
use orthoblend::mocap::{Take, Units};
use orthoblend::rig::RigFace;
use orthoblend::sample::Rng;

use crate::common;

const RATE: f64 = 120.0;
const FRAMES: usize = 1800;
/// ICT's narrow face area (its README): the skin the markers sit on.
const FACE: std::ops::Range<usize> = 0..6706;
const NOISE_MM: f64 = 0.15;

/// Known weights, `frames x shapes`: every shape acts a few times (smooth rises and falls,
/// overlapping others), nothing in the first half second (the neutral).
fn performance(shapes: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    let mut w = vec![0.0; FRAMES * shapes];
    for j in 0..shapes {
        for _ in 0..3 + rng.below(3) {
            let (start, len, amp) = (rng.range(0.6, 14.0), rng.range(0.3, 1.6), rng.range(0.2, 1.0));
            for f in 0..FRAMES {
                let u = (f as f64 / RATE - start) / len;
                if (0.0..1.0).contains(&u) {
                    w[f * shapes + j] += amp * (std::f64::consts::PI * u).sin().powi(2);
                }
            }
        }
    }
    w.iter_mut().for_each(|x| *x = x.min(1.0));
    w
}

/// The rig posed with `weights` (m).
fn pose(rig: &RigFace, weights: &[f64]) -> Vec<f64> {
    let mut p: Vec<f64> = rig.mesh.positions.iter().map(|&x| x as f64).collect();
    for (d, &w) in rig.deltas.iter().zip(weights) {
        if w != 0.0 {
            p.iter_mut().zip(d).for_each(|(p, d)| *p += w * *d as f64);
        }
    }
    p
}

/// The capture of `weights` on `rig`: the layout's markers at their vertices and four head
/// markers on the skull, in a capture frame (mm, +Z up, facing -Y), moved by head motion.
fn capture(rig: &RigFace, layout: &Layout, weights: &[f64], seed: u64) -> Take {
    let n = rig.names.len();
    let mut labels: Vec<String> = layout.regions.iter().flat_map(|r| r.markers.clone()).collect();
    let vertices: Vec<usize> = labels.iter().map(|l| layout.bind[l]).collect();
    // Skull points no shape moves (ICT's head and neck are 9409-11247): the top of the head,
    // its back, and two on the sides above the ears.
    let still: Vec<usize> =
        (9409..11248).filter(|&v| rig.deltas.iter().all(|d| d[v * 3..v * 3 + 3] == [0.0; 3])).collect();
    let at = |v: usize, a: usize| rig.mesh.positions[v * 3 + a] as f64;
    let pick = |score: &dyn Fn(usize) -> f64| still.iter().copied().max_by(|&a, &b| score(a).total_cmp(&score(b)));
    let skull: Vec<usize> =
        [pick(&|v| at(v, 1)), pick(&|v| -at(v, 2)), pick(&|v| at(v, 0) + at(v, 1)), pick(&|v| -at(v, 0) + at(v, 1))]
            .into_iter()
            .map(|v| v.expect("the ICT head has still skull vertices"))
            .collect();
    labels.extend(layout.stabilize.iter().cloned());
    let all: Vec<usize> = vertices.iter().copied().chain(skull).collect();
    let m = labels.len();
    let mut take = Take::empty(labels, RATE, Units::Millimeters, FRAMES);
    let mut rng = Rng::new(seed);
    for f in 0..FRAMES {
        let p = pose(rig, &weights[f * n..(f + 1) * n]);
        let t = f as f64 / RATE;
        let yaw = 0.25 * (0.7 * t).sin();
        let pitch = 0.12 * (1.1 * t + 0.5).sin();
        let rot = nalgebra::Rotation3::from_euler_angles(pitch, 0.05 * (0.5 * t).sin(), yaw);
        let shift = nalgebra::Vector3::new(30.0 * (0.3 * t).sin(), 20.0 * (0.4 * t).cos(), 10.0 * (0.9 * t).sin());
        for (k, &v) in all.iter().enumerate() {
            // Mesh (m, +Y up, facing +Z) to capture (mm, +Z up, facing -Y).
            let q = nalgebra::Vector3::new(p[v * 3], -p[v * 3 + 2], p[v * 3 + 1]) * 1000.0;
            let c = rot * q + shift + nalgebra::Vector3::new(0.0, 0.0, 1500.0);
            for a in 0..3 {
                take.positions[(f * m + k) * 3 + a] = (c[a] + NOISE_MM * rng.normal()) as f32;
            }
            take.valid[f * m + k] = true;
        }
    }
    // Dropouts: each a random face marker for 5-60 frames, about one frame in eight.
    for _ in 0..FRAMES * (m - 4) / 8 / 30 {
        let (k, start, len) = (rng.below(m - 4), rng.below(FRAMES), 5 + rng.below(55));
        for f in start..(start + len).min(FRAMES) {
            take.valid[f * m + k] = false;
        }
    }
    take.normalize_gaps();
    take
}

struct Error {
    mean: f64,
    p95: f64,
    jitter: f64,
}

/// The solved face against the truth over [`FACE`], every 3rd frame; the jitter is the mean
/// norm of the face's second difference in time over the truth's.
fn dense(rig: &RigFace, built: &RigBuilt, truth: &[f64]) -> Error {
    let n = rig.names.len();
    // The weights as the file plays them at each frame: the reduced keys' curve when there is one.
    let rate = built.clip.rate;
    let weights = |f: usize| match &built.clip.curve {
        Some(c) => {
            let mut w = vec![0.0; n];
            c.eval(f as f64 / rate, &mut w);
            w
        }
        None => built.clip.weights[f * n..(f + 1) * n].iter().map(|&w| w as f64).collect(),
    };
    let solved = |f: usize| pose(rig, &weights(f));
    let real = |f: usize| pose(rig, &truth[f * n..(f + 1) * n]);
    let mut e = Vec::new();
    for f in (0..FRAMES).step_by(3) {
        let (a, b) = (solved(f), real(f));
        e.extend(FACE.map(|v| (0..3).map(|k| (a[v * 3 + k] - b[v * 3 + k]).powi(2)).sum::<f64>().sqrt() * 1000.0));
    }
    e.sort_by(f64::total_cmp);
    let second = |frame: &dyn Fn(usize) -> Vec<f64>| {
        let mut sum = 0.0;
        for f in (1..FRAMES - 1).step_by(15) {
            let (a, b, c) = (frame(f - 1), frame(f), frame(f + 1));
            sum += FACE
                .map(|v| (0..3).map(|k| (a[v * 3 + k] - 2.0 * b[v * 3 + k] + c[v * 3 + k]).powi(2)).sum::<f64>().sqrt())
                .sum::<f64>();
        }
        sum
    };
    Error {
        mean: e.iter().sum::<f64>() / e.len() as f64,
        p95: e[e.len() * 95 / 100],
        jitter: second(&solved) / second(&real),
    }
}

fn ict() -> Option<(orthoblend::gltf::Rig, Layout)> {
    let path = common::shared("data/rigs/ict-facekit-arkit.glb")?;
    let rig = orthoblend::gltf::load_rig(&path, None).unwrap();
    let mut layout = Layout::read(&common::root().join("docs/ict-layout.toml")).unwrap();
    layout.mesh_units = Some(Units::Meters);
    Some((rig, layout))
}

#[test]
fn the_ict_rig_recovers_a_known_performance() {
    let Some((rig, layout)) = ict() else { return };
    let face = &rig.face;
    let truth = performance(face.names.len(), 7);
    let take = capture(face, &layout, &truth, 8);
    let solve = |smooth: bool, keys: Option<RigTolerance>| {
        let opts = RigOptions { name: "ict".into(), smooth, keys, ..Default::default() };
        build_rig(take.clone(), face, &layout, &opts).unwrap()
    };
    let (raw, smooth) = (solve(false, None), solve(true, None));
    let reduced = solve(true, Some(RigTolerance::Millimetres(0.1)));
    let (e, es, er) = (dense(face, &raw, &truth), dense(face, &smooth, &truth), dense(face, &reduced, &truth));
    let keys = reduced.report.keys.as_ref().unwrap();
    eprintln!(
        "ICT rig, actor: unsmoothed {:.3} mm mean, {:.3} p95 (jitter {:.2}x); smoothed {:.3}, {:.3} ({:.2}x); \
         {} keys for {FRAMES} frames within 0.1 mm: {:.3}, {:.3} ({:.2}x); held {:?}; {:.2} solves a frame, {:.3} mm marker residual",
        e.mean,
        e.p95,
        e.jitter,
        es.mean,
        es.p95,
        es.jitter,
        keys.keys,
        er.mean,
        er.p95,
        er.jitter,
        raw.report.held.iter().map(|h| h.name.as_str()).collect::<Vec<_>>(),
        raw.report.iterations_per_frame,
        raw.report.residual.mean_mm
    );
    assert!(e.mean <= 0.3 && e.p95 <= 1.0, "unsmoothed {:.3} mm mean, {:.3} p95", e.mean, e.p95);
    assert!(
        es.mean <= 0.2 && es.p95 <= 0.6 && es.jitter <= 3.0,
        "smoothed {:.3} {:.3} {:.2}",
        es.mean,
        es.p95,
        es.jitter
    );
    // Reduced keys cost the face no more than the tolerance allows the markers.
    assert!(keys.keys * 4 < FRAMES && keys.worst_marker_mm <= 0.1 + 1e-9, "{keys:?}");
    assert!(er.mean <= es.mean + 0.05 && er.p95 <= 0.6, "reduced {:.3} {:.3}", er.mean, er.p95);
    assert!(raw.report.actor_rig, "the rig is the actor's face");
    // The layout has no marker where mouthShrugUpper acts (0.08 mm at most); ICT's eyeLook
    // shapes drag the lids, which the eye markers see (up to 7 mm at LEYE4), so they are solved.
    let held: Vec<&str> = raw.report.held.iter().map(|h| h.name.as_str()).collect();
    assert_eq!(held, ["mouthShrugUpper"], "{:?}", raw.report.visibility);
    let n = face.names.len();
    let j = face.names.iter().position(|x| x == "mouthShrugUpper").unwrap();
    assert!((0..FRAMES).all(|f| raw.clip.weights[f * n + j] == 0.0), "a held shape stays at its default weight");
    for built in [&raw, &smooth] {
        let n = face.names.len();
        for (i, &w) in built.clip.weights.iter().enumerate() {
            assert!((0.0..=1.0).contains(&w), "{} = {w} at frame {}", face.names[i % n], i / n);
        }
    }
}

#[test]
fn another_identitys_rig_follows_through_the_neutral() {
    let Some((rig, layout)) = ict() else { return };
    let Some(other) = common::shared("data/meshes/ict-facekit/identities/identity-seed11.obj") else { return };
    let face = &rig.face;
    let truth = performance(face.names.len(), 9);
    let take = capture(face, &layout, &truth, 10);
    // ICT's model is additive: the same deltas on another identity are its expressions.
    let identity = orthoblend::mesh::obj::read(&other).unwrap().mesh;
    let mut character = face.clone();
    for (v, &w) in rig.welded.iter().enumerate() {
        for a in 0..3 {
            character.mesh.positions[w as usize * 3 + a] = identity.positions[v * 3 + a] * 0.01;
        }
    }
    let opts = RigOptions { name: "ict".into(), neutral: Some(Neutral::At(0.25)), ..Default::default() };
    let built = build_rig(take, &character, &layout, &opts).unwrap();
    let e = dense(&character, &built, &truth);
    eprintln!(
        "ICT identity 11 through the neutral: {:.3} mm mean, {:.3} p95; shape residual {:.2} mm",
        e.mean, e.p95, built.report.shape_residual_mm
    );
    assert!(!built.report.actor_rig, "another identity is not the actor's face");
    assert!(e.mean <= 1.0, "{:.3} mm mean on another face", e.mean);
}
