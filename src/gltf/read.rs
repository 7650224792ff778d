//! Reading an orthoblend asset back: the model it carries, the face's weight curves and the head
//! motion, as keyframe tracks to evaluate at any time.
//!
//! Handles `.glb` and `.gltf` with external `.bin` files; weight outputs in f32 or normalized
//! integers; STEP, LINEAR and CUBICSPLINE samplers; animations picked by name. Targets are
//! matched to the model's blendshapes by name, never by index.

use std::path::Path;

use crate::build::AssetModel;
use crate::error::{Error, Location, Result};

/// A sampler's interpolation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Hold the previous key.
    Step,
    /// Linear (rotations: spherical).
    Linear,
    /// Cubic Hermite with in- and out-tangents per key.
    CubicSpline,
}

/// A keyframe track of `width` values per key.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Key times (seconds).
    pub times: Vec<f32>,
    /// How to interpolate.
    pub interpolation: Interpolation,
    /// Values per key.
    pub width: usize,
    /// `keys x width`, or `keys x 3 x width` for CUBICSPLINE (in-tangent, value, out-tangent).
    pub values: Vec<f32>,
}

impl Track {
    /// The track at time `t` (held constant outside the keys).
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let w = self.width;
        let n = self.times.len();
        let cubic = self.interpolation == Interpolation::CubicSpline;
        let value = |k: usize, c: usize| -> f64 {
            if cubic {
                self.values[(k * 3 + 1) * w + c] as f64
            } else {
                self.values[k * w + c] as f64
            }
        };
        if n == 0 {
            out.fill(0.0);
            return;
        }
        let key = |k: usize| self.times[k] as f64;
        if n == 1 || t <= key(0) {
            (0..w).for_each(|c| out[c] = value(0, c));
            return;
        }
        if t >= key(n - 1) {
            (0..w).for_each(|c| out[c] = value(n - 1, c));
            return;
        }
        let k = self.times.partition_point(|&x| x as f64 <= t) - 1;
        let td = key(k + 1) - key(k);
        let s = (t - key(k)) / td;
        for (c, o) in out.iter_mut().enumerate() {
            *o = match self.interpolation {
                Interpolation::Step => value(k, c),
                Interpolation::Linear => value(k, c) + s * (value(k + 1, c) - value(k, c)),
                Interpolation::CubicSpline => {
                    let b = self.values[(k * 3 + 2) * w + c] as f64;
                    let a = self.values[(k + 1) * 3 * w + c] as f64;
                    let (s2, s3) = (s * s, s * s * s);
                    (2.0 * s3 - 3.0 * s2 + 1.0) * value(k, c)
                        + td * (s3 - 2.0 * s2 + s) * b
                        + (-2.0 * s3 + 3.0 * s2) * value(k + 1, c)
                        + td * (s3 - s2) * a
                }
            };
        }
    }

    /// A rotation track (x y z w) at time `t`: spherical between LINEAR keys, normalised.
    pub fn eval_rotation(&self, t: f64) -> [f64; 4] {
        let mut q = [0.0; 4];
        if self.interpolation == Interpolation::Linear && self.times.len() > 1 {
            let n = self.times.len();
            let k = self.times.partition_point(|&x| (x as f64) <= t).saturating_sub(1).min(n - 2);
            let (t0, t1) = (self.times[k] as f64, self.times[k + 1] as f64);
            let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
            let q0 = nalgebra::UnitQuaternion::from_quaternion(quat(&self.values[k * 4..k * 4 + 4]));
            let q1 = nalgebra::UnitQuaternion::from_quaternion(quat(&self.values[(k + 1) * 4..(k + 1) * 4 + 4]));
            let r = q0.slerp(&q1, s);
            return [r.i, r.j, r.k, r.w];
        }
        self.eval(t, &mut q);
        let l = q.iter().map(|x| x * x).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
        q.map(|x| x / l)
    }
}

fn quat(v: &[f32]) -> nalgebra::Quaternion<f64> {
    nalgebra::Quaternion::new(v[3] as f64, v[0] as f64, v[1] as f64, v[2] as f64)
}

/// What reconstruction needs from an asset.
#[derive(Debug, Clone)]
pub struct Imported {
    /// The model carried in `extras.orthoblend`.
    pub model: AssetModel,
    /// The face mesh's target names, in target order.
    pub names: Vec<String>,
    /// The face's weights, `width = names.len()`.
    pub weights: Track,
    /// The head node's rotation, when animated.
    pub head_rotation: Option<Track>,
    /// The head node's translation, when animated.
    pub head_translation: Option<Track>,
    /// The animation read.
    pub animation: String,
}

/// Decodes standard base64 (padding optional, whitespace ignored).
fn base64(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in s.bytes().filter(|c| !c.is_ascii_whitespace() && *c != b'=') {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return None,
        } as u32;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

/// Reads an orthoblend asset's model, weights and head motion. `model_from` supplies the model
/// when a tool dropped it from the edited file (the original asset).
pub fn import(path: &Path, animation: Option<&str>) -> Result<Imported> {
    import_with_model(path, animation, None)
}

/// The model an asset carries in `extras.orthoblend`.
pub fn read_model(path: &Path) -> Result<AssetModel> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let gltf = gltf::Gltf::from_slice_without_validation(&bytes)
        .map_err(|e| Error::format(path, Location::File, format!("not a readable glTF file: {e}")))?;
    model_of(path, &gltf.document)
}

fn model_of(path: &Path, doc: &gltf::Document) -> Result<AssetModel> {
    let bad = |msg: String| Error::format(path, Location::File, msg);
    let extras = doc
        .as_json()
        .extras
        .as_ref()
        .ok_or_else(|| bad("no extras.orthoblend: not an orthoblend asset (give --model)".into()))?;
    let value: serde_json::Value = serde_json::from_str(extras.get()).map_err(|e| bad(format!("extras: {e}")))?;
    serde_json::from_value(
        value.get("orthoblend").cloned().ok_or_else(|| bad("no extras.orthoblend (give --model)".into()))?,
    )
    .map_err(|e| bad(format!("extras.orthoblend: {e}")))
}

/// As [`import`], with the model taken from `model` when given.
pub fn import_with_model(path: &Path, animation: Option<&str>, model: Option<AssetModel>) -> Result<Imported> {
    let bad = |msg: String| Error::format(path, Location::File, msg);
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let gltf =
        gltf::Gltf::from_slice_without_validation(&bytes).map_err(|e| bad(format!("not a readable glTF file: {e}")))?;
    let doc = &gltf.document;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for b in doc.buffers() {
        buffers.push(match b.source() {
            gltf::buffer::Source::Bin => gltf.blob.clone().ok_or_else(|| bad("the GLB has no binary chunk".into()))?,
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                let data = uri
                    .split_once(";base64,")
                    .map(|(_, d)| d)
                    .ok_or_else(|| bad("a data URI that is not base64".into()))?;
                base64(data).ok_or_else(|| bad("a data URI with invalid base64".into()))?
            }
            gltf::buffer::Source::Uri(uri) => {
                let p = dir.join(uri);
                std::fs::read(&p).map_err(|e| Error::io(&p, e))?
            }
        });
    }
    let get = |b: gltf::Buffer| buffers.get(b.index()).map(|v| v.as_slice());
    let model = match model {
        Some(m) => m,
        None => model_of(path, doc)?,
    };
    let wanted = model.model.blendshape_names();
    // The face: the mesh whose target names cover the most blendshapes.
    let target_names = |m: &gltf::Mesh| -> Vec<String> {
        m.extras()
            .as_ref()
            .and_then(|x| serde_json::from_str::<serde_json::Value>(x.get()).ok())
            .and_then(|v| {
                v["targetNames"].as_array().map(|a| a.iter().filter_map(|s| s.as_str().map(String::from)).collect())
            })
            .unwrap_or_default()
    };
    let face = doc
        .meshes()
        .max_by_key(|m| {
            target_names(m).iter().filter(|n| wanted.contains(n)).count() * 2 + usize::from(m.name() == Some("face"))
        })
        .ok_or_else(|| bad("the file has no meshes".into()))?;
    let names = target_names(&face);
    if !names.iter().any(|n| wanted.contains(n)) {
        return Err(bad(format!(
            "no mesh has the model's target names (like '{}')",
            wanted.first().cloned().unwrap_or_default()
        )));
    }
    let face_nodes: Vec<usize> =
        doc.nodes().filter(|n| n.mesh().is_some_and(|m| m.index() == face.index())).map(|n| n.index()).collect();
    let drives = |a: &gltf::Animation| {
        a.channels().any(|c| {
            face_nodes.contains(&c.target().node().index())
                && c.target().property() == gltf::animation::Property::MorphTargetWeights
        })
    };
    let anim = match animation {
        Some(name) => doc
            .animations()
            .find(|a| a.name() == Some(name))
            .ok_or_else(|| bad(format!("no animation named '{name}'")))?,
        None => doc.animations().find(drives).ok_or_else(|| bad("no animation drives the face's weights".into()))?,
    };
    let track = |c: &gltf::animation::Channel, width: usize| -> Result<Track> {
        let r = c.reader(get);
        let times: Vec<f32> = r.read_inputs().ok_or_else(|| bad("an animation input cannot be read".into()))?.collect();
        use gltf::animation::util::ReadOutputs;
        let values: Vec<f32> = match r.read_outputs().ok_or_else(|| bad("an animation output cannot be read".into()))? {
            ReadOutputs::MorphTargetWeights(w) => w.into_f32().collect(),
            ReadOutputs::Rotations(q) => q.into_f32().flatten().collect(),
            ReadOutputs::Translations(t) => t.flatten().collect(),
            ReadOutputs::Scales(s) => s.flatten().collect(),
        };
        let interpolation = match c.sampler().interpolation() {
            gltf::animation::Interpolation::Step => Interpolation::Step,
            gltf::animation::Interpolation::Linear => Interpolation::Linear,
            gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
        };
        let per_key = if interpolation == Interpolation::CubicSpline { 3 * width } else { width };
        if values.len() != times.len() * per_key {
            return Err(bad(format!(
                "animation output has {} values for {} keys of {per_key}",
                values.len(),
                times.len()
            )));
        }
        Ok(Track { times, interpolation, width, values })
    };
    let weights_channel = anim
        .channels()
        .find(|c| {
            face_nodes.contains(&c.target().node().index())
                && c.target().property() == gltf::animation::Property::MorphTargetWeights
        })
        .ok_or_else(|| bad(format!("animation '{}' does not drive the face's weights", anim.name().unwrap_or(""))))?;
    let weights = track(&weights_channel, names.len())?;
    let head = doc.nodes().find(|n| n.name() == Some("head")).map(|n| n.index());
    let head_track = |p: gltf::animation::Property, width: usize| -> Result<Option<Track>> {
        anim.channels()
            .find(|c| Some(c.target().node().index()) == head && c.target().property() == p)
            .map(|c| track(&c, width))
            .transpose()
    };
    Ok(Imported {
        head_rotation: head_track(gltf::animation::Property::Rotation, 4)?,
        head_translation: head_track(gltf::animation::Property::Translation, 3)?,
        model,
        names,
        weights,
        animation: anim.name().unwrap_or("").to_string(),
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_decodes() {
        assert_eq!(super::base64("aGVsbG8gd29ybGQ=").unwrap(), b"hello world");
        assert_eq!(super::base64("AAEC").unwrap(), vec![0, 1, 2]);
        assert!(super::base64("a*b").is_none());
    }
}
