//! A user's blendshape rig in and out: its face read as the solve sees it (welded, with every
//! shape's deltas), and the rig written back with the capture as one more animation. Everything
//! of the rig is kept as it was (meshes, materials, textures, skins, nodes, its targets'
//! accessors and names); added are the clip's accessors, a `head` node above the face that
//! carries the head motion, and the model `reconstruct` needs in `extras.orthoblend`.

use std::path::Path;

use serde_json::{json, Value};

use super::load::Source;
use super::posed::Posed;
use super::rewrite::{f32_bytes, finish, refuse_compressed, views_of, Added};
use crate::asset::RigClip;
use crate::error::{Error, Location, Result};
use crate::mesh::{Corner, Group, Mesh};
use crate::rig::RigFace;

/// A rig as read: its face for the solve and the file it came from.
pub struct Rig {
    /// The face, welded, with its shapes.
    pub face: RigFace,
    /// Each of the face's vertices (every primitive's, in order) as its welded vertex.
    pub welded: Vec<u32>,
    /// The face mesh's index in the file.
    pub mesh: usize,
    /// The first node showing the face.
    pub node: usize,
    /// Whether the face is skinned: glTF ignores a skinned mesh's node transforms, so head
    /// motion on a node above it does not show.
    pub skinned: bool,
    /// What reading set aside.
    pub notes: Vec<String>,
    source: Source,
}

/// Reads the rig in `path`: the mesh named `mesh`, or the triangle mesh with the most targets.
/// A rig is read to be written back with a clip: one that could not be is refused here.
pub fn load_rig(path: &Path, mesh: Option<&str>) -> Result<Rig> {
    let source = Source::open(path)?;
    source.rewritable()?;
    let posed = Posed::from_source_mesh(&source, None, mesh)?;
    let bad = |msg: String| Error::format(path, Location::File, msg);
    if posed.names.is_empty() {
        return Err(bad("the rig's face has no morph targets (a rig is a mesh with named shapes)".into()));
    }
    let weld = posed.weld();
    let mut rank = vec![u32::MAX; weld.len()];
    let mut firsts = Vec::new();
    for (v, &r) in weld.iter().enumerate() {
        if r as usize == v {
            rank[v] = firsts.len() as u32;
            firsts.push(v);
        }
    }
    let welded: Vec<u32> = weld.iter().map(|&r| rank[r as usize]).collect();
    let gather = |a: &[f32]| firsts.iter().flat_map(|&v| [a[v * 3], a[v * 3 + 1], a[v * 3 + 2]]).collect::<Vec<f32>>();
    let corners = posed
        .triangles
        .iter()
        .map(|t| t.map(|i| welded[i as usize]))
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .flat_map(|t| t.map(|v| Corner { v, vt: u32::MAX, vn: u32::MAX }))
        .collect();
    let mesh_out = Mesh {
        positions: gather(&posed.base),
        uvs: Vec::new(),
        normals: Vec::new(),
        groups: vec![Group { material: None, corners }],
        materials: Vec::new(),
        names: Vec::new(),
    };
    let face = RigFace {
        names: posed.names.clone(),
        mesh: mesh_out,
        deltas: posed.targets.iter().map(|t| gather(t)).collect(),
        default_weights: posed.default_weights.clone(),
    };
    let skinned = source.doc.nodes().nth(posed.node).is_some_and(|n| n.skin().is_some());
    Ok(Rig { face, welded, mesh: posed.mesh, node: posed.node, skinned, notes: posed.notes.clone(), source })
}

impl Rig {
    /// The files the rig was read from (the glTF and its external buffers and images).
    pub fn files(&self) -> &[std::path::PathBuf] {
        &self.source.files
    }
}

/// Writes `rig` to `out` (`.glb` or `.gltf`) with `clip` added, atomically; returns the bytes.
pub fn write_rig(rig: &Rig, clip: &RigClip, out: &Path) -> Result<u64> {
    crate::output::atomically(|o| write_rig_to(o, rig, clip, out))
}

/// [`write_rig`], staged among a command's [`Outputs`](crate::output::Outputs).
pub fn write_rig_to(outputs: &mut crate::output::Outputs, rig: &Rig, clip: &RigClip, out: &Path) -> Result<u64> {
    let src = &rig.source;
    let mut root = src.json()?;
    refuse_compressed(&root, src)?;
    let name = clip.name.as_str();
    let taken = root["animations"].as_array().into_iter().flatten().any(|a| a["name"].as_str() == Some(name));
    if taken {
        return Err(Error::Invalid(format!(
            "{}: the rig already has an animation named '{name}' (the take's name)",
            src.path.display()
        )));
    }
    let views_before = views_of(&root);
    let mut added = Added::new(&root);
    let frames = clip.frames();
    let scalar = |count: usize| json!({ "componentType": 5126, "type": "SCALAR", "count": count });
    let frame_times: Vec<f32> = (0..frames).map(|f| (f as f64 / clip.rate) as f32).collect();
    let keys = clip.curve.as_ref().map(|c| c.to_cubic_spline());
    // One key per frame, unless the weights are reduced and the head motion is left out.
    let input = (keys.is_none() || clip.head.is_some()).then(|| times_accessor(&mut added, &frame_times));
    let weights = match (&keys, input) {
        (Some(keys), _) => {
            let input = times_accessor(&mut added, &keys.times);
            let output = added.accessor(scalar(keys.values.len()), f32_bytes(&keys.values));
            json!({ "input": input, "output": output, "interpolation": "CUBICSPLINE" })
        }
        (None, input) => {
            let output = added.accessor(scalar(clip.weights.len()), f32_bytes(&clip.weights));
            json!({ "input": input, "output": output, "interpolation": "LINEAR" })
        }
    };
    let mut samplers = vec![weights];
    let face_nodes: Vec<usize> =
        src.doc.nodes().filter(|n| n.mesh().is_some_and(|m| m.index() == rig.mesh)).map(|n| n.index()).collect();
    let mut channels: Vec<Value> =
        face_nodes.iter().map(|&n| json!({ "sampler": 0, "target": { "node": n, "path": "weights" } })).collect();
    if let Some(head) = &clip.head {
        let node = insert_head(&mut root, rig.node, src)?;
        let rot: Vec<f32> = head.rotations.iter().flatten().copied().collect();
        let tr: Vec<f32> = head.translations.iter().flatten().copied().collect();
        let vec = |t: &str| json!({ "componentType": 5126, "type": t, "count": frames });
        let r = added.accessor(vec("VEC4"), f32_bytes(&rot));
        let t = added.accessor(vec("VEC3"), f32_bytes(&tr));
        for (path, out) in [("rotation", r), ("translation", t)] {
            samplers.push(json!({ "input": input, "output": out, "interpolation": "LINEAR" }));
            channels.push(json!({ "sampler": samplers.len() - 1, "target": { "node": node, "path": path } }));
        }
    }
    let animation = json!({ "name": name, "samplers": samplers, "channels": channels });
    match root.get_mut("animations").and_then(|a| a.as_array_mut()) {
        Some(list) => list.push(animation),
        None => root["animations"] = json!([animation]),
    }
    finish(outputs, (root, src), added, &views_before, &clip.model, out)
}

/// Key times as an animation input accessor, with the bounds glTF asks of one.
fn times_accessor(added: &mut Added, times: &[f32]) -> usize {
    let mut a = json!({ "componentType": 5126, "type": "SCALAR", "count": times.len() });
    a["min"] = json!([times.first().copied().unwrap_or(0.0)]);
    a["max"] = json!([times.last().copied().unwrap_or(0.0)]);
    added.accessor(a, f32_bytes(times))
}

/// Puts a new node named `head` between the face node and its parent (or in its place among
/// the scenes' roots); returns its index. Refused when the rig already has a node of that name,
/// which readers would take for the head.
fn insert_head(root: &mut Value, face: usize, src: &Source) -> Result<usize> {
    let nodes = root["nodes"]
        .as_array_mut()
        .ok_or_else(|| Error::format(&src.path, Location::File, "the rig has no nodes".to_string()))?;
    if nodes.iter().any(|n| n["name"].as_str() == Some("head")) {
        return Err(Error::Invalid(format!(
            "{}: the rig already has a node named 'head', where orthoblend puts the head motion: rename it, \
             or build with --head-motion remove",
            src.path.display()
        )));
    }
    let head = nodes.len();
    let mut parented = false;
    for n in nodes.iter_mut() {
        for c in n.get_mut("children").and_then(|c| c.as_array_mut()).into_iter().flatten() {
            if c.as_u64() == Some(face as u64) {
                *c = json!(head);
                parented = true;
            }
        }
    }
    nodes.push(json!({ "name": "head", "children": [face] }));
    if !parented {
        for scene in root.get_mut("scenes").and_then(|s| s.as_array_mut()).into_iter().flatten() {
            for c in scene.get_mut("nodes").and_then(|n| n.as_array_mut()).into_iter().flatten() {
                if c.as_u64() == Some(face as u64) {
                    *c = json!(head);
                }
            }
        }
    }
    Ok(head)
}

/// A blendshape rig to write: one mesh of triangles with named shapes, no animation (what a
/// user brings to `build --rig`; the sample writes one).
#[derive(Debug, Clone)]
pub struct RigMesh {
    /// The mesh's name.
    pub name: String,
    /// `vertices x 3` rest positions (m).
    pub positions: Vec<f32>,
    /// Triangle indices.
    pub indices: Vec<u32>,
    /// Shape names.
    pub names: Vec<String>,
    /// Per shape, `vertices x 3` position deltas (m).
    pub deltas: Vec<Vec<f32>>,
}

/// Writes `rig` as a glTF file: positions, indices and one sparse POSITION target per shape
/// (the vertices a shape moves), names in `mesh.extras.targetNames`, default weights 0;
/// vertex numbers in 16 bits when there are at most 65,535 vertices.
pub fn write_rig_mesh_to(out: &mut crate::output::Outputs, path: &Path, rig: &RigMesh) -> Result<u64> {
    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    // `target`: 34962 for vertex data, 34963 for indices, none for sparse data.
    let mut view = |bin: &mut Vec<u8>, bytes: Vec<u8>, target: Option<u32>| {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let mut v = json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len() });
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        views.push(v);
        bin.extend(bytes);
        views.len() - 1
    };
    let bounds = |v: &[f32]| {
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for p in v.chunks_exact(3) {
            for a in 0..3 {
                (lo[a], hi[a]) = (lo[a].min(p[a]), hi[a].max(p[a]));
            }
        }
        (lo.map(|x| if x.is_finite() { x } else { 0.0 }), hi.map(|x| if x.is_finite() { x } else { 0.0 }))
    };
    let count = rig.positions.len() / 3;
    let (lo, hi) = bounds(&rig.positions);
    // Vertex numbers as 16-bit integers where they fit, as exporters write them.
    let short = count <= u16::MAX as usize;
    let index_type = if short { 5123 } else { 5125 };
    let numbers = |v: &mut dyn Iterator<Item = u32>| -> Vec<u8> {
        v.flat_map(|i| if short { (i as u16).to_le_bytes().to_vec() } else { i.to_le_bytes().to_vec() }).collect()
    };
    let pos = view(&mut bin, f32_bytes(&rig.positions), Some(34962));
    let idx = view(&mut bin, numbers(&mut rig.indices.iter().copied()), Some(34963));
    let mut accessors = vec![
        json!({ "bufferView": pos, "componentType": 5126, "type": "VEC3", "count": count, "min": lo, "max": hi }),
        json!({ "bufferView": idx, "componentType": index_type, "type": "SCALAR", "count": rig.indices.len() }),
    ];
    let mut targets = Vec::new();
    for d in &rig.deltas {
        let moved: Vec<u32> =
            (0..count as u32).filter(|&v| d[v as usize * 3..v as usize * 3 + 3] != [0.0; 3]).collect();
        let values: Vec<f32> = moved.iter().flat_map(|&v| d[v as usize * 3..v as usize * 3 + 3].to_vec()).collect();
        let (lo, hi) =
            if moved.len() < count { bounds(&[values.as_slice(), &[0.0; 3]].concat()) } else { bounds(&values) };
        let mut acc = json!({ "componentType": 5126, "type": "VEC3", "count": count, "min": lo, "max": hi });
        if !moved.is_empty() {
            let i = view(&mut bin, numbers(&mut moved.iter().copied()), None);
            let v = view(&mut bin, f32_bytes(&values), None);
            acc["sparse"] = json!({ "count": moved.len(), "indices": { "bufferView": i, "componentType": index_type },
                                    "values": { "bufferView": v } });
        }
        targets.push(json!({ "POSITION": accessors.len() }));
        accessors.push(acc);
    }
    let root = json!({
        "asset": { "version": "2.0", "generator": concat!("orthoblend ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "name": rig.name, "mesh": 0 }],
        "materials": [{ "name": "skin", "pbrMetallicRoughness": { "baseColorFactor": [0.8, 0.62, 0.52, 1.0],
                        "metallicFactor": 0.0, "roughnessFactor": 0.6 } }],
        "meshes": [{ "name": rig.name, "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1, "material": 0,
                     "targets": targets }], "weights": vec![0.0; rig.names.len()],
                     "extras": { "targetNames": rig.names } }],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{ "byteLength": bin.len() }],
    });
    let text = serde_json::to_vec(&root).map_err(|e| Error::Invalid(format!("cannot serialise glTF: {e}")))?;
    super::buffer::write_container(out, path, text, bin)
}
