//! The checks a glTF file passes before any command reads it: the JSON within the caps, every
//! index in range, the gltf crate's validation, then every buffer view, accessor, mesh and
//! animation sampler against the sizes it claims, and an orthoblend model against itself. Every
//! problem is collected with its JSON path, so that one reading says all that is wrong.

use std::path::Path;

use super::load::Source;
use crate::error::{Error, Location, Problem, Problems, Result};

/// Parses a glTF file (its JSON, and for a GLB the binary chunk) and checks it: every index in
/// range, then the gltf crate's checks less its refusal of extensions it does not know (such as
/// KHR_mesh_quantization, which we read), so that walking the document cannot panic.
pub(crate) fn parse(path: &Path, bytes: &[u8]) -> Result<(gltf::Gltf, serde_json::Value)> {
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
    let objects = json_objects(json_bytes);
    if objects > MAX_JSON_OBJECTS {
        return Err(Error::limit(
            path,
            Location::File,
            format!("the glTF JSON holds {objects} objects and arrays, more than the {MAX_JSON_OBJECTS} that orthoblend reads"),
        ));
    }
    let json: serde_json::Value =
        serde_json::from_slice(json_bytes).map_err(|e| bad(format!("not a readable glTF file: {e}")))?;
    let mut problems = Problems::default();
    bad_indices(&json, &mut problems);
    problems.into_result(path)?;
    let gltf =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| bad(format!("not a readable glTF file: {e}")))?;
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
    Ok((gltf, json))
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
fn bad_indices(root: &serde_json::Value, out: &mut Problems) {
    use serde_json::Value;
    let len = |key: &str| root[key].as_array().map_or(0, |a| a.len());
    let mut check = |at: String, v: &Value, array: &str, n: usize| {
        if let Some(i) = v.as_u64() {
            if i as usize >= n {
                out.push(at, i.to_string(), Some(format!("an index below {n} (there are {n} {array})")));
            }
        } else if !v.is_null() {
            out.push(at, crate::error::quote(&v.to_string()), Some("an index".into()));
        }
    };
    let each = |key: &str| root[key].as_array().into_iter().flatten().enumerate();
    let (accessors, views, buffers, nodes, meshes) =
        (len("accessors"), len("bufferViews"), len("buffers"), len("nodes"), len("meshes"));
    let (materials, textures, images, samplers, skins, cameras, scenes) = (
        len("materials"),
        len("textures"),
        len("images"),
        len("samplers"),
        len("skins"),
        len("cameras"),
        len("scenes"),
    );
    check("scene".into(), &root["scene"], "scenes", scenes);
    for (i, sc) in each("scenes") {
        for (k, n) in sc["nodes"].as_array().into_iter().flatten().enumerate() {
            check(format!("scenes[{i}].nodes[{k}]"), n, "nodes", nodes);
        }
    }
    for (i, n) in each("nodes") {
        for (k, c) in n["children"].as_array().into_iter().flatten().enumerate() {
            check(format!("nodes[{i}].children[{k}]"), c, "nodes", nodes);
        }
        check(format!("nodes[{i}].mesh"), &n["mesh"], "meshes", meshes);
        check(format!("nodes[{i}].skin"), &n["skin"], "skins", skins);
        check(format!("nodes[{i}].camera"), &n["camera"], "cameras", cameras);
    }
    for (i, m) in each("meshes") {
        for (p, prim) in m["primitives"].as_array().into_iter().flatten().enumerate() {
            for (k, a) in prim["attributes"].as_object().into_iter().flatten() {
                check(format!("meshes[{i}].primitives[{p}].attributes.{k}"), a, "accessors", accessors);
            }
            check(format!("meshes[{i}].primitives[{p}].indices"), &prim["indices"], "accessors", accessors);
            check(format!("meshes[{i}].primitives[{p}].material"), &prim["material"], "materials", materials);
            for (t, target) in prim["targets"].as_array().into_iter().flatten().enumerate() {
                for (k, a) in target.as_object().into_iter().flatten() {
                    check(format!("meshes[{i}].primitives[{p}].targets[{t}].{k}"), a, "accessors", accessors);
                }
            }
        }
    }
    for (i, a) in each("accessors") {
        check(format!("accessors[{i}].bufferView"), &a["bufferView"], "bufferViews", views);
        for part in ["indices", "values"] {
            check(
                format!("accessors[{i}].sparse.{part}.bufferView"),
                &a["sparse"][part]["bufferView"],
                "bufferViews",
                views,
            );
        }
    }
    for (i, v) in each("bufferViews") {
        check(format!("bufferViews[{i}].buffer"), &v["buffer"], "buffers", buffers);
    }
    for (i, a) in each("animations") {
        let sampler_count = a["samplers"].as_array().map_or(0, |s| s.len());
        for (c, ch) in a["channels"].as_array().into_iter().flatten().enumerate() {
            check(
                format!("animations[{i}].channels[{c}].sampler"),
                &ch["sampler"],
                "samplers of the animation",
                sampler_count,
            );
            check(format!("animations[{i}].channels[{c}].target.node"), &ch["target"]["node"], "nodes", nodes);
        }
        for (k, s) in a["samplers"].as_array().into_iter().flatten().enumerate() {
            check(format!("animations[{i}].samplers[{k}].input"), &s["input"], "accessors", accessors);
            check(format!("animations[{i}].samplers[{k}].output"), &s["output"], "accessors", accessors);
        }
    }
    for (i, s) in each("skins") {
        check(format!("skins[{i}].inverseBindMatrices"), &s["inverseBindMatrices"], "accessors", accessors);
        check(format!("skins[{i}].skeleton"), &s["skeleton"], "nodes", nodes);
        for (k, j) in s["joints"].as_array().into_iter().flatten().enumerate() {
            check(format!("skins[{i}].joints[{k}]"), j, "nodes", nodes);
        }
    }
    for (i, t) in each("textures") {
        check(format!("textures[{i}].sampler"), &t["sampler"], "samplers", samplers);
        check(format!("textures[{i}].source"), &t["source"], "images", images);
    }
    for (i, im) in each("images") {
        check(format!("images[{i}].bufferView"), &im["bufferView"], "bufferViews", views);
    }
    for (i, m) in each("materials") {
        let pbr = &m["pbrMetallicRoughness"];
        for (name, info) in [
            ("pbrMetallicRoughness.baseColorTexture", &pbr["baseColorTexture"]),
            ("pbrMetallicRoughness.metallicRoughnessTexture", &pbr["metallicRoughnessTexture"]),
            ("normalTexture", &m["normalTexture"]),
            ("occlusionTexture", &m["occlusionTexture"]),
            ("emissiveTexture", &m["emissiveTexture"]),
        ] {
            check(format!("materials[{i}].{name}.index"), &info["index"], "textures", textures);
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
            let compressed = self.json["bufferViews"][v.index()]["extensions"]
                .as_object()
                .is_some_and(|e| super::load::COMPRESSION.iter().any(|c| e.contains_key(*c)));
            let fallback = self.json["buffers"][v.buffer().index()]["extensions"].is_object();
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
                out.extend(accessor(self, &a)?.into_iter().collect());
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

impl FromIterator<Problem> for Problems {
    fn from_iter<I: IntoIterator<Item = Problem>>(iter: I) -> Self {
        let mut out = Problems::default();
        iter.into_iter().for_each(|p| out.add(p));
        out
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
    let src = Source::open(path)?;
    let mut out = Problems::default();
    let mut note = |at: String, e: Error| {
        for p in e.problems() {
            out.add(Problem { at: Location::Json(at.clone()), found: p.found, expected: p.expected });
        }
    };
    for a in src
        .doc
        .accessors()
        .filter(|a| components(a.dimensions()) <= 4 && a.dimensions() != gltf::accessor::Dimensions::Mat2)
    {
        if let Err(e) = src.read(&a) {
            note(format!("accessors[{}]", a.index()), e);
        }
    }
    for a in src.doc.animations() {
        for s in a.samplers() {
            let Ok(times) = src.read(&s.input()) else { continue };
            if let Some(k) = times.windows(2).position(|w| w[1] <= w[0]) {
                let at = format!("animations[{}].samplers[{}].input", a.index(), s.index());
                out.push(
                    at,
                    format!("key {} at {} s after {} s", k + 1, times[k + 1], times[k]),
                    Some("increasing times".into()),
                );
            }
        }
    }
    for m in src.doc.meshes() {
        for p in m.primitives() {
            let (Some(indices), Some(positions)) = (p.indices(), p.get(&gltf::Semantic::Positions)) else { continue };
            let Ok(ix) = src.read(&indices) else { continue };
            if let Some(&i) = ix.iter().find(|&&i| i as usize >= positions.count()) {
                let at = format!("meshes[{}].primitives[{}].indices", m.index(), p.index());
                out.push(
                    at,
                    format!("vertex {i}"),
                    Some(format!("below the primitive's {} vertices", positions.count())),
                );
            }
        }
    }
    out.into_result(path)
}
