//! The capture on the user's own rig: the markers bound to the rig's face, each frame's marker
//! displacement solved for the rig's weights within their range ([`crate::rig`]), the curves
//! smoothed and reduced to keys on request, and the head motion carried into the rig's frame.
//!
//! The displacement is measured from where the markers sit with every weight at 0: the rig's
//! face at the bound vertices when the rig is the actor's face (a neutral, when named, then
//! only helps fit the similarity), the actor's neutral carried by the similarity on another
//! face, and without a neutral the take's mean, with a warning.

use rayon::prelude::*;
use serde::Serialize;

use super::{animation, binding, neutral, transfer, NeutralReport, ACTOR_RESIDUAL_MM};
use crate::asset::{AssetModel, RigClip, RigModel};
use crate::error::{Error, Location, Result};
use crate::layout::{Layout, Neutral, TransferScale};
use crate::mesh;
use crate::mocap::{stabilize, Take, Units};
use crate::model::Model;
use crate::rig::RigFace;

mod denoise;
mod keys;
mod rest;
mod shapes;

pub use denoise::RigSmoothing;
pub use keys::RigTolerance;
pub use shapes::HeldShape;

/// `build --rig` settings.
#[derive(Debug, Clone, Default)]
pub struct RigOptions {
    /// The clip's name (the take's).
    pub name: String,
    /// Smooth the solved curves within their noise (and within their bounds).
    pub smooth: bool,
    /// Reduce the curves to Catmull-Rom keys within this tolerance (and within their bounds at
    /// every time); `None` writes a key per frame.
    pub keys: Option<RigTolerance>,
    /// Where the actor holds a neutral face (overrides the layout's `[neutral]`).
    pub neutral: Option<Neutral>,
    /// Leave head motion out.
    pub remove_head_motion: bool,
    /// Distance (m) above which a marker's distance from the rig's surface is warned about.
    pub warn_distance: Option<f64>,
    /// A model fitted before (an asset's), instead of one fitted to the take: the take is
    /// stabilized onto its head reference and its markers measured from its mean, so that the
    /// rig's clips of one actor share one head frame and one rest.
    pub model: Option<Model>,
}

/// The clip for the rig and what the build did.
#[derive(Debug, Clone)]
pub struct RigBuilt {
    /// What the glTF layer adds to the rig.
    pub clip: RigClip,
    /// What the build did.
    pub report: RigReport,
}

/// The model the take is measured with and its head motion, removed from `take`: `saved`, onto
/// whose head reference the take is stabilized (in its units), or one fitted to the take.
fn model_of(take: &mut Take, layout: &Layout, saved: Option<&Model>) -> Result<(Model, stabilize::HeadMotion)> {
    if let Some(m) = saved {
        take.convert_units(m.units);
        let motion = crate::model::session::stabilize_onto(m, take)?;
        return Ok((m.clone(), motion));
    }
    let resolved = layout.resolve(take)?;
    let motion = stabilize::stabilize(take, &resolved.stabilize)?;
    let mut model = Model::fit(take, layout, None)?;
    model.stabilization = Some((&motion).into());
    Ok((model, motion))
}

/// Where the markers' displacements are measured from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Origin {
    /// The rig's rest face at the bound vertices: the rig is the actor's face.
    Rig,
    /// The actor's neutral, carried onto the rig by the similarity.
    Neutral,
    /// The take's mean marker shape (another face, and no neutral given).
    Mean,
}

/// How far the solved weights leave the markers from the capture, per frame (the capture's mm,
/// RMS over the frame's markers).
#[derive(Debug, Clone, Serialize)]
pub struct Residual {
    /// Mean over the frames.
    pub mean_mm: f64,
    /// 95th percentile.
    pub p95_mm: f64,
    /// The worst frame's.
    pub max_mm: f64,
    /// The worst frames: (frame, time in s, mm), worst first.
    pub worst: Vec<(usize, f64, f64)>,
}

/// What `build --rig` reports.
#[derive(Debug, Clone, Serialize)]
pub struct RigReport {
    /// Markers and where they sit on the rig's face.
    pub markers: Vec<mesh::BoundMarker>,
    /// What the capture-to-rig similarity was fitted to, and its residual (m).
    pub binding: mesh::BindFit,
    /// RMS distance of the bound markers from their vertices once the fitted shape's expression
    /// is taken out (the capture's mm): how far the rig's face is from the actor's.
    pub shape_residual_mm: f64,
    /// Whether the rig was taken for the actor's own face ([`ACTOR_RESIDUAL_MM`]).
    pub actor_rig: bool,
    /// On the actor's rig, the expression the fitted shape (the neutral, or the take's mean)
    /// carries: the shapes above 0.01, largest first. A real actor's neutral is never quite
    /// neutral; this leftover is kept out of the similarity and so out of the weights. Empty on
    /// another face, whose differences from the actor's no expression stands for.
    pub fitted_expression: Vec<(String, f64)>,
    /// Where the displacements are measured from.
    pub origin: Origin,
    /// The neutral used, when one was given.
    pub neutral: Option<NeutralReport>,
    /// Scale of the capture-to-rig similarity (units and the fit together).
    pub scale: f64,
    /// Where the capture's x, y and z axes point in the rig's frame.
    pub axes: [String; 3],
    /// Frames.
    pub frames: usize,
    /// The rig's shapes.
    pub shapes: usize,
    /// The shapes solved for.
    pub solved: Vec<String>,
    /// The shapes held, with their value and why.
    pub held: Vec<HeldShape>,
    /// The solve's ridge, visibility threshold and sparsity, as the layout gave them or their
    /// defaults (the capture's mm).
    pub terms: crate::layout::RigTerms,
    /// Per shape, the farthest it moves a marker at weight 1 beyond what the larger shapes can
    /// do (the capture's mm): below `[rig] observable_mm` the markers cannot see it.
    pub visibility: Vec<(String, f64)>,
    /// Condition number of the solved shapes at the markers (the ratio of the largest to the
    /// smallest singular value of `B`): how well the markers tell the shapes apart.
    pub condition: f64,
    /// The marker residual of the final weights.
    pub residual: Residual,
    /// Subsystem solves per frame, on average.
    pub iterations_per_frame: f64,
    /// Frames where the solver's iteration limit stopped it (their weights are within bounds).
    pub unconverged: usize,
    /// Frames solved again because an exclusive pair came out active together.
    pub exclusive_frames: usize,
    /// Frames where no face marker was seen (the tracker lost the face, every marker
    /// occluded): their weights run straight between the frames around them, held at the ends,
    /// rather than falling to the rig's rest.
    pub empty_frames: usize,
    /// With `--smooth`: the markers' noise, what was left of it, and how far smoothing moved
    /// the fitted markers.
    pub smoothing: Option<RigSmoothing>,
    /// With key reduction: the keys kept and the worst marker error they leave (the capture's
    /// mm).
    pub keys: Option<super::KeyReport>,
    /// Seconds the solve took.
    pub solve_seconds: f64,
    /// Head-motion rigidity residual (mocap units).
    pub head_rms_residual: f64,
    /// Warnings.
    pub warnings: Vec<String>,
}

/// Builds the clip of `take` on `rig`. Takes the take by value: head motion is removed in place.
pub fn build_rig(mut take: Take, rig: &RigFace, layout: &Layout, opts: &RigOptions) -> Result<RigBuilt> {
    let merged = opts.model.as_ref().map(|m| super::model_layout(m, layout)).transpose()?;
    let layout = merged.as_ref().unwrap_or(layout);
    if let Some(u) = layout.mocap_units {
        take.relabel_units(u);
    }
    let mut warnings: Vec<String> = mesh_units_warning(layout).into_iter().collect();
    check_names(layout, rig)?;
    let (model, motion) = model_of(&mut take, layout, opts.model.as_ref())?;
    let mean: Vec<[f64; 3]> = model.mean().chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let neutral = match opts.neutral.or(layout.transfer.neutral) {
        Some(n) => Some(neutral::neutral_shape(&take, &model, &model.project(&take)?.weights, n)?),
        None => None,
    };
    let shape = neutral.as_ref().map_or(&mean, |n| &n.0);
    let context = binding::Context { mesh_units: Units::Meters, warn_distance: opts.warn_distance };
    let mut binding =
        binding::bind_markers(&model, &motion, &rig.mesh, layout, (shape, neutral.is_some()), context, &mut warnings)?;
    let vertices: Vec<usize> = binding.markers.iter().map(|b| b.vertex as usize).collect();
    let rest::Decided { actor, shape_mm, expression } = rest::decide(shape, &mut binding, rig, layout, take.units)?;
    let s = binding.similarity;
    // The similarity's scale is the rig's metres per unit of the capture.
    let rig_mm = s.scale / take.units.meters();
    let Carried { origin, from, scales } =
        carry(&model, &binding, rig, layout, (shape, neutral.is_some()), (actor, shape_mm), &mut warnings);
    let shapes = shapes::Shapes::new(rig, &vertices, &layout.rig, rig_mm)?;
    let started = std::time::Instant::now();
    let (mut d, valid) = displacements(&take, &model, &s, (&from, &scales), 1000.0 / rig_mm)?;
    let (basis, held) = shapes.basis();
    shapes.remove_held(&mut d, &held);
    let denoise::Solve { mut solved, empty_frames, smoothing } =
        denoise::solve(&basis, &d, &valid, take.frames, opts.smooth)?;
    drop(d);
    let mut report_held = shapes.held_report(&held);
    let residual = std::mem::take(&mut solved.residual);
    let weights = shapes.full_weights(&solved.weights, &held, take.frames);
    let solve_seconds = started.elapsed().as_secs_f64();
    let reduced = opts.keys.map(|t| keys::reduce(&shapes.at_markers(), &weights, take.rate, t)).transpose()?;
    let (curve, keys) = reduced.unzip();
    report_held.sort_by(|a, b| a.name.cmp(&b.name));
    let head = (!opts.remove_head_motion).then(|| animation::head_track(&motion, &s, 1.0, take.frames));
    let rig_model = RigModel {
        names: rig.names.clone(),
        bounds: shapes.bounds.clone(),
        held: held.iter().map(|&(j, v)| (rig.names[j].clone(), v)).collect(),
        origin: from.iter().flatten().copied().collect(),
        basis: shapes.basis_metres(&scales),
    };
    let report = RigReport {
        markers: binding.markers.clone(),
        binding: binding.fit.clone(),
        shape_residual_mm: shape_mm,
        actor_rig: actor,
        fitted_expression: expression,
        origin,
        neutral: neutral.map(|n| n.1),
        scale: s.scale,
        axes: animation::axes(&s),
        frames: take.frames,
        shapes: rig.names.len(),
        solved: basis.names.clone(),
        held: report_held,
        terms: layout.rig.terms(),
        visibility: shapes.visibility(),
        condition: shapes::condition(&basis),
        residual: residual_stats(&residual, take.rate),
        iterations_per_frame: solved.iterations as f64 / take.frames.max(1) as f64,
        unconverged: solved.unconverged,
        empty_frames,
        exclusive_frames: solved.exclusive_frames,
        smoothing,
        keys,
        solve_seconds,
        head_rms_residual: motion.rms_residual,
        warnings,
    };
    let model_rate = model.rate;
    let clip_info = crate::asset::ClipInfo { name: opts.name.clone(), frames: take.frames, rate: take.rate };
    let clip = RigClip {
        name: opts.name.clone(),
        rate: take.rate,
        shapes: rig.names.len(),
        weights: weights.iter().map(|&w| w as f32).collect(),
        curve,
        head,
        model: AssetModel {
            version: crate::asset::MODEL_VERSION,
            model,
            similarity: s,
            mesh_units: Units::Meters,
            meters_per_mesh_unit: 1.0,
            unit_ranges: None,
            frames: Some(take.frames),
            // A take at another rate than a saved model's says its own.
            clips: if take.rate == model_rate { Vec::new() } else { vec![clip_info] },
            rig: Some(rig_model),
        },
    };
    Ok(RigBuilt { clip, report })
}

/// What the layout's `mesh_units` means for a glTF rig: nothing, since glTF is in metres.
fn mesh_units_warning(layout: &Layout) -> Option<String> {
    let u = layout.mesh_units.filter(|&u| u != Units::Meters)?;
    Some(format!(
        "the layout's mesh_units = \"{u}\" is for OBJ meshes; a glTF rig is in metres, as glTF is, and was read so"
    ))
}

/// Where the displacements start and how they are scaled onto the rig.
struct Carried {
    origin: Origin,
    /// Per marker (model order), where it sits with every weight at 0 (rig frame, m).
    from: Vec<[f64; 3]>,
    /// Per marker, its transfer factor on top of the similarity's scale.
    scales: Vec<f64>,
}

/// Decides the origin from whether the rig is the actor's face (`shape_mm`, the shape's residual
/// once its expression is fitted, in the capture's mm, for the warning) and the neutral (`shape`
/// is the neutral marker shape when `neutral`, else the mean), and each marker's transfer factor.
fn carry(
    model: &Model,
    binding: &mesh::Binding,
    rig: &RigFace,
    layout: &Layout,
    (shape, neutral): (&[[f64; 3]], bool),
    (actor, shape_mm): (bool, f64),
    warnings: &mut Vec<String>,
) -> Carried {
    // The rig's own rest face is exact where a neutral frame carries the capture's noise: on
    // the actor's rig the neutral only helps fit the similarity.
    let origin = match (neutral, actor) {
        (_, true) => Origin::Rig,
        (true, false) => Origin::Neutral,
        (false, false) => Origin::Mean,
    };
    if origin == Origin::Mean {
        warnings.push(format!(
            "the rig is not the actor's face: the markers fitted to it sit {shape_mm:.1} mm RMS from their vertices \
             (more than {ACTOR_RESIDUAL_MM} mm), so the take's mean face is taken for the rig's rest pose; name a \
             frame where the actor holds a neutral face (--neutral SECONDS, or [neutral] in the layout)"
        ));
    }
    let scales = match layout.transfer.scale {
        TransferScale::Similarity => vec![1.0; model.markers.len()],
        TransferScale::Region => {
            transfer::marker_scales(model, &transfer::region_scales(model, binding, shape, &rig.mesh))
        }
    };
    let s = binding.similarity;
    let from: Vec<[f64; 3]> = match origin {
        Origin::Rig => binding
            .markers
            .iter()
            .map(|b| {
                let p = rig.mesh.position(b.vertex as usize);
                [0, 1, 2].map(|a| p[a] as f64 + b.lift[a])
            })
            .collect(),
        Origin::Neutral | Origin::Mean => shape.iter().map(|p| s.point(*p)).collect(),
    };
    Carried { origin, from, scales }
}

/// Refuses a `[rig]` entry that names a shape the rig does not have.
fn check_names(layout: &Layout, rig: &RigFace) -> Result<()> {
    match layout.rig.unknown(&rig.names).next() {
        Some((name, line)) => Err(Error::Layout {
            path: layout.lines.path.clone(),
            at: Location::Line(line),
            message: format!(
                "rig: the rig has no shape '{name}' (its {} shapes are {})",
                rig.names.len(),
                mesh::bind::list_labels(&rig.names)
            ),
        }),
        None => Ok(()),
    }
}

/// Marker displacements (the capture's mm, rig frame) per frame from `from` (rig frame, m), each
/// scaled by its marker's transfer factor, `frames x markers x 3`, with which markers each frame
/// has.
type Displacements = (Vec<f32>, Vec<bool>);

fn displacements(
    take: &Take,
    model: &Model,
    s: &mesh::Similarity,
    (from, scales): (&[[f64; 3]], &[f64]),
    to_mm: f64,
) -> Result<Displacements> {
    let idx = model.marker_indices(take)?;
    let (m, count) = (idx.len(), take.markers());
    let mut d = vec![0f32; take.frames * m * 3];
    let mut valid = vec![false; take.frames * m];
    d.par_chunks_mut(m * 3).zip(valid.par_chunks_mut(m)).enumerate().for_each(|(f, (d, valid))| {
        for (k, &i) in idx.iter().enumerate() {
            if !take.valid[f * count + i] {
                continue;
            }
            let p = &take.positions[(f * count + i) * 3..(f * count + i) * 3 + 3];
            let q = s.point([p[0] as f64, p[1] as f64, p[2] as f64]);
            for a in 0..3 {
                d[k * 3 + a] = ((q[a] - from[k][a]) * scales[k] * to_mm) as f32;
            }
            valid[k] = true;
        }
    });
    Ok((d, valid))
}

/// Mean, 95th percentile and worst of per-frame residuals (frames with no marker left out).
fn residual_stats(residual: &[f64], rate: f64) -> Residual {
    let mut frames: Vec<(usize, f64)> = residual.iter().copied().enumerate().filter(|(_, r)| r.is_finite()).collect();
    let mean = frames.iter().map(|f| f.1).sum::<f64>() / frames.len().max(1) as f64;
    frames.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let p95 = frames.get(frames.len() / 20).map_or(0.0, |f| f.1);
    Residual {
        mean_mm: mean,
        p95_mm: p95,
        max_mm: frames.first().map_or(0.0, |f| f.1),
        worst: frames.iter().take(5).map(|&(f, r)| (f, f as f64 / rate, r)).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn residual_statistics_skip_empty_frames_and_rank_the_worst() {
        let mut r: Vec<f64> = (0..100).map(|i| i as f64 / 100.0).collect();
        r[10] = f64::NAN;
        let s = residual_stats(&r, 10.0);
        assert!((s.max_mm - 0.99).abs() < 1e-12 && s.worst[0].0 == 99 && (s.worst[0].1 - 9.9).abs() < 1e-12);
        assert!((s.p95_mm - 0.95).abs() < 1e-12, "{}", s.p95_mm);
        let mean = (r.iter().filter(|x| x.is_finite()).sum::<f64>()) / 99.0;
        assert!((s.mean_mm - mean).abs() < 1e-12);
    }
}
