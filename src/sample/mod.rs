//! The embedded sample: a procedural face, a layout of 90 face markers in the paper's ten
//! regions plus 4 rigid head markers, a 10 s 120 Hz take with correlated facial actions and real
//! head motion, and the dense ground truth, all from a seed.
//!
//! The facial motion is made of linear actions (brow raises, frowns, blinks, smiles, pucker,
//! upper-lip raise: displacement fields with smooth compact support) and a jaw that rotates
//! about a hinge axis (non-linear, so three components per region do not capture it exactly).
//! Markers sit on mesh vertices. The take is the face in the capture system's frame (millimetres,
//! +Z up, facing -Y), moved by head motion, with 0.15 mm noise and occlusion gaps.

mod character;
mod face;
mod long;
mod play;
mod rig;
mod rng;
mod truth;

use std::path::Path;

pub use character::{CHARACTER_OBJ, CHARACTER_TRUTH_FILE};
use face::smoothstep;
pub use face::FaceMesh;
pub use long::{long_take, long_take_without_gaps};
pub use play::{play, write_played, PlayOptions, Played};
pub use rig::{rig, rig_weights, JAW_OPEN_RAD, RIG_FILE};
pub use rng::Rng;
pub use truth::{Truth, MESH_TO_MOCAP, TRUTH_FILE};

use crate::error::{Error, Result};
use crate::layout::{default_hierarchy, Components, Layout, Region};
use crate::mocap::{self, Take, Units};
use crate::output::Outputs;

/// Frame rate of the sample take (Hz).
pub const RATE: f64 = 120.0;
/// Duration of the sample take (s).
pub const SECONDS: f64 = 10.0;
/// Standard deviation of the marker noise (mm).
pub const NOISE_MM: f64 = 0.15;

/// A linear facial action: a displacement (cm) per affected vertex at activation 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Action {
    /// Name, e.g. `smile_left`.
    pub name: String,
    /// Affected vertices, ascending.
    pub vertices: Vec<u32>,
    /// Displacements, `vertices x 3`.
    pub displacements: Vec<f32>,
}

/// Everything the sample generator makes.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The static face mesh (cm).
    pub mesh: FaceMesh,
    /// The marker layout with bindings.
    pub layout: Layout,
    /// The capture (mm).
    pub take: Take,
    /// The dense ground truth.
    pub truth: Truth,
    /// A face of other proportions with the same vertices (cm): a character, not the actor.
    pub character: FaceMesh,
    /// The dense truth of the take's expressions on the character.
    pub character_truth: Truth,
}

fn bump(d2: f64, r: f64) -> f64 {
    let t = 1.0 - d2 / (r * r);
    if t > 0.0 {
        t * t * t
    } else {
        0.0
    }
}

/// The linear actions of the sample face.
fn actions(mesh: &FaceMesh) -> Vec<Action> {
    type Field = Box<dyn Fn(f64, f64, f64) -> [f64; 3]>;
    let (mx, my) = (face::MOUTH_HALF_WIDTH, face::MOUTH_Y);
    let (erx, ery) = face::EYE_RADII;
    let mut fields: Vec<(String, Field)> = Vec::new();
    for (side, s) in [("left", 1.0), ("right", -1.0)] {
        fields.push((
            format!("brow_raise_{side}"),
            Box::new(move |x, y, _| {
                // Brows up, the forehead skin with them (less toward the hairline), the upper lid a little.
                let w = bump((x - 2.6 * s).powi(2) + ((y - 4.6) * 0.6).powi(2), 4.5) * smoothstep(2.5, 3.3, y);
                let lid = bump((x - 3.1 * s).powi(2) + ((y - 3.1) * 2.0).powi(2), 1.6) * smoothstep(2.7, 2.95, y);
                [0.05 * s * w, 0.7 * w + 0.12 * lid, 0.1 * w]
            }),
        ));
    }
    fields.push((
        "frown".into(),
        Box::new(|x, y, _| {
            let mut d = [0.0; 3];
            for s in [1.0, -1.0] {
                let w = bump((x - 1.6 * s).powi(2) + (y - 3.8).powi(2), 2.6) * smoothstep(2.7, 3.3, y);
                d[0] -= 0.3 * s * w;
                d[1] -= 0.35 * w;
                d[2] += 0.12 * w;
            }
            d
        }),
    ));
    for (side, (ex, ey)) in [("left", face::EYES[0]), ("right", face::EYES[1])] {
        fields.push((
            format!("blink_{side}"),
            Box::new(move |x, y, _| {
                let u = ((x - ex) / (erx + 0.3)).abs();
                if u >= 1.0 {
                    return [0.0; 3];
                }
                let lid = 1.0 - u * u;
                if y > ey {
                    let w = bump((y - ey - ery).max(0.0).powi(2), 1.0);
                    [0.0, -2.0 * ery * 0.95 * lid * w, 0.05 * w * lid]
                } else {
                    let w = bump((ey - ery - y).max(0.0).powi(2), 0.5);
                    [0.0, 0.06 * lid * w, 0.0]
                }
            }),
        ));
    }
    for (side, s) in [("left", 1.0), ("right", -1.0)] {
        fields.push((
            format!("smile_{side}"),
            Box::new(move |x, y, _| {
                let w = bump((x - mx * s).powi(2) + (y - my).powi(2), 2.8);
                let c = bump((x - 3.8 * s).powi(2) + ((y + 2.2) * 0.8).powi(2), 2.8);
                [0.45 * s * w + 0.08 * s * c, 0.5 * w + 0.45 * c, -0.25 * w + 0.2 * c]
            }),
        ));
        fields.push((
            format!("squint_{side}"),
            Box::new(move |x, y, _| {
                // The lower lid and the top of the cheek rise (with a smile, or alone).
                let (ex, ey) = if s > 0.0 { face::EYES[0] } else { face::EYES[1] };
                let w =
                    bump((x - ex).powi(2) + ((y - ey + 1.3) * 0.9).powi(2), 2.0) * smoothstep(ey + 0.3, ey - 0.2, y);
                [0.0, 0.25 * w, 0.08 * w]
            }),
        ));
    }
    fields.push((
        "pucker".into(),
        Box::new(move |x, y, _| {
            let w = bump((x / 1.25).powi(2) + ((y - my) / 0.65).powi(2), 2.4);
            [-0.2 * x * w, 0.0, 0.55 * w]
        }),
    ));
    fields.push((
        "chin_raise".into(),
        Box::new(move |x, y, _| {
            // Mentalis: the chin skin and the lower lip push up and out.
            let w = if y < my { bump((x / 1.3).powi(2) + (y + 7.0).powi(2), 3.0) } else { 0.0 };
            [0.0, 0.3 * w, 0.18 * w]
        }),
    ));
    fields.push((
        "upper_lip_raise".into(),
        Box::new(move |x, y, _| {
            let w = if y > my { bump((x / 1.1).powi(2) + ((y - my - 0.3) / 0.8).powi(2), 2.2) } else { 0.0 };
            [0.0, 0.22 * w, 0.05 * w]
        }),
    ));
    fields
        .into_iter()
        .map(|(name, field)| {
            let mut vertices = Vec::new();
            let mut displacements = Vec::new();
            for v in 0..mesh.vertices() {
                let p = mesh.position(v);
                if p[2] < 2.0 {
                    continue;
                }
                let [x, y] = mesh.face_xy[v];
                // Nothing moves above the hairline, where the rigid head markers sit.
                let hair = smoothstep(8.5, 7.2, y);
                let d = field(x, y, p[2]).map(|c| c * hair);
                if d.iter().any(|c| c.abs() > 1e-6) {
                    vertices.push(v as u32);
                    displacements.extend(d.iter().map(|&c| c as f32));
                }
            }
            Action { name, vertices, displacements }
        })
        .collect()
}

/// Jaw weights: 1 on the lower lip and chin, 0 on the upper lip, blending smoothly around the
/// corners of the mouth (the slit separates the lips, so the weight may jump across it).
fn jaw_weights(mesh: &FaceMesh) -> (Vec<u32>, Vec<f32>) {
    let (mx, my) = (face::MOUTH_HALF_WIDTH, face::MOUTH_Y);
    let mut idx = Vec::new();
    let mut w = Vec::new();
    for v in 0..mesh.vertices() {
        let p = mesh.position(v);
        let [x, y] = mesh.face_xy[v];
        let width = 0.05 + (x.abs() - (mx - 0.1)).max(0.0) * 0.9;
        let below = smoothstep(-width, width, my - y);
        let hinge = smoothstep(-0.5, -3.5, y); // fades toward the ear
        let front = smoothstep(-3.0, 2.0, p[2]);
        let neck = smoothstep(-11.4, -9.6, y);
        // Round the opening: near the lip line the lower lip follows less toward the corners.
        let taper = 1.0 - 0.55 * smoothstep(0.2 * mx, mx + 0.3, x.abs()) * smoothstep(my - 2.0, my - 0.2, y);
        let k = below * taper * hinge * front * neck;
        if k > 1e-6 {
            idx.push(v as u32);
            w.push(k as f32);
        }
    }
    (idx, w)
}

/// Marker targets in face coordinates, by region (the paper's ten), and the rigid head markers.
/// Markers of one region: labels and target face coordinates (cm).
type RegionTargets = (&'static str, Vec<(String, [f64; 2])>);

fn marker_targets() -> (Vec<RegionTargets>, Vec<(String, [f64; 3])>) {
    let my = face::MOUTH_Y;
    let mut regions: Vec<RegionTargets> = Vec::new();
    let mut fh = Vec::new();
    for (r, y) in [5.2, 6.6].iter().enumerate() {
        for (c, x) in [-3.0, -1.5, 0.0, 1.5, 3.0].iter().enumerate() {
            fh.push((format!("FH{}", r * 5 + c + 1), [*x, *y]));
        }
    }
    regions.push(("forehead", fh));
    for (region, tag, s) in [("left_eyebrow", "LBRW", 1.0), ("right_eyebrow", "RBRW", -1.0)] {
        let pts = [1.4f64, 2.2, 3.0, 3.8, 4.5].iter().enumerate();
        regions.push((
            region,
            pts.map(|(i, x)| (format!("{tag}{}", i + 1), [x * s, 3.95 + 0.15 * (1.0 - ((x - 3.0) / 1.6).powi(2))]))
                .collect(),
        ));
    }
    for (region, tag, (ex, ey)) in [("left_eye", "LEYE", face::EYES[0]), ("right_eye", "REYE", face::EYES[1])] {
        let pts = [(-0.6, 0.55), (0.0, 0.62), (0.6, 0.55), (-0.4, -0.55), (0.4, -0.55)];
        regions.push((
            region,
            pts.iter().enumerate().map(|(i, (dx, dy))| (format!("{tag}{}", i + 1), [ex + dx, ey + dy])).collect(),
        ));
    }
    for (region, tag, s) in [("left_cheek", "LCHK", 1.0), ("right_cheek", "RCHK", -1.0)] {
        let mut pts = Vec::new();
        for (r, y) in [0.2, -1.5, -3.2, -4.8].iter().enumerate() {
            for (c, x) in [2.7, 3.9, 5.1].iter().enumerate() {
                pts.push((format!("{tag}{}", r * 3 + c + 1), [x * s, *y]));
            }
        }
        regions.push((region, pts));
    }
    let lip_x = [-2.0, -1.4, -0.8, -0.25, 0.25, 0.8, 1.4, 2.0];
    regions.push((
        "upper_lip",
        lip_x.iter().enumerate().map(|(i, x)| (format!("ULIP{}", i + 1), [*x, my + 0.3])).collect(),
    ));
    regions.push((
        "lower_lip",
        lip_x.iter().enumerate().map(|(i, x)| (format!("LLIP{}", i + 1), [*x, my - 0.35])).collect(),
    ));
    let mut jaw = Vec::new();
    for (r, y) in [-6.6, -7.6, -8.6].iter().enumerate() {
        for (c, x) in [-2.4, -1.2, 0.0, 1.2, 2.4].iter().enumerate() {
            jaw.push((format!("JAW{}", r * 5 + c + 1), [*x, *y]));
        }
    }
    for (i, p) in [[4.6, -6.0], [-4.6, -6.0], [4.0, -7.9], [-4.0, -7.9], [0.0, -9.5]].iter().enumerate() {
        jaw.push((format!("JAW{}", 16 + i), *p));
    }
    regions.push(("jaw", jaw));
    let head = vec![
        ("HEAD1".to_string(), [4.5, 9.4, 3.5]),
        ("HEAD2".to_string(), [-4.5, 9.4, 3.5]),
        ("HEAD3".to_string(), [0.0, 10.4, -3.8]),
        ("HEAD4".to_string(), [0.0, 5.0, -9.2]),
    ];
    (regions, head)
}

/// Event envelope: 0 before `t0`, rising over `rise` seconds to 1, holding, falling to 0 at `t1`.
fn envelope(t: f64, t0: f64, t1: f64, rise: f64) -> f64 {
    smoothstep(t0, t0 + rise, t) * (1.0 - smoothstep(t1 - rise, t1, t))
}

/// Per-frame activations of the actions (in `actions` order) and the jaw angle (rad).
fn timeline(rng: &mut Rng, frames: usize, names: &[String]) -> Vec<Vec<f64>> {
    let k = |n: &str| names.iter().position(|m| m == n).expect("action exists");
    let (sql, sqr, chin, lat) = (k("squint_left"), k("squint_right"), k("chin_raise"), k("jaw_lateral"));
    let (brl, brr, frown, bll, blr, sml, smr, puck, ulr) = (
        k("brow_raise_left"),
        k("brow_raise_right"),
        k("frown"),
        k("blink_left"),
        k("blink_right"),
        k("smile_left"),
        k("smile_right"),
        k("pucker"),
        k("upper_lip_raise"),
    );
    let jaw = names.len();
    // Speech: syllables at about 4.5 Hz in two stretches; some rounded ("oo"), some open ("ah").
    let mut syllables = Vec::new();
    for (s0, s1) in [(0.8, 3.6), (5.5, 8.8)] {
        let mut t = s0;
        while t < s1 {
            let d = rng.range(0.16, 0.28);
            syllables.push((t, d, rng.range(0.3, 1.0), rng.unit() < 0.3, rng.range(-1.0, 1.0)));
            t += d + rng.range(0.0, 0.08);
        }
    }
    let drift: Vec<[f64; 3]> =
        (0..jaw).map(|_| [rng.range(0.2, 0.7), rng.range(0.0, 6.3), rng.range(0.01, 0.04)]).collect();
    (0..frames)
        .map(|f| {
            let t = f as f64 / RATE;
            let mut a = vec![0.0; jaw + 1];
            for &(t0, d, amp, round, side) in &syllables {
                let u = (t - t0) / d;
                if (0.0..1.0).contains(&u) {
                    let h = (std::f64::consts::PI * u).sin().powi(2);
                    a[jaw] += 0.22 * amp * h;
                    a[ulr] += 0.5 * amp * h;
                    a[lat] += side * amp * h;
                    if round {
                        a[puck] += 0.8 * h;
                    }
                }
            }
            a[chin] += 0.8 * envelope(t, 2.3, 3.0, 0.2) + envelope(t, 8.9, 9.7, 0.25);
            a[sql] += 0.7 * envelope(t, 4.0, 5.5, 0.4) + 0.8 * envelope(t, 7.2, 7.8, 0.2);
            a[sqr] += 0.6 * envelope(t, 4.1, 5.4, 0.4) + 0.5 * envelope(t, 9.1, 9.7, 0.2);
            a[sml] += envelope(t, 3.8, 5.6, 0.3) + 0.25 * envelope(t, 9.0, 9.8, 0.2);
            a[smr] += 0.85 * envelope(t, 3.85, 5.5, 0.35) + 0.7 * envelope(t, 9.0, 9.8, 0.2);
            a[brl] += 0.8 * envelope(t, 1.5, 2.4, 0.2) + 0.6 * envelope(t, 6.2, 6.9, 0.15);
            a[brr] += 0.8 * envelope(t, 1.5, 2.4, 0.2);
            a[frown] += 0.7 * envelope(t, 7.0, 7.9, 0.25);
            for t0 in [0.5, 3.1, 5.9, 8.2] {
                a[bll] += envelope(t, t0, t0 + 0.16, 0.07);
                a[blr] += envelope(t, t0 + 0.01, t0 + 0.17, 0.07);
            }
            a[bll] += envelope(t, 6.95, 7.12, 0.07);
            for (i, [freq, phase, amp]) in drift.iter().enumerate() {
                a[i] += amp * (1.0 + (std::f64::consts::TAU * freq * t + phase).sin());
            }
            a[bll] = a[bll].min(1.0);
            a[blr] = a[blr].min(1.0);
            a
        })
        .collect()
}

/// Head motion in the capture frame: rotation (degrees) about the head centre and translation.
fn head_motion(t: f64) -> ([f64; 3], [f64; 3]) {
    use std::f64::consts::TAU;
    let yaw = 12.0 * (TAU * 0.11 * t + 0.4).sin() + 4.0 * (TAU * 0.37 * t).sin();
    let pitch = 6.0 * (TAU * 0.17 * t + 1.1).sin() + 1.5 * (TAU * 0.61 * t).sin();
    let roll = 3.0 * (TAU * 0.09 * t + 2.0).sin();
    let d = [20.0 * (TAU * 0.07 * t).sin(), 15.0 * (TAU * 0.13 * t + 0.7).sin(), 8.0 * (TAU * 0.21 * t + 1.9).sin()];
    ([pitch, roll, yaw], d)
}

/// The head's rotation (x y z w) and translation per frame: [`head_motion`] about the head
/// centre (the mesh origin, in capture coordinates).
#[allow(clippy::type_complexity)]
fn head_tracks(frames: usize) -> (Vec<[f32; 4]>, Vec<[f32; 3]>) {
    let centre = nalgebra::Vector3::from(truth::MESH_TO_MOCAP.point([0.0; 3]));
    (0..frames)
        .map(|f| {
            let ([rx, ry, rz], d) = head_motion(f as f64 / RATE);
            let q = nalgebra::UnitQuaternion::from_euler_angles(rx.to_radians(), ry.to_radians(), rz.to_radians());
            let t = centre + nalgebra::Vector3::from(d) - q * centre;
            ([q.i as f32, q.j as f32, q.k as f32, q.w as f32], [t.x as f32, t.y as f32, t.z as f32])
        })
        .unzip()
}

/// Generates the sample from `seed`.
pub fn generate(seed: u64) -> Result<Sample> {
    let mut rng = Rng::new(seed);
    let mesh = face::build();
    let mut actions = actions(&mesh);
    let (jaw_vertices, jaw_weights) = jaw_weights(&mesh);
    // The jaw also slides sideways a little in speech: the same weights, a lateral shift.
    actions.push(Action {
        name: "jaw_lateral".into(),
        vertices: jaw_vertices.clone(),
        displacements: jaw_weights.iter().flat_map(|&w| [0.22 * w, 0.0, 0.0]).collect(),
    });
    let names: Vec<String> = actions.iter().map(|a| a.name.clone()).collect();
    let frames = (SECONDS * RATE).round() as usize;
    let params = timeline(&mut rng, frames, &names);

    // Markers: the nearest front vertex to each target, never the same vertex twice; lip markers
    // stay on their own side of the mouth slit.
    let (regions, head) = marker_targets();
    let mut taken = std::collections::HashSet::new();
    let mut pick = |target: [f64; 2], side: Option<bool>| -> Result<u32> {
        (0..mesh.vertices())
            .filter(|&v| mesh.position(v)[2] > 3.0 && !taken.contains(&v))
            .filter(|&v| side.is_none_or(|above| (mesh.face_xy[v][1] > face::MOUTH_Y) == above))
            .min_by(|&a, &b| {
                let d = |v: usize| (mesh.face_xy[v][0] - target[0]).powi(2) + (mesh.face_xy[v][1] - target[1]).powi(2);
                d(a).total_cmp(&d(b))
            })
            .map(|v| {
                taken.insert(v);
                v as u32
            })
            .ok_or_else(|| Error::Invalid("no vertex left for a marker".into()))
    };
    let mut layout_regions = Vec::new();
    let mut labels = Vec::new();
    let mut bound = Vec::new();
    for (name, markers) in &regions {
        let side = match *name {
            "upper_lip" => Some(true),
            "lower_lip" => Some(false),
            _ => None,
        };
        for (label, target) in markers {
            labels.push(label.clone());
            bound.push(pick(*target, side)?);
        }
        layout_regions.push(Region {
            name: name.to_string(),
            markers: markers.iter().map(|m| m.0.clone()).collect(),
            components: Components::Count(3),
        });
    }
    let mut stabilize = Vec::new();
    for (label, target) in &head {
        let v = (0..mesh.vertices())
            .min_by(|&a, &b| {
                let d = |v: usize| (0..3).map(|k| (mesh.position(v)[k] - target[k]).powi(2)).sum::<f64>();
                d(a).total_cmp(&d(b))
            })
            .ok_or_else(|| Error::Invalid("empty mesh".into()))?;
        labels.push(label.clone());
        bound.push(v as u32);
        stabilize.push(label.clone());
    }
    let layout = Layout {
        mocap_units: Some(Units::Millimeters),
        mesh_units: Some(Units::Centimeters),
        stabilize,
        regions: layout_regions,
        nodes: default_hierarchy(),
        bind: labels.iter().cloned().zip(bound.iter().map(|&v| v as usize)).collect(),
        deform: Default::default(),
        attach: Vec::new(),
        transfer: Default::default(),
        offsets: Default::default(),
        rig: crate::layout::RigSettings {
            exclusive: vec![["jaw_left".into(), "jaw_right".into()]],
            ..Default::default()
        },
        lines: Default::default(),
    };

    let (head_rotations, head_translations) = head_tracks(frames);
    let truth_base = Truth {
        neutral: mesh.positions.clone(),
        actions,
        jaw_vertices,
        jaw_weights,
        jaw_pivot: [0.0, -1.2, -1.5],
        jaw_axis: [1.0, 0.0, 0.0],
        params: params.iter().flat_map(|a| a.iter().map(|&x| x as f32)).collect(),
        frames,
        rate: RATE,
        markers: bound.clone(),
        mesh_to_mocap: truth::MESH_TO_MOCAP,
        head_rotations: Vec::new(),
        head_translations: Vec::new(),
    };
    let truth = Truth { head_rotations, head_translations, ..truth_base };

    // The take: bound vertices through the mesh-to-capture map and the head motion, with noise
    // rounded to 0.01 mm, then occlusions.
    let m = labels.len();
    let mut take = Take::empty(labels, RATE, Units::Millimeters, frames);
    for f in 0..frames {
        let world = truth.markers_in_capture(f);
        for k in 0..m {
            for a in 0..3 {
                let v = world[k * 3 + a] as f64 + NOISE_MM * rng.normal();
                take.positions[(f * m + k) * 3 + a] = ((v * 100.0).round() / 100.0) as f32;
            }
            take.valid[f * m + k] = true;
        }
    }
    occlude(&mut take, &truth, &mut rng);
    take.normalize_gaps();
    let (character, character_truth) = character::character(&mesh, &truth);
    Ok(Sample { mesh, layout, take, truth, character, character_truth })
}

/// Occlusion gaps: random dropouts, the far cheek when the head turns away, and a stretch where
/// two head markers are hidden (so head motion must be interpolated there).
fn occlude(take: &mut Take, truth: &Truth, rng: &mut Rng) {
    let m = take.markers();
    let face_markers = m - 4;
    for _ in 0..14 {
        let k = rng.below(face_markers);
        let start = rng.below(take.frames);
        let len = 5 + rng.below(50);
        for f in start..(start + len).min(take.frames) {
            take.valid[f * m + k] = false;
        }
    }
    for f in 0..take.frames {
        let ([_, _, yaw], _) = head_motion(f as f64 / RATE);
        if yaw.abs() > 13.0 {
            for k in 0..face_markers {
                let v = truth.markers[k] as usize;
                let x = truth.neutral[v * 3] as f64;
                if x * yaw.signum() < -4.6 {
                    take.valid[f * m + k] = false;
                }
            }
        }
    }
    for f in 600..612 {
        take.valid[f * m + m - 3] = false;
        take.valid[f * m + m - 2] = false;
    }
}

/// Writes the sample to `dir`, all files or none: `face.obj` and `face.mtl`, `layout.toml`,
/// `take.c3d`, `take.trc`, the ground truth, and the character (`character.obj` and its truth).
pub fn write(sample: &Sample, dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    let mut out = scene(sample, dir)?;
    mocap::c3d::write(&mut out, &dir.join("take.c3d"), &sample.take)?;
    mocap::trc::write(&mut out, &dir.join("take.trc"), &sample.take)?;
    out.write(&dir.join(TRUTH_FILE), &sample.truth.to_bytes())?;
    let obj = sample.character.to_obj("face.mtl").replacen("sample face", "sample character", 1);
    out.write(&dir.join(CHARACTER_OBJ), obj.as_bytes())?;
    out.write(&dir.join(CHARACTER_TRUTH_FILE), &sample.character_truth.to_bytes())?;
    crate::gltf::write_rig_mesh_to(&mut out, &dir.join(RIG_FILE), &rig(&sample.mesh, &sample.truth))?;
    out.commit()
}

/// Writes a long take ([`long_take`]) to `dir` with the sample's face and layout: `face.obj`,
/// `face.mtl`, `layout.toml` and `take.c3d` (no ground truth: the sample's truth is of its own
/// take).
pub fn write_long(sample: &Sample, take: &Take, dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    let mut out = scene(sample, dir)?;
    mocap::c3d::write(&mut out, &dir.join("take.c3d"), take)?;
    out.commit()
}

/// The face and the layout, staged.
fn scene(sample: &Sample, dir: &Path) -> Result<Outputs> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Outputs::new();
    out.write(&dir.join("face.obj"), sample.mesh.to_obj("face.mtl").as_bytes())?;
    out.write(
        &dir.join("face.mtl"),
        b"# orthoblend sample face\nnewmtl skin\nKd 0.80 0.62 0.52\nKs 0.05 0.05 0.05\nNs 20\n",
    )?;
    let header = "# The orthoblend sample layout, written by `orthoblend sample`; see docs/layout.md.\n\
                  # 90 face markers in the ten regions of Li and Deng, 4 rigid head markers, the default\n\
                  # hierarchy, every marker bound to a vertex of face.obj (rig.glb has the same vertices),\n\
                  # and the exclusive jaw pair of rig.glb for `build --rig`.\n";
    out.write(&dir.join("layout.toml"), format!("{header}{}", sample.layout.to_toml()).as_bytes())?;
    Ok(out)
}

/// The sample's layout with its markers re-bound to vertices of another face mesh, to try the
/// sample take on it: the sample's marker positions (x, y) are mapped onto the bounding box of
/// the front-facing (+Z) vertices among `candidates`, and each face marker takes the nearest free one
/// (the head markers are left unbound).
/// Both faces are taken to face +Z with +Y up.
pub fn rebind(sample: &Sample, mesh: &crate::mesh::Mesh, candidates: std::ops::Range<usize>) -> Layout {
    let normals = crate::mesh::vertex_normals(&mesh.positions, &mesh.triangles());
    let front: Vec<usize> = candidates.filter(|&v| v < mesh.vertices() && normals[v * 3 + 2] > 0.3).collect();
    let bbox = |pts: &mut dyn Iterator<Item = [f64; 2]>| {
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for p in pts {
            b = [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])];
        }
        b
    };
    // The head markers of the sample sit where the other face has no counterpart: not bound.
    let labels: Vec<String> =
        sample.layout.bind.keys().filter(|l| !sample.layout.stabilize.contains(l)).cloned().collect();
    let src: Vec<[f64; 3]> = labels.iter().map(|l| sample.mesh.position(sample.layout.bind[l])).collect();
    let sb = bbox(&mut src.iter().filter(|p| p[2] > 0.0).map(|p| [p[0], p[1]]));
    let tb = bbox(&mut front.iter().map(|&v| {
        let p = mesh.position(v);
        [p[0] as f64, p[1] as f64]
    }));
    let mut taken = std::collections::HashSet::new();
    let mut layout = sample.layout.clone();
    layout.bind.retain(|l, _| labels.contains(l));
    for (label, p) in labels.iter().zip(&src) {
        let x = tb[0] + (p[0] - sb[0]) / (sb[2] - sb[0]) * (tb[2] - tb[0]);
        let y = tb[1] + (p[1] - sb[1]) / (sb[3] - sb[1]) * (tb[3] - tb[1]);
        let nearest = front.iter().filter(|v| !taken.contains(*v)).min_by(|&&a, &&b| {
            let d = |v: usize| {
                let q = mesh.position(v);
                (q[0] as f64 - x).powi(2) + (q[1] as f64 - y).powi(2)
            };
            d(a).total_cmp(&d(b))
        });
        if let Some(&v) = nearest {
            taken.insert(v);
            layout.bind.insert(label.clone(), v);
        }
    }
    layout
}
