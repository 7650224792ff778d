//! A marker capture made from a take of weights: the weights played on a rig, markers at the
//! layout's vertices of the posed face, head markers on the skull, the take's head rotation (and,
//! where it has none, a head that sways as a seated actor's does), noise and gaps that do not
//! repeat. A real performance (an iPhone's ARKit weights) played on a rig so becomes a marker
//! capture with an exact dense truth: the rig posed with the same weights.

use nalgebra::{Rotation3, Vector3};

use super::Rng;
use crate::error::{Error, Result};
use crate::layout::Layout;
use crate::mesh::Similarity;
use crate::mocap::{Take, Units};
use crate::output::Outputs;
use crate::rig::RigFace;
use crate::weights::{match_names, NameMatch, WeightTake};

/// How the capture is made.
#[derive(Debug, Clone, PartialEq)]
pub struct PlayOptions {
    /// Standard deviation of the marker noise (mm).
    pub noise_mm: f64,
    /// Occlusions per face marker per minute, each 0.05 to 0.5 s, at places drawn afresh for
    /// every marker.
    pub gaps_per_minute: f64,
    /// Whether the head also sways and drifts (a few degrees and centimetres, slowly), on top of
    /// the take's own head angles.
    pub sway: bool,
    /// Seed of the noise, the gaps and the sway's phases.
    pub seed: u64,
}

impl Default for PlayOptions {
    fn default() -> Self {
        PlayOptions { noise_mm: super::NOISE_MM, gaps_per_minute: 6.0, sway: true, seed: 1 }
    }
}

/// The capture and its truth.
#[derive(Debug, Clone)]
pub struct Played {
    /// The marker capture (mm, +Z up, the face toward -Y): the layout's face markers, then its
    /// head markers.
    pub take: Take,
    /// The rig's weights at every frame (`frames x rig shapes`), lost frames filled between the
    /// frames around them: the truth the capture was made from.
    pub weights: Vec<f32>,
    /// How the take's shapes were matched to the rig's.
    pub names: NameMatch,
    /// The rig's vertex under each marker of the take.
    pub vertices: Vec<usize>,
}

/// The rig (metres, +Y up, facing +Z) in the capture's frame: millimetres, +Z up, facing -Y,
/// the head 1.65 m above the floor.
const RIG_TO_MOCAP: Similarity = Similarity {
    scale: 1000.0,
    rotation: [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
    translation: [0.0, 0.0, 1650.0],
};

/// Plays `weights` on `rig` as a marker capture with `layout`'s markers, every face marker
/// bound to a vertex of the rig (welded numbering, as `build --rig` reads it). Head markers the
/// layout does not bind go on skull vertices no shape moves, spread as far apart as they go.
pub fn play(weights: &WeightTake, rig: &RigFace, layout: &Layout, opts: &PlayOptions) -> Result<Played> {
    let names = match_names(&weights.names, &rig.names);
    if names.pairs.is_empty() {
        return Err(Error::Invalid("no shape of the take of weights matches a shape of the rig".into()));
    }
    let filled =
        weights.filled().ok_or_else(|| Error::Invalid("the take of weights has no frame with a face".into()))?;
    let frames = weights.frames();
    let (n, shapes) = (weights.names.len(), rig.names.len());
    let mut truth = Vec::with_capacity(frames * shapes);
    for f in 0..frames {
        truth.extend(names.rig_weights(&filled[f * n..(f + 1) * n], &rig.default_weights));
    }
    let (labels, vertices, face) = markers(rig, layout)?;
    let m = labels.len();
    let mut take = Take::empty(labels, weights.rate, Units::Millimeters, frames);
    let mut rng = Rng::new(opts.seed);
    let pivot = pivot(rig);
    let phases: [f64; 6] = std::array::from_fn(|_| rng.range(0.0, std::f64::consts::TAU));
    for f in 0..frames {
        let t = f as f64 / weights.rate;
        let w = &truth[f * shapes..(f + 1) * shapes];
        let [yaw, pitch, roll] = weights.head[f].map(f64::from);
        let (sway, shift) = if opts.sway { sway(t, &phases) } else { ([0.0; 3], [0.0; 3]) };
        // Yaw about the rig's up axis, pitch about its left-right axis, roll about its forward axis.
        let r = Rotation3::from_euler_angles(pitch + sway[1], yaw + sway[0], roll + sway[2]);
        for (k, &v) in vertices.iter().enumerate() {
            let p = posed(rig, w, v);
            let q = r * (Vector3::from(p) - pivot) + pivot;
            let c = RIG_TO_MOCAP.point([q.x, q.y, q.z]);
            for a in 0..3 {
                take.positions[(f * m + k) * 3 + a] = (c[a] + shift[a] + opts.noise_mm * rng.normal()) as f32;
            }
            take.valid[f * m + k] = k >= face || weights.seen[f];
        }
    }
    occlude(&mut take, face, opts, &mut rng);
    take.normalize_gaps();
    Ok(Played { take, weights: truth, names, vertices })
}

/// The take's labels and their rig vertices: the layout's face markers, then its head markers;
/// and how many of them are face markers.
fn markers(rig: &RigFace, layout: &Layout) -> Result<(Vec<String>, Vec<usize>, usize)> {
    let verts = rig.mesh.positions.len() / 3;
    let mut labels = Vec::new();
    let mut vertices = Vec::new();
    for label in layout.modelled_markers() {
        let v = *layout.bind.get(label).ok_or_else(|| {
            Error::Invalid(format!(
                "marker {label} is not bound to a vertex: playing a take needs every face marker bound"
            ))
        })?;
        if v >= verts {
            return Err(Error::Invalid(format!("marker {label} is bound to vertex {v}; the rig has {verts}")));
        }
        labels.push(label.to_string());
        vertices.push(v);
    }
    let face = labels.len();
    let unbound: Vec<&String> = layout.stabilize.iter().filter(|l| !layout.bind.contains_key(*l)).collect();
    let mut skull = skull_points(rig, unbound.len())?.into_iter();
    for label in &layout.stabilize {
        let v = match layout.bind.get(label) {
            Some(&v) if v < verts => v,
            Some(&v) => {
                return Err(Error::Invalid(format!("marker {label} is bound to vertex {v}; the rig has {verts}")))
            }
            None => skull.next().ok_or_else(|| Error::Invalid("the rig has too few still vertices".into()))?,
        };
        labels.push(label.clone());
        vertices.push(v);
    }
    Ok((labels, vertices, face))
}

/// `count` vertices that no shape moves, spread over the top and back of the head: the highest
/// first, then each the farthest from those chosen, among the still vertices above the rig's
/// middle.
fn skull_points(rig: &RigFace, count: usize) -> Result<Vec<usize>> {
    let p = &rig.mesh.positions;
    let verts = p.len() / 3;
    let (lo, hi) =
        (0..verts).map(|v| p[v * 3 + 1]).fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), y| (a.min(y), b.max(y)));
    let middle = (lo + hi) / 2.0;
    let still: Vec<usize> = (0..verts)
        .filter(|&v| p[v * 3 + 1] > middle && rig.deltas.iter().all(|d| d[v * 3..v * 3 + 3] == [0.0; 3]))
        .collect();
    if still.len() < count {
        return Err(Error::Invalid(format!(
            "the rig has {} vertices above its middle that no shape moves; the layout's head needs {count}",
            still.len()
        )));
    }
    let at = |v: usize| Vector3::new(p[v * 3] as f64, p[v * 3 + 1] as f64, p[v * 3 + 2] as f64);
    let mut chosen: Vec<usize> = Vec::with_capacity(count);
    let mut nearest = vec![f64::INFINITY; still.len()];
    for _ in 0..count {
        let pick = match chosen.last() {
            None => still.iter().copied().max_by(|&a, &b| p[a * 3 + 1].total_cmp(&p[b * 3 + 1])),
            Some(&c) => {
                still.iter().zip(&mut nearest).for_each(|(&v, d)| *d = d.min((at(v) - at(c)).norm()));
                still.iter().zip(&nearest).max_by(|a, b| a.1.total_cmp(b.1)).map(|(&v, _)| v)
            }
        };
        chosen.extend(pick);
    }
    Ok(chosen)
}

/// The point the head turns about: below and behind the middle of the rig's rest face, where
/// the neck meets the skull.
fn pivot(rig: &RigFace) -> Vector3<f64> {
    let p = &rig.mesh.positions;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for v in p.chunks_exact(3) {
        for a in 0..3 {
            lo[a] = lo[a].min(v[a] as f64);
            hi[a] = hi[a].max(v[a] as f64);
        }
    }
    let size = hi[1] - lo[1];
    Vector3::new((lo[0] + hi[0]) / 2.0, lo[1] + 0.25 * size, (lo[2] + hi[2]) / 2.0 - 0.1 * size)
}

/// A seated actor's head at time `t`: yaw, pitch and roll (rad) and a drift (mm), each a slow
/// sum of two sines.
fn sway(t: f64, phase: &[f64; 6]) -> ([f64; 3], [f64; 3]) {
    let s = |a: f64, w: f64, k: usize| a * ((w * t + phase[k]).sin() + 0.5 * (2.3 * w * t + phase[(k + 3) % 6]).sin());
    ([s(0.15, 0.35, 0), s(0.08, 0.5, 1), s(0.04, 0.27, 2)], [s(15.0, 0.2, 3), s(10.0, 0.25, 4), s(5.0, 0.4, 5)])
}

/// Rig vertex `v` posed with weights `w` (metres).
fn posed(rig: &RigFace, w: &[f32], v: usize) -> [f64; 3] {
    let mut p = [0, 1, 2].map(|a| rig.mesh.positions[v * 3 + a] as f64);
    for (d, &x) in rig.deltas.iter().zip(w) {
        if x != 0.0 {
            (0..3).for_each(|a| p[a] += x as f64 * d[v * 3 + a] as f64);
        }
    }
    p
}

/// Occlusions of the first `face` markers: each marker's own, at places drawn afresh.
fn occlude(take: &mut Take, face: usize, opts: &PlayOptions, rng: &mut Rng) {
    let (frames, m) = (take.frames, take.markers());
    let minutes = frames as f64 / take.rate / 60.0;
    for k in 0..face {
        let expected = opts.gaps_per_minute * minutes;
        let count = expected.floor() as usize + usize::from(rng.unit() < expected.fract());
        for _ in 0..count {
            let start = rng.below(frames.max(1));
            let len = (rng.range(0.05, 0.5) * take.rate).round().max(1.0) as usize;
            for f in start..(start + len).min(frames) {
                take.valid[f * m + k] = false;
            }
        }
    }
}

/// Writes a played take into `dir`: the capture as `<stem>.c3d` and its truth, the rig's
/// weights per frame, as `<stem>-weights.csv` (`frame,time` then one column per rig shape),
/// atomically and never over one of `inputs`.
pub fn write_played(
    played: &Played,
    rig_names: &[String],
    dir: &std::path::Path,
    stem: &str,
    inputs: &[&std::path::Path],
) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Outputs::protecting(inputs.iter().copied());
    crate::mocap::c3d::write(&mut out, &dir.join(format!("{stem}.c3d")), &played.take)?;
    let n = rig_names.len();
    let mut csv = String::from("frame,time");
    for name in rig_names {
        let quoted = name.contains([',', '"', '\n']);
        csv.push_str(&if quoted { format!(",\"{}\"", name.replace('"', "\"\"")) } else { format!(",{name}") });
    }
    csv.push('\n');
    for (f, w) in played.weights.chunks_exact(n.max(1)).enumerate() {
        csv.push_str(&format!("{f},{:.6}", f as f64 / played.take.rate));
        w.iter().for_each(|x| csv.push_str(&format!(",{x}")));
        csv.push('\n');
    }
    out.write(&dir.join(format!("{stem}-weights.csv")), csv.as_bytes())?;
    out.commit()
}
