//! The main job: a take, a static mesh and a layout become an [`Asset`]: the mesh deformed to the
//! mean face, one morph target per blendshape (the deformation of `sigma_ij b_ij`), the marker
//! points with the raw eigenvectors as targets, the capture as weight animation and the head
//! motion, all in the mesh's own frame in metres, plus the model that turns weights back into
//! mocap.
//!
//! The stages: `binding` puts the markers on the mesh, `neutral` and `transfer` decide how the
//! capture's motion is carried onto a mesh that may not be the actor's face, `targets` deforms
//! the mesh into the base face and the targets, `animation` carries the head motion into the mesh
//! frame, and `curves` smooths and reduces the weight curves. `finish` turns each clip with the
//! blendshapes' signs, gives it the head motion and the stored range, in memory or as the writer
//! reads it back from a scratch file. `extend` projects new takes onto an existing asset's model,
//! as clips for its face.

mod animation;
mod binding;
mod curves;
mod expression;
mod extend;
mod finish;
mod neutral;
mod orient;
mod quiet;
mod rest;
mod rig;
mod targets;
mod transfer;

use serde::Serialize;

use crate::asset::{Asset, AssetModel, Clip, ClipInfo};
use crate::error::Result;
use crate::gltf::WriteReport;
use crate::layout::{Layout, Neutral, TransferScale};
use crate::mesh::{self, Mesh};
use crate::mocap::{stabilize, Take, Takes, Units};
use crate::model::Model;
use finish::{Clips, Finish};

pub use crate::asset::WeightRange;
pub use curves::{KeyReport, SmoothReport};
pub use extend::{extend, ExtendReport, Extended};
pub use finish::SpilledClips;
pub use neutral::NeutralReport;
pub use quiet::PlacedFrom;
pub use rig::{build_rig, HeldShape, Origin, Residual, RigBuilt, RigOptions, RigReport, RigSmoothing, RigTolerance};
pub use targets::{DeformReport, ZERO_NORMAL, ZERO_OFFSET};
pub use transfer::{Base, TransferReport, ACTOR_RESIDUAL_MM};

/// A built asset and what the build did.
#[derive(Debug)]
pub struct Built {
    /// The asset, ready for the glTF writer; without clips when they were spilled.
    pub asset: Asset,
    /// What the build did.
    pub report: BuildReport,
    /// The clips, when [`BuildOptions::spill`] kept them in a scratch file rather than in
    /// `asset.clips`.
    pub spilled: Option<SpilledClips>,
}

impl Built {
    /// Stages the asset as glTF among `out`'s outputs, its clips from wherever the build kept
    /// them: the same file either way.
    pub fn write_to(&mut self, out: &mut crate::output::Outputs, path: &std::path::Path) -> Result<WriteReport> {
        match &mut self.spilled {
            Some(clips) => crate::gltf::write_clips_to(out, &self.asset, clips, path),
            None => crate::gltf::write_to(out, &self.asset, path),
        }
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
    /// How the capture was carried onto the mesh: the shape residual, the neutral, the base.
    pub transfer: TransferReport,
    /// Scale of the capture-to-mesh similarity (units and the fit together).
    pub scale: f64,
    /// Where the capture's x, y and z axes point in the mesh frame (nearest axis, e.g. "+Y").
    pub axes: [String; 3],
    /// Frames, over every take.
    pub frames: usize,
    /// Morph targets.
    pub targets: usize,
    /// Per region: name, fraction of its variance the kept components explain, and the RMSE of
    /// the reconstruction against the capture (capture units; over the takes, weighted by their
    /// frames).
    pub regions: Vec<(String, f64, f64)>,
    /// Marker samples filled from the model, over every take.
    pub filled_samples: usize,
    /// What `--smooth` removed, for a build of one take (per take in `clips`).
    pub smoothing: Option<SmoothReport>,
    /// The key reduction, with `--interpolation catmull-rom`, for a build of one take (per take
    /// in `clips`).
    pub keys: Option<KeyReport>,
    /// Head-motion rigidity residual (mocap units; over the takes, weighted by their frames).
    pub head_rms_residual: f64,
    /// The conditional estimator's shrinkage stored with the model, as chosen on held-out frames
    /// (a model fitted before keeps its own).
    pub shrinkage: Option<crate::model::ShrinkageChoice>,
    /// Per take, its clip.
    pub clips: Vec<ClipReport>,
    /// Warnings.
    pub warnings: Vec<String>,
}

/// What `build` reports of one take's clip.
#[derive(Debug, Clone, Serialize)]
pub struct ClipReport {
    /// The clip's name (the take's).
    pub name: String,
    /// Frames of the take.
    pub frames: usize,
    /// Its frame rate (Hz).
    pub rate: f64,
    /// Per region, the RMSE of the reconstruction against this take (capture units): a take the
    /// session's model fits badly shows here.
    pub region_rmse: Vec<f64>,
    /// Marker samples filled from the model.
    pub filled_samples: usize,
    /// What `--smooth` removed.
    pub smoothing: Option<SmoothReport>,
    /// The key reduction, with `--interpolation catmull-rom`.
    pub keys: Option<KeyReport>,
    /// Head-motion rigidity residual (mocap units).
    pub head_rms_residual: f64,
}

/// How the mesh follows the markers.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Deform {
    /// Biharmonic interpolation of the marker displacements ([`mesh::Biharmonic`]).
    #[default]
    Biharmonic,
    /// The paper's feature-point deformation: geodesic sine falloff ([`mesh::Deformation::new`]).
    Fpd,
}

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
    /// Where the actor holds a neutral face (overrides the layout's `[neutral]`).
    pub neutral: Option<Neutral>,
    /// The face the targets move from; `None` lets the build choose from the shape residual.
    pub base: Option<Base>,
    /// Keeps each clip in an unnamed scratch file in this folder as soon as its take is
    /// projected, rather than in memory, for sessions of many long takes: memory then holds one
    /// take and not every clip. The asset's `clips` stay empty, and [`Built::write_to`] writes
    /// them from the file.
    pub spill: Option<std::path::PathBuf>,
}

/// Builds the asset of one take, the clip `take`.
pub fn build(take: Take, mesh: &Mesh, layout: &Layout, opts: &BuildOptions) -> Result<Built> {
    build_takes(Takes::one("take", take), mesh, layout, opts)
}

/// Builds one asset from the takes of one session: one model over all of them, one face with
/// one set of targets, and a clip per take. The takes are read one at a time, twice (the last
/// once): first for the model, then each projected onto it.
pub fn build_takes(mut takes: Takes, mesh: &Mesh, layout: &Layout, opts: &BuildOptions) -> Result<Built> {
    let mut session = crate::model::session::fit(&mut takes, layout, true)?;
    let shrinkage = session.choose_shrinkage()?;
    let projected = project_takes(&mut takes, &mut session, layout, opts)?;
    let motions = std::mem::take(&mut session.motions);
    let mut built = assemble(session.model, motions, projected, (mesh, layout), (opts, Signs::Orient))?;
    built.report.shrinkage = shrinkage;
    Ok(built)
}

/// Builds a fresh asset on `mesh` from a model fitted before (an asset's): the takes are
/// projected onto it in one pass, each stabilized onto its head reference, so every clip
/// means the same blendshapes as the model's other assets. `layout` binds and deforms the new
/// mesh; its regions, when it lists any, must be the model's.
pub fn build_onto(model: Model, mut takes: Takes, mesh: &Mesh, layout: &Layout, opts: &BuildOptions) -> Result<Built> {
    let layout = &model_layout(&model, layout)?;
    let names = takes.names().to_vec();
    let mut clips = Clips::new(names.len(), opts.spill.as_deref())?;
    let (mut reports, mut motions, mut neutral) = (Vec::new(), Vec::new(), None);
    for (i, name) in names.iter().enumerate() {
        let (take, motion) = crate::model::session::onto(&model, &mut takes, i)?;
        let (clip, report) = project_take(&take, name, &model, &motion, opts).map_err(|e| takes.naming(i, e))?;
        if let Some(n) = opts.neutral.or(layout.transfer.neutral).filter(|_| i == 0) {
            neutral = Some(neutral::neutral_shape(&take, &model, &clip.weights, n).map_err(|e| takes.naming(0, e))?);
        }
        drop(take);
        clips.put(i, clip)?;
        reports.push(report);
        motions.push(motion);
    }
    assemble(model, motions, Projected { clips, reports, neutral, first: None }, (mesh, layout), (opts, Signs::Keep))
}

/// `layout` for a mesh built on `model`: its binding, deformation and transfer settings with the
/// model's markers, regions, hierarchy and head markers. A layout whose regions differ from the
/// model's is refused: the model's blendshapes are over its own regions.
pub(super) fn model_layout(model: &Model, layout: &Layout) -> Result<Layout> {
    let theirs = &model.layout;
    let differs = |a: &crate::layout::Region, b: &crate::layout::Region| a.name != b.name || a.markers != b.markers;
    let listed = !layout.regions.is_empty();
    if listed
        && (layout.regions.len() != theirs.regions.len()
            || layout.regions.iter().zip(&theirs.regions).any(|(a, b)| differs(a, b)))
    {
        let mine: Vec<&str> = layout.regions.iter().map(|r| r.name.as_str()).collect();
        let model: Vec<&str> = theirs.regions.iter().map(|r| r.name.as_str()).collect();
        return Err(crate::error::Error::Invalid(format!(
            "{}: its regions ({}) are not the model's ({}, with their markers): the model's blendshapes are over its \
             own regions, so leave [[region]] out of the layout or list the model's",
            layout.lines.path.display(),
            mine.join(", "),
            model.join(", ")
        )));
    }
    let mut l = layout.clone();
    l.regions.clone_from(&theirs.regions);
    l.nodes.clone_from(&theirs.nodes);
    l.stabilize.clone_from(&theirs.stabilize);
    l.mocap_units = theirs.mocap_units;
    Ok(l)
}

/// Whether a build turns the model's blendshapes to the expected signs: a fresh model's are
/// turned, a saved one's kept (its other assets mean them as they are).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Signs {
    Orient,
    Keep,
}

/// The face, its targets and the clips' head motion for `model` and its projected takes: the
/// asset, and the build's report.
fn assemble(
    mut model: Model,
    motions: Vec<stabilize::HeadMotion>,
    projected: Projected,
    (mesh, layout): (&Mesh, &Layout),
    (opts, signs): (&BuildOptions, Signs),
) -> Result<Built> {
    let mesh_units = layout.mesh_units.unwrap_or(Units::Centimeters);
    let mut warnings = Vec::new();
    if layout.mesh_units.is_none() {
        warnings.push("the layout gives no mesh_units; assuming cm".into());
    }
    let started = std::time::Instant::now();
    let mean_pts = model.mean().chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect::<Vec<[f64; 3]>>();
    let neutral = projected.neutral;
    let rate = projected.reports.first().map_or(model.rate, |r| r.rate);
    let placed_from = projected
        .first
        .as_ref()
        .and_then(|(w, step)| quiet::rest_frame(&model, (w, *step), mesh, layout, (rate, transfer::mm(mesh_units))));
    let shape = neutral.as_ref().map(|n| &n.0).or(placed_from.as_ref().map(|p| &p.1)).unwrap_or(&mean_pts);
    let context = binding::Context { mesh_units, warn_distance: opts.warn_distance };
    let motion =
        motions.first().ok_or_else(|| crate::error::Error::Invalid("a build needs at least one take".into()))?;
    let at_rest = neutral.is_some() || placed_from.is_some();
    let mut binding = binding::bind_markers(&model, motion, mesh, layout, (shape, at_rest), context, &mut warnings)?;
    // Signs first, so that a saved model's build (its signs kept) fits the same expression.
    let flipped = if signs == Signs::Orient { orient::orient(&mut model, &binding.similarity) } else { Vec::new() };
    let fitted = rest::fit(&model, &binding, mesh, shape, transfer::mm(mesh_units))?;
    let plain_mm = binding.fit.rms_residual * transfer::mm(mesh_units);
    let (actor, shape_mm, weights) = expression::decide(fitted, plain_mm, &mut binding.similarity);
    let expression = rest::largest(&model, &weights);
    let s = binding.similarity;
    let mut carried =
        carry(&model, &binding, mesh, layout, (&mean_pts, neutral), (opts.base, actor, shape_mm), &mut warnings);
    carried.report.fitted_expression = expression;
    carried.report.placed_from = placed_from.map(|p| p.0);
    let (deformation, mut deform) = targets::deformation(mesh, layout, &binding, opts.deform)?;
    deform.seconds = started.elapsed().as_secs_f64();
    let k = mesh_units.meters() as f32;
    let (base, base_normals) = targets::base_face(mesh, &deformation, &carried.offsets);
    let shapes = (model.blendshapes(), model.dims());
    let (faces, dropped) =
        targets::targets(mesh, &deformation, (&base, &base_normals), (&shapes.0, shapes.1), (&s, &carried.scales), k)?;
    deform.largest_dropped = dropped as f64;
    let finish = Finish { flipped, head: (!opts.remove_head_motion).then_some((s, k)), ranges: None };
    let marker_positions = carried.marker_positions(&mean_pts, &binding, mesh, k);
    let names = model.blendshape_names();
    let reports = projected.reports;
    let infos: Vec<ClipInfo> =
        reports.iter().map(|r| ClipInfo { name: r.name.clone(), frames: r.frames, rate: r.rate }).collect();
    let report = BuildReport {
        markers: binding.markers.clone(),
        binding: binding.fit.clone(),
        deformation: deform,
        transfer: carried.report,
        scale: s.scale,
        axes: animation::axes(&s),
        frames: reports.iter().map(|r| r.frames).sum(),
        targets: names.len(),
        regions: pooled_regions(&model, &reports),
        filled_samples: reports.iter().map(|r| r.filled_samples).sum(),
        smoothing: reports.first().filter(|_| reports.len() == 1).and_then(|r| r.smoothing.clone()),
        keys: reports.first().filter(|_| reports.len() == 1).and_then(|r| r.keys.clone()),
        head_rms_residual: pooled(&reports, |r| r.head_rms_residual),
        shrinkage: None,
        warnings,
        clips: reports,
    };
    let mut asset = Asset {
        default_weights: vec![0.0; names.len()],
        names,
        primitives: faces.primitives,
        target_positions: faces.positions,
        target_normals: faces.normals,
        materials: mesh.materials.clone(),
        marker_labels: model.markers.clone(),
        marker_positions,
        marker_targets: faces.markers,
        model: AssetModel {
            version: crate::asset::MODEL_VERSION,
            similarity: s,
            mesh_units,
            meters_per_mesh_unit: mesh_units.meters(),
            unit_ranges: None,
            frames: infos.first().map(|c| c.frames),
            clips: if infos.len() > 1 { infos } else { Vec::new() },
            rig: None,
            model,
        },
        clips: Vec::new(),
    };
    let spilled = finish_clips(&mut asset, projected.clips, motions, finish, opts.weights);
    Ok(Built { asset, report, spilled })
}

/// The clips finished for `asset`, which takes the held ones and moves into the unit range when
/// `range` says so; spilled clips come back to be finished as they are written.
fn finish_clips(
    asset: &mut Asset,
    clips: Clips,
    motions: Vec<stabilize::HeadMotion>,
    mut finish: Finish,
    range: WeightRange,
) -> Option<SpilledClips> {
    match clips {
        Clips::Held(clips) => {
            for (mut clip, motion) in clips.into_iter().flatten().zip(&motions) {
                finish.apply(&mut clip, motion);
                asset.clips.push(clip);
            }
            if range == WeightRange::Unit {
                asset.to_unit_range();
            }
            None
        }
        Clips::Spilled(spill) => {
            if range == WeightRange::Unit {
                finish.ranges = Some(asset.to_unit_range_covering(spill.peak_weights()));
            }
            Some(SpilledClips::new(spill, motions, finish))
        }
    }
}

/// Every take projected onto the model, as clips without head motion yet (it needs the mesh
/// frame), with their reports and the neutral shape (from the first take).
struct Projected {
    clips: Clips,
    reports: Vec<ClipReport>,
    neutral: Option<NeutralShape>,
    /// The first take's weights, every so many frames, with that step: kept when no neutral is
    /// named and markers are to be placed, what [`quiet::rest_frame`] chooses from.
    first: Option<(crate::model::Weights, usize)>,
}

/// The second pass: every take projected onto the model, the clips in the takes' order.
fn project_takes(
    takes: &mut Takes,
    session: &mut crate::model::session::Session,
    layout: &Layout,
    opts: &BuildOptions,
) -> Result<Projected> {
    let names = takes.names().to_vec();
    let mut clips = Clips::new(names.len(), opts.spill.as_deref())?;
    let mut reports: Vec<Option<ClipReport>> = vec![None; names.len()];
    let (mut neutral, mut first) = (None, None);
    let places = layout.modelled_markers().iter().any(|l| !layout.bind.contains_key(*l));
    session.revisit(takes, layout, |session, at, take| {
        let (clip, report) = project_take(take, &names[at], &session.model, &session.motions[at], opts)?;
        match opts.neutral.or(layout.transfer.neutral) {
            Some(n) if at == 0 => neutral = Some(neutral::neutral_shape(take, &session.model, &clip.weights, n)),
            None if at == 0 && places => first = Some(quiet::sampled(&clip.weights)),
            _ => {}
        }
        clips.put(at, clip)?;
        reports[at] = Some(report);
        Ok(())
    })?;
    let neutral = neutral.transpose().map_err(|e| takes.naming(0, e))?;
    Ok(Projected { clips, reports: reports.into_iter().flatten().collect(), neutral, first })
}

/// One stabilized take projected onto the model: its clip (weights in sigmas, smoothed and keyed
/// as asked, no head motion yet) and its report.
fn project_take(
    take: &Take,
    name: &str,
    model: &Model,
    motion: &stabilize::HeadMotion,
    opts: &BuildOptions,
) -> Result<(Clip, ClipReport)> {
    let mut projection = model.project(take)?;
    let region_rmse = projection.region_rmse();
    let smoothing = opts.smooth.then(|| curves::smooth_weights(model, &mut projection.weights));
    let (curve, keys) = match opts.interpolation {
        Interpolation::Linear => (None, None),
        Interpolation::CatmullRom(tolerance) => {
            let (c, r) = curves::reduce_keys(model, &projection.weights, take.rate, tolerance)?;
            (Some(c), Some(r))
        }
    };
    let weights = projection.weights;
    let report = ClipReport {
        name: name.to_string(),
        frames: take.frames,
        rate: take.rate,
        region_rmse,
        filled_samples: projection.filled_samples,
        smoothing,
        keys,
        head_rms_residual: motion.rms_residual,
    };
    Ok((Clip { name: name.to_string(), weights, curve, rate: take.rate, head: None }, report))
}

/// Per region: name, variance explained, and the reconstruction RMSE over every take.
fn pooled_regions(model: &Model, reports: &[ClipReport]) -> Vec<(String, f64, f64)> {
    let regions = model.regions.iter().enumerate();
    regions.map(|(i, r)| (r.name.clone(), r.explained(r.components()), pooled(reports, |c| c.region_rmse[i]))).collect()
}

/// An RMS figure over the takes, each weighted by its frames.
fn pooled(reports: &[ClipReport], of: impl Fn(&ClipReport) -> f64) -> f64 {
    crate::model::session::pooled_rms(reports.iter().map(|r| (of(r), r.frames)))
}

/// The actor's neutral marker shape (model order) and what the build used for it.
type NeutralShape = (Vec<[f64; 3]>, NeutralReport);

/// How the capture is carried onto the mesh: the base face's offset at each marker's vertex, each
/// marker's factor on the similarity's scale, and the report.
struct Carried {
    offsets: Vec<f32>,
    scales: Vec<f64>,
    report: TransferReport,
}

impl Carried {
    /// The asset's marker points (metres): where the base face puts each marker's vertex, or the
    /// mean marker shape itself when the base is the mean markers.
    fn marker_positions(&self, mean: &[[f64; 3]], binding: &mesh::Binding, mesh: &Mesh, k: f32) -> Vec<f32> {
        let s = binding.similarity;
        if self.report.base == Base::MeanMarkers {
            return mean.iter().flat_map(|p| s.point(*p).map(|x| x as f32 * k)).collect();
        }
        let at = binding.markers.iter().map(|b| (mesh.position(b.vertex as usize), b.lift));
        at.zip(self.offsets.chunks_exact(3))
            .flat_map(|((v, lift), o)| [0, 1, 2].map(|a| (v[a] + o[a] + lift[a] as f32) * k))
            .collect()
    }
}

/// Decides the base face from whether the mesh is the actor's (`rms`, the shape residual in mm)
/// and the neutral, when given, and the scale of each marker's displacement; warns when the mesh
/// is not the actor's and no neutral was named.
fn carry(
    model: &Model,
    binding: &mesh::Binding,
    mesh: &Mesh,
    layout: &Layout,
    (mean, neutral): (&[[f64; 3]], Option<NeutralShape>),
    (base, actor, rms): (Option<Base>, bool, f64),
    warnings: &mut Vec<String>,
) -> Carried {
    let units = layout.mesh_units.unwrap_or(Units::Centimeters);
    let shape = neutral.as_ref().map_or(mean, |n| &n.0);
    let max = binding.fit.max_residual * transfer::mm(units);
    let base = base.unwrap_or(match (&neutral, actor) {
        (_, true) => Base::MeanMarkers,
        (Some(_), false) => Base::Neutral,
        (None, false) => Base::Mesh,
    });
    if base == Base::Mesh && !actor && neutral.is_none() {
        warnings.push(format!(
            "the mesh is not the actor's face: the markers fitted to it sit {rms:.1} mm RMS from their vertices (more than \
             {ACTOR_RESIDUAL_MM} mm), so the mesh is kept as it is and taken as the take's mean face; name a frame \
             where the actor holds a neutral face (--neutral SECONDS, or [neutral] in the layout) to carry the mean \
             expression over too"
        ));
    }
    let scale = layout.transfer.scale;
    let region_scales = match scale {
        TransferScale::Similarity => vec![1.0; model.regions.len()],
        TransferScale::Region => transfer::region_scales(model, binding, shape, mesh),
    };
    let scales = transfer::marker_scales(model, &region_scales);
    let offsets = transfer::base_offsets(base, binding, mesh, mean, neutral.as_ref().map(|n| &n.0[..]), &scales);
    let report = TransferReport {
        shape_residual_mm: rms,
        shape_residual_max_mm: max,
        actor_mesh: actor,
        fitted_expression: Vec::new(),
        placed_from: None,
        base,
        neutral: neutral.map(|n| n.1),
        scale,
        region_scales: model.regions.iter().map(|r| r.name.clone()).zip(region_scales).collect(),
    };
    Carried { offsets, scales, report }
}
