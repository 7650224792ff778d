//! Writes an imported glTF file back with new face weights, keeping everything else of it: nodes,
//! meshes, materials, other animations, extensions and extras. All buffers are merged into one
//! (the GLB's binary chunk, or one `.bin` beside a `.gltf`); buffer views that only the old
//! weights used are dropped, so the file carries no dead data.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde_json::{json, Value};

use super::read::{encode_unit, Imported};
use crate::error::{Error, Result};
use crate::model::{Interpolation, Track};

fn index(v: &Value) -> Option<usize> {
    v.as_u64().map(|x| x as usize)
}

/// Every buffer view a document refers to, as (JSON pointer to the reference, view).
fn view_refs(root: &Value) -> Vec<(String, usize)> {
    let mut refs = Vec::new();
    for (i, a) in root["accessors"].as_array().into_iter().flatten().enumerate() {
        if let Some(v) = index(&a["bufferView"]) {
            refs.push((format!("/accessors/{i}/bufferView"), v));
        }
        for part in ["indices", "values"] {
            if let Some(v) = index(&a["sparse"][part]["bufferView"]) {
                refs.push((format!("/accessors/{i}/sparse/{part}/bufferView"), v));
            }
        }
    }
    for (i, im) in root["images"].as_array().into_iter().flatten().enumerate() {
        if let Some(v) = index(&im["bufferView"]) {
            refs.push((format!("/images/{i}/bufferView"), v));
        }
    }
    for (m, mesh) in root["meshes"].as_array().into_iter().flatten().enumerate() {
        for (p, prim) in mesh["primitives"].as_array().into_iter().flatten().enumerate() {
            if let Some(v) = index(&prim["extensions"]["KHR_draco_mesh_compression"]["bufferView"]) {
                refs.push((format!("/meshes/{m}/primitives/{p}/extensions/KHR_draco_mesh_compression/bufferView"), v));
            }
        }
    }
    refs
}

/// Every reference to an accessor, as (JSON pointer to the reference, accessor): animation
/// samplers, mesh attributes, indices and targets, skins, and GPU instancing attributes.
pub(super) fn accessor_refs(root: &Value) -> Vec<(String, usize)> {
    let mut refs = Vec::new();
    let mut add = |ptr: String, v: &Value| {
        if let Some(i) = index(v) {
            refs.push((ptr, i));
        }
    };
    for (a, anim) in root["animations"].as_array().into_iter().flatten().enumerate() {
        for (s, sampler) in anim["samplers"].as_array().into_iter().flatten().enumerate() {
            for part in ["input", "output"] {
                add(format!("/animations/{a}/samplers/{s}/{part}"), &sampler[part]);
            }
        }
    }
    let attributes = |v: &Value| {
        v.as_object()
            .into_iter()
            .flatten()
            .map(|(k, v)| (k.replace('~', "~0").replace('/', "~1"), v.clone()))
            .collect::<Vec<_>>()
    };
    for (m, mesh) in root["meshes"].as_array().into_iter().flatten().enumerate() {
        for (p, prim) in mesh["primitives"].as_array().into_iter().flatten().enumerate() {
            let at = format!("/meshes/{m}/primitives/{p}");
            add(format!("{at}/indices"), &prim["indices"]);
            for (k, v) in attributes(&prim["attributes"]) {
                add(format!("{at}/attributes/{k}"), &v);
            }
            for (t, target) in prim["targets"].as_array().into_iter().flatten().enumerate() {
                for (k, v) in attributes(target) {
                    add(format!("{at}/targets/{t}/{k}"), &v);
                }
            }
        }
    }
    for (i, skin) in root["skins"].as_array().into_iter().flatten().enumerate() {
        add(format!("/skins/{i}/inverseBindMatrices"), &skin["inverseBindMatrices"]);
    }
    for (i, node) in root["nodes"].as_array().into_iter().flatten().enumerate() {
        for (k, v) in attributes(&node["extensions"]["EXT_mesh_gpu_instancing"]["attributes"]) {
            add(format!("/nodes/{i}/extensions/EXT_mesh_gpu_instancing/attributes/{k}"), &v);
        }
    }
    refs
}

/// How many samplers, meshes, skins and nodes refer to each accessor.
fn accessor_uses(root: &Value) -> BTreeMap<usize, usize> {
    let mut uses = BTreeMap::new();
    for (_, i) in accessor_refs(root) {
        *uses.entry(i).or_insert(0) += 1;
    }
    uses
}

/// A buffer view's buffer, byte offset and byte length (0 where absent).
fn view_range(view: &Value) -> (usize, usize, usize) {
    let at = |k: &str| index(&view[k]).unwrap_or(0);
    (at("buffer"), at("byteOffset"), at("byteLength"))
}

/// The byte spans of the source buffers that the kept views cover, each the union of the views
/// that overlap it: the bytes are copied once however many views repeat or overlap them, so the
/// written binary is never larger than the source's buffers plus the new data.
struct Spans {
    /// Per span, its buffer, start and end (sorted, disjoint within a buffer).
    spans: Vec<(usize, usize, usize)>,
}

impl Spans {
    fn of(root: &Value, src: &super::load::Source, keep: &[bool]) -> Result<Spans> {
        let mut ranges = Vec::new();
        for (v, view) in root["bufferViews"].as_array().into_iter().flatten().enumerate() {
            if !keep.get(v).copied().unwrap_or(false) {
                continue;
            }
            let (b, off, len) = view_range(view);
            let fits = src.buffers.get(b).is_some_and(|d| off.checked_add(len).is_some_and(|end| end <= d.len()));
            if !fits {
                return Err(Error::Invalid(format!("{}: buffer view {v} is outside its buffer", src.path.display())));
            }
            ranges.push((b, off, off + len));
        }
        ranges.sort_unstable();
        let mut spans: Vec<(usize, usize, usize)> = Vec::new();
        for (b, start, end) in ranges {
            match spans.last_mut() {
                Some(last) if last.0 == b && start <= last.2 => last.2 = last.2.max(end),
                _ => spans.push((b, start, end)),
            }
        }
        Ok(Spans { spans })
    }

    /// Appends every span's bytes to `bin`, each at a position congruent to its source offset
    /// modulo 8 (so every accessor keeps its alignment); returns where each span went.
    fn copy_into(&self, src: &super::load::Source, bin: &mut Vec<u8>) -> Vec<usize> {
        let mut placed = Vec::with_capacity(self.spans.len());
        for &(b, start, end) in &self.spans {
            while bin.len() % 8 != start % 8 {
                bin.push(0);
            }
            placed.push(bin.len());
            bin.extend_from_slice(&src.buffers[b][start..end]);
        }
        placed
    }

    /// Where the byte at `offset` of buffer `buffer` went, for a byte some kept view covers.
    fn moved(&self, placed: &[usize], buffer: usize, offset: usize) -> usize {
        let i = self.spans.partition_point(|s| (s.0, s.1) <= (buffer, offset)).saturating_sub(1);
        placed[i] + offset - self.spans[i].1
    }
}

pub(super) fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Refuses a file that uses a compression extension: its views hold what only a decoder reads.
pub(super) fn refuse_compressed(root: &Value, src: &super::load::Source) -> Result<()> {
    let used = root["extensionsUsed"].as_array().into_iter().flatten().filter_map(|e| e.as_str());
    match used.into_iter().find(|e| super::load::COMPRESSION.contains(e)) {
        Some(ext) => Err(Error::Invalid(format!(
            "{}: uses {ext}; orthoblend cannot rewrite compressed files (export without compression)",
            src.path.display()
        ))),
        None => Ok(()),
    }
}

/// What the rewrite adds to the file: new buffer views' bytes (numbered after the file's own
/// `views`) and new accessors (after its own `accessors`).
pub(super) struct Added {
    views: usize,
    accessors_before: usize,
    bytes: Vec<Vec<u8>>,
    accessors: Vec<Value>,
}

impl Added {
    pub(super) fn new(root: &Value) -> Added {
        let len = |k: &str| root[k].as_array().map_or(0, |a| a.len());
        Added {
            views: len("bufferViews"),
            accessors_before: len("accessors"),
            bytes: Vec::new(),
            accessors: Vec::new(),
        }
    }

    /// A new view of `bytes`: its index.
    pub(super) fn view(&mut self, bytes: Vec<u8>) -> usize {
        self.bytes.push(bytes);
        self.views + self.bytes.len() - 1
    }

    /// A new accessor `acc` over a new view of `bytes`: the accessor's index.
    pub(super) fn accessor(&mut self, mut acc: Value, bytes: Vec<u8>) -> usize {
        acc["bufferView"] = json!(self.view(bytes));
        self.accessors.push(acc);
        self.accessors_before + self.accessors.len() - 1
    }
}

/// Points every weights sampler of the face at the `stored` track: its output accessor replaced
/// in place when only weight samplers use it (else a new one), its input kept when the times are
/// unchanged (it is often shared with the head's samplers). Samplers sharing accessors are
/// rewritten once.
fn replace_weight_samplers(root: &mut Value, imported: &Imported, stored: &Track, added: &mut Added) {
    let src = &imported.source;
    let uses = accessor_uses(root);
    let mut done: BTreeMap<usize, usize> = BTreeMap::new();
    let times_min = stored.times.first().copied().unwrap_or(0.0);
    let times_max = stored.times.last().copied().unwrap_or(0.0);
    let input_accessor = json!({
        "componentType": 5126, "type": "SCALAR", "count": stored.times.len(),
        "min": [times_min], "max": [times_max],
    });
    let output_accessor = json!({ "componentType": 5126, "type": "SCALAR", "count": stored.values.len() });
    let (mut input_index, mut output_index) = (None, None);
    let interp = match stored.interpolation {
        Interpolation::Step => "STEP",
        Interpolation::Linear => "LINEAR",
        Interpolation::CubicSpline => "CUBICSPLINE",
    };
    for &(a, s) in &imported.weight_samplers {
        let sampler = &root["animations"][a]["samplers"][s];
        let (old_in, old_out) = (index(&sampler["input"]), index(&sampler["output"]));
        let out_idx = match old_out {
            Some(o) if done.contains_key(&o) => done[&o],
            Some(o) if uses.get(&o).copied().unwrap_or(0) <= imported.weight_samplers.len() => {
                let mut acc = output_accessor.clone();
                acc["bufferView"] = json!(added.view(f32_bytes(&stored.values)));
                root["accessors"][o] = acc;
                done.insert(o, o);
                o
            }
            _ => {
                *output_index.get_or_insert_with(|| added.accessor(output_accessor.clone(), f32_bytes(&stored.values)))
            }
        };
        let same_times = old_in
            .and_then(|i| src.doc.accessors().nth(i))
            .and_then(|acc| src.read(&acc).ok())
            .is_some_and(|t| t == stored.times);
        let in_idx = match old_in {
            Some(i) if same_times => i,
            _ => *input_index.get_or_insert_with(|| added.accessor(input_accessor.clone(), f32_bytes(&stored.times))),
        };
        let sampler = &mut root["animations"][a]["samplers"][s];
        sampler["input"] = json!(in_idx);
        sampler["output"] = json!(out_idx);
        sampler["interpolation"] = json!(interp);
    }
}

/// The one binary buffer: the byte spans of the views still referred to (and of those nothing
/// ever referred to), then the added views; views that only the replaced accessors used are
/// dropped and the rest renumbered in `root`.
fn rebuild_binary(
    root: &mut Value,
    src: &super::load::Source,
    added: &Added,
    views_before: &BTreeSet<usize>,
) -> Result<Vec<u8>> {
    let n_views = added.views;
    let refs = view_refs(root);
    let used: BTreeSet<usize> = refs.iter().map(|r| r.1).collect();
    let total_views = n_views + added.bytes.len();
    let keep: Vec<bool> = (0..total_views).map(|v| used.contains(&v) || !views_before.contains(&v)).collect();
    let mut renumber = vec![usize::MAX; total_views];
    let spans = Spans::of(root, src, &keep[..n_views])?;
    let mut bin: Vec<u8> = Vec::new();
    let placed = spans.copy_into(src, &mut bin);
    let mut views_out = Vec::new();
    let mut views_in = match root["bufferViews"].take() {
        Value::Array(views) => views,
        _ => Vec::new(),
    };
    for v in (0..total_views).filter(|&v| keep[v]) {
        let mut view = if v < n_views {
            let mut view = views_in[v].take();
            let (b, off, _) = view_range(&view);
            view["byteOffset"] = json!(spans.moved(&placed, b, off));
            view
        } else {
            pad(&mut bin, 8);
            let bytes = &added.bytes[v - n_views];
            let view = json!({ "byteOffset": bin.len(), "byteLength": bytes.len() });
            bin.extend_from_slice(bytes);
            view
        };
        view["buffer"] = json!(0);
        renumber[v] = views_out.len();
        views_out.push(view);
    }
    pad(&mut bin, 4);
    for (ptr, v) in refs {
        if let Some(slot) = root.pointer_mut(&ptr) {
            *slot = json!(renumber[v]);
        }
    }
    root["bufferViews"] = Value::Array(views_out);
    Ok(bin)
}

/// Zeros until `bin`'s length is a multiple of `n`.
fn pad(bin: &mut Vec<u8>, n: usize) {
    while !bin.len().is_multiple_of(n) {
        bin.push(0);
    }
}

/// Embeds the images that relative URIs (in `dir`) refer to into `bin`, so the output stands
/// alone.
fn embed_images(root: &mut Value, dir: &Path, bin: &mut Vec<u8>) -> Result<()> {
    let Some(images) = root.get_mut("images").and_then(|v| v.as_array_mut()) else { return Ok(()) };
    let mut extra_views = Vec::new();
    for im in images.iter_mut() {
        let Some(uri) = im["uri"].as_str().filter(|u| !u.starts_with("data:")).map(String::from) else {
            continue;
        };
        let p = dir.join(&uri);
        let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
        let mime = if uri.to_ascii_lowercase().ends_with(".png") { "image/png" } else { "image/jpeg" };
        pad(bin, 8);
        extra_views.push(json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len() }));
        bin.extend_from_slice(&bytes);
        let obj = im.as_object_mut().ok_or_else(|| Error::Invalid("an image is not an object".into()))?;
        obj.remove("uri");
        obj.insert("mimeType".into(), json!(mime));
        obj.insert("bufferView".into(), json!(usize::MAX));
    }
    let mut next = root["bufferViews"].as_array().map_or(0, |a| a.len());
    if let Some(images) = root.get_mut("images").and_then(|v| v.as_array_mut()) {
        for im in images.iter_mut().filter(|im| im["bufferView"] == json!(usize::MAX)) {
            im["bufferView"] = json!(next);
            next += 1;
        }
    }
    if let Some(views) = root.get_mut("bufferViews").and_then(|v| v.as_array_mut()) {
        views.extend(extra_views);
    }
    pad(bin, 4);
    Ok(())
}

/// Writes `imported`'s file to `out` (`.glb` or `.gltf`) with `weights` (sigmas, the face's
/// target order) as the face's weight animation, stored in the asset's weight range. The model
/// goes into `extras.orthoblend`, so a file that had lost it carries it again. Returns the bytes
/// written.
pub fn write_weights(imported: &Imported, weights: &Track, out: &Path) -> Result<u64> {
    crate::output::atomically(|o| write_weights_to(o, imported, weights, out))
}

/// [`write_weights`], staged among a command's [`Outputs`](crate::output::Outputs).
pub fn write_weights_to(
    outputs: &mut crate::output::Outputs,
    imported: &Imported,
    weights: &Track,
    out: &Path,
) -> Result<u64> {
    let src = &imported.source;
    let mut root = src.json()?;
    refuse_compressed(&root, src)?;
    let mut stored = weights.clone();
    if imported.model.unit_ranges.is_some() {
        encode_unit(&mut stored, &imported.model.unit_ranges_for(&imported.targets));
    }
    let views_before = views_of(&root);
    let mut added = Added::new(&root);
    replace_weight_samplers(&mut root, imported, &stored, &mut added);
    finish(outputs, (root, src), added, &views_before, &imported.model, out)
}

/// Moves `added`'s accessors into `root`, then removes the accessors in `dead` (which nothing
/// refers to any more) and renumbers every reference to the accessors after them. Their views
/// then go with the other unreferenced ones.
pub(super) fn drop_accessors(root: &mut Value, added: &mut Added, dead: &BTreeSet<usize>) {
    if dead.is_empty() {
        return;
    }
    let refs = accessor_refs(root);
    let Some(list) = root.get_mut("accessors").and_then(|v| v.as_array_mut()) else { return };
    list.append(&mut added.accessors);
    let len = list.len();
    for &i in dead.range(..len).rev() {
        list.remove(i);
    }
    added.accessors_before = list.len();
    for (ptr, i) in refs {
        if let Some(slot) = root.pointer_mut(&ptr) {
            *slot = json!(i - dead.range(..i).count());
        }
    }
}

/// Every buffer view the document refers to now, before anything is added or replaced.
pub(super) fn views_of(root: &Value) -> BTreeSet<usize> {
    view_refs(root).into_iter().map(|r| r.1).collect()
}

/// Writes `root` (the source's document with `added`) to `out`: the model in
/// `extras.orthoblend` and its accessor (replacing the one that held it), one binary buffer
/// with the views still referred to and the added ones, the images embedded.
pub(super) fn finish(
    outputs: &mut crate::output::Outputs,
    (mut root, src): (Value, &super::load::Source),
    mut added: Added,
    views_before: &BTreeSet<usize>,
    model: &crate::asset::AssetModel,
    out: &Path,
) -> Result<u64> {
    let glb = out.extension().is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    // The model's arrays, written again: into the accessor that held them (its old view then goes
    // with the other unreferenced ones), or a new one for a file that had lost them.
    let packed = super::model::pack(model)?;
    if !packed.bytes.is_empty() {
        let acc = packed.accessor(added.view(packed.bytes.clone()));
        let name = json!(super::model::ACCESSOR_NAME);
        match root["accessors"].as_array().and_then(|a| a.iter().position(|x| x["name"] == name)) {
            Some(i) => root["accessors"][i] = acc,
            None => added.accessors.push(acc),
        }
    }
    if let Some(acc) = root.get_mut("accessors").and_then(|v| v.as_array_mut()) {
        acc.append(&mut added.accessors);
    } else if !added.accessors.is_empty() {
        root["accessors"] = Value::Array(std::mem::take(&mut added.accessors));
    }
    let mut bin = rebuild_binary(&mut root, src, &added, views_before)?;
    embed_images(&mut root, src.path.parent().unwrap_or(Path::new(".")), &mut bin)?;
    let bin_path = out.with_extension("bin");
    let mut buffer = json!({ "byteLength": bin.len() });
    if !glb {
        buffer["uri"] = json!(bin_path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
    }
    root["buffers"] = json!([buffer]);
    let extras = root.as_object_mut().ok_or_else(|| Error::Invalid("the glTF root is not an object".into()))?;
    let mut ext = extras.get("extras").cloned().filter(|e| e.is_object()).unwrap_or_else(|| json!({}));
    ext["orthoblend"] = packed.extras();
    extras.insert("extras".into(), ext);
    let text = serde_json::to_vec(&root).map_err(|e| Error::Invalid(format!("cannot serialise glTF: {e}")))?;
    super::buffer::write_container(outputs, out, text, bin)
}
