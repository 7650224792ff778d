//! Reading an orthoblend asset back: the model it carries, the face's weight curves and the head
//! motion, as keyframe tracks to evaluate at any time.
//!
//! Handles `.glb` and `.gltf` with external `.bin` files; weight outputs in f32 or normalized
//! integers; STEP, LINEAR and CUBICSPLINE samplers; animations picked by name. Targets are
//! matched to the model's blendshapes by name, never by index.

use crate::asset::UnitRange;
use std::path::Path;

use crate::model::{Interpolation, Track};

use super::load::Source;
use crate::asset::{AssetModel, TargetMap};
use crate::error::{Error, Location, Result};

/// How the asset's target names line up with the model's blendshapes.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Matching {
    /// Blendshapes the asset has no target for (their weights are 0).
    pub missing: Vec<String>,
    /// Targets the model does not know (ignored).
    pub extra: Vec<String>,
    /// `(model name, asset name)` where a missing blendshape's place holds an extra target:
    /// probably renamed by a tool. Reported, never matched.
    pub renamed: Vec<(String, String)>,
}

/// What reconstruction and editing need from an asset.
pub struct Imported {
    /// The model carried in `extras.orthoblend` (or given).
    pub model: AssetModel,
    /// The face mesh's target names, in target order.
    pub names: Vec<String>,
    /// The face's weights in sigmas (decoded from the asset's weight range), `width = names.len()`.
    pub weights: Track,
    /// The head node's rotation, when animated.
    pub head_rotation: Option<Track>,
    /// The head node's translation, when animated.
    pub head_translation: Option<Track>,
    /// The animation read.
    pub animation: String,
    /// Every animation in the file, by name.
    pub animations: Vec<String>,
    /// Targets against blendshapes: what is missing, extra or renamed.
    pub matching: Matching,
    /// Which target shows which of the model's blendshapes.
    pub targets: TargetMap,
    /// What the reader noticed about the file (clamped weights, ...).
    pub warnings: Vec<String>,
    /// The file itself, for writing it back with new weights.
    pub source: Source,
    /// `(animation, sampler)` of every channel that drives weights with the face's target names.
    pub(crate) weight_samplers: Vec<(usize, usize)>,
}

impl Imported {
    /// The frame count (when the model records it) and the rate of the take behind the
    /// animation read: its clip's, or the model's for an asset of one take.
    pub fn take_frames(&self) -> (Option<usize>, f64) {
        match self.model.clip_frames(&self.animation) {
            Some((frames, rate)) => (Some(frames), rate),
            None => (None, self.model.model.rate),
        }
    }
}

/// Reads an orthoblend asset's model, weights and head motion.
pub fn import(path: &Path, animation: Option<&str>) -> Result<Imported> {
    import_with_model(path, animation, None)
}

/// The model an asset carries in `extras.orthoblend` (and its binary buffer view).
pub fn read_model(path: &Path) -> Result<AssetModel> {
    super::model::read(&Source::open(path)?)
}

/// Reads a channel's track through our own accessor decoding, checking its shape.
pub(crate) fn track(src: &Source, c: &gltf::animation::Channel, width: usize) -> Result<Track> {
    let bad = |msg: String| Error::format(&src.path, Location::File, msg);
    let s = c.sampler();
    let times = src.read(&s.input())?;
    let values = src.read(&s.output())?;
    let interpolation = match s.interpolation() {
        gltf::animation::Interpolation::Step => Interpolation::Step,
        gltf::animation::Interpolation::Linear => Interpolation::Linear,
        gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
    };
    let per_key = if interpolation == Interpolation::CubicSpline { 3 * width } else { width };
    if values.len() != times.len() * per_key {
        return Err(bad(format!(
            "animation output (accessor {}) has {} values for {} keys of {per_key}",
            s.output().index(),
            values.len(),
            times.len()
        )));
    }
    if times.windows(2).any(|w| w[1] <= w[0]) || times.iter().any(|t| !t.is_finite()) {
        return Err(bad(format!("animation input (accessor {}) is not strictly increasing", s.input().index())));
    }
    Ok(Track { times, interpolation, width, values })
}

/// As [`import`], with the model taken from `model` when given.
pub fn import_with_model(path: &Path, animation: Option<&str>, model: Option<AssetModel>) -> Result<Imported> {
    import_source(Source::open(path)?, animation, model)
}

/// The asset an edit of clip `animation` is compared with (the original of `--reference`): its
/// clip of that name when it has one, else the animation [`import`] reads by default.
pub fn import_reference(path: &Path, animation: &str, model: Option<AssetModel>) -> Result<Imported> {
    let source = Source::open(path)?;
    let has = source.doc.animations().any(|a| a.name() == Some(animation));
    import_source(source, Some(animation).filter(|_| has), model)
}

fn import_source(source: Source, animation: Option<&str>, model: Option<AssetModel>) -> Result<Imported> {
    let path = source.path.clone();
    let bad = |msg: String| Error::format(&path, Location::File, msg);
    let doc = &source.doc;
    let model = match model {
        Some(m) => m,
        None => super::model::read(&source)?,
    };
    let wanted = model.blendshape_names();
    // The face: the mesh whose target names cover the most blendshapes.
    let face = doc
        .meshes()
        .max_by_key(|m| {
            source.target_names(m).iter().filter(|n| wanted.contains(n)).count() * 2
                + usize::from(m.name() == Some("face"))
        })
        .ok_or_else(|| bad("the file has no meshes".into()))?;
    let names = source.target_names(&face);
    if !names.iter().any(|n| wanted.contains(n)) {
        return Err(bad(format!(
            "no mesh has the model's target names (like '{}'); its meshes have {}",
            wanted.first().cloned().unwrap_or_default(),
            doc.meshes().map(|m| format!("{} targets", source.target_names(&m).len())).collect::<Vec<_>>().join(", ")
        )));
    }
    let face_nodes: Vec<usize> =
        doc.nodes().filter(|n| n.mesh().is_some_and(|m| m.index() == face.index())).map(|n| n.index()).collect();
    let drives_face = |c: &gltf::animation::Channel| {
        face_nodes.contains(&c.target().node().index())
            && c.target().property() == gltf::animation::Property::MorphTargetWeights
    };
    let animations: Vec<String> =
        doc.animations().map(|a| a.name().map(String::from).unwrap_or_else(|| format!("#{}", a.index()))).collect();
    let anim = match animation {
        Some(name) => doc
            .animations()
            .find(|a| a.name() == Some(name) || format!("#{}", a.index()) == name)
            .ok_or_else(|| bad(format!("no animation named '{name}' (the file has: {})", animations.join(", "))))?,
        None => doc
            .animations()
            .find(|a| a.channels().any(|c| drives_face(&c)))
            .ok_or_else(|| bad("no animation drives the face's weights".into()))?,
    };
    let weights_channel = anim
        .channels()
        .find(drives_face)
        .ok_or_else(|| bad(format!("animation '{}' does not drive the face's weights", anim.name().unwrap_or(""))))?;
    let mut weights = track(&source, &weights_channel, names.len())?;
    let mut warnings = source.notes.clone();
    let out = weights_channel.sampler().output();
    let unsigned = matches!(out.data_type(), gltf::accessor::DataType::U8 | gltf::accessor::DataType::U16);
    if out.normalized() && unsigned && model.unit_ranges.is_none() {
        warnings.push(format!(
            "the weights are stored as unsigned normalized integers ({:?}), which cannot hold the negative \
             weights of a sigma-range asset: a tool clamped them to [0, 1]. Build with `--weights unit` (the default, \
             not `--weights sigma`) for such tools",
            out.data_type()
        ));
    }
    // Every weights channel of a mesh with the same target names (the face's primitives and the
    // markers) is rewritten together when the file is written back.
    let weight_samplers = anim
        .channels()
        .filter(|c| {
            c.target().property() == gltf::animation::Property::MorphTargetWeights
                && c.target().node().mesh().is_some_and(|m| source.target_names(&m) == names)
        })
        .map(|c| (anim.index(), c.sampler().index()))
        .collect();
    let targets = TargetMap::new(&wanted, &names);
    if model.unit_ranges.is_some() {
        decode_unit(&mut weights, &model.unit_ranges_for(&targets));
    }
    let mut matching = Matching {
        missing: wanted.iter().filter(|n| !names.contains(n)).cloned().collect(),
        extra: names.iter().filter(|n| !wanted.contains(n)).cloned().collect(),
        renamed: Vec::new(),
    };
    for (j, w) in wanted.iter().enumerate() {
        if let Some(n) = names.get(j).filter(|n| matching.missing.contains(w) && matching.extra.contains(n)) {
            matching.renamed.push((w.clone(), n.clone()));
        }
    }
    let head = doc.nodes().find(|n| n.name() == Some("head")).map(|n| n.index());
    let head_track = |p: gltf::animation::Property, width: usize| -> Result<Option<Track>> {
        anim.channels()
            .find(|c| Some(c.target().node().index()) == head && c.target().property() == p)
            .map(|c| track(&source, &c, width))
            .transpose()
    };
    let head_rotation = head_track(gltf::animation::Property::Rotation, 4)?;
    let head_translation = head_track(gltf::animation::Property::Translation, 3)?;
    let animation = anim.name().unwrap_or("").to_string();
    Ok(Imported {
        head_rotation,
        head_translation,
        model,
        names,
        weights,
        animation,
        animations,
        matching,
        targets,
        warnings,
        weight_samplers,
        source,
    })
}

impl Imported {
    /// `weights` (sigmas) as a reader of this asset written with them gets them back: through
    /// the asset's f32 unit range and back, so that what is computed from it in memory (the
    /// studio's export) is what is computed from the saved file (`reconstruct`), to the bit.
    pub fn as_stored(&self, weights: &Track) -> Track {
        let mut t = weights.clone();
        if self.model.unit_ranges.is_some() {
            let ranges = self.model.unit_ranges_for(&self.targets);
            encode_unit(&mut t, &ranges);
            decode_unit(&mut t, &ranges);
        }
        t
    }
}

/// Unit-range weights back to sigmas, per target (`None`: left as is).
pub(crate) fn decode_unit(t: &mut Track, ranges: &[Option<UnitRange>]) {
    unit_map(t, ranges, UnitRange::decode, UnitRange::decode_slope);
}

/// Sigmas to unit-range weights, the inverse of [`decode_unit`].
pub(crate) fn encode_unit(t: &mut Track, ranges: &[Option<UnitRange>]) {
    unit_map(t, ranges, UnitRange::encode, UnitRange::encode_slope);
}

/// Maps a track's values with `value` and its CUBICSPLINE tangents with `tangent`, per channel.
fn unit_map(
    t: &mut Track,
    ranges: &[Option<UnitRange>],
    value: fn(UnitRange, f64) -> f64,
    tangent: fn(UnitRange, f64) -> f64,
) {
    let w = t.width;
    let cubic = t.interpolation == Interpolation::CubicSpline;
    for (i, v) in t.values.iter_mut().enumerate() {
        let (slot, c) = ((i / w) % 3, i % w);
        if let Some(r) = ranges[c] {
            let f = if !cubic || slot == 1 { value } else { tangent };
            *v = f(r, *v as f64) as f32;
        }
    }
}
