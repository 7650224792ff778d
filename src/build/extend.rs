//! New takes of the same actor against an existing asset: each take stabilized onto the asset
//! model's head reference and projected onto its blendshapes, as clips for the asset's own face
//! and targets. Nothing of the face is made again, so the asset's mesh and targets stay as they
//! are and every clip means the same blendshapes.

use serde::Serialize;

use super::{animation, project_take, BuildOptions, ClipReport};
use crate::asset::{AssetModel, Clip, UnitRange};
use crate::error::{Error, Result};
use crate::mocap::Takes;

/// The new takes' clips, weights in sigmas in the model's blendshape order, with what the
/// projection found.
#[derive(Debug, Clone)]
pub struct Extended {
    /// One clip per take, in order, with its head motion in the mesh frame unless removed.
    pub clips: Vec<Clip>,
    /// What `build --model` reports.
    pub report: ExtendReport,
}

/// What `build --model` reports of the takes it added.
#[derive(Debug, Clone, Serialize)]
pub struct ExtendReport {
    /// Per take, its clip (fit per region, smoothing, keys, head rigidity).
    pub clips: Vec<ClipReport>,
    /// Per region, how well the model fits the takes it was fitted to (RMSE, capture units):
    /// what each clip's `region_rmse` is measured against.
    pub model_rmse: Vec<f64>,
    /// Per take, its worst region's RMSE over the model's own there: about 1 for a take like
    /// the session's, clearly more for one that asks for blendshapes the model lacks.
    pub fit_ratio: Vec<(String, f64)>,
    /// Per take, the blendshapes whose weights leave the asset's unit range, with the largest
    /// weight reached (sigmas) and the range (sigmas): stored there, they fall outside [0, 1].
    pub beyond_range: Vec<Vec<(String, f64, f64)>>,
    /// Warnings.
    pub warnings: Vec<String>,
}

/// Projects every take of `takes` onto the model `asset` carries, one take at a time: the clips
/// to add to that asset. A rig asset is refused: its weights are a rig solve, not a projection.
pub fn extend(asset: &AssetModel, takes: &mut Takes, opts: &BuildOptions) -> Result<Extended> {
    if asset.rig.is_some() {
        return Err(Error::Invalid("the asset drives a rig: build new takes on a rig with --rig, not --model".into()));
    }
    let model = &asset.model;
    let k = asset.meters_per_mesh_unit as f32;
    let names = takes.names().to_vec();
    let (mut clips, mut reports, mut beyond) = (Vec::new(), Vec::new(), Vec::new());
    for (i, name) in names.iter().enumerate() {
        let (take, motion) = crate::model::session::onto(model, takes, i)?;
        let (mut clip, report) = project_take(&take, name, model, &motion, opts).map_err(|e| takes.naming(i, e))?;
        if !opts.remove_head_motion {
            clip.head = Some(animation::head_track(&motion, &asset.similarity, k, take.frames));
        }
        beyond.push(beyond_range(asset, &clip));
        clips.push(clip);
        reports.push(report);
    }
    let model_rmse: Vec<f64> = model.regions.iter().map(|r| r.own_rmse()).collect();
    let fit_ratio = fit_ratios(model, &model_rmse, &reports);
    let mut warnings = fit_warnings(&names, &fit_ratio);
    warnings.extend(range_warnings(&names, &beyond));
    let report = ExtendReport { clips: reports, model_rmse, fit_ratio, beyond_range: beyond, warnings };
    Ok(Extended { clips, report })
}

/// A region's fit worse than its own by more than this factor is called clearly worse.
const WORSE: f64 = 1.5;

/// Per take, its worst region (by the ratio of its RMSE to the model's own) and that ratio.
fn fit_ratios(model: &crate::model::Model, own: &[f64], reports: &[ClipReport]) -> Vec<(String, f64)> {
    reports
        .iter()
        .map(|r| {
            let ratios = r.region_rmse.iter().zip(own).map(|(e, o)| if *o > 0.0 { e / o } else { f64::INFINITY });
            let worst = ratios.enumerate().max_by(|a, b| a.1.total_cmp(&b.1));
            worst.map_or((String::new(), 1.0), |(i, x)| (model.regions[i].name.clone(), x))
        })
        .collect()
}

/// A warning per take the model fits clearly worse than its own takes, with the way out.
fn fit_warnings(names: &[String], ratios: &[(String, f64)]) -> Vec<String> {
    ratios
        .iter()
        .zip(names)
        .filter(|((_, x), _)| *x > WORSE)
        .map(|((region, x), name)| {
            format!(
                "take '{name}': the model fits region {region} {x:.1}x worse than the takes it was built from: the take asks \
                 for motion the model's blendshapes lack; rebuild the session with this take among the others \
                 (orthoblend build --mocap with every take) to give it blendshapes of its own"
            )
        })
        .collect()
}

/// The blendshapes of `clip` (sigmas) that pass the asset's unit range, with their largest
/// magnitude and the range; none for a sigma-range asset.
fn beyond_range(asset: &AssetModel, clip: &Clip) -> Vec<(String, f64, f64)> {
    let Some(ranges) = &asset.unit_ranges else { return Vec::new() };
    let names = clip.weights.names.iter();
    let over = names.zip(clip.peak_weights()).zip(ranges).filter(|((_, p), &r)| UnitRange(r).encode(*p) > 1.0 + 1e-6);
    over.map(|((name, p), &r)| (name.clone(), p, r)).collect()
}

/// A warning per take whose weights leave the unit range: the targets are kept, so those
/// weights are stored outside [0, 1], which Blender's sliders and 8-bit weights clamp.
fn range_warnings(names: &[String], beyond: &[Vec<(String, f64, f64)>]) -> Vec<String> {
    let each = names.iter().zip(beyond).filter(|(_, b)| !b.is_empty());
    each.map(|(name, b)| {
        let worst = b.iter().max_by(|x, y| (x.1 / x.2).total_cmp(&(y.1 / y.2)));
        let worst = worst.map(|(n, p, r)| format!("{n} reaches {p:.2} sigma, its range {r:.2}")).unwrap_or_default();
        format!(
            "take '{name}' moves {} blendshapes beyond the asset's unit range ({worst}): their weights are stored \
             outside [0, 1], which Blender's sliders and 8-bit weights clamp; build all the takes together to widen \
             the range",
            b.len()
        )
    })
    .collect()
}
