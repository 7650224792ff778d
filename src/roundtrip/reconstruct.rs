//! Back from an asset to mocap: the weight curves evaluated at the capture's frame times, an edit
//! optionally propagated through the model's hierarchy, the markers rebuilt with the model
//! carried in the file (or, for a user's rig, with its shapes at the markers), head motion re-applied from the `head` node's animation, in the
//! capture's own frame, units, labels and rate.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::asset::TargetMap;
use crate::error::{Error, Result};
use crate::gltf::{Imported, Matching};
use crate::mocap::Take;
use crate::model::{Estimate, Estimator, Weights};
use crate::model::{Interpolation, Track};

/// What reconstruction matched and filled in.
#[derive(Debug, Clone, Serialize)]
pub struct ReconstructReport {
    /// Frames written.
    pub frames: usize,
    /// Frame rate (Hz).
    pub rate: f64,
    /// The asset's targets against the model's blendshapes.
    pub matching: Matching,
    /// Whether head motion was re-applied.
    pub head_motion: bool,
    /// What propagation did, when asked for.
    pub propagation: Option<PropagationReport>,
}

/// How an edit is propagated on re-import.
#[derive(Debug, Clone)]
pub struct PropagateOptions {
    /// Regions locked in place.
    pub constrain: Vec<String>,
    /// The estimator at each node, and its shrinkage.
    pub estimate: Estimate,
    /// A blendshape whose weight differs from the reference by more than this (sigmas) is edited.
    pub tolerance: f64,
}

impl Default for PropagateOptions {
    fn default() -> Self {
        PropagateOptions { constrain: Vec::new(), estimate: Estimator::Projection.into(), tolerance: 1e-3 }
    }
}

/// What propagation found and changed.
#[derive(Debug, Clone, Serialize)]
pub struct PropagationReport {
    /// Frames with at least one edited blendshape.
    pub edited_frames: usize,
    /// Per region: frames in which it was edited.
    pub edited_regions: Vec<(String, usize)>,
    /// Regions locked.
    pub constrained: Vec<String>,
}

/// The frames to evaluate at `rate`: the capture's own frames when the model knows them and the
/// rate is the capture's, else every frame time up to the end of the curves.
/// Refused, with the size it would take, when the frames would not fit in memory (a rate or a
/// frame count from the file can ask for anything).
pub fn frame_count(imported: &Imported, rate: f64) -> Result<usize> {
    let m = &imported.model;
    let (take_frames, take_rate) = imported.take_frames();
    let same_rate = (rate - take_rate).abs() < 1e-9 * rate;
    let frames = match take_frames {
        Some(f) if same_rate => f as f64,
        Some(f) if f > 0 => ((f - 1) as f64 / take_rate * rate + 1e-6).floor() + 1.0,
        _ => {
            let end = imported.weights.times.last().copied().unwrap_or(0.0) as f64;
            (end * rate + 1e-6).floor() + 1.0
        }
    };
    // Per frame: the weights (f32) and the markers (xyz f32 and a validity byte), twice over
    // while propagating.
    let per_frame = 2.0 * (4.0 * imported.names.len() as f64 + 13.0 * m.model.markers.len() as f64);
    crate::limits::fit(
        frames,
        per_frame,
        "frames",
        || format!("{} at {rate} Hz", imported.source.path.display()),
        " (lower --rate)",
    )
}

/// The face's weights (sigmas, model order; 0 for blendshapes the asset lacks) at `frames`
/// frame times of `rate`.
pub fn sample(imported: &Imported, rate: f64, frames: usize) -> Weights {
    sample_track(imported, &imported.weights, rate, frames)
}

/// As [`sample`], for a weight track over the asset's targets other than its own (an edit).
pub fn sample_track(imported: &Imported, track: &Track, rate: f64, frames: usize) -> Weights {
    let names = imported.model.blendshape_names();
    let n = names.len();
    let mut values = vec![0f32; frames * n];
    values.par_chunks_mut(n.max(1)).enumerate().for_each_init(
        || vec![0.0; imported.names.len()],
        |w_asset, (f, out)| {
            track.eval(f as f64 / rate, w_asset);
            for (o, i) in out.iter_mut().zip(&imported.targets.of_blendshape) {
                *o = i.map_or(0.0, |i| w_asset[i] as f32);
            }
        },
    );
    Weights { names, frames, values }
}

/// Rebuilds the take of an imported asset at `rate` (the capture's rate by default).
pub fn reconstruct(imported: &Imported, rate: Option<f64>) -> Result<(Take, ReconstructReport)> {
    let rate = checked_rate(imported, rate)?;
    let weights = sample(imported, rate, frame_count(imported, rate)?);
    let take = markers(imported, &weights, rate);
    Ok((take, report(imported, &weights, rate, None)))
}

/// Rebuilds the take with the edit propagated: per frame, the blendshapes whose weights differ
/// from `reference` (the original asset) are the animator's edits, propagated through the
/// hierarchy with the constrained regions locked. Also returns the propagated weights.
pub fn reconstruct_propagated(
    imported: &Imported,
    reference: &Imported,
    rate: Option<f64>,
    opts: &PropagateOptions,
) -> Result<(Take, Weights, ReconstructReport)> {
    if imported.model.rig.is_some() {
        return Err(super::no_propagation_on_rig(&imported.source.path, "reconstruct without --propagate"));
    }
    let rate = checked_rate(imported, rate)?;
    let frames = frame_count(imported, rate)?;
    let edited = sample(imported, rate, frames);
    let original = sample(reference, rate, frames);
    if original.names != edited.names {
        return Err(Error::Invalid("the reference asset carries a different model than the edited one".into()));
    }
    let (weights, prop) = propagate(imported, &original, &edited, opts)?;
    let take = markers(imported, &weights, rate);
    let r = report(imported, &weights, rate, Some(prop));
    Ok((take, weights, r))
}

/// Propagates per frame the difference between `original` and `edited` weights.
pub fn propagate(
    imported: &Imported,
    original: &Weights,
    edited: &Weights,
    opts: &PropagateOptions,
) -> Result<(Weights, PropagationReport)> {
    let m = &imported.model.model;
    let constrained = m.constrained_regions(&opts.constrain)?;
    let before: Vec<f64> = original.values.iter().map(|&x| x as f64).collect();
    let mut after: Vec<f64> = edited.values.iter().map(|&x| x as f64).collect();
    let flags = m.propagate_frames(&before, &mut after, &constrained, opts.estimate, opts.tolerance)?;
    let values: Vec<f32> = after.iter().map(|&x| x as f32).collect();
    let edited_frames = flags.iter().filter(|f| f.iter().any(|e| *e)).count();
    let edited_regions = m
        .regions
        .iter()
        .enumerate()
        .map(|(i, r)| (r.name.clone(), flags.iter().filter(|f| f[i]).count()))
        .filter(|(_, c)| *c > 0)
        .collect();
    Ok((
        Weights { names: edited.names.clone(), frames: edited.frames, values },
        PropagationReport { edited_frames, edited_regions, constrained: opts.constrain.clone() },
    ))
}

/// The per-frame weights as a LINEAR track over the face's targets (for writing them back).
pub fn weights_track(imported: &Imported, weights: &Weights, rate: f64) -> Track {
    let width = imported.names.len();
    let index = TargetMap::new(&weights.names, &imported.names).of_target;
    let mut values = vec![0f32; weights.frames * width];
    for (f, out) in values.chunks_exact_mut(width.max(1)).enumerate() {
        let w = weights.frame(f);
        for (o, i) in out.iter_mut().zip(&index) {
            *o = i.map_or(0.0, |i| w[i]);
        }
    }
    Track {
        times: (0..weights.frames).map(|f| (f as f64 / rate) as f32).collect(),
        interpolation: Interpolation::Linear,
        width,
        values,
    }
}

fn checked_rate(imported: &Imported, rate: Option<f64>) -> Result<f64> {
    let rate = rate.unwrap_or(imported.take_frames().1);
    if !(rate.is_finite() && rate > 0.0) {
        return Err(Error::Invalid(format!("frame rate {rate} is not positive")));
    }
    Ok(rate)
}

fn report(imported: &Imported, w: &Weights, rate: f64, propagation: Option<PropagationReport>) -> ReconstructReport {
    ReconstructReport {
        frames: w.frames,
        rate,
        matching: imported.matching.clone(),
        head_motion: imported.head_rotation.is_some() || imported.head_translation.is_some(),
        propagation,
    }
}

/// The markers of per-frame `weights`, with the head motion of the asset re-applied and the
/// stabilization markers carried rigidly.
pub fn markers(imported: &Imported, weights: &Weights, rate: f64) -> Take {
    let m = &imported.model.model;
    let n = weights.names.len();
    // Stabilization markers that are not modelled are carried rigidly with the head.
    let rigid: Vec<(String, [f64; 3])> = m
        .stabilization
        .as_ref()
        .map(|s| {
            s.labels
                .iter()
                .enumerate()
                .filter(|(_, l)| !m.markers.contains(l))
                .map(|(i, l)| (l.clone(), [0, 1, 2].map(|a| s.reference[i * 3 + a] as f64)))
                .collect()
        })
        .unwrap_or_default();
    let mut labels = m.markers.clone();
    labels.extend(rigid.iter().map(|r| r.0.clone()));
    let mut take = Take::empty(labels, rate, m.units, weights.frames);
    let count = take.markers();
    // Head motion in the mesh frame (metres) back to the capture frame: R = A^T R' A,
    // t = A^T (t' / k - c + R' c) / s.
    let sim = imported.model.similarity;
    let a = Matrix3::from_fn(|i, j| sim.rotation[i][j]);
    let c = Vector3::from(sim.translation);
    let k = imported.model.meters_per_mesh_unit;
    let head = imported.head_rotation.is_some() || imported.head_translation.is_some();
    take.positions.par_chunks_mut(count * 3).enumerate().for_each_init(
        || vec![0.0; n],
        |w, (f, out)| {
            let t = f as f64 / rate;
            for (o, &x) in w.iter_mut().zip(weights.frame(f)) {
                *o = x as f64;
            }
            let shape = match &imported.model.rig {
                // The rig's shapes at the markers, in the rig's frame, back to the capture's.
                Some(r) => r.markers(w).chunks_exact(3).flat_map(|p| sim.inverse_point([p[0], p[1], p[2]])).collect(),
                None => m.shape(w),
            };
            let (r, tv) = if head {
                let r2 = imported
                    .head_rotation
                    .as_ref()
                    .map(|q| {
                        let [x, y, z, ww] = q.eval_rotation(t);
                        UnitQuaternion::from_quaternion(Quaternion::new(ww, x, y, z)).to_rotation_matrix().into_inner()
                    })
                    .unwrap_or_else(Matrix3::identity);
                let mut tr = [0.0; 3];
                if let Some(tt) = &imported.head_translation {
                    tt.eval(t, &mut tr);
                }
                (a.transpose() * r2 * a, a.transpose() * (Vector3::from(tr) / k - c + r2 * c) / sim.scale)
            } else {
                (Matrix3::identity(), Vector3::zeros())
            };
            let points = shape
                .chunks_exact(3)
                .map(|p| Vector3::new(p[0], p[1], p[2]))
                .chain(rigid.iter().map(|r| Vector3::from(r.1)));
            for (o, p) in out.chunks_exact_mut(3).zip(points) {
                let q = r * p + tv;
                o.copy_from_slice(&[q.x as f32, q.y as f32, q.z as f32]);
            }
        },
    );
    take.valid.fill(true);
    take
}
