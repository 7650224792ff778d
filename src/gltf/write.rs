//! Writes an [`Asset`] as glTF 2.0: `.glb`, or `.gltf` with a `.bin` beside it.
//!
//! Scene: node `head` (animated head motion) with children `face` (mesh `face`, one primitive per
//! material, all sharing the morph targets, `extras.targetNames` the blendshape names) and
//! `markers` (a POINTS primitive whose targets are the raw marker eigenvectors). Animation `take`:
//! one weights channel per node sharing one LINEAR sampler at the capture rate, and the head's
//! rotation and translation. The model travels in the root's `extras.orthoblend`.

use gltf_json as json;
use json::validation::{Checked::Valid, USize64};
use serde_json::value::RawValue;
use std::collections::BTreeMap;
use std::path::Path;

use super::buffer::{Buffer, Sink};
use crate::asset::{Asset, Clip, ClipSource};
use crate::error::{Error, Result};
use crate::output::Outputs;

/// What was written.
#[derive(Debug, Clone, serde::Serialize)]
pub struct WriteReport {
    /// Bytes of the file (and of the `.bin` beside a `.gltf`).
    pub bytes: u64,
    /// Bytes of binary data.
    pub buffer_bytes: u64,
    /// Morph-target accessors written sparse.
    pub sparse_accessors: usize,
    /// Morph-target accessors written dense (where sparse would be larger).
    pub dense_accessors: usize,
    /// Morph-target accessors that are zero: no data at all (no buffer view; the specification
    /// initialises such an accessor with zeros).
    pub zero_accessors: usize,
    /// Bytes the sparse and zero accessors saved against writing every target dense.
    pub sparse_saved_bytes: u64,
    /// Bytes of the model's JSON metadata in `extras.orthoblend`.
    pub model_json_bytes: u64,
    /// Bytes of the model's arrays in its buffer view.
    pub model_binary_bytes: u64,
    /// What was left out (unreadable textures).
    pub warnings: Vec<String>,
}

/// A VEC3 float accessor without a buffer view: zeros, with `sparse` values over them if given.
fn viewless_vec3(
    count: usize,
    min: Option<serde_json::Value>,
    max: Option<serde_json::Value>,
    sparse: Option<json::accessor::sparse::Sparse>,
) -> json::Accessor {
    json::Accessor {
        buffer_view: None,
        byte_offset: None,
        count: USize64(count as u64),
        component_type: Valid(json::accessor::GenericComponentType(json::accessor::ComponentType::F32)),
        extensions: None,
        extras: None,
        type_: Valid(json::accessor::Type::Vec3),
        min,
        max,
        name: None,
        normalized: false,
        sparse,
    }
}

/// How a morph-target accessor was written.
#[derive(Clone, Copy, PartialEq)]
enum Delta {
    Zero,
    Sparse,
    Dense,
}

struct Bin {
    data: Sink,
    root: json::Root,
    /// Bytes saved by sparse accessors.
    saved: u64,
}

impl Bin {
    fn view(&mut self, bytes: &[u8], target: Option<json::buffer::Target>) -> json::Index<json::buffer::View> {
        self.data.align(4);
        let offset = self.data.len();
        self.data.extend(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64(bytes.len() as u64),
            byte_offset: Some(USize64(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: None,
        })
    }

    /// A float accessor of `n`-component elements, with min and max when asked.
    fn floats(
        &mut self,
        values: &[f32],
        n: usize,
        bounds: bool,
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::Accessor> {
        let count = values.len() / n;
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, target);
        let (min, max) = if bounds {
            let mut lo = vec![f32::INFINITY; n];
            let mut hi = vec![f32::NEG_INFINITY; n];
            for e in values.chunks_exact(n) {
                for i in 0..n {
                    lo[i] = lo[i].min(e[i]);
                    hi[i] = hi[i].max(e[i]);
                }
            }
            (Some(serde_json::json!(lo)), Some(serde_json::json!(hi)))
        } else {
            (None, None)
        };
        let type_ = match n {
            1 => json::accessor::Type::Scalar,
            2 => json::accessor::Type::Vec2,
            3 => json::accessor::Type::Vec3,
            _ => json::accessor::Type::Vec4,
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64(count as u64),
            component_type: Valid(json::accessor::GenericComponentType(json::accessor::ComponentType::F32)),
            extensions: None,
            extras: None,
            type_: Valid(type_),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// A VEC3 float accessor for morph-target deltas: no data where every delta is zero, sparse
    /// (no base buffer view, so zeros, plus the non-zero elements) where that is smaller than
    /// dense, else dense.
    fn deltas(&mut self, values: &[f32], bounds: bool) -> (json::Index<json::Accessor>, Delta) {
        let count = values.len() / 3;
        let nonzero: Vec<usize> = (0..count).filter(|&i| values[i * 3..i * 3 + 3].iter().any(|v| *v != 0.0)).collect();
        if nonzero.is_empty() {
            self.saved += (count * 12) as u64;
            let zero = bounds.then(|| serde_json::json!([0.0, 0.0, 0.0]));
            let accessor = self.root.push(viewless_vec3(count, zero.clone(), zero, None));
            return (accessor, Delta::Zero);
        }
        let wide = count > u16::MAX as usize;
        let sparse_bytes = nonzero.len() * (if wide { 4 } else { 2 } + 12);
        if sparse_bytes >= count * 12 {
            return (self.floats(values, 3, bounds, Some(json::buffer::Target::ArrayBuffer)), Delta::Dense);
        }
        self.saved += (count * 12 - sparse_bytes) as u64;
        let idx: Vec<u8> = if wide {
            nonzero.iter().flat_map(|&i| (i as u32).to_le_bytes()).collect()
        } else {
            nonzero.iter().flat_map(|&i| (i as u16).to_le_bytes()).collect()
        };
        let vals: Vec<u8> =
            nonzero.iter().flat_map(|&i| values[i * 3..i * 3 + 3].iter().flat_map(|v| v.to_le_bytes())).collect();
        let (iv, vv) = (self.view(&idx, None), self.view(&vals, None));
        let (min, max) = if bounds {
            let mut lo = [0.0f32; 3];
            let mut hi = [0.0f32; 3];
            for &i in &nonzero {
                for a in 0..3 {
                    lo[a] = lo[a].min(values[i * 3 + a]);
                    hi[a] = hi[a].max(values[i * 3 + a]);
                }
            }
            (Some(serde_json::json!(lo)), Some(serde_json::json!(hi)))
        } else {
            (None, None)
        };
        let index_type = if wide { json::accessor::ComponentType::U32 } else { json::accessor::ComponentType::U16 };
        let sparse = json::accessor::sparse::Sparse {
            count: USize64(nonzero.len() as u64),
            indices: json::accessor::sparse::Indices {
                buffer_view: iv,
                byte_offset: USize64(0),
                component_type: Valid(json::accessor::IndexComponentType(index_type)),
                extensions: None,
                extras: None,
            },
            values: json::accessor::sparse::Values {
                buffer_view: vv,
                byte_offset: USize64(0),
                extensions: None,
                extras: None,
            },
            extensions: None,
            extras: None,
        };
        let accessor = self.root.push(viewless_vec3(count, min, max, Some(sparse)));
        (accessor, Delta::Sparse)
    }

    fn indices(&mut self, values: &[u32]) -> json::Index<json::Accessor> {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(json::buffer::Target::ElementArrayBuffer));
        self.u32_scalars(view, values.len(), None)
    }

    /// A SCALAR unsigned 32-bit accessor over all of `view`.
    fn u32_scalars(
        &mut self,
        view: json::Index<json::buffer::View>,
        count: usize,
        name: Option<String>,
    ) -> json::Index<json::Accessor> {
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64(count as u64),
            component_type: Valid(json::accessor::GenericComponentType(json::accessor::ComponentType::U32)),
            extensions: None,
            extras: None,
            type_: Valid(json::accessor::Type::Scalar),
            min: None,
            max: None,
            name,
            normalized: false,
            sparse: None,
        })
    }
}

fn raw(v: &impl serde::Serialize) -> Result<Box<RawValue>> {
    serde_json::value::to_raw_value(v).map_err(|e| Error::Invalid(format!("cannot serialise: {e}")))
}

fn primitive(
    attributes: BTreeMap<json::validation::Checked<json::mesh::Semantic>, json::Index<json::Accessor>>,
    indices: Option<json::Index<json::Accessor>>,
    material: Option<json::Index<json::Material>>,
    mode: json::mesh::Mode,
    targets: Vec<json::mesh::MorphTarget>,
) -> json::mesh::Primitive {
    json::mesh::Primitive {
        attributes,
        extensions: None,
        extras: None,
        indices,
        material,
        mode: Valid(mode),
        targets: Some(targets),
    }
}

/// Writes the asset, atomically; `.glb` or `.gltf` (with `NAME.bin`) by extension.
pub fn write(asset: &Asset, path: &Path) -> Result<WriteReport> {
    crate::output::atomically(|out| write_to(out, asset, path))
}

/// Stages the asset among a command's [`Outputs`]; `.glb` or `.gltf` (with `NAME.bin`) by
/// extension.
pub fn write_to(out: &mut Outputs, asset: &Asset, path: &Path) -> Result<WriteReport> {
    let (text, bin, mut report) = encode_with(asset, &mut &asset.clips[..], buffer_uri(path), Sink::held())?;
    report.bytes = super::buffer::write_buffer(out, path, text, bin)?;
    Ok(report)
}

/// [`write_to`] with the clips from `clips` instead of the asset's own (which it ignores), read
/// one at a time and written to a scratch buffer beside `path` as they come: memory holds one
/// clip, however many the asset has. The file is the same, byte for byte.
pub fn write_clips_to(
    out: &mut Outputs,
    asset: &Asset,
    clips: &mut dyn ClipSource,
    path: &Path,
) -> Result<WriteReport> {
    let folder = path.parent().unwrap_or(Path::new("."));
    let (text, bin, mut report) = encode_with(asset, clips, buffer_uri(path), Sink::spilled(folder)?)?;
    report.bytes = super::buffer::write_buffer(out, path, text, bin)?;
    Ok(report)
}

/// The buffer's URI for `path`: none for a GLB (its own chunk), else `NAME.bin` beside it.
fn buffer_uri(path: &Path) -> Option<String> {
    let glb = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    let bin_name = path.with_extension("bin");
    (!glb).then(|| bin_name.file_name().map(|n| n.to_string_lossy().into_owned())).flatten()
}

/// The asset's glTF JSON and binary buffer, the buffer at `bin_uri` (none: a GLB's own chunk),
/// with the report (`bytes` still zero).
pub(crate) fn encode(asset: &Asset, bin_uri: Option<String>) -> Result<(Vec<u8>, Vec<u8>, WriteReport)> {
    let (text, bin, report) = encode_with(asset, &mut &asset.clips[..], bin_uri, Sink::held())?;
    match bin {
        Buffer::Held(bytes) => Ok((text, bytes, report)),
        Buffer::Spilled(..) => Err(Error::Invalid("an asset encoded in memory came back in a scratch file".into())),
    }
}

/// The asset's glTF JSON and its binary buffer in `sink`, the clips from `clips`.
fn encode_with(
    asset: &Asset,
    clips: &mut dyn ClipSource,
    bin_uri: Option<String>,
    sink: Sink,
) -> Result<(Vec<u8>, Buffer, WriteReport)> {
    let mut b = Bin { data: sink, root: json::Root::default(), saved: 0 };
    b.root.asset =
        json::Asset { generator: Some(format!("orthoblend {}", env!("CARGO_PKG_VERSION"))), ..Default::default() };
    let mut warnings = Vec::new();
    b.materials(asset, &mut warnings);
    let (face_mesh, [sparse, dense, zero]) = b.face_mesh(asset)?;
    let marker_mesh = b.marker_mesh(asset)?;
    let face = b.root.push(json::Node { name: Some("face".into()), mesh: Some(face_mesh), ..Default::default() });
    let markers =
        b.root.push(json::Node { name: Some("markers".into()), mesh: Some(marker_mesh), ..Default::default() });
    let head = b.root.push(json::Node {
        name: Some("head".into()),
        children: Some(vec![face, markers]),
        ..Default::default()
    });
    let scene =
        b.root.push(json::Scene { extensions: None, extras: None, name: Some("scene".into()), nodes: vec![head] });
    b.root.scene = Some(scene);
    for i in 0..clips.count() {
        let clip = clips.clip(i)?;
        b.animation(&clip, face, markers, head);
    }
    let (model_json_bytes, model_binary_bytes) = b.model(asset)?;
    b.data.align(4);
    b.root.push(json::Buffer {
        byte_length: USize64(b.data.len()),
        name: None,
        uri: bin_uri,
        extensions: None,
        extras: None,
    });
    let text = json::serialize::to_vec(&b.root).map_err(|e| Error::Invalid(format!("cannot serialise glTF: {e}")))?;
    let report = WriteReport {
        bytes: 0,
        buffer_bytes: b.data.len(),
        sparse_accessors: sparse,
        dense_accessors: dense,
        zero_accessors: zero,
        model_json_bytes,
        model_binary_bytes,
        sparse_saved_bytes: b.saved,
        warnings,
    };
    Ok((text, b.data.finish()?, report))
}

/// The parts of the asset, each added to the document and its buffer.
impl Bin {
    /// Materials, with their base colour textures embedded (a texture that cannot be read is
    /// left out, with a warning).
    fn materials(&mut self, asset: &Asset, warnings: &mut Vec<String>) {
        let mut sampler = None;
        for m in &asset.materials {
            let texture = m.texture.as_ref().and_then(|t| self.texture(t, &mut sampler, warnings));
            self.root.push(json::Material {
                name: Some(m.name.clone()),
                pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                    base_color_factor: json::material::PbrBaseColorFactor(m.base_color),
                    base_color_texture: texture,
                    metallic_factor: json::material::StrengthFactor(0.0),
                    roughness_factor: json::material::StrengthFactor(0.8),
                    ..Default::default()
                },
                ..Default::default()
            });
        }
    }

    /// One embedded PNG or JPEG texture, with the sampler every texture shares.
    fn texture(
        &mut self,
        t: &Path,
        sampler: &mut Option<json::Index<json::texture::Sampler>>,
        warnings: &mut Vec<String>,
    ) -> Option<json::texture::Info> {
        let mime = match t.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
            Some("png") => "image/png",
            Some("jpg" | "jpeg") => "image/jpeg",
            _ => {
                warnings.push(format!("texture {} is not PNG or JPEG; left out", t.display()));
                return None;
            }
        };
        let bytes = match std::fs::read(t) {
            Ok(b) => b,
            Err(e) => {
                warnings.push(format!("texture {}: {e}; left out", t.display()));
                return None;
            }
        };
        let view = self.view(&bytes, None);
        let image = self.root.push(json::Image {
            buffer_view: Some(view),
            mime_type: Some(json::image::MimeType(mime.into())),
            name: t.file_name().map(|n| n.to_string_lossy().into_owned()),
            uri: None,
            extensions: None,
            extras: None,
        });
        let s = match *sampler {
            Some(s) => s,
            None => *sampler.insert(self.root.push(json::texture::Sampler {
                mag_filter: Some(Valid(json::texture::MagFilter::Linear)),
                min_filter: Some(Valid(json::texture::MinFilter::LinearMipmapLinear)),
                name: None,
                wrap_s: Valid(json::texture::WrappingMode::Repeat),
                wrap_t: Valid(json::texture::WrappingMode::Repeat),
                extensions: None,
                extras: None,
            })),
        };
        let tex = self.root.push(json::Texture {
            name: None,
            sampler: Some(s),
            source: image,
            extensions: None,
            extras: None,
        });
        Some(json::texture::Info { index: tex, tex_coord: 0, extensions: None, extras: None })
    }

    /// The face: its primitives, every one carrying every target. Returns the mesh and how many
    /// target accessors are sparse, dense and all zero.
    fn face_mesh(&mut self, asset: &Asset) -> Result<(json::Index<json::Mesh>, [usize; 3])> {
        let targets = asset.names.len();
        let mut prims = Vec::new();
        let (mut sparse, mut dense, mut zero) = (0usize, 0usize, 0usize);
        for p in &asset.primitives {
            let mut attributes = BTreeMap::new();
            attributes.insert(
                Valid(json::mesh::Semantic::Positions),
                self.floats(&p.positions, 3, true, Some(json::buffer::Target::ArrayBuffer)),
            );
            attributes.insert(
                Valid(json::mesh::Semantic::Normals),
                self.floats(&p.normals, 3, false, Some(json::buffer::Target::ArrayBuffer)),
            );
            if let Some(uv) = &p.uvs {
                attributes.insert(
                    Valid(json::mesh::Semantic::TexCoords(0)),
                    self.floats(uv, 2, false, Some(json::buffer::Target::ArrayBuffer)),
                );
            }
            let obj: Vec<f32> = p.obj_vertex.iter().map(|&v| v as f32).collect();
            attributes.insert(
                Valid(json::mesh::Semantic::Extras("OBJ_VERTEX".into())),
                self.floats(&obj, 1, false, Some(json::buffer::Target::ArrayBuffer)),
            );
            let indices = self.indices(&p.indices);
            let mut morphs = Vec::with_capacity(targets);
            for t in 0..targets {
                let gather = |src: &[f32]| -> Vec<f32> {
                    p.obj_vertex.iter().flat_map(|&v| src[v as usize * 3..v as usize * 3 + 3].iter().copied()).collect()
                };
                let (pos, sp) = self.deltas(&gather(&asset.target_positions[t]), true);
                let (nrm, sn) = self.deltas(&gather(&asset.target_normals[t]), false);
                for d in [sp, sn] {
                    match d {
                        Delta::Zero => zero += 1,
                        Delta::Sparse => sparse += 1,
                        Delta::Dense => dense += 1,
                    }
                }
                morphs.push(json::mesh::MorphTarget { positions: Some(pos), normals: Some(nrm), tangents: None });
            }
            let material = p.material.map(|m| json::Index::new(m as u32));
            prims.push(primitive(attributes, Some(indices), material, json::mesh::Mode::Triangles, morphs));
        }
        let names_extra = raw(&serde_json::json!({ "targetNames": asset.names }))?;
        let face_mesh = self.root.push(json::Mesh {
            extensions: None,
            extras: Some(names_extra),
            name: Some("face".into()),
            primitives: prims,
            weights: Some(asset.default_weights.clone()),
        });
        Ok((face_mesh, [sparse, dense, zero]))
    }

    /// The marker points, with the raw eigenvectors as targets.
    fn marker_mesh(&mut self, asset: &Asset) -> Result<json::Index<json::Mesh>> {
        let targets = asset.names.len();
        let mut attributes = BTreeMap::new();
        attributes.insert(
            Valid(json::mesh::Semantic::Positions),
            self.floats(&asset.marker_positions, 3, true, Some(json::buffer::Target::ArrayBuffer)),
        );
        let morphs = (0..targets)
            .map(|t| json::mesh::MorphTarget {
                positions: Some(self.floats(
                    &asset.marker_targets[t],
                    3,
                    true,
                    Some(json::buffer::Target::ArrayBuffer),
                )),
                normals: None,
                tangents: None,
            })
            .collect();
        let marker_mesh = self.root.push(json::Mesh {
            extensions: None,
            extras: Some(raw(&serde_json::json!({ "targetNames": asset.names, "markerLabels": asset.marker_labels }))?),
            name: Some("markers".into()),
            primitives: vec![primitive(attributes, None, None, json::mesh::Mode::Points, morphs)],
            weights: Some(asset.default_weights.clone()),
        });
        Ok(marker_mesh)
    }

    /// A clip, named by its take: weights of both meshes on one sampler (LINEAR at the capture
    /// rate, or the clip's cubic-spline keys); head rotation and translation on the `head` node.
    fn animation(
        &mut self,
        clip: &Clip,
        face: json::Index<json::Node>,
        markers: json::Index<json::Node>,
        head: json::Index<json::Node>,
    ) {
        let frames = clip.weights.frames;
        if frames > 0 {
            let times: Vec<f32> = (0..frames).map(|f| (f as f64 / clip.rate) as f32).collect();
            let input = self.floats(&times, 1, true, None);
            let weights_sampler = match &clip.curve {
                None => json::animation::Sampler {
                    extensions: None,
                    extras: None,
                    input,
                    interpolation: Valid(json::animation::Interpolation::Linear),
                    output: self.floats(&clip.weights.values, 1, false, None),
                },
                Some(curve) => {
                    let keys = curve.to_cubic_spline();
                    json::animation::Sampler {
                        extensions: None,
                        extras: None,
                        input: self.floats(&keys.times, 1, true, None),
                        interpolation: Valid(json::animation::Interpolation::CubicSpline),
                        output: self.floats(&keys.values, 1, false, None),
                    }
                }
            };
            let mut samplers = vec![weights_sampler];
            let channel = |sampler: u32, node: json::Index<json::Node>, path: json::animation::Property| {
                json::animation::Channel {
                    sampler: json::Index::new(sampler),
                    target: json::animation::Target { extensions: None, extras: None, node, path: Valid(path) },
                    extensions: None,
                    extras: None,
                }
            };
            let mut channels = vec![
                channel(0, face, json::animation::Property::MorphTargetWeights),
                channel(0, markers, json::animation::Property::MorphTargetWeights),
            ];
            if let Some(h) = &clip.head {
                let r: Vec<f32> = h.rotations.iter().flatten().copied().collect();
                let t: Vec<f32> = h.translations.iter().flatten().copied().collect();
                for (data, n, path) in
                    [(&r, 4, json::animation::Property::Rotation), (&t, 3, json::animation::Property::Translation)]
                {
                    let output = self.floats(data, n, false, None);
                    samplers.push(json::animation::Sampler {
                        extensions: None,
                        extras: None,
                        input,
                        interpolation: Valid(json::animation::Interpolation::Linear),
                        output,
                    });
                    channels.push(channel(samplers.len() as u32 - 1, head, path));
                }
            }
            self.root.push(json::Animation {
                extensions: None,
                extras: None,
                channels,
                name: Some(clip.name.clone()),
                samplers,
            });
        }
    }

    /// The model: metadata in the JSON, its arrays as exact f64 in a named buffer view
    /// (8-aligned). Returns the bytes of each.
    fn model(&mut self, asset: &Asset) -> Result<(u64, u64)> {
        let packed = super::model::pack(&asset.model)?;
        if !packed.bytes.is_empty() {
            self.data.align(8);
            let view = self.view(&packed.bytes, None);
            self.u32_scalars(view, packed.bytes.len() / 4, Some(super::model::ACCESSOR_NAME.into()));
        }
        let extras = packed.extras();
        let model_json_bytes = serde_json::to_vec(&extras).map_or(0, |v| v.len()) as u64;
        let model_binary_bytes = packed.bytes.len() as u64;
        self.root.extras = Some(raw(&serde_json::json!({ "orthoblend": extras }))?);
        Ok((model_json_bytes, model_binary_bytes))
    }
}
