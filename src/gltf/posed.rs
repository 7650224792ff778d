//! Any glTF face with morph targets, ready to pose: the face mesh (all primitives, in the
//! face node's frame), its targets, the marker points when the asset has them, the weight
//! animation and the node animations above the face, so that the face can be evaluated at any
//! time or with any weights. What the pictures and vertex animation textures are made of.

use crate::asset::UnitRange;
use std::path::Path;

use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3, Vector4};

use super::load::Source;
use crate::error::{Error, Location, Result};
use crate::model::Track;

/// A point set with targets (the asset's markers).
#[derive(Debug, Clone)]
pub struct Points {
    /// Labels (from `extras.markerLabels`, else numbers).
    pub labels: Vec<String>,
    /// `points x 3` rest positions (scene space at rest, metres).
    pub base: Vec<f32>,
    /// Per target, `points x 3` deltas.
    pub targets: Vec<Vec<f32>>,
}

/// A face mesh with its targets and animation.
#[derive(Debug, Clone)]
pub struct Posed {
    /// Target names, in target order.
    pub names: Vec<String>,
    /// The face's mesh index in the file.
    pub mesh: usize,
    /// The first node that shows the face mesh.
    pub node: usize,
    /// `vertices x 3` rest positions, every primitive's vertices one after another, in the face
    /// node's frame (metres).
    pub base: Vec<f32>,
    /// Per target, `vertices x 3` position deltas.
    pub targets: Vec<Vec<f32>>,
    /// Triangles (indices into `base`).
    pub triangles: Vec<[u32; 3]>,
    /// The mesh's default weights (the rest pose).
    pub default_weights: Vec<f32>,
    /// The marker points, when the asset has a mesh of points with the same targets.
    pub markers: Option<Points>,
    /// The weight track of the animation (stored values, as in the file).
    pub weights: Option<Track>,
    /// Per target, the unit range when the asset stores weights in [0, 1] (from the model).
    pub unit_ranges: Vec<Option<UnitRange>>,
    /// The capture's rate when the asset carries an orthoblend model.
    pub rate: Option<f64>,
    /// Whether the face is a user's rig driven by the capture (`build --rig`): its weights are
    /// the rig's own, not sigmas.
    pub rig: bool,
    /// The face node's chain from the root: (rest matrix, animated TRS tracks).
    chain: Vec<NodeMotion>,
    /// Triangles with vertices that share a rest position (split at UV seams) merged, for
    /// smooth normals across seams.
    welded: Vec<[u32; 3]>,
    /// Each vertex's representative in `welded`.
    weld: Vec<u32>,
    /// The files it was read from (the glTF and its external buffers).
    pub files: Vec<std::path::PathBuf>,
    /// What the reader set aside (animation channels of properties it does not know).
    pub notes: Vec<String>,
}

#[derive(Debug, Clone)]
struct NodeMotion {
    translation: Vector3<f64>,
    rotation: UnitQuaternion<f64>,
    scale: Vector3<f64>,
    t: Option<Track>,
    r: Option<Track>,
    s: Option<Track>,
}

impl NodeMotion {
    fn matrix(&self, time: Option<f64>) -> Matrix4<f64> {
        let mut tr = self.translation;
        let mut rot = self.rotation;
        let mut sc = self.scale;
        if let Some(t) = time {
            let mut v = [0.0; 3];
            if let Some(k) = &self.t {
                k.eval(t, &mut v);
                tr = Vector3::from(v);
            }
            if let Some(k) = &self.r {
                let [x, y, z, w] = k.eval_rotation(t);
                rot = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            }
            if let Some(k) = &self.s {
                k.eval(t, &mut v);
                sc = Vector3::from(v);
            }
        }
        Matrix4::new_translation(&tr) * rot.to_homogeneous() * Matrix4::new_nonuniform_scaling(&sc)
    }
}

fn transform(m: &Matrix4<f64>, v: &[f32], w: f64) -> Vec<f32> {
    v.chunks_exact(3)
        .flat_map(|c| {
            let q = m * Vector4::new(c[0] as f64, c[1] as f64, c[2] as f64, w);
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect()
}

/// Whether every primitive of a mesh is points (the markers), not triangles.
fn is_points(m: &gltf::Mesh) -> bool {
    m.primitives().all(|p| p.mode() == gltf::mesh::Mode::Points)
}

/// The track of `anim`'s channel animating `prop` of node `node`, if it has one.
fn channel_track(
    src: &Source,
    anim: Option<&gltf::Animation>,
    node: usize,
    prop: gltf::animation::Property,
    width: usize,
) -> Result<Option<Track>> {
    let Some(a) = anim else { return Ok(None) };
    let Some(c) = a.channels().find(|c| c.target().node().index() == node && c.target().property() == prop) else {
        return Ok(None);
    };
    super::read::track(src, &c, width).map(Some)
}

/// The chain of nodes from the root down to the face node's parent, each with its rest
/// transform and animation; the face node's own transform is applied to the geometry at rest
/// (a quantizer's dequantization lives there).
fn chain(src: &Source, node: &gltf::Node, anim: Option<&gltf::Animation>) -> Result<Vec<NodeMotion>> {
    use gltf::animation::Property as P;
    let doc = &src.doc;
    let mut parent = vec![None; doc.nodes().len()];
    for n in doc.nodes() {
        for c in n.children() {
            parent[c.index()] = Some(n.index());
        }
    }
    let mut chain_nodes = Vec::new();
    let mut p = parent[node.index()];
    while let Some(i) = p {
        chain_nodes.push(i);
        p = parent[i];
        if chain_nodes.len() > parent.len() {
            break;
        }
    }
    chain_nodes.reverse();
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let mut chain = Vec::new();
    for &i in &chain_nodes {
        let (t, r, s) = nodes[i].transform().decomposed();
        chain.push(NodeMotion {
            translation: Vector3::from(t.map(f64::from)),
            rotation: UnitQuaternion::from_quaternion(Quaternion::new(
                r[3] as f64,
                r[0] as f64,
                r[1] as f64,
                r[2] as f64,
            )),
            scale: Vector3::from(s.map(f64::from)),
            t: channel_track(src, anim, i, P::Translation, 3)?,
            r: channel_track(src, anim, i, P::Rotation, 4)?,
            s: channel_track(src, anim, i, P::Scale, 3)?,
        });
    }
    Ok(chain)
}

/// Every triangle primitive of the face, vertices concatenated, in the face node's parent frame.
struct Geometry {
    base: Vec<f32>,
    /// Per target, position deltas.
    targets: Vec<Vec<f32>>,
    triangles: Vec<[u32; 3]>,
}

/// The face's [`Geometry`], with its node's own transform `own` applied.
fn geometry(src: &Source, face: &gltf::Mesh, own: &Matrix4<f64>, targets: usize) -> Result<Geometry> {
    let mut base = Vec::new();
    let mut deltas = vec![Vec::new(); targets];
    let mut triangles = Vec::new();
    for prim in face.primitives() {
        let Some(pos) = prim.get(&gltf::Semantic::Positions) else { continue };
        let first = (base.len() / 3) as u32;
        let count = pos.count();
        base.extend(transform(own, &src.read(&pos)?, 1.0));
        let mut morphs = prim.morph_targets();
        for t in deltas.iter_mut() {
            match morphs.next().and_then(|m| m.positions()) {
                Some(a) => t.extend(transform(own, &src.read(&a)?, 0.0)),
                None => t.extend(std::iter::repeat_n(0.0, count * 3)),
            }
        }
        let idx: Vec<u32> = match prim.indices() {
            Some(a) => src.read(&a)?.into_iter().map(|x| x as u32).collect(),
            None => (0..count as u32).collect(),
        };
        match prim.mode() {
            gltf::mesh::Mode::Triangles => {
                for t in idx.chunks_exact(3) {
                    triangles.push([t[0] + first, t[1] + first, t[2] + first]);
                }
            }
            gltf::mesh::Mode::TriangleStrip => {
                for k in 2..idx.len() {
                    let (a, b, c) = (idx[k - 2], idx[k - 1], idx[k]);
                    let t = if k % 2 == 0 { [a, b, c] } else { [b, a, c] };
                    triangles.push(t.map(|x| x + first));
                }
            }
            gltf::mesh::Mode::TriangleFan => {
                for k in 2..idx.len() {
                    triangles.push([idx[0] + first, idx[k - 1] + first, idx[k] + first]);
                }
            }
            _ => {}
        }
    }
    Ok(Geometry { base, targets: deltas, triangles })
}

/// The markers: a points mesh with the face's target names, in the face node's parent frame.
fn markers(src: &Source, node: &gltf::Node, own: &Matrix4<f64>, names: &[String]) -> Option<Points> {
    let doc = &src.doc;
    doc.meshes().filter(|m| is_points(m) && src.target_names(m) == names).find_map(|m| {
        let n = doc.nodes().find(|n| n.mesh().is_some_and(|x| x.index() == m.index()))?;
        let world = src.world_matrices()[n.index()];
        let face_world = src.world_matrices()[node.index()];
        let to_face = face_world * own.try_inverse()?;
        let m_local = to_face.try_inverse()? * world;
        let prim = m.primitives().next()?;
        let pos = prim.get(&gltf::Semantic::Positions)?;
        let base = transform(&m_local, &src.read(&pos).ok()?, 1.0);
        let targets = prim
            .morph_targets()
            .map(|t| t.positions().and_then(|a| src.read(&a).ok()).map(|d| transform(&m_local, &d, 0.0)))
            .collect::<Option<Vec<_>>>()?;
        let labels = m
            .extras()
            .as_ref()
            .and_then(|x| serde_json::from_str::<serde_json::Value>(x.get()).ok())
            .and_then(|v| {
                v["markerLabels"].as_array().map(|a| a.iter().filter_map(|s| s.as_str().map(String::from)).collect())
            })
            .unwrap_or_else(|| (0..pos.count()).map(|i| i.to_string()).collect());
        Some(Points { labels, base, targets })
    })
}

impl Posed {
    /// Loads the face of `path`: the mesh with the most targets (named `face` on a tie), the
    /// animation `animation` (default: the first that drives its weights).
    pub fn load(path: &Path, animation: Option<&str>) -> Result<Posed> {
        Self::from_source(&Source::open(path)?, animation)
    }

    /// The face of an asset built in memory, as [`Posed::load`] would read it once written.
    pub fn of_asset(asset: &crate::asset::Asset) -> Result<Posed> {
        let (text, bin, _) = super::write::encode(asset, None)?;
        Self::from_source(&Source::from_parts(Path::new("the built asset"), &text, bin)?, None)
    }

    /// The face of a loaded file.
    pub fn from_source(src: &Source, animation: Option<&str>) -> Result<Posed> {
        Self::from_source_mesh(src, animation, None)
    }

    /// The face of a loaded file: the mesh named `mesh`, or by default the triangle mesh with the
    /// most targets (named `face` on a tie).
    pub fn from_source_mesh(src: &Source, animation: Option<&str>, mesh: Option<&str>) -> Result<Posed> {
        let bad = |msg: String| Error::format(&src.path, Location::File, msg);
        let doc = &src.doc;
        let face = match mesh {
            Some(name) => doc.meshes().find(|m| m.name() == Some(name)).ok_or_else(|| {
                let names: Vec<String> = doc.meshes().map(|m| format!("'{}'", m.name().unwrap_or(""))).collect();
                bad(format!("no mesh named '{name}' (the file has {})", names.join(", ")))
            })?,
            None => doc
                .meshes()
                .filter(|m| !is_points(m))
                .max_by_key(|m| (src.target_names(m).len(), m.name() == Some("face")))
                .ok_or_else(|| bad("the file has no triangle mesh".into()))?,
        };
        let names = src.target_names(&face);
        let node = doc
            .nodes()
            .find(|n| n.mesh().is_some_and(|m| m.index() == face.index()))
            .ok_or_else(|| bad("no node shows the face mesh".into()))?;
        let anim = match animation {
            Some(name) => Some(doc.animations().find(|a| a.name() == Some(name)).ok_or_else(|| {
                let names: Vec<String> =
                    doc.animations().map(|a| a.name().unwrap_or("(unnamed)").to_string()).collect();
                let has = if names.is_empty() { "none".to_string() } else { names.join(", ") };
                bad(format!("no animation named '{name}' (the file has: {has})"))
            })?),
            None => doc
                .animations()
                .find(|a| {
                    a.channels().any(|c| {
                        c.target().property() == gltf::animation::Property::MorphTargetWeights
                            && c.target().node().mesh().is_some_and(|m| m.index() == face.index())
                    })
                })
                .or_else(|| doc.animations().next()),
        };
        let chain = chain(src, &node, anim.as_ref())?;
        let own = {
            let m = node.transform().matrix();
            Matrix4::from_fn(|r, c| m[c][r] as f64)
        };
        let Geometry { base, targets, triangles } = geometry(src, &face, &own, names.len())?;
        if triangles.iter().flatten().any(|&i| i as usize >= base.len() / 3) {
            return Err(bad("a triangle index is past the face's vertices".into()));
        }
        let default_weights: Vec<f32> = {
            let w: Vec<f32> = face.weights().map(|w| w.to_vec()).unwrap_or_default();
            (0..names.len()).map(|i| w.get(i).copied().unwrap_or(0.0)).collect()
        };
        let markers = markers(src, &node, &own, &names);
        let weights = channel_track(
            src,
            anim.as_ref(),
            node.index(),
            gltf::animation::Property::MorphTargetWeights,
            names.len(),
        )?;
        let model = super::model::read(src).ok();
        let unit_ranges =
            model.as_ref().map_or_else(|| vec![None; names.len()], |m| m.unit_ranges_for(&m.target_map(&names)));
        let mut first: std::collections::HashMap<[u32; 3], u32> = std::collections::HashMap::new();
        let weld: Vec<u32> = base
            .chunks_exact(3)
            .enumerate()
            .map(|(i, p)| *first.entry([p[0].to_bits(), p[1].to_bits(), p[2].to_bits()]).or_insert(i as u32))
            .collect();
        let welded = triangles.iter().map(|t| t.map(|i| weld[i as usize])).collect();
        Ok(Posed {
            mesh: face.index(),
            node: node.index(),
            welded,
            weld,
            names,
            base,
            targets,
            triangles,
            default_weights,
            markers,
            weights,
            unit_ranges,
            rig: model.as_ref().is_some_and(|m| m.rig.is_some()),
            rate: model.map(|m| {
                let clip = anim.as_ref().and_then(|a| a.name()).and_then(|name| m.clip_frames(name));
                clip.map_or(m.model.rate, |c| c.1)
            }),
            chain,
            files: src.files.clone(),
            notes: src.notes.clone(),
        })
    }

    /// Vertices.
    pub fn vertices(&self) -> usize {
        self.base.len() / 3
    }

    /// The time of the weight animation's last key (s), 0 without animation: where playing
    /// and sampling stop (a take's duration, frames / rate, is one frame more).
    pub fn last_key(&self) -> f64 {
        self.weights.as_ref().and_then(|w| w.times.last()).map_or(0.0, |&t| t as f64)
    }

    /// The stored weights at time `t` (the default weights without animation).
    pub fn weights_at(&self, t: f64) -> Vec<f32> {
        match &self.weights {
            Some(track) => {
                let mut w = vec![0.0; self.names.len()];
                track.eval(t, &mut w);
                w.into_iter().map(|x| x as f32).collect()
            }
            None => self.default_weights.clone(),
        }
    }

    /// A weight in sigmas as the asset stores it (unit-range assets map it into [0, 1]).
    pub fn stored(&self, target: usize, sigma: f64) -> f32 {
        match self.unit_ranges[target] {
            Some(r) => r.encode(sigma) as f32,
            None => sigma as f32,
        }
    }

    /// A stored weight in sigmas.
    pub fn sigma(&self, target: usize, stored: f64) -> f64 {
        match self.unit_ranges[target] {
            Some(r) => r.decode(stored),
            None => stored,
        }
    }

    /// The stored weights of the mean face (every blendshape at 0 sigma).
    pub fn mean_weights(&self) -> Vec<f32> {
        (0..self.names.len()).map(|i| self.stored(i, 0.0)).collect()
    }

    /// The matrix above the face at time `t` (`None`: at rest).
    pub fn head_matrix(&self, t: Option<f64>) -> Matrix4<f64> {
        self.chain.iter().fold(Matrix4::identity(), |m, n| m * n.matrix(t))
    }

    /// Face positions for `weights` (stored values), before the head matrix.
    pub fn positions(&self, weights: &[f32]) -> Vec<f32> {
        let mut p = self.base.clone();
        for (t, &w) in self.targets.iter().zip(weights) {
            if w != 0.0 {
                for (o, d) in p.iter_mut().zip(t) {
                    *o += w * d;
                }
            }
        }
        p
    }

    /// Unit vertex normals of posed `positions`, smooth across seams.
    pub fn normals(&self, positions: &[f32]) -> Vec<f32> {
        let n = crate::mesh::vertex_normals(positions, &self.welded);
        self.weld.iter().flat_map(|&r| n[r as usize * 3..r as usize * 3 + 3].to_vec()).collect()
    }

    /// Marker positions for `weights`, when the asset has markers.
    pub fn marker_positions(&self, weights: &[f32]) -> Option<Vec<f32>> {
        let m = self.markers.as_ref()?;
        let mut p = m.base.clone();
        for (t, &w) in m.targets.iter().zip(weights) {
            for (o, d) in p.iter_mut().zip(t) {
                *o += w * d;
            }
        }
        Some(p)
    }

    /// Each vertex's representative among the vertices that share its rest position (the
    /// lowest index), for smooth normals across UV seams.
    pub fn weld(&self) -> &[u32] {
        &self.weld
    }

    /// Applies a matrix to points.
    pub fn apply(m: &Matrix4<f64>, points: &[f32]) -> Vec<f32> {
        transform(m, points, 1.0)
    }
}
