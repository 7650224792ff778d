//! The main job: a take, a static mesh and a layout become an [`Asset`]: the mesh deformed to the
//! mean face, one morph target per blendshape (the deformation of `sigma_ij b_ij`), the marker
//! points with the raw eigenvectors as targets, the capture as weight animation and the head
//! motion, all in the mesh's own frame in metres, plus the model that turns weights back into
//! mocap.

use nalgebra::{Matrix3, UnitQuaternion};
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::layout::Layout;
use crate::mesh::{self, Binding, Deformation, Material, Mesh};
use crate::mocap::{stabilize, Take, Units};
use crate::model::{CatmullRom, Model, Weights};

/// One glTF primitive: the triangles of one material, vertices split where UVs or normals differ.
#[derive(Debug, Clone)]
pub struct Primitive {
    /// Material index into [`Asset::materials`].
    pub material: Option<usize>,
    /// `vertices x 3` positions of the mean face (m).
    pub positions: Vec<f32>,
    /// `vertices x 3` unit normals of the mean face.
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
    /// Per frame weights, as stored (sigmas, or unit range).
    pub weights: Weights,
    /// The meshes' default weights (the mean face).
    pub default_weights: Vec<f32>,
    /// The weight curves as reduced Catmull-Rom keys, when asked for.
    pub curve: Option<CatmullRom>,
    /// Frame rate (Hz).
    pub rate: f64,
    /// The head motion in the mesh frame, when exported.
    pub head: Option<HeadTrack>,
    /// The model and the maps that travel in the asset.
    pub model: AssetModel,
    /// What the build did.
    pub report: BuildReport,
}

/// The model data carried in the asset (`extras.orthoblend`).
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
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
    /// Per blendshape `R` (sigmas) when the weights are stored in the unit range,
    /// `u = 0.5 + w / (2 R)`, for tools that clamp weights to [0, 1]; absent: weights in sigmas.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit_ranges: Option<Vec<f64>>,
    /// Frames of the capture, so that reconstruction writes exactly its frame times.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames: Option<usize>,
}

impl Asset {
    /// The per-frame weights in sigmas, whatever range the asset stores.
    pub fn sigma_weights(&self) -> Weights {
        let mut w = self.weights.clone();
        if let Some(ranges) = &self.model.unit_ranges {
            let n = w.names.len();
            for frame in w.values.chunks_exact_mut(n) {
                for (v, &r) in frame.iter_mut().zip(ranges) {
                    *v = ((*v as f64 - 0.5) * 2.0 * r) as f32;
                }
            }
        }
        w
    }
}

impl AssetModel {
    /// The unit-range `R` of each of `targets` (asset target names), matched by name; `None`
    /// for targets the model does not know and for every target of a sigma-range asset.
    pub fn unit_ranges_for(&self, targets: &[String]) -> Vec<Option<f64>> {
        let Some(ranges) = &self.unit_ranges else { return vec![None; targets.len()] };
        let names = self.model.blendshape_names();
        targets.iter().map(|t| names.iter().position(|n| n == t).and_then(|j| ranges.get(j).copied())).collect()
    }
}

/// What `build` reports.
#[derive(Debug, Clone, Serialize)]
pub struct BuildReport {
    /// Markers and where they sit on the mesh.
    pub markers: Vec<mesh::BoundMarker>,
    /// What the capture-to-mesh similarity was fitted to, and its residual (mesh units).
    pub binding: mesh::BindFit,
    /// How the mesh follows the markers.
    pub deformation: DeformReport,
    /// Scale of the capture-to-mesh similarity (units and the fit together).
    pub scale: f64,
    /// Where the capture's x, y and z axes point in the mesh frame (nearest axis, e.g. "+Y").
    pub axes: [String; 3],
    /// Frames.
    pub frames: usize,
    /// Morph targets.
    pub targets: usize,
    /// Per region: name, fraction of its variance the kept components explain, and the RMSE of
    /// the reconstruction against the capture (capture units).
    pub regions: Vec<(String, f64, f64)>,
    /// Marker samples filled from the model.
    pub filled_samples: usize,
    /// What `--smooth` removed.
    pub smoothing: Option<SmoothReport>,
    /// The key reduction, with `--interpolation catmull-rom`.
    pub keys: Option<KeyReport>,
    /// Head-motion rigidity residual (mocap units).
    pub head_rms_residual: f64,
    /// Warnings.
    pub warnings: Vec<String>,
}

/// How the mesh follows the markers.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Deform {
    /// Biharmonic interpolation of the marker displacements ([`mesh::Biharmonic`]).
    #[default]
    Biharmonic,
    /// The paper's feature-point deformation: geodesic sine falloff ([`Deformation::new`]).
    Fpd,
}

/// What the deformation did.
#[derive(Debug, Clone, Serialize)]
pub struct DeformReport {
    /// The method.
    pub method: Deform,
    /// Biharmonic: skin farther than this from every marker holds still (mesh units).
    pub radius: Option<f64>,
    /// Biharmonic: the median geodesic distance between neighbouring markers (mesh units).
    pub spacing: Option<f64>,
    /// Biharmonic: welded vertices solved for.
    pub solved: Option<usize>,
    /// Biharmonic: welded vertices held still on the parts that carry markers.
    pub held: Option<usize>,
    /// Connected parts of the mesh that carry no marker (they stay still unless attached).
    pub still_parts: Option<usize>,
    /// Parts attached by the layout's `[[attach]]`, with their vertex counts.
    pub attached: Vec<(String, usize)>,
    /// Target offsets below [`ZERO_OFFSET`] are stored as zero; the largest so dropped (m).
    pub largest_dropped: f64,
    /// Seconds spent on the binding and the deformation map.
    pub seconds: f64,
}

/// Target offsets (m per sigma) at most this long are stored as exact zeros, so the biharmonic
/// field's far tail, which decays but never vanishes, does not make sparse targets dense: 3 µm
/// per sigma is under 0.01 mm at three sigma, a tenth of an optical capture's marker noise.
pub const ZERO_OFFSET: f32 = 3e-6;

/// How an asset stores its weights; every command speaks sigmas either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WeightRange {
    /// In [0, 1], 0.5 = the mean face (see [`AssetModel::unit_ranges`]): what every client keeps
    /// (Blender's sliders and gltfpack's 8-bit weights clamp to [0, 1]).
    #[default]
    Unit,
    /// In standard deviations of the capture, 0 = the mean face.
    Sigma,
}

/// Normal deltas at most this long (a turn of 0.06 degrees, invisible in shading) are stored as
/// exact zeros, for the same reason.
pub const ZERO_NORMAL: f32 = 1e-3;

/// How the weight animation is keyed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Interpolation {
    /// A LINEAR key per captured frame.
    #[default]
    Linear,
    /// Catmull-Rom keys reduced to a tolerance, written as glTF CUBICSPLINE.
    CatmullRom(Tolerance),
}

/// How far reduced weight curves may stray from the captured frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    /// At most this many sigmas on every curve at every frame.
    Sigma(f64),
    /// Every reconstructed marker within this many millimetres of its unreduced position at every
    /// frame: keys go where the reduced curves move a marker farthest from where the captured
    /// weights put it, until no marker is farther than this anywhere.
    Millimetres(f64),
}

/// What the key reduction did.
#[derive(Debug, Clone, Serialize)]
pub struct KeyReport {
    /// Keys kept (shared by every blendshape: glTF has one sampler for a mesh's weights).
    pub keys: usize,
    /// Frames of the capture.
    pub frames: usize,
    /// Per blendshape, the keys whose span its curve ended (the one that would have moved a marker
    /// too far had the span reached farther): which curves the key count is spent on.
    pub limited_by: Vec<(String, usize)>,
    /// The largest distance of a reconstructed marker from its unreduced position, over every
    /// frame (mm).
    pub worst_marker_mm: f64,
}

/// What smoothing removed from the weight curves.
#[derive(Debug, Clone, Serialize)]
pub struct SmoothReport {
    /// RMS over every marker and frame of the distance smoothing moved the marker (mm).
    pub removed_rms_mm: f64,
    /// The largest such distance (mm).
    pub removed_max_mm: f64,
    /// Per blendshape, the noise level of its curve (sigmas).
    pub noise: Vec<(String, f64)>,
}

/// Build settings.
#[derive(Debug, Clone, Default)]
pub struct BuildOptions {
    /// Keys of the weight animation.
    pub interpolation: Interpolation,
    /// Leave head motion out of the asset.
    pub remove_head_motion: bool,
    /// Distance (mesh units) above which a marker's distance from the surface is warned about.
    pub warn_distance: Option<f64>,
    /// How weights are stored.
    pub weights: WeightRange,
    /// How the mesh follows the markers.
    pub deform: Deform,
    /// Remove frame-to-frame noise below the capture's noise level from the weight curves.
    pub smooth: bool,
}

/// Headroom of the unit range over the capture's largest weight, for edits that exaggerate.
pub const UNIT_HEADROOM: f64 = 1.5;

/// Area-weighted vertex normals of a triangle mesh.
pub fn vertex_normals(positions: &[f32], triangles: &[[u32; 3]]) -> Vec<f32> {
    let mut n = vec![0.0f64; positions.len()];
    let p = |v: u32| {
        nalgebra::Vector3::new(
            positions[v as usize * 3] as f64,
            positions[v as usize * 3 + 1] as f64,
            positions[v as usize * 3 + 2] as f64,
        )
    };
    for t in triangles {
        let c = (p(t[1]) - p(t[0])).cross(&(p(t[2]) - p(t[0])));
        for &v in t {
            for a in 0..3 {
                n[v as usize * 3 + a] += c[a];
            }
        }
    }
    n.chunks_exact(3)
        .flat_map(|c| {
            let l = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            if l > 0.0 {
                [(c[0] / l) as f32, (c[1] / l) as f32, (c[2] / l) as f32]
            } else {
                [0.0, 0.0, 1.0]
            }
        })
        .collect()
}

/// Builds the asset. Takes the take by value: head motion is removed in place, so a paper-scale
/// capture is not copied.
pub fn build(mut take: Take, mesh: &Mesh, layout: &Layout, opts: &BuildOptions) -> Result<Asset> {
    if let Some(u) = layout.mocap_units {
        take.relabel_units(u);
    }
    let mesh_units = layout.mesh_units.unwrap_or(Units::Centimeters);
    let mut warnings = Vec::new();
    if layout.mesh_units.is_none() {
        warnings.push("the layout gives no mesh_units; assuming cm".into());
    }
    let resolved = layout.resolve(&take)?;
    let motion = stabilize::stabilize(&mut take, &resolved.stabilize)?;
    let mut model = Model::fit(&take, layout, None)?;
    model.stabilization = Some((&motion).into());
    let mut projection = model.project(&take)?;
    let rmse = projection.region_rmse();
    let smoothing = opts.smooth.then(|| smooth_weights(&model, &mut projection.weights));
    let started = std::time::Instant::now();
    let mean = model.mean();
    let mean_pts: Vec<[f64; 3]> = mean.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let names = model.blendshape_names();
    let shapes = model.blendshapes();
    let d = model.dims();
    let stillness: Vec<f64> = (0..model.markers.len())
        .map(|m| (0..names.len()).map(|t| (0..3).map(|a| shapes[t * d + m * 3 + a].powi(2)).sum::<f64>()).sum())
        .collect();
    // The rigid markers in the stabilized frame are head-motion removal's reference shape, when
    // the layout names them (without [stabilize] every face marker is used, which is not rigid).
    let rigid: Vec<(String, [f64; 3])> = if layout.stabilize.is_empty() {
        Vec::new()
    } else {
        motion
            .labels
            .iter()
            .zip(motion.reference.chunks_exact(3))
            .map(|(l, p)| (l.clone(), [p[0] as f64, p[1] as f64, p[2] as f64]))
            .collect()
    };
    let input = mesh::BindInput { labels: &model.markers, mean: &mean_pts, motion: &stillness, rigid: &rigid };
    let binding: Binding = mesh::bind(mesh, input, &layout.bind)?;
    let limit = opts.warn_distance.unwrap_or(0.5 / mesh_units.meters() * 0.01);
    for m in binding.markers.iter().filter(|m| m.distance > limit) {
        warnings.push(format!("marker {} is {:.3} {mesh_units} from the mesh surface", m.label, m.distance));
    }
    warnings.extend(binding.fit.note.clone());
    if binding.fit.rms_residual > 0.5 * limit {
        warnings.push(format!(
            "the capture-to-mesh fit to the {} markers {} is off by {:.3} {mesh_units} RMS ({:.3} at most): \
             check their [bind] vertices",
            binding.fit.source,
            crate::mesh::bind::list_labels(&binding.fit.markers),
            binding.fit.rms_residual,
            binding.fit.max_residual
        ));
    }
    let s = binding.similarity;
    let feature: Vec<u32> = binding.markers.iter().map(|m| m.vertex).collect();
    let triangles = mesh.triangles();
    let mut report = DeformReport {
        method: opts.deform,
        radius: None,
        spacing: None,
        solved: None,
        held: None,
        still_parts: None,
        attached: Vec::new(),
        largest_dropped: 0.0,
        seconds: 0.0,
    };
    let mut deformation = match opts.deform {
        Deform::Fpd => Deformation::new(&mesh.positions, &triangles, &feature)?,
        Deform::Biharmonic => {
            let b = mesh::Biharmonic::new(
                &mesh.positions,
                &triangles,
                &feature,
                &mesh::BiharmonicOptions { radius: layout.deform.radius.map(|r| r as f32) },
            )?;
            report.radius = Some(b.radius as f64);
            report.spacing = Some(b.spacing as f64);
            report.solved = Some(b.solved);
            report.held = Some(b.held);
            report.still_parts = Some(b.still_parts);
            b.deformation
        }
    };
    report.attached = attach_parts(&mut deformation, mesh, layout, &binding)?;
    report.seconds = started.elapsed().as_secs_f64();
    let k = mesh_units.meters() as f32;
    // The mean face: the static mesh deformed to the mean marker shape.
    let rest: Vec<[f64; 3]> = feature.iter().map(|&v| mesh.position(v as usize).map(f64::from)).collect();
    let dp: Vec<f32> = mean_pts
        .iter()
        .zip(&rest)
        .flat_map(|(m, r)| {
            let q = s.point(*m);
            [(q[0] - r[0]) as f32, (q[1] - r[1]) as f32, (q[2] - r[2]) as f32]
        })
        .collect();
    let base_delta = deformation.apply(&dp);
    let base: Vec<f32> = mesh.positions.iter().zip(&base_delta).map(|(p, d)| p + d).collect();
    let base_normals = vertex_normals(&base, &triangles);
    // Targets: the deformation of each blendshape's marker displacement.
    let mut target_positions = Vec::with_capacity(names.len());
    let mut target_normals = Vec::with_capacity(names.len());
    let mut marker_targets = Vec::with_capacity(names.len());
    for t in 0..names.len() {
        let row = &shapes[t * d..(t + 1) * d];
        let mdp: Vec<f32> = row.chunks_exact(3).flat_map(|c| s.vector([c[0], c[1], c[2]]).map(|x| x as f32)).collect();
        let delta = deformation.apply(&mdp);
        let mut offsets: Vec<f32> = delta.iter().map(|x| x * k).collect();
        report.largest_dropped = report.largest_dropped.max(drop_tiny(&mut offsets) as f64);
        let moved: Vec<f32> = base.iter().zip(&offsets).map(|(b, o)| b + o / k).collect();
        let normals = vertex_normals(&moved, &triangles);
        let mut normal_deltas: Vec<f32> = normals.iter().zip(&base_normals).map(|(a, b)| a - b).collect();
        for n in normal_deltas.chunks_exact_mut(3) {
            if n[0] * n[0] + n[1] * n[1] + n[2] * n[2] <= ZERO_NORMAL * ZERO_NORMAL {
                n.fill(0.0);
            }
        }
        target_normals.push(normal_deltas);
        target_positions.push(offsets);
        marker_targets.push(mdp.iter().map(|x| x * k).collect());
    }
    // Primitives: vertices split where the corner's UV or normal index differs.
    let mut primitives = Vec::new();
    for g in &mesh.groups {
        let mut map = std::collections::HashMap::new();
        let mut p = Primitive {
            material: g.material.as_ref().and_then(|m| mesh.materials.iter().position(|x| &x.name == m)),
            positions: Vec::new(),
            normals: Vec::new(),
            uvs: if g.corners.iter().all(|c| c.vt != u32::MAX) { Some(Vec::new()) } else { None },
            obj_vertex: Vec::new(),
            indices: Vec::with_capacity(g.corners.len()),
        };
        for c in &g.corners {
            let key = (c.v, if p.uvs.is_some() { c.vt } else { u32::MAX });
            let next = p.obj_vertex.len() as u32;
            let i = *map.entry(key).or_insert_with(|| {
                let v = c.v as usize;
                p.positions.extend(base[v * 3..v * 3 + 3].iter().map(|x| x * k));
                p.normals.extend_from_slice(&base_normals[v * 3..v * 3 + 3]);
                if let Some(uv) = p.uvs.as_mut() {
                    let t = c.vt as usize;
                    uv.extend_from_slice(&[mesh.uvs[t * 2], 1.0 - mesh.uvs[t * 2 + 1]]);
                }
                p.obj_vertex.push(c.v);
                next
            });
            p.indices.push(i);
        }
        primitives.push(p);
    }
    if primitives.is_empty() {
        return Err(Error::Invalid("the mesh has no faces".into()));
    }
    // Head motion in the mesh frame: R' = A R A^T (the quaternion conjugated by A's), t' = c - R' c
    // + s A t, in metres.
    let head = (!opts.remove_head_motion).then(|| {
        let a = Matrix3::from_fn(|i, j| s.rotation[i][j]);
        let qa = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(a));
        let c = nalgebra::Vector3::from(s.translation);
        let mut rot = Vec::with_capacity(take.frames);
        let mut tr = Vec::with_capacity(take.frames);
        for f in 0..take.frames {
            let [x, y, z, w] = motion.rotations[f].map(f64::from);
            let q = qa * UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)) * qa.inverse();
            let t = nalgebra::Vector3::from(motion.translations[f].map(f64::from));
            let t2 = (c - q * c + a * t * s.scale) * k as f64;
            // One hemisphere, so keys interpolate the short way.
            let q = if q.w < 0.0 { -q.into_inner() } else { q.into_inner() };
            rot.push([q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
            tr.push([t2.x as f32, t2.y as f32, t2.z as f32]);
        }
        HeadTrack { rotations: rot, translations: tr }
    });
    let (curve, keys) = match opts.interpolation {
        Interpolation::Linear => (None, None),
        Interpolation::CatmullRom(tolerance) => {
            let (c, r) = reduce_keys(&model, &projection.weights, take.rate, tolerance)?;
            (Some(c), Some(r))
        }
    };
    let marker_positions: Vec<f32> = mean_pts.iter().flat_map(|p| s.point(*p).map(|x| x as f32 * k)).collect();
    let axes = std::array::from_fn(|j| {
        let col = [s.rotation[0][j], s.rotation[1][j], s.rotation[2][j]];
        let k = (0..3).max_by(|&a, &b| col[a].abs().total_cmp(&col[b].abs())).unwrap_or(0);
        format!("{}{}", if col[k] < 0.0 { "-" } else { "+" }, ["X", "Y", "Z"][k])
    });
    let report = BuildReport {
        markers: binding.markers.clone(),
        binding: binding.fit.clone(),
        deformation: report,
        scale: s.scale,
        axes,
        frames: take.frames,
        targets: names.len(),
        regions: model
            .regions
            .iter()
            .zip(&rmse)
            .map(|(r, &e)| (r.name.clone(), r.explained(r.components()), e))
            .collect(),
        filled_samples: projection.filled_samples,
        smoothing,
        keys,
        head_rms_residual: motion.rms_residual,
        warnings,
    };
    let default_weights = vec![0.0; names.len()];
    let mut asset = Asset {
        names,
        primitives,
        target_positions,
        target_normals,
        materials: mesh.materials.clone(),
        marker_labels: model.markers.clone(),
        marker_positions,
        marker_targets,
        weights: projection.weights,
        curve,
        rate: take.rate,
        head,
        default_weights,
        model: AssetModel {
            version: 1,
            model,
            similarity: s,
            mesh_units,
            meters_per_mesh_unit: mesh_units.meters(),
            unit_ranges: None,
            frames: Some(take.frames),
        },
        report,
    };
    if opts.weights == WeightRange::Unit {
        to_unit_range(&mut asset);
    }
    Ok(asset)
}

/// Smooths every weight curve (sigmas) within its noise level ([`crate::model::smooth`]).
fn smooth_weights(model: &Model, w: &mut Weights) -> SmoothReport {
    let n = w.names.len();
    let curves: Vec<(Vec<f64>, f64)> = (0..n)
        .into_par_iter()
        .map(|c| {
            let mut y: Vec<f64> = (0..w.frames).map(|f| w.values[f * n + c] as f64).collect();
            let noise = crate::model::smooth::smooth(&mut y);
            (y, noise)
        })
        .collect();
    let (rms, max) = marker_deviation(model, w.frames, |f, out| {
        for (c, o) in out.iter_mut().enumerate() {
            *o = curves[c].0[f] - w.values[f * n + c] as f64;
        }
    });
    for (c, (y, _)) in curves.iter().enumerate() {
        for (f, v) in y.iter().enumerate() {
            w.values[f * n + c] = *v as f32;
        }
    }
    SmoothReport {
        removed_rms_mm: rms,
        removed_max_mm: max,
        noise: w.names.iter().cloned().zip(curves.iter().map(|c| c.1)).collect(),
    }
}

/// How far weight deviations (sigmas) move the markers: per region, the sum of its blendshapes'
/// marker displacements, in millimetres.
struct MarkerShift<'a> {
    model: &'a Model,
    offsets: Vec<usize>,
    to_mm: f64,
}

impl<'a> MarkerShift<'a> {
    fn new(model: &'a Model) -> MarkerShift<'a> {
        MarkerShift { model, offsets: model.weight_offsets(), to_mm: model.units.factor_to(Units::Millimeters) }
    }

    fn buffer(&self) -> Vec<f64> {
        vec![0.0; self.model.regions.iter().map(|r| r.dims()).max().unwrap_or(0)]
    }

    /// Calls `each(region, distance)` for every marker, region by region.
    fn each(&self, dev: &[f64], buf: &mut [f64], mut each: impl FnMut(usize, f64)) {
        for (i, r) in self.model.regions.iter().enumerate() {
            let dx = &mut buf[..r.dims()];
            dx.fill(0.0);
            for j in 0..self.offsets[i + 1] - self.offsets[i] {
                let e = dev[self.offsets[i] + j] * r.sigmas[j];
                for (x, v) in dx.iter_mut().zip(r.vector(j)) {
                    *x += e * v;
                }
            }
            for c in dx.chunks_exact(3) {
                each(i, (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() * self.to_mm);
            }
        }
    }

    /// The farthest moved marker (mm), and the blendshape that moves it most.
    fn worst(&self, dev: &[f64], buf: &mut [f64]) -> (f64, usize) {
        let mut worst = (0.0, 0usize, 0usize);
        let mut marker = 0;
        let mut region = usize::MAX;
        self.each(dev, buf, |r, d| {
            marker = if r == region { marker + 1 } else { 0 };
            region = r;
            if d > worst.0 {
                worst = (d, r, marker);
            }
        });
        let (d, r, m) = worst;
        let region = &self.model.regions[r];
        let blame = (0..region.components())
            .map(|j| {
                let v = &region.vector(j)[m * 3..m * 3 + 3];
                let size = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() * region.sigmas[j];
                (dev[self.offsets[r] + j].abs() * size, self.offsets[r] + j)
            })
            .fold((-1.0, 0), |a, b| if b.0 > a.0 { b } else { a });
        (d, blame.1)
    }
}

/// RMS and largest distance (mm), over every marker and frame, of the marker displacement that
/// per-frame weight deviations (sigmas, filled by `delta(frame, out)`) make.
fn marker_deviation(model: &Model, frames: usize, delta: impl Fn(usize, &mut [f64]) + Sync) -> (f64, f64) {
    let shift = MarkerShift::new(model);
    let n = *shift.offsets.last().unwrap_or(&0);
    // Fixed chunks combined in order, so the sums are the same on any thread count.
    let starts: Vec<usize> = (0..frames).step_by(256).collect();
    let parts: Vec<(f64, f64, usize)> = starts
        .par_iter()
        .map(|&start| {
            let (mut sum, mut max, mut count) = (0.0f64, 0.0f64, 0usize);
            let (mut e, mut buf) = (vec![0.0; n], shift.buffer());
            for f in start..(start + 256).min(frames) {
                delta(f, &mut e);
                shift.each(&e, &mut buf, |_, d| {
                    sum += d * d;
                    max = max.max(d);
                    count += 1;
                });
            }
            (sum, max, count)
        })
        .collect();
    let (sum, max, count) = parts.iter().fold((0.0, 0.0f64, 0), |a, p| (a.0 + p.0, a.1.max(p.1), a.2 + p.2));
    ((sum / count.max(1) as f64).sqrt(), max)
}

/// Reduces the weight curves to Catmull-Rom keys within `tolerance`, and measures the worst
/// marker error of the reduction over every frame.
fn reduce_keys(model: &Model, w: &Weights, rate: f64, tolerance: Tolerance) -> Result<(CatmullRom, KeyReport)> {
    let n = w.names.len();
    let times: Vec<f64> = (0..w.frames).map(|f| f as f64 / rate).collect();
    let samples: Vec<f64> = w.values.iter().map(|&v| v as f64).collect();
    let shift = MarkerShift::new(model);
    let (curve, blame) = match tolerance {
        Tolerance::Sigma(t) => {
            CatmullRom::fit_with(&times, &samples, n, |_, dev| crate::model::worst_ratio(dev, |_| t))?
        }
        Tolerance::Millimetres(mm) => {
            let buf = std::cell::RefCell::new(shift.buffer());
            let f = |_: usize, dev: &[f64]| {
                let (d, c) = shift.worst(dev, &mut buf.borrow_mut());
                (d / mm, c)
            };
            CatmullRom::fit_with(&times, &samples, n, f)?
        }
    };
    let (_, worst) = marker_deviation(model, w.frames, |f, out| {
        curve.eval(times[f], out);
        out.iter_mut().zip(&samples[f * n..(f + 1) * n]).for_each(|(o, s)| *o -= s);
    });
    let mut limited = vec![0usize; n];
    blame.iter().flatten().for_each(|&c| limited[c] += 1);
    let report = KeyReport {
        keys: curve.keys(),
        frames: w.frames,
        limited_by: w.names.iter().cloned().zip(limited).collect(),
        worst_marker_mm: worst,
    };
    Ok((curve, report))
}

/// Applies the layout's `[[attach]]` parts to the deformation; returns each part's vertex count.
fn attach_parts(
    deformation: &mut Deformation,
    mesh: &Mesh,
    layout: &Layout,
    binding: &Binding,
) -> Result<Vec<(String, usize)>> {
    let mut parts = Vec::new();
    let mut counts = Vec::new();
    let err = |line: usize, message: String| Error::Layout {
        path: layout.lines.path.clone(),
        at: crate::error::Location::Line(line),
        message,
    };
    for a in &layout.attach {
        let mut vertices = match &a.part {
            Some(p) => mesh
                .part(p)
                .ok_or_else(|| err(a.line, format!("attach: the mesh has no object, group or material '{p}'")))?,
            None => Vec::new(),
        };
        for &[first, last] in &a.vertices {
            if last as usize >= mesh.vertices() {
                return Err(err(
                    a.line,
                    format!("attach: vertices [{first}, {last}] run past the mesh's {} vertices", mesh.vertices()),
                ));
            }
            vertices.extend(first..=last);
        }
        vertices.sort_unstable();
        vertices.dedup();
        let carried: Vec<&str> = binding
            .markers
            .iter()
            .filter(|m| vertices.binary_search(&m.vertex).is_ok())
            .map(|m| m.label.as_str())
            .collect();
        if !carried.is_empty() {
            return Err(err(
                a.line,
                format!(
                    "attach: part '{}' carries the markers {}; it follows them already",
                    a.name(),
                    carried.join(", ")
                ),
            ));
        }
        counts.push((a.name(), vertices.len()));
        parts.push(match &a.follow {
            crate::layout::Follow::Skin => mesh::attach::Attachment::Skin(vertices),
            crate::layout::Follow::Markers(labels) => {
                let mut markers = Vec::with_capacity(labels.len());
                for l in labels {
                    let i = binding.markers.iter().position(|m| &m.label == l).ok_or_else(|| {
                        err(a.line, format!("attach '{}': marker '{l}' is not a region marker", a.name()))
                    })?;
                    let v = binding.markers[i].vertex as usize;
                    markers.push((i as u32, mesh.position(v).map(f64::from)));
                }
                mesh::attach::Attachment::Markers(vertices, markers)
            }
        });
    }
    mesh::attach::attach(deformation, &mesh.positions, &parts)?;
    Ok(counts)
}

/// Sets every vertex offset of at most [`ZERO_OFFSET`] to zero; returns the longest so dropped.
fn drop_tiny(offsets: &mut [f32]) -> f32 {
    let mut largest = 0.0f32;
    for o in offsets.chunks_exact_mut(3) {
        let len = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
        if len <= ZERO_OFFSET && len > 0.0 {
            largest = largest.max(len);
            o.fill(0.0);
        }
    }
    largest
}

/// Re-expresses the asset with weights in [0, 1]: target `j` scaled by `2 R_j` and the base
/// moved by `-R_j` of it, so `u = 0.5` everywhere is the mean face and every captured weight,
/// with [`UNIT_HEADROOM`], lies inside the range. Tools that clamp weights to [0, 1] (Blender's
/// sliders, gltfpack's 8-bit weights) then keep the animation.
fn to_unit_range(asset: &mut Asset) {
    let n = asset.names.len();
    let mut peak = vec![0f64; n];
    for frame in asset.weights.values.chunks_exact(n) {
        for (p, &w) in peak.iter_mut().zip(frame) {
            *p = p.max((w as f64).abs());
        }
    }
    if let Some(c) = &asset.curve {
        for key in c.values.chunks_exact(n) {
            for (p, &w) in peak.iter_mut().zip(key) {
                *p = p.max(w.abs());
            }
        }
    }
    // Rounded up to a quarter sigma, so the ranges read well in a DCC tool.
    let ranges: Vec<f64> = peak.iter().map(|p| ((p * UNIT_HEADROOM).max(1.0) * 4.0).ceil() / 4.0).collect();
    for (j, &r) in ranges.iter().enumerate() {
        let (r2, rf) = (2.0 * r as f32, r as f32);
        for prim in &mut asset.primitives {
            for (i, &v) in prim.obj_vertex.iter().enumerate() {
                let v = v as usize;
                for a in 0..3 {
                    prim.positions[i * 3 + a] -= rf * asset.target_positions[j][v * 3 + a];
                    prim.normals[i * 3 + a] -= rf * asset.target_normals[j][v * 3 + a];
                }
            }
        }
        for (p, d) in asset.marker_positions.iter_mut().zip(&asset.marker_targets[j]) {
            *p -= rf * d;
        }
        asset.target_positions[j].iter_mut().for_each(|x| *x *= r2);
        asset.target_normals[j].iter_mut().for_each(|x| *x *= r2);
        asset.marker_targets[j].iter_mut().for_each(|x| *x *= r2);
    }
    // glTF normals are unit vectors; viewers normalise after morphing anyway.
    for prim in &mut asset.primitives {
        for nrm in prim.normals.chunks_exact_mut(3) {
            let l = (nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2]).sqrt().max(f32::MIN_POSITIVE);
            nrm.iter_mut().for_each(|x| *x /= l);
        }
    }
    for frame in asset.weights.values.chunks_exact_mut(n) {
        for (w, &r) in frame.iter_mut().zip(&ranges) {
            *w = (0.5 + *w as f64 / (2.0 * r)) as f32;
        }
    }
    if let Some(c) = &mut asset.curve {
        for key in c.values.chunks_exact_mut(n) {
            for (w, &r) in key.iter_mut().zip(&ranges) {
                *w = 0.5 + *w / (2.0 * r);
            }
        }
        for key in c.slopes.chunks_exact_mut(n) {
            for (m, &r) in key.iter_mut().zip(&ranges) {
                *m /= 2.0 * r;
            }
        }
    }
    asset.default_weights = vec![0.5; n];
    asset.model.unit_ranges = Some(ranges);
}
