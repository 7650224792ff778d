//! The character is not the actor: a performance captured on one face and built onto another.
//!
//! The ICT-FaceKit rig's expression deltas give the same expression on every ICT identity
//! (`../shared/README.md`), so a performance played on the generic head (the actor, whose skin the
//! markers sit on) has an exact dense truth on the other identities (the characters):
//! `identity + sum_k w_k delta_k`. The markers are those of `docs/ict-layout.toml`, captured in
//! millimetres with Z up, head motion, noise and gaps; the face error is measured on the written
//! asset's own surface (base + weights x targets) over the ICT face area.

use crate::common;

use orthoblend::asset::Asset;
use orthoblend::build::{Base, BuildOptions, Built};
use orthoblend::layout::{Layout, Neutral};
use orthoblend::mocap::{Take, Units};
use orthoblend::sample::Rng;

/// ICT-FaceKit's narrow face area (vertices 0-6705).
const FACE: std::ops::Range<usize> = 0..6706;
const RATE: f64 = 60.0;
const FRAMES: usize = 720;
/// The actor holds a neutral face for the first second.
const NEUTRAL: f64 = 0.5;

struct Rig {
    names: Vec<String>,
    /// Per shape, `vertices x 3` deltas (cm).
    deltas: Vec<Vec<f32>>,
}

fn rig() -> Option<Rig> {
    let path = common::shared("data/rigs/ict-facekit-arkit.glb")?;
    let posed = orthoblend::gltf::Posed::load(&path, None).unwrap();
    let deltas = posed.targets.iter().map(|t| t.iter().map(|x| x * 100.0).collect()).collect();
    Some(Rig { names: posed.names, deltas })
}

fn ict(name: &str) -> Option<orthoblend::mesh::Mesh> {
    let path = common::shared(&format!("data/meshes/ict-facekit/{name}"))?;
    Some(orthoblend::mesh::obj::read(&path).unwrap().mesh)
}

/// A performance as weights `frames x shapes` in [0, 1]: a neutral first second, then held and
/// blended expressions, speech-like jaw motion and blinks.
fn performance(rig: &Rig, seed: u64) -> Vec<f32> {
    let id = |n: &str| rig.names.iter().position(|x| x == n).unwrap();
    let both = |n: &str, w: f64| vec![(id(&format!("{n}_L")), w), (id(&format!("{n}_R")), w)];
    let expressions: Vec<Vec<(usize, f64)>> = vec![
        [both("mouthSmile", 0.8), both("cheekSquint", 0.4), both("eyeSquint", 0.2)].concat(),
        [both("browInnerUp", 0.8), both("browOuterUp", 0.7), both("eyeWide", 0.5), vec![(id("jawOpen"), 0.4)]].concat(),
        [both("browDown", 0.7), both("mouthFrown", 0.6), both("noseSneer", 0.3)].concat(),
        vec![(id("mouthPucker"), 0.8), (id("mouthFunnel"), 0.3)],
        [vec![(id("jawOpen"), 0.7)], both("mouthLowerDown", 0.3)].concat(),
        [both("noseSneer", 0.7), both("mouthUpperUp", 0.5), both("browDown", 0.3)].concat(),
        [both("mouthPress", 0.6), vec![(id("mouthRollLower"), 0.3), (id("mouthShrugLower"), 0.3)]].concat(),
        vec![(id("jawLeft"), 0.5), (id("mouthLeft"), 0.3)],
        vec![(id("mouthSmile_L"), 0.7), (id("cheekSquint_L"), 0.3), (id("browOuterUp_R"), 0.4)],
        [both("mouthStretch", 0.5), both("mouthDimple", 0.4), vec![(id("jawOpen"), 0.2)]].concat(),
    ];
    let n = rig.names.len();
    let mut rng = Rng::new(seed);
    let mut w = vec![0.0f32; FRAMES * n];
    // Expression segments: each blends in over 0.25 s from the previous one.
    let mut t = 1.0;
    let mut previous = vec![0.0f64; n];
    while t < FRAMES as f64 / RATE {
        let length = rng.range(0.6, 1.4);
        let (e, k) = (&expressions[rng.below(expressions.len())], rng.range(0.4, 1.0));
        let mut target = vec![0.0f64; n];
        e.iter().for_each(|&(s, x)| target[s] = x * k);
        for f in (t * RATE) as usize..(((t + length) * RATE) as usize).min(FRAMES) {
            let b = ((f as f64 / RATE - t) / 0.25).clamp(0.0, 1.0);
            let b = b * b * (3.0 - 2.0 * b);
            for s in 0..n {
                w[f * n + s] = (previous[s] * (1.0 - b) + target[s] * b) as f32;
            }
        }
        previous = target;
        t += length;
    }
    // Speech: jaw cycles at about 4 Hz with a slow envelope; blinks every 2.5-4 s.
    let (jaw, blink) = (id("jawOpen"), [id("eyeBlink_L"), id("eyeBlink_R")]);
    let mut next_blink = 1.8;
    for f in RATE as usize..FRAMES {
        let t = f as f64 / RATE;
        let envelope = (0.5 + 0.5 * (t * 0.9).sin()).powi(2);
        w[f * n + jaw] += (0.18 * envelope * (0.5 + 0.5 * (t * 25.0).sin())) as f32;
        if t >= next_blink {
            let phase = (t - next_blink) / 0.15;
            let b = if phase < 1.0 { (phase * std::f64::consts::PI).sin() } else { 0.0 };
            blink.iter().for_each(|&s| w[f * n + s] = w[f * n + s].max(b as f32));
            if phase >= 1.0 {
                next_blink = t + rng.range(2.5, 4.0);
            }
        }
    }
    w.iter_mut().for_each(|x| *x = x.clamp(0.0, 1.0));
    w
}

/// The face at frame `f` (cm): `face + sum_k w_k delta_k`, at `vertices`.
fn posed(face: &[f32], rig: &Rig, w: &[f32], vertices: impl Iterator<Item = usize>) -> Vec<[f64; 3]> {
    vertices
        .map(|v| {
            std::array::from_fn(|a| {
                let i = v * 3 + a;
                face[i] as f64 + rig.deltas.iter().zip(w).map(|(d, &x)| d[i] as f64 * x as f64).sum::<f64>()
            })
        })
        .collect()
}

/// The capture of the performance on the generic head (the actor): the layout's face markers
/// on their vertices and four rigid head markers, in millimetres with Z up, with head motion,
/// 0.15 mm noise and a few gaps.
fn capture(actor: &[f32], rig: &Rig, layout: &Layout, weights: &[f32], seed: u64) -> Take {
    capture_off_the_skin(actor, rig, layout, weights, seed, None)
}

/// [`capture`] with every face marker `lift` cm off the skin along its vertex's neutral normal
/// (`(normals, lift)`), as real markers sit.
fn capture_off_the_skin(
    actor: &[f32],
    rig: &Rig,
    layout: &Layout,
    weights: &[f32],
    seed: u64,
    lift: Option<(&[f32], f64)>,
) -> Take {
    let face: Vec<(String, usize)> =
        layout.modelled_markers().iter().map(|m| (m.to_string(), layout.bind[*m])).collect();
    let head = [[0.0, 14.0, -6.0], [7.0, 9.0, -9.0], [-7.0, 9.0, -9.0], [0.0, 11.0, -14.0]];
    let mut labels: Vec<String> = face.iter().map(|m| m.0.clone()).collect();
    labels.extend(layout.stabilize.iter().cloned());
    let mut take = Take::empty(labels, RATE, Units::Millimeters, FRAMES);
    let m = take.markers();
    let n = rig.names.len();
    let mut rng = Rng::new(seed);
    let to_mocap = orthoblend::sample::MESH_TO_MOCAP;
    for f in 0..FRAMES {
        let t = f as f64 / RATE;
        let mut points = posed(actor, rig, &weights[f * n..(f + 1) * n], face.iter().map(|x| x.1));
        if let Some((normals, h)) = lift {
            for (p, (_, v)) in points.iter_mut().zip(&face) {
                (0..3).for_each(|a| p[a] += h * normals[v * 3 + a] as f64);
            }
        }
        let (yaw, pitch) = (0.12 * (t * 0.7).sin(), 0.06 * (t * 1.1).sin());
        let r = nalgebra::Rotation3::from_euler_angles(pitch, yaw, 0.0);
        let shift = nalgebra::Vector3::new(8.0 * (t * 0.4).sin(), 5.0 * (t * 0.6).cos(), 3.0 * (t * 0.9).sin());
        for (i, p) in points.iter().chain(&head).enumerate() {
            let q = r * nalgebra::Vector3::from(*p);
            let c = to_mocap.point([q.x, q.y, q.z]);
            for a in 0..3 {
                take.positions[(f * m + i) * 3 + a] = (c[a] + shift[a] + 0.15 * rng.normal()) as f32;
            }
        }
    }
    take.valid.fill(true);
    // Occlusions: short gaps that do not repeat, a few per marker.
    for i in 0..face.len() {
        for _ in 0..3 {
            let (start, length) = (rng.below(FRAMES - 40) + 60, 5 + rng.below(25));
            for f in start..(start + length).min(FRAMES) {
                take.valid[f * m + i] = false;
            }
        }
    }
    take
}

/// Mean and 95th percentile (mm) of the asset's face against the character's truth, every 4th
/// frame over the face area.
fn dense_error(asset: &Asset, character: &[f32], rig: &Rig, weights: &[f32]) -> (f64, f64) {
    let vertices = character.len() / 3;
    let mut base = vec![[0.0f64; 3]; vertices];
    for p in &asset.primitives {
        for (i, &v) in p.obj_vertex.iter().enumerate() {
            base[v as usize] = std::array::from_fn(|a| p.positions[i * 3 + a] as f64);
        }
    }
    let (n, targets) = (rig.names.len(), asset.names.len());
    let w = asset.sigma_weights(0);
    assert!(asset.model.unit_ranges.is_none(), "evaluated in sigmas");
    let mut errors = Vec::new();
    for f in (0..FRAMES).step_by(4) {
        let truth = posed(character, rig, &weights[f * n..(f + 1) * n], FACE);
        for (v, t) in FACE.zip(&truth) {
            let mut p = base[v];
            for j in 0..targets {
                let x = w.values[f * targets + j] as f64;
                (0..3).for_each(|a| p[a] += x * asset.target_positions[j][v * 3 + a] as f64);
            }
            errors.push((0..3).map(|a| (p[a] * 1000.0 - t[a] * 10.0).powi(2)).sum::<f64>().sqrt());
        }
    }
    errors.sort_by(f64::total_cmp);
    (errors.iter().sum::<f64>() / errors.len() as f64, errors[errors.len() * 95 / 100])
}

fn build(
    take: &Take,
    mesh: &orthoblend::mesh::Mesh,
    layout: &Layout,
    neutral: Option<f64>,
    base: Option<Base>,
) -> Built {
    let opts = BuildOptions {
        weights: orthoblend::build::WeightRange::Sigma,
        remove_head_motion: true,
        neutral: neutral.map(Neutral::At),
        base,
        ..Default::default()
    };
    orthoblend::build::build(take.clone(), mesh, layout, &opts).unwrap()
}

/// The performance, its capture, and the three ICT faces: the actor and two characters.
struct Scene {
    rig: Rig,
    weights: Vec<f32>,
    take: Take,
    layout: Layout,
    faces: Vec<(&'static str, orthoblend::mesh::Mesh)>,
}

fn scene() -> Option<Scene> {
    let rig = rig()?;
    let mut faces = Vec::new();
    for (name, file) in [
        ("actor", "generic_neutral_mesh.obj"),
        ("seed11", "identities/identity-seed11.obj"),
        ("seed12", "identities/identity-seed12.obj"),
    ] {
        faces.push((name, ict(file)?));
    }
    let mut layout = Layout::read(&common::root().join("docs/ict-layout.toml")).unwrap();
    // The neutral is the test's to give (the example layout names the sample take's).
    layout.transfer.neutral = None;
    let weights = performance(&rig, 7);
    let take = capture(&faces[0].1.positions, &rig, &layout, &weights, 8);
    Some(Scene { rig, weights, take, layout, faces })
}

#[test]
fn a_performance_transfers_onto_another_face_with_a_neutral() {
    let Some(s) = scene() else { return };
    for (name, mesh) in &s.faces {
        let actor = *name == "actor";
        // Without a neutral: the actor's mesh is corrected to the mean marker shape, any other is
        // kept as it is (and the build says to name a neutral).
        let plain = build(&s.take, mesh, &s.layout, None, None);
        let (plain_mean, _) = dense_error(&plain.asset, &mesh.positions, &s.rig, &s.weights);
        let t = &plain.report.transfer;
        assert_eq!(t.actor_mesh, actor, "{name}: shape residual {:.2} mm", t.shape_residual_mm);
        assert_eq!(t.base, if actor { Base::MeanMarkers } else { Base::Mesh }, "{name}");
        assert_eq!(plain.report.warnings.iter().any(|w| w.contains("--neutral")), !actor, "{name}");
        // With the neutral: the character keeps its own face and takes the actor's motion.
        let built = build(&s.take, mesh, &s.layout, Some(NEUTRAL), None);
        let (mean, p95) = dense_error(&built.asset, &mesh.positions, &s.rig, &s.weights);
        let t = &built.report.transfer;
        assert_eq!(t.neutral.as_ref().map(|n| n.frames), Some([30, 30]));
        assert_eq!(t.base, if actor { Base::MeanMarkers } else { Base::Neutral }, "{name}");
        // The other base, for the figures: the actor's shape pressed into the character, or the
        // actor's own mesh without its mean-expression correction.
        let other =
            build(&s.take, mesh, &s.layout, Some(NEUTRAL), Some(if actor { Base::Neutral } else { Base::MeanMarkers }));
        let (other_mean, other_p95) = dense_error(&other.asset, &mesh.positions, &s.rig, &s.weights);
        println!(
            "{name}: shape residual {:.2} mm at the neutral ({:.2} mm of the mean shape); dense error without a \
             neutral {plain_mean:.3} mm mean; with it {mean:.3} mm mean, {p95:.3} mm p95 (base {:?}); the other \
             base {other_mean:.3} mm mean, {other_p95:.3} mm p95",
            t.shape_residual_mm, plain.report.transfer.shape_residual_mm, t.base
        );
        if actor {
            assert!(mean <= 1.45 && mean <= other_mean, "{name}: {mean} mm ({other_mean} with the other base)");
        } else {
            assert!(mean <= 1.7 && p95 <= 5.0, "{name}: {mean} mm mean, {p95} mm p95");
            assert!(mean < 0.5 * other_mean && mean < plain_mean, "{name}: the neutral must help");
        }
    }
}

#[test]
fn per_region_scale_against_the_similarity_on_faces_of_other_proportions() {
    let Some(s) = scene() else { return };
    let mut region = s.layout.clone();
    region.transfer.scale = orthoblend::layout::TransferScale::Region;
    for (name, mesh) in &s.faces[1..] {
        let a = build(&s.take, mesh, &s.layout, Some(NEUTRAL), None);
        let b = build(&s.take, mesh, &region, Some(NEUTRAL), None);
        let (ea, pa) = dense_error(&a.asset, &mesh.positions, &s.rig, &s.weights);
        let (eb, pb) = dense_error(&b.asset, &mesh.positions, &s.rig, &s.weights);
        let scales: Vec<String> = b.report.transfer.region_scales.iter().map(|(r, x)| format!("{r} {x:.3}")).collect();
        println!(
            "{name}: similarity scale {ea:.3} mm mean, {pa:.3} p95; per-region scale {eb:.3} mm mean, {pb:.3} p95 ({})",
            scales.join(", ")
        );
        assert!(b.report.transfer.region_scales.iter().all(|(_, x)| (0.5..2.0).contains(x)));
        assert!(ea <= 1.7 && eb <= 1.7, "{name}: both transfers stay on the character");
    }
}

/// How far each placed marker's vertex is from the vertex it really sits on (mm; `truth` binds
/// every marker).
fn placement_errors(built: &Built, mesh: &orthoblend::mesh::Mesh, truth: &Layout) -> Vec<f64> {
    let placed = built.report.markers.iter().filter(|m| !m.bound);
    placed
        .map(|m| {
            let (p, q) = (mesh.position(m.vertex as usize), mesh.position(truth.bind[&m.label]));
            10.0 * (0..3).map(|a| (p[a] - q[a]).powi(2) as f64).sum::<f64>().sqrt()
        })
        .collect()
}

/// The layout with only `count` of its face markers bound, spread over the face as a user would
/// click landmarks: farthest-point picks on the actor's mesh, from the first marker.
pub fn landmarks(layout: &Layout, actor: &orthoblend::mesh::Mesh, count: usize) -> Layout {
    let labels: Vec<&str> = layout.modelled_markers();
    let at = |l: &str| actor.position(layout.bind[l]).map(f64::from);
    let distance = |a: [f64; 3], b: [f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    let mut chosen = vec![labels[0]];
    while chosen.len() < count {
        let far = labels
            .iter()
            .max_by(|a, b| {
                let d = |l: &str| chosen.iter().map(|c| distance(at(c), at(l))).fold(f64::INFINITY, f64::min);
                d(a).total_cmp(&d(b))
            })
            .copied();
        chosen.extend(far);
    }
    let mut out = layout.clone();
    out.bind.retain(|l, _| chosen.contains(&l.as_str()));
    out
}

#[test]
fn eight_landmarks_place_the_other_markers_by_registration() {
    let Some(s) = scene() else { return };
    let few = landmarks(&s.layout, &s.faces[0].1, 8);
    assert_eq!(few.bind.len(), 8);
    for (name, mesh) in &s.faces {
        let all = build(&s.take, mesh, &s.layout, Some(NEUTRAL), None);
        let started = std::time::Instant::now();
        let placed = build(&s.take, mesh, &few, Some(NEUTRAL), None);
        let seconds = started.elapsed().as_secs_f64();
        let (ea, pa) = dense_error(&all.asset, &mesh.positions, &s.rig, &s.weights);
        let (el, pl) = dense_error(&placed.asset, &mesh.positions, &s.rig, &s.weights);
        let off = placement_errors(&placed, mesh, &s.layout);
        let last_move = placed.report.markers.iter().filter_map(|m| m.placed).map(|p| p.last_move).fold(0.0, f64::max);
        println!(
            "{name}: all bound {ea:.3} mm mean, {pa:.3} p95; 8 landmarks {el:.3} mm mean, {pl:.3} p95 (bound {:.2}x); \
             placed markers {:.2} mm from their true vertices on average, {:.2} at most; last move {:.4} cm; build {seconds:.2} s",
            el / ea,
            off.iter().sum::<f64>() / off.len() as f64,
            off.iter().copied().fold(0.0, f64::max),
            last_move
        );
        assert_eq!(placed.report.markers.iter().filter(|m| m.placed.is_some()).count(), 82);
        assert!(el <= 1.25 * ea + 0.1, "{name}: {el} mm with 8 landmarks against {ea} mm all bound");
    }
}

#[test]
fn markers_off_the_skin_are_bound_by_their_offset() {
    let Some(s) = scene() else { return };
    let actor = &s.faces[0].1;
    let normals = orthoblend::mesh::vertex_normals(&actor.positions, &actor.triangles());
    // Markers 4 mm off the skin, as on a real actor.
    let take = capture_off_the_skin(&actor.positions, &s.rig, &s.layout, &s.weights, 8, Some((&normals, 0.4)));
    let mut told = s.layout.clone();
    told.offsets.default = 4.0;
    let few = landmarks(&told, actor, 8);
    for (name, mesh) in &s.faces[..2] {
        let plain = build(&take, mesh, &s.layout, Some(NEUTRAL), None);
        let lifted = build(&take, mesh, &told, Some(NEUTRAL), None);
        let placed = build(&take, mesh, &few, Some(NEUTRAL), None);
        let (ep, _) = dense_error(&plain.asset, &mesh.positions, &s.rig, &s.weights);
        let (el, _) = dense_error(&lifted.asset, &mesh.positions, &s.rig, &s.weights);
        let (ef, _) = dense_error(&placed.asset, &mesh.positions, &s.rig, &s.weights);
        let (rp, rl) = (plain.report.transfer.shape_residual_mm, lifted.report.transfer.shape_residual_mm);
        println!(
            "{name}, markers 4 mm off the skin: without [offset] residual {rp:.2} mm, dense {ep:.3} mm; with it \
             residual {rl:.2} mm, dense {el:.3} mm; 8 landmarks with it {ef:.3} mm"
        );
        // Told the offset, the actor's head is recognised again and the face lands as well as with
        // markers on the skin.
        if *name == "actor" {
            assert!(rl < 0.5 && rl < 0.5 * rp, "{rl} mm against {rp} mm");
            assert!(lifted.report.transfer.actor_mesh);
        }
        let off = placement_errors(&placed, mesh, &s.layout);
        println!(
            "  placed vertices {:.2} mm off on average, {:.2} at most",
            off.iter().sum::<f64>() / off.len() as f64,
            off.iter().copied().fold(0.0, f64::max)
        );
        assert!(el < ep + 0.02, "{name}: the offset must not hurt ({el} against {ep})");
        // Measured 1.35x on the actor's head: one marker near the lips is placed 5.6 mm off
        // (docs/method.md); on the skin the same landmarks come within 1.00x.
        assert!(el <= 1.7 && ef <= 1.4 * el + 0.1, "{name}: {el} mm, {ef} mm with 8 landmarks");
        assert!(lifted
            .report
            .markers
            .iter()
            .all(|m| (m.lift.iter().map(|x| x * x).sum::<f64>().sqrt() - 0.4).abs() < 1e-6));
    }
}

/// Mean and 95th percentile (mm) of the asset's face against `truth` (the sample's format),
/// every 6th frame over the vertices the truth moves.
fn sample_error(asset: &Asset, truth: &orthoblend::sample::Truth) -> (f64, f64) {
    let n = truth.vertices();
    let mut base = vec![[0.0f64; 3]; n];
    for p in &asset.primitives {
        for (i, &v) in p.obj_vertex.iter().enumerate() {
            base[v as usize] = std::array::from_fn(|a| p.positions[i * 3 + a] as f64);
        }
    }
    let mut moving = vec![false; n];
    truth.actions.iter().flat_map(|a| &a.vertices).for_each(|&v| moving[v as usize] = true);
    truth.jaw_vertices.iter().for_each(|&v| moving[v as usize] = true);
    let w = asset.sigma_weights(0);
    let targets = asset.names.len();
    let mut errors = Vec::new();
    for f in (0..truth.frames).step_by(6) {
        let t = truth.frame(f);
        for v in (0..n).filter(|&v| moving[v]) {
            let mut p = base[v];
            for j in 0..targets {
                let x = w.values[f * targets + j] as f64;
                (0..3).for_each(|a| p[a] += x * asset.target_positions[j][v * 3 + a] as f64);
            }
            errors.push((0..3).map(|a| (p[a] * 1000.0 - t[v * 3 + a] as f64 * 10.0).powi(2)).sum::<f64>().sqrt());
        }
    }
    errors.sort_by(f64::total_cmp);
    (errors.iter().sum::<f64>() / errors.len() as f64, errors[errors.len() * 95 / 100])
}

#[test]
fn the_samples_character_takes_the_take_with_a_neutral_all_bound_and_from_landmarks() {
    let s = orthoblend::sample::generate(1).unwrap();
    let dir = common::root().join("samples");
    let read = |name: &str| orthoblend::mesh::obj::read(&dir.join(name)).unwrap().mesh;
    let (actor, character) = (read("face.obj"), read(orthoblend::sample::CHARACTER_OBJ));
    let few = landmarks(&s.layout, &actor, 8);
    let mut region = s.layout.clone();
    region.transfer.scale = orthoblend::layout::TransferScale::Region;
    // The take starts at rest: its first frame is the neutral.
    let neutral = Some(0.0);
    for (name, mesh, truth) in [("actor", &actor, &s.truth), ("character", &character, &s.character_truth)] {
        let plain = build(&s.take, mesh, &s.layout, None, None);
        let all = build(&s.take, mesh, &s.layout, neutral, None);
        let placed = build(&s.take, mesh, &few, neutral, None);
        let scaled = build(&s.take, mesh, &region, neutral, None);
        let e = |b: &Built| sample_error(&b.asset, truth);
        let ((ep, _), (ea, pa), (el, _), (er, _)) = (e(&plain), e(&all), e(&placed), e(&scaled));
        let t = &all.report.transfer;
        println!(
            "sample {name}: residual {:.2} mm at the neutral ({:.2} without); dense error without a neutral \
             {ep:.3} mm, with it {ea:.3} mm mean {pa:.3} p95 (base {:?}), 8 landmarks {el:.3}, per-region scale \
             {er:.3}",
            t.shape_residual_mm, plain.report.transfer.shape_residual_mm, t.base
        );
        assert_eq!(t.actor_mesh, name == "actor", "{name}: {} mm", t.shape_residual_mm);
        assert!(ea <= 1.7 && pa <= 5.0, "{name}: {ea} mm mean, {pa} mm p95");
        assert!(el <= 1.25 * ea + 0.1, "{name}: {el} mm from 8 landmarks against {ea} mm");
        if name == "character" {
            assert!(ea < ep, "{name}: the neutral must help ({ea} against {ep})");
        }
    }
}
