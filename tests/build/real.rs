//! Real performances: the actor's own ARKit weights from `../shared/data/performances/`
//! (Live Link Face takes, one actor) played on the ICT-FaceKit rig as marker captures with the
//! layout of `docs/ict-layout.toml`, noise, gaps that do not repeat and a swaying head. Unlike
//! the synthetic performances, the quietest frame still carries expression and the curves carry
//! the tracker's jitter. The dense truth is the rig posed with the same weights, on the actor's
//! head and, through ICT's additive identities, on the other faces.

use orthoblend::asset::Asset;
use orthoblend::build::{BuildOptions, Built, RigBuilt, RigOptions};
use orthoblend::layout::{Layout, Neutral};
use orthoblend::mesh::Mesh;
use orthoblend::mocap::Units;
use orthoblend::sample::{PlayOptions, Played};
use orthoblend::weights::WeightTake;

use crate::common;

/// ICT-FaceKit's narrow face area (vertices 0-6705).
const FACE: std::ops::Range<usize> = 0..6706;

/// One shared take played on the ICT rig.
pub struct Performance {
    pub rig: orthoblend::gltf::Rig,
    pub layout: Layout,
    pub weights: WeightTake,
    pub played: Played,
}

impl Performance {
    /// The quietest frame's time (s): where a user would put `--neutral`.
    pub fn quietest(&self) -> f64 {
        self.weights.quietest().unwrap() as f64 / self.weights.rate
    }

    /// The truth at frame `f` on `face` (the rest face in the OBJ's numbering, `unit` per metre),
    /// at the face area's vertices.
    fn truth(&self, face: &[f32], unit: f64, f: usize) -> Vec<[f64; 3]> {
        let n = self.rig.face.names.len();
        let w = &self.played.weights[f * n..(f + 1) * n];
        FACE.map(|v| {
            let welded = self.rig.welded[v] as usize;
            std::array::from_fn(|a| {
                let d: f64 =
                    self.rig.face.deltas.iter().zip(w).map(|(d, &x)| x as f64 * d[welded * 3 + a] as f64).sum();
                face[v * 3 + a] as f64 + d * unit
            })
        })
        .collect()
    }

    /// Frames the error is measured at: every `step`th frame the tracker saw.
    fn frames(&self, step: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.weights.frames()).step_by(step).filter(|&f| self.weights.seen[f])
    }
}

/// `file` of the shared Live Link Face takes on the ICT rig.
pub fn performance(file: &str, seed: u64) -> Option<Performance> {
    let mut layout = Layout::read(&common::root().join("docs/ict-layout.toml")).unwrap();
    layout.transfer.neutral = None;
    performance_with(file, seed, layout)
}

/// `file` played on the ICT rig with the markers of `layout`.
pub fn performance_with(file: &str, seed: u64, layout: Layout) -> Option<Performance> {
    let rig_path = common::shared("data/rigs/ict-facekit-arkit.glb")?;
    let take_path = common::shared(&format!("data/performances/live-link-face/{file}"))?;
    let rig = orthoblend::gltf::load_rig(&rig_path, None).unwrap();
    let (weights, _) = orthoblend::weights::live_link::read(&take_path, None).unwrap();
    let opts = PlayOptions { seed, ..Default::default() };
    let played = orthoblend::sample::play(&weights, &rig.face, &layout, &opts).unwrap();
    Some(Performance { rig, layout, weights, played })
}

/// An ICT face as an OBJ mesh (cm).
pub fn ict(name: &str) -> Option<Mesh> {
    let path = common::shared(&format!("data/meshes/ict-facekit/{name}"))?;
    Some(orthoblend::mesh::obj::read(&path).unwrap().mesh)
}

/// Mean and 95th percentile (mm) of an orthoblend asset's face against the truth on `mesh`.
pub fn asset_error(p: &Performance, asset: &Asset, mesh: &Mesh) -> (f64, f64) {
    assert!(asset.model.unit_ranges.is_none(), "evaluated in sigmas");
    clip_error(p, asset, &asset.sigma_weights(0), mesh)
}

/// [`asset_error`] of the asset's face and targets moved by `w` (sigmas, the asset's order).
pub fn clip_error(p: &Performance, asset: &Asset, w: &orthoblend::model::Weights, mesh: &Mesh) -> (f64, f64) {
    let mut base = vec![[0.0f64; 3]; mesh.positions.len() / 3];
    for prim in &asset.primitives {
        for (i, &v) in prim.obj_vertex.iter().enumerate() {
            base[v as usize] = std::array::from_fn(|a| prim.positions[i * 3 + a] as f64);
        }
    }
    let targets = asset.names.len();
    let mut errors = Vec::new();
    for f in p.frames(4) {
        for (v, t) in FACE.zip(p.truth(&mesh.positions, 100.0, f)) {
            let mut q = base[v];
            for j in 0..targets {
                let x = w.values[f * targets + j] as f64;
                (0..3).for_each(|a| q[a] += x * asset.target_positions[j][v * 3 + a] as f64);
            }
            errors.push((0..3).map(|a| (q[a] * 1000.0 - t[a] * 10.0).powi(2)).sum::<f64>().sqrt());
        }
    }
    summary(errors)
}

fn summary(mut errors: Vec<f64>) -> (f64, f64) {
    errors.sort_by(f64::total_cmp);
    (errors.iter().sum::<f64>() / errors.len() as f64, errors[errors.len() * 95 / 100])
}

/// A rig solve against the truth: mean and p95 (mm), and the face's jitter (the mean norm of
/// its second difference over frames) over the true face's.
pub fn rig_error(p: &Performance, face: &orthoblend::rig::RigFace, built: &RigBuilt) -> (f64, f64, f64) {
    let n = face.names.len();
    let rate = built.clip.rate;
    let solved = |f: usize| -> Vec<f64> {
        match &built.clip.curve {
            Some(c) => {
                let mut w = vec![0.0; n];
                c.eval(f as f64 / rate, &mut w);
                w
            }
            None => built.clip.weights[f * n..(f + 1) * n].iter().map(|&w| w as f64).collect(),
        }
    };
    let posed = |w: &[f64]| -> Vec<[f64; 3]> {
        FACE.map(|v| {
            std::array::from_fn(|a| {
                let d: f64 = face.deltas.iter().zip(w).map(|(d, &x)| x * d[v * 3 + a] as f64).sum();
                face.mesh.positions[v * 3 + a] as f64 + d
            })
        })
        .collect()
    };
    let truth = |f: usize| -> Vec<f64> { p.played.weights[f * n..(f + 1) * n].iter().map(|&w| w as f64).collect() };
    let mut errors = Vec::new();
    for f in p.frames(4) {
        let (a, b) = (posed(&solved(f)), posed(&truth(f)));
        errors
            .extend(a.iter().zip(&b).map(|(a, b)| 1000.0 * (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()));
    }
    let second = |frame: &dyn Fn(usize) -> Vec<f64>| {
        let mut sum = 0.0;
        for f in (1..p.weights.frames() - 1).step_by(5).filter(|&f| (f - 1..=f + 1).all(|g| p.weights.seen[g])) {
            let (a, b, c) = (posed(&frame(f - 1)), posed(&frame(f)), posed(&frame(f + 1)));
            sum += (0..a.len())
                .map(|v| (0..3).map(|k| (a[v][k] - 2.0 * b[v][k] + c[v][k]).powi(2)).sum::<f64>().sqrt())
                .sum::<f64>();
        }
        sum
    };
    let (mean, p95) = summary(errors);
    (mean, p95, second(&solved) / second(&truth))
}

/// An orthoblend build of the performance on `mesh` in sigmas, with head motion removed.
pub fn build(p: &Performance, mesh: &Mesh, layout: &Layout, neutral: Option<f64>) -> Built {
    let opts = BuildOptions {
        weights: orthoblend::build::WeightRange::Sigma,
        remove_head_motion: true,
        neutral: neutral.map(Neutral::At),
        ..Default::default()
    };
    orthoblend::build::build(p.played.take.clone(), mesh, layout, &opts).unwrap()
}

/// The rig posed as `identity` (an ICT OBJ in cm), as a character's rig.
pub fn character_rig(p: &Performance, identity: &Mesh) -> orthoblend::rig::RigFace {
    let mut character = p.rig.face.clone();
    for (v, &w) in p.rig.welded.iter().enumerate() {
        for a in 0..3 {
            character.mesh.positions[w as usize * 3 + a] = identity.positions[v * 3 + a] * 0.01;
        }
    }
    character
}

#[test]
fn a_real_performance_on_the_actors_head_and_another_face() {
    let Some(p) = performance("facial.csv", 3) else { return };
    let Some(actor) = ict("generic_neutral_mesh.obj") else { return };
    let Some(other) = ict("identities/identity-seed11.obj") else { return };
    let mut layout = p.layout.clone();
    layout.mesh_units = Some(Units::Centimeters);
    let neutral = p.quietest();
    for (name, mesh) in [("actor", &actor), ("seed11", &other)] {
        let plain = build(&p, mesh, &layout, None);
        let with = build(&p, mesh, &layout, Some(neutral));
        let (e0, p0) = asset_error(&p, &plain.asset, mesh);
        let (e1, p1) = asset_error(&p, &with.asset, mesh);
        println!(
            "real, {name}: without --neutral {e0:.3} mm mean, {p0:.3} p95 (actor {}); with --neutral {neutral:.3} s \
             {e1:.3} mm mean, {p1:.3} p95 (actor {}, shape residual {:.2} mm, base {:?})",
            plain.report.transfer.actor_mesh,
            with.report.transfer.actor_mesh,
            with.report.transfer.shape_residual_mm,
            with.report.transfer.base
        );
        assert!(e1 <= 1.40 && p1 <= 4.2, "{name}: {e1:.3} mm mean, {p1:.3} p95 with --neutral");
        if name == "actor" {
            assert!(plain.report.transfer.actor_mesh && with.report.transfer.actor_mesh, "the actor's own head");
            assert!(e1 <= e0 + 0.05, "--neutral on the actor's head: {e1:.3} mm against {e0:.3} without");
            let few = crate::transfer::landmarks(&layout, mesh, 8);
            let placed = build(&p, mesh, &few, None);
            let (el, pl) = asset_error(&p, &placed.asset, mesh);
            let from = placed.report.transfer.placed_from.expect("placed from the take's nearest frame to the mesh");
            println!(
                "real, actor, 8 landmarks and no neutral: {el:.3} mm mean, {pl:.3} p95 ({:.2}x all bound), placed \
                 from {:.2} s ({:.2} mm)",
                el / e0,
                from.time,
                from.residual_mm
            );
            assert!(placed.report.transfer.actor_mesh, "the actor's head from 8 landmarks");
            assert!(el <= 1.25 * e0 + 0.1, "8 landmarks: {el:.3} mm against {e0:.3} all bound");
        } else {
            assert!(!with.report.transfer.actor_mesh, "another face is not the actor's");
        }
    }
}

#[test]
fn a_real_performance_on_the_ict_rig() {
    let Some(p) = performance("facial.csv", 5) else { return };
    let Some(other) = ict("identities/identity-seed11.obj") else { return };
    let mut layout = p.layout.clone();
    layout.mesh_units = Some(Units::Meters);
    let face = &p.rig.face;
    let solve = |face: &orthoblend::rig::RigFace, smooth: bool, neutral: Option<f64>| {
        let opts = RigOptions { name: "real".into(), smooth, neutral: neutral.map(Neutral::At), ..Default::default() };
        orthoblend::build::build_rig(p.played.take.clone(), face, &layout, &opts).unwrap()
    };
    let (raw, smooth) = (solve(face, false, None), solve(face, true, None));
    let (e, p95, j) = rig_error(&p, face, &raw);
    let (es, ps, js) = rig_error(&p, face, &smooth);
    let character = character_rig(&p, &other);
    let through = solve(&character, false, Some(p.quietest()));
    let (ec, pc, _) = rig_error(&p, &character, &through);
    println!(
        "real, ICT rig: actor unsmoothed {e:.3} mm mean, {p95:.3} p95, jitter {j:.2}x; smoothed {es:.3}, {ps:.3}, \
         {js:.2}x; identity 11 through the neutral {ec:.3} mm mean, {pc:.3} p95"
    );
    assert!(raw.report.actor_rig && raw.report.shape_residual_mm < 0.2, "{} mm", raw.report.shape_residual_mm);
    assert!(!through.report.actor_rig, "identity 11's rig is not the actor's face");
    assert!(es <= 0.15 && ps <= 0.5 && js <= 2.0, "smoothed: {es:.3} mm mean, {ps:.3} p95, jitter {js:.2}x");
    assert!(es < e && js < j, "smoothing brings the face closer and calmer");
    assert!(ec <= 0.85, "identity 11 through the neutral: {ec:.3} mm");
    // Eight landmarks are too few for the rig's shapes to tell a face from an expression: the
    // plain fit decides, and identity 11's rig is still not the actor's.
    let few = crate::transfer::landmarks(&layout, &character.mesh, 8);
    let opts = RigOptions { name: "real".into(), ..Default::default() };
    let placed = orthoblend::build::build_rig(p.played.take.clone(), &character, &few, &opts).unwrap();
    assert!(!placed.report.actor_rig, "8 landmarks on identity 11: {} mm", placed.report.shape_residual_mm);
}

/// The other three performances, the actor's rig with `--smooth`: `S07-001` and `S88-001` hold
/// the line; `apfel` does not yet (0.163 mm, 0.540 p95; docs/rig.md, "Smoothing") and is kept
/// from getting worse.
#[test]
fn the_actors_rig_smoothed_on_every_performance() {
    for (file, mean, p95) in [("S07-001.csv", 0.15, 0.5), ("S88-001.csv", 0.15, 0.5), ("apfel.csv", 0.17, 0.56)] {
        let Some(p) = performance(file, 5) else { return };
        let mut layout = p.layout.clone();
        layout.mesh_units = Some(Units::Meters);
        let opts = RigOptions { name: "real".into(), smooth: true, ..Default::default() };
        let built = orthoblend::build::build_rig(p.played.take.clone(), &p.rig.face, &layout, &opts).unwrap();
        let (e, e95, jitter) = rig_error(&p, &p.rig.face, &built);
        let sm = built.report.smoothing.as_ref().unwrap();
        println!(
            "real, {file}, the actor's rig smoothed: {e:.3} mm mean, {e95:.3} p95, jitter {jitter:.2}x; markers' \
             noise {:.3} mm, {:.0}% left",
            sm.marker_noise_mm,
            100.0 * sm.noise_left
        );
        assert!(e <= mean && e95 <= p95 && jitter <= 2.0, "{file}: {e:.3} mm mean, {e95:.3} p95, jitter {jitter:.2}x");
        // The sample's markers carry 0.15 mm of noise; the residual also holds the rig's misfit.
        assert!((0.14..0.2).contains(&sm.marker_noise_mm), "{file}: noise {:.3} mm", sm.marker_noise_mm);
        assert!((0.3..0.8).contains(&sm.noise_left), "{file}: {:.2} of the noise left", sm.noise_left);
    }
}

#[test]
fn the_shared_live_link_takes_read_with_their_lost_frames() {
    let lost = [
        ("S07-001.csv", 0),
        ("S88-001.csv", 277),
        ("alex_rom_3.csv", 0),
        ("alex_rom_4.csv", 0),
        ("apfel.csv", 35),
        ("facial.csv", 0),
    ];
    for (file, rows_lost) in lost {
        let Some(path) = common::shared(&format!("data/performances/live-link-face/{file}")) else { return };
        let (take, warnings) = orthoblend::weights::live_link::read(&path, None).unwrap();
        assert_eq!(take.names.len(), 52, "{file}: the 52 ARKit shapes");
        assert_eq!((take.rate, take.timecode_rate), (30.0, Some(60.0)), "{file}");
        assert!(
            take.lost() >= rows_lost,
            "{file}: {} frames lost, the file has {rows_lost} rows without a face",
            take.lost()
        );
        let f = take.quietest().unwrap();
        let sum: f32 = take.frame(f).iter().sum();
        assert!(
            take.seen[f] && (1.0..5.0).contains(&sum),
            "{file}: the quietest frame still carries expression ({sum})"
        );
        // ARKit's eye-look weights pass 1 a little (to 1.08 in these takes); they are kept as read.
        assert!(take.weights.iter().filter(|w| !w.is_nan()).all(|w| (0.0..=1.1).contains(w)), "{file}");
        println!("{file}: {} frames at {} Hz, {} lost; {warnings:?}", take.frames(), take.rate, take.lost());
    }
}

#[test]
fn a_fourth_take_against_a_sessions_model() {
    let files = ["alex_rom_3.csv", "alex_rom_4.csv", "S07-001.csv"];
    let session: Option<Vec<Performance>> = files.iter().zip(21..).map(|(f, seed)| performance(f, seed)).collect();
    let (Some(session), Some(p), Some(actor)) =
        (session, performance("facial.csv", 3), ict("generic_neutral_mesh.obj"))
    else {
        return;
    };
    let mut layout = p.layout.clone();
    layout.mesh_units = Some(Units::Centimeters);
    let opts =
        BuildOptions { weights: orthoblend::build::WeightRange::Sigma, remove_head_motion: true, ..Default::default() };
    let names: Vec<String> = files.iter().map(|f| f.trim_end_matches(".csv").to_string()).collect();
    let takes = orthoblend::mocap::Takes::new(names, |i| Ok(session[i].played.take.clone())).unwrap();
    let three = orthoblend::build::build_takes(takes, &actor, &layout, &opts).unwrap();
    let mut fourth = orthoblend::mocap::Takes::one("facial", p.played.take.clone());
    let extended = orthoblend::build::extend(&three.asset.model, &mut fourth, &opts).unwrap();
    let (e4, p4) = clip_error(&p, &three.asset, &extended.clips[0].weights, &actor);
    let single = build(&p, &actor, &layout, None);
    let (e1, _) = asset_error(&p, &single.asset, &actor);
    let r = &extended.report;
    println!(
        "real, a fourth take with --model: {e4:.3} mm mean, {p4:.3} p95; its own build {e1:.3} mm; worst region {} at \
         {:.2}x the model's own fit; warnings {:?}",
        r.fit_ratio[0].0, r.fit_ratio[0].1, r.warnings
    );
    assert!(e4 <= e1 + 0.25, "a fourth take: {e4:.3} mm against {e1:.3} built alone");
    assert_eq!(r.model_rmse.len(), three.asset.model.model.regions.len());
    assert!(r.fit_ratio[0].1.is_finite() && r.fit_ratio[0].1 > 0.5, "{:?}", r.fit_ratio);
}
