//! The asset: the face, its morph targets, the marker points, the weight animation and head
//! motion, in the mesh's own frame in metres, with the model that turns weights back into mocap.
//!
//! It belongs to no stage: `build` makes one, the glTF writer writes one, and the round trip
//! (edit, reconstruct, studio, diff) reads the model it carries.

pub mod motion;
mod rig;
mod spill;
mod targets;
mod unit;

use serde::Serialize;

use crate::error::Problems;
use crate::mesh::{self, Material};
use crate::mocap::Units;
use crate::model::{CatmullRom, Model, Weights};

pub use rig::{RigClip, RigModel};
pub use spill::{ClipSource, ClipSpill};
pub use targets::TargetMap;
pub use unit::{UnitRange, UNIT_HEADROOM};

/// One glTF primitive: the triangles of one material, vertices split where UVs or normals differ.
#[derive(Debug, Clone)]
pub struct Primitive {
    /// Material index into [`Asset::materials`].
    pub material: Option<usize>,
    /// `vertices x 3` positions of the base face (m).
    pub positions: Vec<f32>,
    /// `vertices x 3` unit normals of the base face.
    pub normals: Vec<f32>,
    /// `vertices x 2` UVs (glTF convention, V down), when the OBJ has them.
    pub uvs: Option<Vec<f32>>,
    /// The OBJ vertex of each vertex (exact as f32 below 2^24).
    pub obj_vertex: Vec<u32>,
    /// Triangle indices.
    pub indices: Vec<u32>,
}

/// Per frame head rotation (quaternion x y z w) and translation (m), in the mesh frame.
#[derive(Debug, Clone)]
pub struct HeadTrack {
    /// Rotations.
    pub rotations: Vec<[f32; 4]>,
    /// Translations.
    pub translations: Vec<[f32; 3]>,
}

/// One take's animation in an asset: the weights of its frames (or their reduced keys) and its
/// head motion, named by the take. An asset of many takes has one clip per take over the same
/// face and targets.
#[derive(Debug, Clone)]
pub struct Clip {
    /// The animation's name: the take's file stem.
    pub name: String,
    /// Per frame weights, as stored (sigmas, or unit range).
    pub weights: Weights,
    /// The weight curves as reduced Catmull-Rom keys, when asked for.
    pub curve: Option<CatmullRom>,
    /// Frame rate (Hz).
    pub rate: f64,
    /// The head motion in the mesh frame, when exported.
    pub head: Option<HeadTrack>,
}

impl Clip {
    /// What reconstruction needs to know of the clip to write its take's frames back.
    pub fn info(&self) -> ClipInfo {
        ClipInfo { name: self.name.clone(), frames: self.weights.frames, rate: self.rate }
    }

    /// Per blendshape, the largest absolute weight of the clip's frames and of its keys, as
    /// stored: what a weight range has to cover.
    pub fn peak_weights(&self) -> Vec<f64> {
        let n = self.weights.names.len();
        let mut peak = vec![0f64; n];
        for frame in self.weights.values.chunks_exact(n.max(1)) {
            for (p, &w) in peak.iter_mut().zip(frame) {
                *p = p.max((w as f64).abs());
            }
        }
        for key in self.curve.iter().flat_map(|c| c.values.chunks_exact(n.max(1))) {
            for (p, &w) in peak.iter_mut().zip(key) {
                *p = p.max(w.abs());
            }
        }
        peak
    }
}

/// A clip's take as the asset's model records it: reconstruction writes exactly its frames.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct ClipInfo {
    /// The animation's name.
    pub name: String,
    /// Frames of the take.
    pub frames: usize,
    /// The take's frame rate (Hz).
    pub rate: f64,
}

/// Everything the glTF writer needs.
#[derive(Debug, Clone)]
pub struct Asset {
    /// Blendshape names.
    pub names: Vec<String>,
    /// Face primitives.
    pub primitives: Vec<Primitive>,
    /// Per target, per OBJ vertex position deltas (m), `obj vertices x 3`.
    pub target_positions: Vec<Vec<f32>>,
    /// Per target, per OBJ vertex normal deltas.
    pub target_normals: Vec<Vec<f32>>,
    /// Materials.
    pub materials: Vec<Material>,
    /// Marker labels (model order).
    pub marker_labels: Vec<String>,
    /// Mean marker positions in the mesh frame (m).
    pub marker_positions: Vec<f32>,
    /// Per target, marker deltas (m).
    pub marker_targets: Vec<Vec<f32>>,
    /// The meshes' default weights (the mean face).
    pub default_weights: Vec<f32>,
    /// One animation per take, in order.
    pub clips: Vec<Clip>,
    /// The model and the maps that travel in the asset.
    pub model: AssetModel,
}

/// The model data carried in the asset (`extras.orthoblend`). It deserialises only through
/// [`AssetModel::check`], so a model whose sizes or indices disagree cannot be had from a file.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
#[serde(try_from = "UncheckedModel")]
pub struct AssetModel {
    /// Format version of this block.
    pub version: u32,
    /// The blendshape model (stabilized capture frame, mocap units).
    pub model: Model,
    /// Capture (stabilized) to mesh (mesh units).
    pub similarity: mesh::Similarity,
    /// Units of the mesh.
    pub mesh_units: Units,
    /// Metres per mesh unit (glTF is in metres).
    pub meters_per_mesh_unit: f64,
    /// Per blendshape `R` (sigmas) when the weights are stored in the unit range
    /// ([`UnitRange`]); absent: weights in sigmas.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit_ranges: Option<Vec<f64>>,
    /// Frames of the capture, so that reconstruction writes exactly its frame times (of the
    /// first clip, at the model's rate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<usize>,
    /// Every clip's take, when the asset has more than one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub clips: Vec<ClipInfo>,
    /// For the user's own rig driven by the capture: its shapes at the markers. The rig's
    /// weights are then the asset's, and the region model only names the markers and the head
    /// motion's reference.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig: Option<RigModel>,
}

/// The version of `extras.orthoblend` this orthoblend writes, and the newest it reads.
pub const MODEL_VERSION: u32 = 1;

/// `extras.orthoblend` as read, before [`AssetModel::check`].
#[derive(serde::Deserialize)]
pub(crate) struct UncheckedModel {
    version: u32,
    model: Model,
    similarity: mesh::Similarity,
    mesh_units: Units,
    meters_per_mesh_unit: f64,
    #[serde(default)]
    unit_ranges: Option<Vec<f64>>,
    #[serde(default)]
    frames: Option<usize>,
    #[serde(default)]
    clips: Vec<ClipInfo>,
    #[serde(default)]
    rig: Option<RigModel>,
}

impl TryFrom<UncheckedModel> for AssetModel {
    type Error = String;

    fn try_from(u: UncheckedModel) -> Result<AssetModel, String> {
        let model = AssetModel::unchecked(u);
        model.check()?;
        Ok(model)
    }
}

impl AssetModel {
    /// The model as read, for the reader to check with every problem's place.
    pub(crate) fn unchecked(u: UncheckedModel) -> AssetModel {
        AssetModel {
            version: u.version,
            model: u.model,
            similarity: u.similarity,
            mesh_units: u.mesh_units,
            meters_per_mesh_unit: u.meters_per_mesh_unit,
            unit_ranges: u.unit_ranges,
            frames: u.frames,
            clips: u.clips,
            rig: u.rig,
        }
    }
}

/// How an asset stores its weights; every command speaks sigmas either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WeightRange {
    /// In [0, 1], 0.5 = the mean face (see [`UnitRange`]): what every client keeps (Blender's
    /// sliders and gltfpack's 8-bit weights clamp to [0, 1]).
    #[default]
    Unit,
    /// In standard deviations of the capture, 0 = the mean face.
    Sigma,
}

impl Asset {
    /// Clip `clip`'s per-frame weights in sigmas, whatever range the asset stores.
    pub fn sigma_weights(&self, clip: usize) -> Weights {
        let mut w = self.clips[clip].weights.clone();
        if let Some(ranges) = &self.model.unit_ranges {
            let n = w.names.len();
            for frame in w.values.chunks_exact_mut(n) {
                for (v, &r) in frame.iter_mut().zip(ranges) {
                    *v = UnitRange(r).decode(*v as f64) as f32;
                }
            }
        }
        w
    }

    /// Re-expresses a sigma-range asset with weights in [0, 1]: target `j` scaled by `2 R_j` and
    /// the base moved by `-R_j` of it, so `u = 0.5` everywhere is the mean face and every
    /// captured weight lies inside the range ([`UnitRange::covering`]).
    pub fn to_unit_range(&mut self) {
        let mut peak = vec![0f64; self.names.len()];
        for clip in &self.clips {
            for (p, c) in peak.iter_mut().zip(clip.peak_weights()) {
                *p = p.max(c);
            }
        }
        self.to_unit_range_covering(&peak);
    }

    /// [`Asset::to_unit_range`] with ranges covering `peak` (per blendshape, the largest
    /// absolute weight in sigmas): for clips kept elsewhere, which then need
    /// [`Clip::to_unit_range`] with the ranges returned.
    pub fn to_unit_range_covering(&mut self, peak: &[f64]) -> Vec<UnitRange> {
        let n = self.names.len();
        let ranges: Vec<UnitRange> = (0..n).map(|j| UnitRange::covering(peak.get(j).copied().unwrap_or(0.0))).collect();
        for (j, &UnitRange(r)) in ranges.iter().enumerate() {
            self.scale_target(j, r as f32);
        }
        // glTF normals are unit vectors; viewers normalise after morphing anyway.
        for prim in &mut self.primitives {
            for nrm in prim.normals.chunks_exact_mut(3) {
                let l = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt().max(f32::MIN_POSITIVE);
                nrm.iter_mut().for_each(|x| *x /= l);
            }
        }
        for clip in &mut self.clips {
            clip.to_unit_range(&ranges);
        }
        self.default_weights = vec![0.5; n];
        self.model.unit_ranges = Some(ranges.iter().map(|r| r.0).collect());
        ranges
    }

    /// Moves the base by `-r` of target `j` and scales the target by `2 r`.
    fn scale_target(&mut self, j: usize, r: f32) {
        let r2 = 2.0 * r;
        for prim in &mut self.primitives {
            for (i, &v) in prim.obj_vertex.iter().enumerate() {
                let v = v as usize;
                for a in 0..3 {
                    prim.positions[i * 3 + a] -= r * self.target_positions[j][v * 3 + a];
                    prim.normals[i * 3 + a] -= r * self.target_normals[j][v * 3 + a];
                }
            }
        }
        for (p, d) in self.marker_positions.iter_mut().zip(&self.marker_targets[j]) {
            *p -= r * d;
        }
        self.target_positions[j].iter_mut().for_each(|x| *x *= r2);
        self.target_normals[j].iter_mut().for_each(|x| *x *= r2);
        self.marker_targets[j].iter_mut().for_each(|x| *x *= r2);
    }
}

impl Clip {
    /// Moves the clip's weights and keys from sigmas into the unit range of each blendshape.
    pub fn to_unit_range(&mut self, ranges: &[UnitRange]) {
        let n = ranges.len();
        for frame in self.weights.values.chunks_exact_mut(n) {
            for (w, r) in frame.iter_mut().zip(ranges) {
                *w = r.encode(*w as f64) as f32;
            }
        }
        if let Some(c) = &mut self.curve {
            for key in c.values.chunks_exact_mut(n) {
                for (w, r) in key.iter_mut().zip(ranges) {
                    *w = r.encode(*w);
                }
            }
            for key in c.slopes.chunks_exact_mut(n).chain(c.out_slopes.chunks_exact_mut(n)) {
                for (m, r) in key.iter_mut().zip(ranges) {
                    *m = r.encode_slope(*m);
                }
            }
        }
    }
}

impl AssetModel {
    /// The frame count and rate of animation `name`'s take: from the clips the model records,
    /// or, for an asset of one take, its frames at the model's rate. `None` when unknown.
    pub fn clip_frames(&self, name: &str) -> Option<(usize, f64)> {
        if self.clips.is_empty() {
            return self.frames.map(|f| (f, self.model.rate));
        }
        self.clips.iter().find(|c| c.name == name).map(|c| (c.frames, c.rate))
    }

    /// Checks that the model and what goes with it agree (see [`Model::check`]); the error
    /// names the first problem and how many more there are.
    pub fn check(&self) -> Result<(), String> {
        let mut out = Problems::default();
        self.problems(&mut out);
        out.into_message()
    }

    /// Every disagreement of the model and what goes with it (a unit range per blendshape, a
    /// finite similarity and mesh scale, the clips' takes, the rig's arrays), at JSON paths
    /// under `extras.orthoblend`.
    pub(crate) fn problems(&self, out: &mut Problems) {
        const AT: &str = "extras.orthoblend";
        self.model.problems(&format!("{AT}.model"), out);
        if let Some(r) = &self.rig {
            r.problems(self.model.markers.len(), &format!("{AT}.rig"), out);
        }
        let count = self.blendshape_names().len();
        if let Some(r) = &self.unit_ranges {
            if r.len() != count {
                let expected = format!("{count} (one per blendshape)");
                out.push(format!("{AT}.unit_ranges"), format!("{} ranges", r.len()), Some(expected));
            }
            if let Some((i, x)) = r.iter().enumerate().find(|(_, x)| !(x.is_finite() && **x > 0.0)) {
                out.push(format!("{AT}.unit_ranges[{i}]"), x.to_string(), Some("a range above 0 sigmas".into()));
            }
        }
        let s = &self.similarity;
        let mut numbers = [s.scale].into_iter().chain(s.rotation.iter().flatten().copied()).chain(s.translation);
        if numbers.any(|x| !x.is_finite()) || s.scale <= 0.0 {
            out.push(format!("{AT}.similarity"), "a scale of 0 or less, or a number that is not finite", None);
        }
        if !(self.meters_per_mesh_unit.is_finite() && self.meters_per_mesh_unit > 0.0) {
            let found = self.meters_per_mesh_unit.to_string();
            out.push(format!("{AT}.meters_per_mesh_unit"), found, Some("a length above 0 m".into()));
        }
        if self.frames == Some(0) {
            out.push(format!("{AT}.frames"), "0", Some("the take's frames, at least 1".into()));
        }
        for (i, c) in self.clips.iter().enumerate() {
            if c.frames == 0 {
                out.push(format!("{AT}.clips[{i}].frames"), "0", Some("the take's frames, at least 1".into()));
            }
            if !(c.rate.is_finite() && c.rate > 0.0) {
                out.push(format!("{AT}.clips[{i}].rate"), c.rate.to_string(), Some("a frame rate above 0 Hz".into()));
            }
            if let Some(k) = self.clips[..i].iter().position(|o| o.name == c.name) {
                let found = format!("'{}' again", crate::error::quote(&c.name));
                out.push(format!("{AT}.clips[{i}].name"), found, Some(format!("a name not taken (clips[{k}] has it)")));
            }
        }
    }

    /// The unit range of each asset target, through `targets` (asset target to blendshape);
    /// `None` for a target the model does not know and for every target of a sigma-range asset.
    pub fn unit_ranges_for(&self, targets: &TargetMap) -> Vec<Option<UnitRange>> {
        let Some(ranges) = &self.unit_ranges else { return vec![None; targets.of_target.len()] };
        targets.of_target.iter().map(|j| j.and_then(|j| ranges.get(j).map(|&r| UnitRange(r)))).collect()
    }

    /// The matching of the model's blendshapes with an asset's `targets` (by name).
    pub fn target_map(&self, targets: &[String]) -> TargetMap {
        TargetMap::new(&self.blendshape_names(), targets)
    }

    /// What the asset's weights drive: the rig's shapes, or the model's blendshapes.
    pub fn blendshape_names(&self) -> Vec<String> {
        match &self.rig {
            Some(r) => r.names.clone(),
            None => self.model.blendshape_names(),
        }
    }
}
