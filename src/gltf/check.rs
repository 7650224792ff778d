//! The checks a glTF file passes before any command reads it: the JSON within the caps, every
//! index in range, the gltf crate's validation, then every buffer view, accessor, mesh and
//! animation sampler against the sizes it claims, and an orthoblend model against itself. Every
//! problem is collected with its JSON path, so that one reading says all that is wrong.

use std::path::Path;

use super::load::Source;
use crate::error::{Error, Location, Problem, Problems, Result};

/// The extensions of a buffer view or a buffer, by name only.
#[derive(serde::Deserialize)]
struct Extensions {
    #[serde(default)]
    extensions: Option<std::collections::BTreeMap<String, serde::de::IgnoredAny>>,
}

/// The top-level arrays whose extensions [`extension_flags`] reads.
#[derive(serde::Deserialize)]
struct Arrays {
    #[serde(default, rename = "bufferViews")]
    views: Vec<Extensions>,
    #[serde(default)]
    buffers: Vec<Extensions>,
}

/// Per buffer view, the compression extension it has (whose decoder alone has its bytes); per
/// buffer, whether it has extensions (the data-less fallback of EXT_meshopt_compression).
pub(crate) fn extension_flags(path: &Path, text: &[u8]) -> Result<(Vec<Option<&'static str>>, Vec<bool>)> {
    let arrays: Arrays = serde_json::from_slice(text)
        .map_err(|e| Error::format(path, Location::File, format!("not a readable glTF file: {e}")))?;
    let compressed = arrays
        .views
        .iter()
        .map(|v| {
            v.extensions.as_ref().and_then(|e| super::load::COMPRESSION.iter().copied().find(|c| e.contains_key(*c)))
        })
        .collect();
    Ok((compressed, arrays.buffers.iter().map(|b| b.extensions.is_some()).collect()))
}

/// Bytes a JSON value takes per object or array once parsed, for rewriting a file (serde_json's
/// maps allocate a B-tree node of eleven entries for any object with a key: measured, 632 bytes,
/// plus the values).
pub(crate) const VALUE_BYTES_PER_OBJECT: usize = 700;

/// Bytes the typed glTF document takes per object or array of the JSON (measured: 107 on a
/// file of 812,000, accessors mostly).
const DOCUMENT_BYTES_PER_OBJECT: usize = 150;

/// Most bytes a parse may take beyond [`PARSE_FACTOR`] times the text: enough for any face
/// asset or rig (tens of thousands of objects), far short of the machine.
pub(crate) const MAX_PARSED_BYTES: usize = 128 << 20;

/// A parse may take this many times its text, plus [`MAX_PARSED_BYTES`]: so that a file is
/// read in a few times its size.
const PARSE_FACTOR: usize = 3;

/// Refuses, before it is parsed, JSON whose objects would take more than [`PARSE_FACTOR`]
/// times its size plus [`MAX_PARSED_BYTES`] at `per_object` bytes each; `what` the parse is for
/// (`reading`, `rewriting`).
pub(crate) fn within_budget(path: &Path, text: &[u8], per_object: usize, what: &str) -> Result<()> {
    let objects = json_objects(text);
    let need = objects.saturating_mul(per_object);
    let allowed = text.len().saturating_mul(PARSE_FACTOR).saturating_add(MAX_PARSED_BYTES);
    if need > allowed {
        return Err(Error::limit(
            path,
            Location::File,
            format!(
                "the glTF JSON holds {objects} objects and arrays in {:.1} MB: {what} them would take about {} MB, \
                 more than the {} MB that orthoblend gives a file of this size",
                text.len() as f64 / (1 << 20) as f64,
                need >> 20,
                allowed >> 20
            ),
        ));
    }
    Ok(())
}

/// Parses a glTF file (its JSON, and for a GLB the binary chunk) and checks it: every index in
/// range, then the gltf crate's checks less its refusal of extensions it does not know (such as
/// KHR_mesh_quantization, which we read), so that walking the document cannot panic.
pub(crate) fn parse(path: &Path, bytes: &[u8]) -> Result<(gltf::Gltf, Vec<u8>)> {
    let bad = |msg: String| Error::format(path, Location::File, msg);
    let json_bytes: &[u8] = if bytes.starts_with(b"glTF") {
        // The gltf crate subtracts the header's 12 bytes from this length unchecked.
        let total = bytes.get(8..12).map_or(0, |b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        if total < 12 {
            let msg = format!("the GLB header gives a length of {total} bytes, less than the header itself");
            return Err(Error::format(path, Location::Byte(8), msg));
        }
        let len = bytes.get(12..16).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize).unwrap_or(0);
        let cut = || Error::format(path, Location::Byte(12), "the GLB's JSON chunk is cut short");
        bytes.get(20..20 + len).ok_or_else(cut)?
    } else {
        bytes
    };
    within_budget(path, json_bytes, DOCUMENT_BYTES_PER_OBJECT, "reading")?;
    let objects = json_objects(json_bytes);
    if objects > MAX_JSON_OBJECTS {
        return Err(Error::limit(
            path,
            Location::File,
            format!("the glTF JSON holds {objects} objects and arrays, more than the {MAX_JSON_OBJECTS} that orthoblend reads"),
        ));
    }
    let gltf =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| bad(format!("not a readable glTF file: {e}")))?;
    let mut problems = Problems::default();
    bad_indices(gltf.document.as_json(), &mut problems);
    problems.into_result(path)?;
    let mut problems = Problems::default();
    {
        use gltf_json::validation::Validate;
        let root = gltf.document.as_json();
        root.validate(root, gltf_json::Path::new, &mut |at, error| {
            let at = at().to_string();
            let unsupported_extension =
                at.starts_with("extensionsRequired") && error == gltf_json::validation::Error::Unsupported;
            // gltf-json 1.4.1 asks every accessor for a buffer view or sparse values, but glTF
            // 2.0 lets an accessor have neither: it is all zeros (our zero morph targets).
            let zeros = at.starts_with("accessors[")
                && at.ends_with("].bufferView")
                && error == gltf_json::validation::Error::Missing;
            if !unsupported_extension && !zeros {
                problems.push(at, error.to_string(), None);
            }
        });
    }
    problems.into_result(path)?;
    Ok((gltf, json_bytes.to_vec()))
}

/// Most objects and arrays a glTF JSON may hold. Each costs a few hundred bytes once parsed (twice:
/// as the document and as the JSON kept for rewriting), so a small file of many empty objects
/// would otherwise take a hundred times its size; a face rig with a thousand morph targets holds
/// under 100,000.
pub const MAX_JSON_OBJECTS: usize = 1 << 20;

/// The objects and arrays of JSON text (`{` and `[` outside strings), counted without parsing.
fn json_objects(text: &[u8]) -> usize {
    let (mut count, mut in_string, mut escaped) = (0, false, false);
    for &b in text {
        if in_string {
            match b {
                _ if escaped => escaped = false,
                b'\\' => escaped = true,
                b'"' => in_string = false,
                _ => {}
            }
        } else {
            match b {
                b'"' => in_string = true,
                b'{' | b'[' => count += 1,
                _ => {}
            }
        }
    }
    count
}

/// Every index reference of a glTF document that points past its array. (The gltf crate's own
/// checks index some arrays before checking the index.)
fn bad_indices(root: &gltf_json::Root, out: &mut Problems) {
    use gltf_json::Index;
    let mut check = |at: String, i: Option<u32>, array: &str, n: usize| {
        if let Some(i) = i.filter(|&i| i as usize >= n) {
            out.push(at, i.to_string(), Some(format!("an index below {n} (there are {n} {array})")));
        }
    };
    fn ix<T>(i: &Index<T>) -> Option<u32> {
        Some(i.value() as u32)
    }
    fn opt<T>(i: &Option<Index<T>>) -> Option<u32> {
        i.as_ref().map(|i| i.value() as u32)
    }
    let (accessors, views, buffers, nodes, meshes) =
        (root.accessors.len(), root.buffer_views.len(), root.buffers.len(), root.nodes.len(), root.meshes.len());
    let (materials, textures, images, samplers) =
        (root.materials.len(), root.textures.len(), root.images.len(), root.samplers.len());
    let (skins, cameras, scenes) = (root.skins.len(), root.cameras.len(), root.scenes.len());
    check("scene".into(), opt(&root.scene), "scenes", scenes);
    for (i, sc) in root.scenes.iter().enumerate() {
        for (k, n) in sc.nodes.iter().enumerate() {
            check(format!("scenes[{i}].nodes[{k}]"), ix(n), "nodes", nodes);
        }
    }
    for (i, n) in root.nodes.iter().enumerate() {
        for (k, c) in n.children.iter().flatten().enumerate() {
            check(format!("nodes[{i}].children[{k}]"), ix(c), "nodes", nodes);
        }
        check(format!("nodes[{i}].mesh"), opt(&n.mesh), "meshes", meshes);
        check(format!("nodes[{i}].skin"), opt(&n.skin), "skins", skins);
        check(format!("nodes[{i}].camera"), opt(&n.camera), "cameras", cameras);
    }
    for (i, m) in root.meshes.iter().enumerate() {
        for (p, prim) in m.primitives.iter().enumerate() {
            let at = format!("meshes[{i}].primitives[{p}]");
            for (k, a) in &prim.attributes {
                let name = match k {
                    gltf_json::validation::Checked::Valid(s) => s.to_string(),
                    gltf_json::validation::Checked::Invalid => "?".into(),
                };
                check(format!("{at}.attributes.{name}"), ix(a), "accessors", accessors);
            }
            check(format!("{at}.indices"), opt(&prim.indices), "accessors", accessors);
            check(format!("{at}.material"), opt(&prim.material), "materials", materials);
            for (t, target) in prim.targets.iter().flatten().enumerate() {
                for (k, a) in
                    [("POSITION", &target.positions), ("NORMAL", &target.normals), ("TANGENT", &target.tangents)]
                {
                    check(format!("{at}.targets[{t}].{k}"), opt(a), "accessors", accessors);
                }
            }
        }
    }
    for (i, a) in root.accessors.iter().enumerate() {
        check(format!("accessors[{i}].bufferView"), opt(&a.buffer_view), "bufferViews", views);
        if let Some(s) = &a.sparse {
            check(
                format!("accessors[{i}].sparse.indices.bufferView"),
                ix(&s.indices.buffer_view),
                "bufferViews",
                views,
            );
            check(format!("accessors[{i}].sparse.values.bufferView"), ix(&s.values.buffer_view), "bufferViews", views);
        }
    }
    for (i, v) in root.buffer_views.iter().enumerate() {
        check(format!("bufferViews[{i}].buffer"), ix(&v.buffer), "buffers", buffers);
    }
    for (i, a) in root.animations.iter().enumerate() {
        for (c, ch) in a.channels.iter().enumerate() {
            let at = format!("animations[{i}].channels[{c}]");
            check(format!("{at}.sampler"), ix(&ch.sampler), "samplers of the animation", a.samplers.len());
            check(format!("{at}.target.node"), ix(&ch.target.node), "nodes", nodes);
        }
        for (k, s) in a.samplers.iter().enumerate() {
            check(format!("animations[{i}].samplers[{k}].input"), ix(&s.input), "accessors", accessors);
            check(format!("animations[{i}].samplers[{k}].output"), ix(&s.output), "accessors", accessors);
        }
    }
    for (i, s) in root.skins.iter().enumerate() {
        check(format!("skins[{i}].inverseBindMatrices"), opt(&s.inverse_bind_matrices), "accessors", accessors);
        check(format!("skins[{i}].skeleton"), opt(&s.skeleton), "nodes", nodes);
        for (k, j) in s.joints.iter().enumerate() {
            check(format!("skins[{i}].joints[{k}]"), ix(j), "nodes", nodes);
        }
    }
    for (i, t) in root.textures.iter().enumerate() {
        check(format!("textures[{i}].sampler"), opt(&t.sampler), "samplers", samplers);
        check(format!("textures[{i}].source"), ix(&t.source), "images", images);
    }
    for (i, im) in root.images.iter().enumerate() {
        check(format!("images[{i}].bufferView"), opt(&im.buffer_view), "bufferViews", views);
    }
    for (i, m) in root.materials.iter().enumerate() {
        let pbr = &m.pbr_metallic_roughness;
        let textures_of = [
            ("pbrMetallicRoughness.baseColorTexture", pbr.base_color_texture.as_ref().map(|t| &t.index)),
            (
                "pbrMetallicRoughness.metallicRoughnessTexture",
                pbr.metallic_roughness_texture.as_ref().map(|t| &t.index),
            ),
            ("normalTexture", m.normal_texture.as_ref().map(|t| &t.index)),
            ("occlusionTexture", m.occlusion_texture.as_ref().map(|t| &t.index)),
            ("emissiveTexture", m.emissive_texture.as_ref().map(|t| &t.index)),
        ];
        for (name, index) in textures_of {
            check(format!("materials[{i}].{name}.index"), index.and_then(ix), "textures", textures);
        }
    }
}

/// Most values an accessor without a buffer view (zeros, or sparse values over zeros) may claim.
const MAX_VIEWLESS: usize = 1 << 27;

impl Source {
    /// Every buffer view, accessor, mesh and animation sampler whose sizes disagree; an error
    /// for what no reading gets past (an accessor past the caps).
    pub(crate) fn problems(&self) -> Result<Problems> {
        let mut out = Problems::default();
        for v in self.doc.views() {
            // A compressed view's bytes are its decoder's, and so are those of a fallback buffer
            // without data (EXT_meshopt_compression): reading them says so.
            let compressed = self.compressed.get(v.index()).is_some_and(|c| c.is_some());
            let fallback = self.fallback.get(v.buffer().index()).copied().unwrap_or(false);
            if compressed || fallback {
                continue;
            }
            let len = self.buffers[v.buffer().index()].len();
            let end = v.offset().checked_add(v.length());
            if end.is_none_or(|end| end > len) {
                out.push(
                    format!("bufferViews[{}]", v.index()),
                    format!("bytes {} to {}", v.offset(), end.map_or("past 2^64".into(), |e| e.to_string())),
                    Some(format!("within buffer {}, which holds {len} bytes", v.buffer().index())),
                );
            }
        }
        if out.is_empty() {
            for a in self.doc.accessors() {
                if let Some(p) = accessor(self, &a)? {
                    out.add(p);
                }
            }
        }
        for m in self.doc.meshes() {
            mesh(&m, &mut out);
        }
        for a in self.doc.animations() {
            animation(&a, &mut out);
        }
        Ok(out)
    }
}

/// Values per element of an accessor of `d`.
pub(crate) fn components(d: gltf::accessor::Dimensions) -> usize {
    use gltf::accessor::Dimensions;
    match d {
        Dimensions::Scalar => 1,
        Dimensions::Vec2 => 2,
        Dimensions::Vec3 => 3,
        Dimensions::Vec4 | Dimensions::Mat2 => 4,
        Dimensions::Mat3 => 9,
        Dimensions::Mat4 => 16,
    }
}

/// Checks, before anything is allocated, that accessor `a`'s count fits its buffer view (or,
/// without a view, [`MAX_VIEWLESS`]) and that its sparse data fits theirs: a count can claim
/// anything. A view compressed by an extension is an error (its bytes are the decoder's).
pub(crate) fn accessor(src: &Source, a: &gltf::Accessor) -> Result<Option<Problem>> {
    let n = components(a.dimensions());
    let (count, size) = (a.count(), a.data_type().size());
    let problem = |found: String, expected: String| {
        Some(Problem { at: Location::Json(format!("accessors[{}]", a.index())), found, expected: Some(expected) })
    };
    if let Some(view) = a.view() {
        let Ok(bytes) = src.view_bytes(&view) else { return Ok(None) };
        let stride = view.stride().unwrap_or(size * n);
        let need = match count {
            0 => Some(a.offset()),
            c => (c - 1).checked_mul(stride).and_then(|x| x.checked_add(a.offset() + size * n)),
        };
        if need.is_none_or(|need| need > bytes.len()) {
            let need = need.map_or("more than 2^64".to_string(), |n| n.to_string());
            let found = format!("{count} elements that need {need} bytes of buffer view {}", view.index());
            return Ok(problem(found, format!("at most the view's {} bytes", bytes.len())));
        }
    } else if count.saturating_mul(n) > MAX_VIEWLESS {
        return Err(Error::limit(
            &src.path,
            Location::Json(format!("accessors[{}].count", a.index())),
            format!("{count} elements without a buffer view, past the {MAX_VIEWLESS} values that orthoblend reads"),
        ));
    }
    if let Some(sparse) = a.sparse() {
        let k = sparse.count();
        let isize = match sparse.indices().index_type() {
            gltf::accessor::sparse::IndexType::U8 => 1,
            gltf::accessor::sparse::IndexType::U16 => 2,
            gltf::accessor::sparse::IndexType::U32 => 4,
        };
        let fits = |view: &gltf::buffer::View, offset: usize, each: usize| {
            src.view_bytes(view)
                .map_or(true, |b| k.checked_mul(each).and_then(|x| x.checked_add(offset)).is_some_and(|x| x <= b.len()))
        };
        if k > count {
            return Ok(problem(format!("{k} sparse values"), format!("at most its {count} elements")));
        }
        if !fits(&sparse.indices().view(), sparse.indices().offset(), isize)
            || !fits(&sparse.values().view(), sparse.values().offset(), size * n)
        {
            let found = format!("{k} sparse indices and values");
            return Ok(problem(found, "as many as their buffer views hold".into()));
        }
    }
    Ok(None)
}

/// A mesh's primitives: the same number of morph targets in each, one default weight per target,
/// and every attribute and target of a primitive with as many elements as its positions.
fn mesh(m: &gltf::Mesh, out: &mut Problems) {
    let at = format!("meshes[{}]", m.index());
    let targets = m.primitives().next().map_or(0, |p| p.morph_targets().count());
    if let Some(w) = m.weights().filter(|w| w.len() != targets) {
        out.push(
            format!("{at}.weights"),
            format!("{} weights", w.len()),
            Some(format!("{targets} (one per morph target)")),
        );
    }
    for p in m.primitives() {
        let at = format!("{at}.primitives[{}]", p.index());
        let t = p.morph_targets().count();
        if t != targets {
            out.push(format!("{at}.targets"), format!("{t} targets"), Some(format!("{targets} (as primitive 0)")));
        }
        let Some(vertices) = p.get(&gltf::Semantic::Positions).map(|a| a.count()) else { continue };
        let expected = || Some(format!("{vertices} (the primitive's vertices)"));
        for (semantic, a) in p.attributes() {
            if a.count() != vertices {
                let found = format!("accessor {} of {} elements", a.index(), a.count());
                out.push(format!("{at}.attributes.{}", semantic.to_string()), found, expected());
            }
        }
        for (k, target) in p.morph_targets().enumerate() {
            let attributes =
                [("POSITION", target.positions()), ("NORMAL", target.normals()), ("TANGENT", target.tangents())];
            for (name, a) in attributes.into_iter().filter_map(|(n, a)| Some((n, a?))) {
                if a.count() != vertices {
                    let found = format!("accessor {} of {} elements", a.index(), a.count());
                    out.push(format!("{at}.targets[{k}].{name}"), found, expected());
                }
            }
        }
    }
}

/// An animation's samplers against the channels that use them: times in a float `SCALAR`
/// input, and an output of one value per key (three for `CUBICSPLINE`) of the width the
/// channel's property has (a weight per morph target of the node's mesh; a weights channel of
/// a node without a mesh drives nothing).
fn animation(a: &gltf::Animation, out: &mut Problems) {
    use gltf::animation::{Interpolation, Property};
    for c in a.channels() {
        let s = c.sampler();
        let at = format!("animations[{}].samplers[{}]", a.index(), s.index());
        let (input, output) = (s.input(), s.output());
        if input.dimensions() != gltf::accessor::Dimensions::Scalar
            || input.data_type() != gltf::accessor::DataType::F32
        {
            out.push(
                format!("{at}.input"),
                format!("accessor {} is not of float times", input.index()),
                Some("a SCALAR float accessor".into()),
            );
            continue;
        }
        let width = match c.target().property() {
            Property::Translation | Property::Scale => 3,
            Property::Rotation => 4,
            Property::MorphTargetWeights => match c.target().node().mesh() {
                Some(m) => m.primitives().next().map_or(0, |p| p.morph_targets().count()),
                // Blender writes such channels for a node whose mesh is elsewhere; every
                // reader ignores them.
                None => continue,
            },
        };
        let per_key = if s.interpolation() == Interpolation::CubicSpline { 3 } else { 1 };
        let values = output.count() * components(output.dimensions());
        if values != input.count() * per_key * width {
            let found = format!("{values} values for {} keys", input.count());
            let expected =
                format!("{} ({} keys x {per_key} x {width})", input.count() * per_key * width, input.count());
            out.push(format!("{at}.output"), found, Some(expected));
        }
    }
}

/// Reads `path` as every command does, then reads every accessor's values (finite numbers,
/// sparse indices in range), every animation's times (increasing) and every primitive's indices
/// (below its vertices): all that a command checks only when it reads that part.
pub fn check(path: &Path) -> crate::error::CheckReport {
    crate::error::CheckReport::new(path, check_deep(path))
}

fn check_deep(path: &Path) -> Result<()> {
    use std::collections::HashMap;
    let src = Source::open(path)?;
    // What an accessor holds besides numbers: a sampler's key times, a primitive's triangles
    // (with its vertex count), each at its JSON path. Every accessor is then read once.
    let mut times: HashMap<usize, Vec<String>> = HashMap::new();
    let mut triangles: HashMap<usize, Vec<(String, usize)>> = HashMap::new();
    for a in src.doc.animations() {
        for s in a.samplers() {
            let at = format!("animations[{}].samplers[{}].input", a.index(), s.index());
            times.entry(s.input().index()).or_default().push(at);
        }
    }
    for m in src.doc.meshes() {
        for p in m.primitives() {
            let (Some(indices), Some(positions)) = (p.indices(), p.get(&gltf::Semantic::Positions)) else { continue };
            let at = format!("meshes[{}].primitives[{}].indices", m.index(), p.index());
            triangles.entry(indices.index()).or_default().push((at, positions.count()));
        }
    }
    let mut out = Problems::default();
    let matrix = |d| {
        matches!(
            d,
            gltf::accessor::Dimensions::Mat2 | gltf::accessor::Dimensions::Mat3 | gltf::accessor::Dimensions::Mat4
        )
    };
    for a in src.doc.accessors().filter(|a| !matrix(a.dimensions())) {
        let values = match src.read(&a) {
            Ok(v) => v,
            Err(e) => {
                for p in e.problems() {
                    let at = Location::Json(format!("accessors[{}]", a.index()));
                    out.add(Problem { at, found: p.found, expected: p.expected });
                }
                continue;
            }
        };
        for at in times.get(&a.index()).into_iter().flatten() {
            if let Some(k) = values.windows(2).position(|w| w[1] <= w[0]) {
                let found = format!("key {} at {} s after {} s", k + 1, values[k + 1], values[k]);
                out.push(at.clone(), found, Some("increasing times".into()));
            }
        }
        for (at, vertices) in triangles.get(&a.index()).into_iter().flatten() {
            if let Some(&i) = values.iter().find(|&&i| i as usize >= *vertices) {
                out.push(at.clone(), format!("vertex {i}"), Some(format!("below the primitive's {vertices} vertices")));
            }
        }
    }
    out.into_result(path)
}
