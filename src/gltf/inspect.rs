//! `inspect` for glTF files: nodes, meshes with their morph targets and names, animations with
//! key counts and durations, extensions, and for orthoblend assets the model they carry.
//!
//! Reads without the gltf crate's validation, so files that require extensions it does not know
//! (`KHR_mesh_quantization`) are summarised too.

use serde::Serialize;
use std::path::Path;

use crate::error::Result;

/// One mesh.
#[derive(Debug, Clone, Serialize)]
pub struct MeshReport {
    /// Name.
    pub name: Option<String>,
    /// Primitives.
    pub primitives: usize,
    /// Vertices over all primitives.
    pub vertices: usize,
    /// Morph targets (of the first primitive).
    pub targets: usize,
    /// `extras.targetNames`, or the target accessors' names where tools put them instead.
    pub target_names: Vec<String>,
}

/// One animation channel.
#[derive(Debug, Clone, Serialize)]
pub struct ChannelReport {
    /// Target node name (or index).
    pub node: String,
    /// Animated property.
    pub path: String,
    /// Sampler interpolation.
    pub interpolation: String,
    /// Keyframes.
    pub keys: usize,
}

/// One animation.
#[derive(Debug, Clone, Serialize)]
pub struct AnimationReport {
    /// Name.
    pub name: Option<String>,
    /// Duration (seconds), as a mocap file's: frames / rate, from the first frame to one frame
    /// past the last, for the take an orthoblend asset's model describes; for any other
    /// animation, its last key time (all that glTF states).
    pub duration: f64,
    /// The largest key time (seconds).
    pub last_key: f64,
    /// The take's frames, when the asset's model describes this animation.
    pub frames: Option<u64>,
    /// Channels.
    pub channels: Vec<ChannelReport>,
}

/// The rig block of a `build --rig` asset.
#[derive(Debug, Clone, Serialize)]
pub struct RigSummary {
    /// The rig's shapes.
    pub shapes: usize,
    /// The shapes held, by name.
    pub held: Vec<String>,
}

/// What an orthoblend asset carries in `extras.orthoblend`.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    /// Regions and their blendshape counts.
    pub regions: Vec<(String, usize)>,
    /// Hierarchy nodes and their component counts.
    pub nodes: Vec<(String, usize)>,
    /// Modelled markers.
    pub markers: usize,
    /// Capture rate (Hz).
    pub rate: f64,
    /// Capture units.
    pub units: String,
    /// Mesh units.
    pub mesh_units: String,
    /// How weights are stored: `sigma`, `unit` (in [0, 1], see `build --weights`), or `rig`
    /// (a user's rig's own weights, `build --rig`).
    pub weights: String,
    /// For a rig asset: its shapes and those the solve held.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rig: Option<RigSummary>,
    /// Frames of the capture, when recorded.
    pub frames: Option<u64>,
    /// For an asset of many takes, each clip's take: name, frames and rate (Hz).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub clips: Vec<(String, u64, f64)>,
    /// What each blendshape does: its most-moving marker and that marker's motion at +1 sigma
    /// (empty for a rig asset, whose shapes are the rig's).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub blendshapes: Vec<BlendshapeSummary>,
    /// Bytes of the model's metadata in `extras.orthoblend`.
    pub json_bytes: u64,
    /// Bytes of its arrays in the accessor `orthoblend.model`.
    pub binary_bytes: u64,
}

/// One blendshape in words.
#[derive(Debug, Clone, Serialize)]
pub struct BlendshapeSummary {
    /// `<region>_<k>`.
    pub name: String,
    /// What +1 sigma does, e.g. "JAW8 moves 5.7 mm down and 4.1 mm back".
    pub description: String,
    /// The motion itself.
    pub motion: crate::asset::motion::ShapeMotion,
}

/// The `inspect` report of a glTF file.
#[derive(Debug, Clone, Serialize)]
pub struct GltfReport {
    /// The file.
    pub file: String,
    /// `asset.generator`.
    pub generator: Option<String>,
    /// Node names (or indices), in order.
    pub nodes: Vec<String>,
    /// Meshes.
    pub meshes: Vec<MeshReport>,
    /// Animations.
    pub animations: Vec<AnimationReport>,
    /// `extensionsUsed`.
    pub extensions_used: Vec<String>,
    /// `extensionsRequired`.
    pub extensions_required: Vec<String>,
    /// The orthoblend model, for our assets.
    pub model: Option<ModelSummary>,
    /// Why the model could not be read, when the file names one that is not there.
    pub model_problem: Option<String>,
    /// What reading set aside (animation channels of properties glTF 2.0 does not name).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

/// Summarises a `.glb` or `.gltf` file.
pub fn inspect(path: &Path) -> Result<GltfReport> {
    let src = super::load::Source::open(path)?;
    let doc = &src.doc;
    let label = |n: gltf::Node| n.name().map(str::to_string).unwrap_or_else(|| format!("#{}", n.index()));
    let meshes = doc
        .meshes()
        .map(|m| {
            let first = m.primitives().next();
            let targets = first.as_ref().map_or(0, |p| p.morph_targets().count());
            let mut names: Vec<String> = m
                .extras()
                .as_ref()
                .and_then(|x| serde_json::from_str::<serde_json::Value>(x.get()).ok())
                .and_then(|v| {
                    v["targetNames"].as_array().map(|a| a.iter().filter_map(|s| s.as_str().map(String::from)).collect())
                })
                .unwrap_or_default();
            if names.is_empty() {
                if let Some(p) = &first {
                    names = p
                        .morph_targets()
                        .filter_map(|t| t.positions().and_then(|a| a.name().map(String::from)))
                        .collect();
                }
            }
            MeshReport {
                name: m.name().map(String::from),
                primitives: m.primitives().count(),
                vertices: m.primitives().filter_map(|p| p.get(&gltf::Semantic::Positions).map(|a| a.count())).sum(),
                targets,
                target_names: names,
            }
        })
        .collect();
    let mut animations: Vec<AnimationReport> = doc
        .animations()
        .map(|a| {
            let mut duration = 0.0f64;
            let channels = a
                .channels()
                .map(|c| {
                    let s = c.sampler();
                    if let Some(m) = s.input().max().and_then(|v| v.get(0).and_then(|x| x.as_f64())) {
                        duration = duration.max(m);
                    }
                    ChannelReport {
                        node: label(c.target().node()),
                        path: format!("{:?}", c.target().property()),
                        interpolation: format!("{:?}", s.interpolation()),
                        keys: s.input().count(),
                    }
                })
                .collect();
            AnimationReport { name: a.name().map(String::from), duration, last_key: duration, frames: None, channels }
        })
        .collect();
    // The model was checked when the file was read; a model whose data a tool dropped is said.
    let read = src.model().ok();
    let model_problem = src.model_dropped().then(|| src.model().err().map(|e| e.to_string())).flatten();
    let unpacked = super::model::model_json(&src);
    let extras = src.member("extras")?;
    let packed = extras.get("orthoblend");
    let json_bytes = packed.and_then(|p| serde_json::to_vec(p).ok()).map_or(0, |v| v.len() as u64);
    let binary_bytes = packed.and_then(|p| p["data"]["byteLength"].as_u64()).unwrap_or(0);
    let model = unpacked
        .as_ref()
        .map(|o| ModelSummary { blendshapes: blendshapes(read), ..summary(o, json_bytes, binary_bytes) });
    if let Some(m) = &model {
        take_durations(&mut animations, m);
    }
    Ok(GltfReport {
        file: path.display().to_string(),
        generator: doc.as_json().asset.generator.clone(),
        nodes: doc.nodes().map(label).collect(),
        meshes,
        animations,
        extensions_used: doc.extensions_used().map(String::from).collect(),
        extensions_required: doc.extensions_required().map(String::from).collect(),
        model,
        model_problem,
        notes: src.notes.clone(),
    })
}

/// Each blendshape of `model` in words; none for a rig asset.
fn blendshapes(model: Option<&crate::asset::AssetModel>) -> Vec<BlendshapeSummary> {
    let Some(m) = model.filter(|m| m.rig.is_none()) else { return Vec::new() };
    let motions = crate::asset::motion::shape_motions(&m.model, &m.similarity);
    motions
        .into_iter()
        .map(|motion| BlendshapeSummary {
            name: motion.name.clone(),
            description: crate::asset::motion::describe(&motion),
            motion,
        })
        .collect()
}

/// The summary of `extras.orthoblend` (`o`, its arrays unpacked).
fn summary(o: &serde_json::Value, json_bytes: u64, binary_bytes: u64) -> ModelSummary {
    let m = &o["model"];
    let list = |key: &str, comps: &dyn Fn(&serde_json::Value) -> usize| -> Vec<(String, usize)> {
        m[key].as_array().map_or(Vec::new(), |a| {
            a.iter()
                .map(|r| {
                    (
                        r.pointer("/space/name").or(r.get("name")).and_then(|n| n.as_str()).unwrap_or("").to_string(),
                        comps(r),
                    )
                })
                .collect()
        })
    };
    ModelSummary {
        regions: list("regions", &|r| r["sigmas"].as_array().map_or(0, |s| s.len())),
        nodes: list("nodes", &|r| r["space"]["sigmas"].as_array().map_or(0, |s| s.len())),
        markers: m["markers"].as_array().map_or(0, |a| a.len()),
        rate: m["rate"].as_f64().unwrap_or(0.0),
        units: m["units"].as_str().unwrap_or("").to_string(),
        mesh_units: o["mesh_units"].as_str().unwrap_or("").to_string(),
        weights:
            match (o.get("rig").is_some_and(|r| r.is_object()), o.get("unit_ranges").is_some_and(|r| r.is_array())) {
                (true, _) => "rig",
                (false, true) => "unit",
                (false, false) => "sigma",
            }
            .into(),
        rig: o.get("rig").filter(|r| r.is_object()).map(|r| RigSummary {
            shapes: r["names"].as_array().map_or(0, |a| a.len()),
            held: r["held"].as_array().into_iter().flatten().filter_map(|h| h[0].as_str().map(String::from)).collect(),
        }),
        frames: o["frames"].as_u64(),
        clips: o["clips"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|c| Some((c["name"].as_str()?.to_string(), c["frames"].as_u64()?, c["rate"].as_f64()?)))
            .collect(),
        blendshapes: Vec::new(),
        json_bytes,
        binary_bytes,
    }
}

/// Gives each take that `model` describes its duration as the capture had it, frames / rate: the
/// clip of that name, or for an asset of one take the animation whose last key is the capture's
/// last frame (within half a frame).
fn take_durations(animations: &mut [AnimationReport], model: &ModelSummary) {
    if !model.clips.is_empty() {
        for a in animations.iter_mut() {
            let clip = model.clips.iter().find(|c| a.name.as_deref() == Some(c.0.as_str()));
            if let Some((_, frames, rate)) = clip.filter(|c| c.1 > 0 && c.2 > 0.0) {
                (a.duration, a.frames) = (*frames as f64 / rate, Some(*frames));
            }
        }
        return;
    }
    let Some(frames) = model.frames.filter(|&f| f > 0 && model.rate > 0.0) else { return };
    let last_frame = (frames - 1) as f64 / model.rate;
    for a in animations.iter_mut().filter(|a| (a.last_key - last_frame).abs() <= 0.5 / model.rate) {
        a.duration = frames as f64 / model.rate;
        a.frames = Some(frames);
    }
}
