//! Opening any glTF 2.0 file for reading: `.glb`, `.gltf` with external buffers or data URIs,
//! and accessors decoded by our own code (f32, normalized or plain integers as
//! `KHR_mesh_quantization` allows, sparse with or without a bufferView), because the gltf crate
//! refuses quantized files and panics on some of their data.

use std::path::{Path, PathBuf};

use nalgebra::Matrix4;

use super::model::Carried;
use crate::asset::AssetModel;
use crate::error::{Error, Location, Result};

/// Compression extensions whose data only their decoder can read.
pub(crate) const COMPRESSION: [&str; 3] =
    ["EXT_meshopt_compression", "KHR_meshopt_compression", "KHR_draco_mesh_compression"];

/// Removes the animation channels whose target path is none of the four glTF 2.0 names
/// (`translation`, `rotation`, `scale`, `weights`) from the document, and says which. Extensions
/// may animate other properties (KHR_animation_pointer's `pointer`), so such a file is legal; the
/// gltf crate does not check the path and panics when it is asked for one it does not know.
fn drop_unknown_channels(gltf: &mut gltf::Gltf) -> Vec<String> {
    use gltf_json::validation::Checked;
    let mut root =
        std::mem::replace(&mut gltf.document, gltf::Document::from_json_without_validation(Default::default()))
            .into_json();
    let mut notes = Vec::new();
    for (i, a) in root.animations.iter_mut().enumerate() {
        let before = a.channels.len();
        a.channels.retain(|c| matches!(c.target.path, Checked::Valid(_)));
        if a.channels.len() < before {
            let name = a.name.as_deref().map_or_else(|| format!("#{i}"), |n| format!("'{}'", crate::error::quote(n)));
            notes.push(format!(
                "animation {name}: {} channel(s) animate a property other than translation, rotation, scale or \
                 weights (an extension's, such as KHR_animation_pointer's); ignored",
                before - a.channels.len()
            ));
        }
    }
    gltf.document = gltf::Document::from_json_without_validation(root);
    notes
}

/// Resolves a buffer URI to its bytes and the file they came from.
type External<'a> = dyn FnMut(&str) -> Result<(Vec<u8>, Option<PathBuf>)> + 'a;

/// A glTF file with its buffers loaded.
pub struct Source {
    /// The file.
    pub path: PathBuf,
    /// The document (read without the gltf crate's validation).
    pub doc: gltf::Document,
    /// The JSON text, parsed into a value only when the file is rewritten ([`Source::json`]):
    /// as a value it takes several times its size.
    text: Vec<u8>,
    /// Per buffer view, the compression extension it has, if any.
    pub(crate) compressed: Vec<Option<&'static str>>,
    /// Per buffer, whether it is a fallback without data of such an extension.
    pub(crate) fallback: Vec<bool>,
    /// Buffer contents, by buffer index (empty for a buffer without data).
    pub buffers: Vec<Vec<u8>>,
    /// Whether the file was a GLB.
    pub glb: bool,
    /// What was set aside while reading (animation channels of unknown properties).
    pub notes: Vec<String>,
    /// Every file read: the glTF and its external buffers (the inputs an output must not replace).
    pub files: Vec<PathBuf>,
    /// The orthoblend model the file carries, checked.
    carried: Carried,
}

impl Source {
    /// Reads `path` and every buffer it refers to.
    pub fn open(path: &Path) -> Result<Source> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::parse(path, &bytes, None, &mut |uri| {
            let p = dir.join(percent_decode(uri));
            let data = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
            Ok((data, Some(p)))
        })
    }

    /// A glTF JSON document (`text`) whose one buffer holds `bin`, as written in memory, named
    /// `path` in messages.
    pub(crate) fn from_parts(path: &Path, text: &[u8], bin: Vec<u8>) -> Result<Source> {
        let mut external = |_: &str| Ok((Vec::new(), None));
        let mut src = Self::parse(path, text, Some(bin), &mut external)?;
        src.files.clear();
        Ok(src)
    }

    /// `bytes` (GLB or JSON) with buffer URIs resolved by `external`, which returns the buffer
    /// and the file it came from; then every check of [`super::check`], whose problems together
    /// refuse the file.
    fn parse(path: &Path, bytes: &[u8], mut bin: Option<Vec<u8>>, external: &mut External<'_>) -> Result<Source> {
        let (mut gltf, text) = super::check::parse(path, bytes)?;
        let notes = drop_unknown_channels(&mut gltf);
        let glb = bytes.starts_with(b"glTF");
        let (doc, mut blob) = (gltf.document, gltf.blob);
        let required: Vec<&str> = doc.extensions_required().collect();
        if let Some(ext) = COMPRESSION.iter().find(|e| required.contains(e)) {
            return Err(Error::unsupported(
                path,
                Location::Json("extensionsRequired".into()),
                format!(
                    "the file is compressed with {ext}, which orthoblend does not decode; export it again without \
                     that compression (glTF-Transform without `meshopt`/`draco`, gltfpack without -c/-cc)"
                ),
            ));
        }
        let mut buffers = Vec::new();
        let mut files = vec![path.to_path_buf()];
        for b in doc.buffers() {
            let at = || Location::Json(format!("buffers[{}].uri", b.index()));
            buffers.push(match b.source() {
                gltf::buffer::Source::Bin if b.index() == 0 => blob.take().or_else(|| bin.take()).unwrap_or_default(),
                gltf::buffer::Source::Bin => Vec::new(),
                gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                    let data = uri
                        .split_once(";base64,")
                        .map(|(_, d)| d)
                        .ok_or_else(|| Error::format(path, at(), "a data URI that is not base64"))?;
                    base64(data).ok_or_else(|| Error::format(path, at(), "a data URI with invalid base64"))?
                }
                gltf::buffer::Source::Uri(uri) => {
                    let (data, file) = external(uri)?;
                    files.extend(file);
                    data
                }
            });
        }
        let (compressed, fallback) = super::check::extension_flags(path, &text)?;
        let mut src = Source {
            path: path.to_path_buf(),
            doc,
            text,
            buffers,
            glb,
            notes,
            files,
            compressed,
            fallback,
            carried: Carried::None,
        };
        let mut problems = src.problems()?;
        if problems.is_empty() {
            src.carried = super::model::carried(&src, &mut problems)?;
        }
        problems.into_result(path)?;
        Ok(src)
    }

    /// The whole JSON as a value, for rewriting the file: refused before it is parsed when it
    /// would take more than three times the text plus 128 MB (a value takes about 700 bytes per
    /// JSON object).
    pub fn json(&self) -> Result<serde_json::Value> {
        self.rewritable()?;
        serde_json::from_slice(&self.text).map_err(|e| self.bad(format!("not a readable glTF file: {e}")))
    }

    /// Whether [`Source::json`] would parse the file for rewriting it: an error, before any
    /// work, for a file that would not be written back.
    pub fn rewritable(&self) -> Result<()> {
        super::check::within_budget(&self.path, &self.text, super::check::VALUE_BYTES_PER_OBJECT, "rewriting")
    }

    /// Top-level member `key` of the JSON as a value (`Null` when absent), parsed alone.
    pub(crate) fn member(&self, key: &str) -> Result<serde_json::Value> {
        let raw = self.raw_member(key)?;
        raw.map_or(Ok(serde_json::Value::Null), |r| {
            super::check::within_budget(
                &self.path,
                r.get().as_bytes(),
                super::check::VALUE_BYTES_PER_OBJECT,
                "reading",
            )?;
            serde_json::from_str(r.get()).map_err(|e| self.bad(format!("{key}: {e}")))
        })
    }

    /// Top-level member `key` of the JSON as text, when there is one.
    pub(crate) fn raw_member(&self, key: &str) -> Result<Option<&serde_json::value::RawValue>> {
        let members: std::collections::BTreeMap<String, &serde_json::value::RawValue> =
            serde_json::from_slice(&self.text).map_err(|e| self.bad(format!("not a readable glTF file: {e}")))?;
        Ok(members.get(key).copied())
    }

    /// The orthoblend model the file carries (checked when the file was read), or an error
    /// saying why there is none.
    pub fn model(&self) -> Result<&AssetModel> {
        let bad = |msg: String| Error::format(&self.path, Location::Json("extras.orthoblend".into()), msg);
        match &self.carried {
            Carried::Model(m) => Ok(m),
            Carried::None => {
                Err(bad("not there: not an orthoblend asset, or a tool dropped it (give --model ORIGINAL.glb)".into()))
            }
            Carried::Dropped => Err(bad(format!(
                "the model's binary data (accessor '{}') is not in the file: a tool dropped unreferenced \
                 data; give --model ORIGINAL.glb",
                super::model::ACCESSOR_NAME
            ))),
        }
    }

    /// True when the file names a model whose binary data a tool dropped.
    pub fn model_dropped(&self) -> bool {
        matches!(self.carried, Carried::Dropped)
    }

    fn bad(&self, msg: String) -> Error {
        Error::format(&self.path, Location::File, msg)
    }

    /// The bytes of a buffer view, refusing views that only a decoder could fill.
    pub(crate) fn view_bytes(&self, view: &gltf::buffer::View) -> Result<&[u8]> {
        if let Some(name) = self.compressed.get(view.index()).copied().flatten() {
            return Err(self.bad(format!(
                "buffer view {} is compressed with {name}, which orthoblend does not decode; export the file \
                 again without that compression",
                view.index()
            )));
        }
        let buf = &self.buffers[view.buffer().index()];
        buf.get(view.offset()..view.offset() + view.length()).ok_or_else(|| {
            self.bad(format!(
                "buffer view {} reaches byte {} of buffer {}, which holds {} bytes",
                view.index(),
                view.offset() + view.length(),
                view.buffer().index(),
                buf.len()
            ))
        })
    }

    /// An accessor's elements as f32, `count x components` (normalized integers mapped to
    /// [-1, 1] or [0, 1], other integers converted), sparse substitution applied.
    pub fn read(&self, a: &gltf::Accessor) -> Result<Vec<f32>> {
        use gltf::accessor::{DataType, Dimensions};
        let n = match a.dimensions() {
            Dimensions::Scalar => 1,
            Dimensions::Vec2 => 2,
            Dimensions::Vec3 => 3,
            Dimensions::Vec4 => 4,
            _ => return Err(self.bad(format!("accessor {} is a matrix, which is not supported here", a.index()))),
        };
        let (ty, norm) = (a.data_type(), a.normalized());
        let size = ty.size();
        // Each element starts on a 4-byte boundary in a vertex attribute; the column stride is
        // the component size otherwise.
        let decode = move |b: &[u8]| -> f32 {
            match (ty, norm) {
                (DataType::F32, _) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                (DataType::I8, true) => (b[0] as i8 as f32 / 127.0).max(-1.0),
                (DataType::I8, false) => b[0] as i8 as f32,
                (DataType::U8, true) => b[0] as f32 / 255.0,
                (DataType::U8, false) => b[0] as f32,
                (DataType::I16, true) => (i16::from_le_bytes([b[0], b[1]]) as f32 / 32767.0).max(-1.0),
                (DataType::I16, false) => i16::from_le_bytes([b[0], b[1]]) as f32,
                (DataType::U16, true) => u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0,
                (DataType::U16, false) => u16::from_le_bytes([b[0], b[1]]) as f32,
                (DataType::U32, _) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            }
        };
        let count = a.count();
        if let Some(p) = super::check::accessor(self, a)? {
            return Err(Error::Inconsistent { path: self.path.clone(), problems: vec![p], more: 0 });
        }
        let view_bytes = a.view().map(|v| self.view_bytes(&v).map(|b| (v, b))).transpose()?;
        let mut out = vec![0f32; count * n];
        if let Some((view, bytes)) = view_bytes {
            let stride = view.stride().unwrap_or(size * n);
            let data = &bytes[a.offset()..];
            if ty == DataType::F32 && stride == 4 * n {
                for (o, b) in out.iter_mut().zip(data.chunks_exact(4)) {
                    *o = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
            } else {
                for (e, o) in out.chunks_exact_mut(n).enumerate() {
                    let el = &data[e * stride..];
                    for (c, v) in o.iter_mut().enumerate() {
                        *v = decode(&el[c * size..]);
                    }
                }
            }
        }
        if let Some(sparse) = a.sparse() {
            let k = sparse.count();
            let iv = self.view_bytes(&sparse.indices().view())?;
            let isize = match sparse.indices().index_type() {
                gltf::accessor::sparse::IndexType::U8 => 1,
                gltf::accessor::sparse::IndexType::U16 => 2,
                gltf::accessor::sparse::IndexType::U32 => 4,
            };
            let vv = self.view_bytes(&sparse.values().view())?;
            // check_accessor has made sure both views hold the k indices and values.
            let (io, vo) = (sparse.indices().offset(), sparse.values().offset());
            for s in 0..k {
                let b = &iv[io + s * isize..];
                let i = match isize {
                    1 => b[0] as usize,
                    2 => u16::from_le_bytes([b[0], b[1]]) as usize,
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
                };
                if i >= count {
                    return Err(
                        self.bad(format!("accessor {}: sparse index {i} is past its {count} elements", a.index()))
                    );
                }
                for c in 0..n {
                    out[i * n + c] = decode(&vv[vo + (s * n + c) * size..]);
                }
            }
        }
        // The validator's ACCESSOR_INVALID_FLOAT: NaN and infinity have no meaning in a position,
        // a time or a weight, and would poison every sum and search downstream.
        if let Some(e) = out.iter().position(|v| !v.is_finite()) {
            return Err(self.bad(format!(
                "accessor {}: element {} holds {}, and glTF floats must be finite",
                a.index(),
                e / n,
                out[e]
            )));
        }
        Ok(out)
    }

    /// The scene-space (rest pose) matrix of every node; nodes outside any scene get their own
    /// local chain.
    pub fn world_matrices(&self) -> Vec<Matrix4<f64>> {
        let nodes: Vec<gltf::Node> = self.doc.nodes().collect();
        let mut parent = vec![None; nodes.len()];
        for n in &nodes {
            for c in n.children() {
                parent[c.index()] = Some(n.index());
            }
        }
        let local: Vec<Matrix4<f64>> = nodes
            .iter()
            .map(|n| {
                let m = n.transform().matrix();
                Matrix4::from_fn(|r, c| m[c][r] as f64)
            })
            .collect();
        (0..nodes.len())
            .map(|i| {
                let mut m = local[i];
                let mut p = parent[i];
                let mut guard = 0;
                while let Some(j) = p {
                    m = local[j] * m;
                    p = parent[j];
                    guard += 1;
                    if guard > nodes.len() {
                        break;
                    }
                }
                m
            })
            .collect()
    }

    /// A mesh's target names: `extras.targetNames`, or else the names of its first primitive's
    /// POSITION target accessors.
    pub fn target_names(&self, mesh: &gltf::Mesh) -> Vec<String> {
        let from_extras: Option<Vec<String>> =
            mesh.extras().as_ref().and_then(|x| serde_json::from_str::<serde_json::Value>(x.get()).ok()).and_then(
                |v| {
                    v["targetNames"].as_array().map(|a| a.iter().filter_map(|s| s.as_str().map(String::from)).collect())
                },
            );
        from_extras.unwrap_or_else(|| {
            mesh.primitives()
                .next()
                .map(|p| {
                    p.morph_targets()
                        .enumerate()
                        .map(|(k, t)| {
                            t.positions().and_then(|a| a.name().map(String::from)).unwrap_or_else(|| format!("#{k}"))
                        })
                        .collect()
                })
                .unwrap_or_default()
        })
    }
}

/// Decodes `%XX` escapes in a relative URI (or in a query string, after `+` became a space).
pub(crate) fn percent_decode(uri: &str) -> String {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Decodes standard base64 (padding optional, whitespace ignored).
pub(crate) fn base64(s: &str) -> Option<Vec<u8>> {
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

#[cfg(test)]
mod tests {
    #[test]
    fn base64_decodes() {
        assert_eq!(super::base64("aGVsbG8gd29ybGQ=").unwrap(), b"hello world");
        assert_eq!(super::base64("AAEC").unwrap(), vec![0, 1, 2]);
        assert!(super::base64("a*b").is_none());
    }

    #[test]
    fn percent_escapes_decode() {
        assert_eq!(super::percent_decode("my%20face.bin"), "my face.bin");
        assert_eq!(super::percent_decode("100%"), "100%");
    }
}
