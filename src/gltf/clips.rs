//! New clips added to an existing asset file: one animation per take over the face's own
//! targets, beside the animations it has, with the head motion on its `head` node. Everything
//! else of the file (meshes, targets, materials, the other animations) is kept byte for byte;
//! the model in `extras.orthoblend` is written again, recording the new clips' takes.

use std::collections::BTreeSet;
use std::path::Path;

use serde::Serialize;
use serde_json::{json, Value};

use super::read::{encode_unit, Imported};
use super::rewrite::{self, f32_bytes, Added};
use crate::asset::{AssetModel, Clip, ClipInfo};
use crate::error::{Error, Result};
use crate::model::{Interpolation, Track};

/// What adding clips did to the file.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ClipsReport {
    /// Bytes written.
    pub bytes: u64,
    /// The clips added as new animations.
    pub added: Vec<String>,
    /// The clips that replaced an animation of the same name.
    pub replaced: Vec<String>,
    /// What was left out (head motion on a file without a `head` node).
    pub warnings: Vec<String>,
}

/// Writes `imported`'s file to `out` with `clips` (weights in sigmas, the model's blendshape
/// order) added as animations. A clip named like an animation of the file is refused, or with
/// `replace` takes that animation's place.
pub fn add_clips(imported: &Imported, clips: &[Clip], replace: bool, out: &Path) -> Result<ClipsReport> {
    crate::output::atomically(|o| add_clips_to(o, imported, clips, replace, out))
}

/// [`add_clips`], staged among a command's [`Outputs`](crate::output::Outputs).
pub fn add_clips_to(
    outputs: &mut crate::output::Outputs,
    imported: &Imported,
    clips: &[Clip],
    replace: bool,
    out: &Path,
) -> Result<ClipsReport> {
    let src = &imported.source;
    let mut root = src.json()?;
    rewrite::refuse_compressed(&root, src)?;
    let nodes = weight_nodes(&root, imported);
    let head = root["nodes"].as_array().and_then(|n| n.iter().position(|n| n["name"] == "head"));
    let mut infos = existing_clips(imported);
    let mut report = ClipsReport::default();
    let views_before = rewrite::views_of(&root);
    let mut added = Added::new(&root);
    let mut dead = BTreeSet::new();
    for clip in clips {
        let track = stored_track(imported, clip)?;
        if clip.head.is_some() && head.is_none() && report.warnings.is_empty() {
            report
                .warnings
                .push(format!("{}: no node is named 'head'; the head motion is left out", src.path.display()));
        }
        let anim = animation(&mut added, clip, &track, &nodes, head);
        let at = (root["animations"].as_array().into_iter().flatten()).position(|a| a["name"] == clip.name.as_str());
        match at {
            Some(_) if !replace => {
                return Err(Error::Invalid(format!(
                    "{} already has an animation named '{}': rename the take, or give --replace to replace it",
                    src.path.display(),
                    clip.name
                )))
            }
            Some(a) => {
                dead.extend(only_used_by(&root, a));
                root["animations"][a] = anim;
                report.replaced.push(clip.name.clone());
            }
            None => {
                match root["animations"].as_array_mut() {
                    Some(list) => list.push(anim),
                    None => root["animations"] = json!([anim]),
                }
                report.added.push(clip.name.clone());
            }
        }
        match infos.iter_mut().find(|c| c.name == clip.name) {
            Some(info) => *info = clip.info(),
            None => infos.push(clip.info()),
        }
    }
    rewrite::drop_accessors(&mut root, &mut added, &dead);
    let model = with_clips(&imported.model, infos);
    report.bytes = rewrite::finish(outputs, (root, src), added, &views_before, &model, out)?;
    Ok(report)
}

/// The nodes the face's weights animation drives (the face and its marker points).
fn weight_nodes(root: &Value, imported: &Imported) -> Vec<usize> {
    let mut nodes = Vec::new();
    for &(a, s) in &imported.weight_samplers {
        for c in root["animations"][a]["channels"].as_array().into_iter().flatten() {
            let node = c["target"]["node"].as_u64().map(|n| n as usize);
            if c["sampler"].as_u64() == Some(s as u64) && c["target"]["path"] == "weights" {
                nodes.extend(node.filter(|n| !nodes.contains(n)));
            }
        }
    }
    nodes
}

/// The takes of the clips the file has, as its model records them: its clips, or for an asset
/// of one take, the animation read with the model's frames and rate.
fn existing_clips(imported: &Imported) -> Vec<ClipInfo> {
    let m = &imported.model;
    if !m.clips.is_empty() {
        return m.clips.clone();
    }
    let rate = m.model.rate;
    let span = imported.weights.times.last().map_or(0, |&t| (t as f64 * rate).round() as usize + 1);
    vec![ClipInfo { name: imported.animation.clone(), frames: m.frames.unwrap_or(span), rate }]
}

/// The model with `clips` recorded: the first clip's frames, and every clip's take when there is
/// more than one (or the one is at another rate than the model's).
fn with_clips(model: &AssetModel, clips: Vec<ClipInfo>) -> AssetModel {
    let mut m = model.clone();
    m.frames = clips.first().map(|c| c.frames).or(m.frames);
    let one_at_model_rate = clips.len() == 1 && clips[0].rate == m.model.rate;
    m.clips = if one_at_model_rate { Vec::new() } else { clips };
    m
}

/// The clip's weights as the file stores them: in the face's target order (a target that shows
/// no blendshape at 0), in the asset's weight range, one key per frame or the reduced keys.
fn stored_track(imported: &Imported, clip: &Clip) -> Result<Track> {
    let n = clip.weights.names.len();
    let width = imported.names.len();
    if clip.weights.frames == 0 || n != imported.targets.of_blendshape.len() {
        return Err(Error::Invalid(format!(
            "clip '{}' has {} frames of {n} blendshapes; the asset's model has {}",
            clip.name,
            clip.weights.frames,
            imported.targets.of_blendshape.len()
        )));
    }
    let (times, interpolation, model_values) = match &clip.curve {
        None => (frame_times(clip), Interpolation::Linear, clip.weights.values.clone()),
        Some(curve) => {
            let keys = curve.to_cubic_spline();
            (keys.times, Interpolation::CubicSpline, keys.values)
        }
    };
    let mut values = vec![0f32; model_values.len() / n * width];
    for (from, to) in model_values.chunks_exact(n).zip(values.chunks_exact_mut(width)) {
        imported.targets.to_targets(from, to);
    }
    let mut track = Track { times, interpolation, width, values };
    encode_unit(&mut track, &imported.model.unit_ranges_for(&imported.targets));
    Ok(track)
}

/// The clip's frame times (seconds).
fn frame_times(clip: &Clip) -> Vec<f32> {
    (0..clip.weights.frames).map(|f| (f as f64 / clip.rate) as f32).collect()
}

/// The clip's animation, as the writer makes one: the weights of `nodes` on one sampler, the
/// head's rotation and translation on `head` at the frame times.
fn animation(added: &mut Added, clip: &Clip, track: &Track, nodes: &[usize], head: Option<usize>) -> Value {
    let times = |added: &mut Added, t: &[f32]| {
        let (lo, hi) = (t.first().copied().unwrap_or(0.0), t.last().copied().unwrap_or(0.0));
        let acc = json!({ "componentType": 5126, "type": "SCALAR", "count": t.len(), "min": [lo], "max": [hi] });
        added.accessor(acc, f32_bytes(t))
    };
    let floats = |added: &mut Added, v: &[f32], kind: &str, width: usize| {
        added.accessor(json!({ "componentType": 5126, "type": kind, "count": v.len() / width }), f32_bytes(v))
    };
    let input = times(added, &track.times);
    let (interpolation, frame_input) = match track.interpolation {
        Interpolation::CubicSpline => ("CUBICSPLINE", None),
        Interpolation::Linear => ("LINEAR", Some(input)),
        Interpolation::Step => ("STEP", None),
    };
    let output = floats(added, &track.values, "SCALAR", 1);
    let mut samplers = vec![json!({ "input": input, "interpolation": interpolation, "output": output })];
    let mut channels: Vec<Value> =
        nodes.iter().map(|&n| json!({ "sampler": 0, "target": { "node": n, "path": "weights" } })).collect();
    if let (Some(h), Some(node)) = (&clip.head, head) {
        let input = frame_input.unwrap_or_else(|| times(added, &frame_times(clip)));
        let r: Vec<f32> = h.rotations.iter().flatten().copied().collect();
        let t: Vec<f32> = h.translations.iter().flatten().copied().collect();
        for (data, kind, width, path) in [(&r, "VEC4", 4, "rotation"), (&t, "VEC3", 3, "translation")] {
            let output = floats(added, data, kind, width);
            samplers.push(json!({ "input": input, "interpolation": "LINEAR", "output": output }));
            channels.push(json!({ "sampler": samplers.len() - 1, "target": { "node": node, "path": path } }));
        }
    }
    json!({ "channels": channels, "name": clip.name, "samplers": samplers })
}

/// The accessors that only animation `a`'s samplers refer to: they go with it when it is
/// replaced.
fn only_used_by(root: &Value, a: usize) -> BTreeSet<usize> {
    let prefix = format!("/animations/{a}/");
    let refs = rewrite::accessor_refs(root);
    let mine: BTreeSet<usize> = refs.iter().filter(|r| r.0.starts_with(&prefix)).map(|r| r.1).collect();
    let elsewhere: BTreeSet<usize> = refs.iter().filter(|r| !r.0.starts_with(&prefix)).map(|r| r.1).collect();
    mine.difference(&elsewhere).copied().collect()
}
