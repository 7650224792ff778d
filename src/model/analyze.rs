//! The `analyze` report: what the model explains, how orthogonal it is, what it filled in, and
//! whether propagation helps on held-out frames.

use serde::Serialize;

use super::{held_out_check, holdout_split, Model, PropagationCheck, Subspace, CHECK_FRAMES};
use crate::error::{Error, Result};
use crate::layout::Layout;
use crate::mocap::{stabilize, Take, Takes, Units};

/// One region's or node's PCA, as reported.
#[derive(Debug, Clone, Serialize)]
pub struct SpaceReport {
    /// Name.
    pub name: String,
    /// Markers it covers.
    pub markers: usize,
    /// Frames its covariance came from.
    pub frames: usize,
    /// Components kept.
    pub components: usize,
    /// Cumulative fraction of variance explained by 1, 2, ... components (up to the kept count).
    pub explained: Vec<f64>,
    /// Standard deviation of each kept component (take units).
    pub sigmas: Vec<f64>,
    /// RMSE (3D, per marker) that the dropped eigenvalues predict on complete frames.
    pub predicted_rmse: f64,
    /// RMSE of the reconstruction against the take's valid samples (regions only).
    pub rmse: Option<f64>,
    /// Share of the covariance's variance in negative eigenvalues, set to zero (nodes only: their
    /// covariance is assembled from pairwise-complete blocks, see [`super::Holdout::clamped`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clamped: Option<f64>,
}

impl SpaceReport {
    fn new(s: &Subspace, rmse: Option<f64>, clamped: Option<f64>) -> SpaceReport {
        let k = s.components();
        SpaceReport {
            name: s.name.clone(),
            markers: s.dims() / 3,
            frames: s.frames,
            components: k,
            explained: (1..=k).map(|j| s.explained(j)).collect(),
            sigmas: s.sigmas.clone(),
            predicted_rmse: (s.eigenvalues[k..].iter().sum::<f64>() / (s.dims() / 3).max(1) as f64).sqrt(),
            rmse,
            clamped,
        }
    }
}

/// Head-motion removal, as reported.
#[derive(Debug, Clone, Serialize)]
pub struct StabilizationReport {
    /// Stabilization markers used.
    pub markers: Vec<String>,
    /// RMS distance of the head markers from rigid (take units).
    pub rms_residual: f64,
    /// Frames whose head transform was interpolated.
    pub interpolated_frames: usize,
}

/// One take of a session, as `analyze` reports it: how well the session's model fits it.
#[derive(Debug, Clone, Serialize)]
pub struct TakeFit {
    /// The take's name.
    pub name: String,
    /// Its frames.
    pub frames: usize,
    /// Its frame rate (Hz).
    pub rate: f64,
    /// Per region (in the model's order), the RMSE of the reconstruction against this take: a
    /// take the session's model fits badly shows here.
    pub region_rmse: Vec<f64>,
    /// How rigid its head markers were onto the session's head reference (take units).
    pub head_rms_residual: f64,
}

/// Everything `orthoblend analyze` reports.
#[derive(Debug, Clone, Serialize)]
pub struct Analysis {
    /// Frames of the take.
    pub frames: usize,
    /// Frame rate (Hz).
    pub rate: f64,
    /// Units of every length.
    pub units: Units,
    /// Head-motion removal.
    pub stabilization: StabilizationReport,
    /// Leaf regions.
    pub regions: Vec<SpaceReport>,
    /// Hierarchy nodes.
    pub nodes: Vec<SpaceReport>,
    /// Number of blendshapes.
    pub blendshapes: usize,
    /// Largest `|B^T B - I|` over all blendshape directions.
    pub orthogonality_error: f64,
    /// Marker samples that were gaps and that the model fills.
    pub filled_samples: usize,
    /// Region-frames fitted to some of their markers.
    pub partial_fits: usize,
    /// Region-frames interpolated in time (no valid marker).
    pub interpolated_region_frames: usize,
    /// Propagation on held-out frames: of one take, its last fifth; of a session, its last take
    /// against the model of the others.
    pub propagation: PropagationCheck,
    /// For a session of more than one take, each take's fit (the figures above are then over
    /// all of them).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub takes: Vec<TakeFit>,
}

/// Stabilizes `take` (in place: it is consumed) with the layout's stabilization markers, fits
/// the model on all frames, and reports; the propagation check trains on the first 80% of the
/// frames, from the same covariance pass.
pub fn analyze(mut take: Take, layout: &Layout) -> Result<(Model, Analysis)> {
    if let Some(u) = layout.mocap_units {
        take.relabel_units(u);
    }
    let resolved = layout.resolve(&take)?;
    let motion = stabilize::stabilize(&mut take, &resolved.stabilize)?;
    let split = holdout_split(take.frames, 0.8)?;
    let super::Holdout { all: mut model, first: trained, clamped } = Model::fit_with_holdout(&take, layout, split)?;
    model.stabilization = Some((&motion).into());
    let projection = model.project(&take)?;
    let rmse = projection.region_rmse();
    let propagation = held_out_check(&trained, &take, split, CHECK_FRAMES)?;
    let analysis = Analysis {
        frames: take.frames,
        rate: take.rate,
        units: take.units,
        stabilization: StabilizationReport {
            markers: motion.labels.clone(),
            rms_residual: motion.rms_residual,
            interpolated_frames: motion.interpolated_frames(),
        },
        regions: model.regions.iter().zip(&rmse).map(|(r, &e)| SpaceReport::new(r, Some(e), None)).collect(),
        nodes: model.nodes.iter().zip(&clamped).map(|(n, &c)| SpaceReport::new(&n.space, None, Some(c))).collect(),
        blendshapes: model.blendshape_names().len(),
        orthogonality_error: model.orthogonality_error(),
        filled_samples: projection.filled_samples,
        partial_fits: projection.partial_fits,
        interpolated_region_frames: projection.interpolated,
        propagation,
        takes: Vec::new(),
    };
    Ok((model, analysis))
}

/// [`analyze`] over the takes of a session: one model over all of them (as `build` fits it),
/// each take's own fit, and propagation tested on the last take against the model of the others,
/// as a new take of the same actor would meet it. One take is [`analyze`]d alone.
pub fn analyze_takes(mut takes: Takes, layout: &Layout) -> Result<(Model, Analysis)> {
    let count = takes.names().len();
    if count == 1 {
        return analyze(takes.read(0, None, None)?, layout);
    }
    let mut session = super::session::fit(&mut takes, layout, true)?;
    let trained = session.trained.take().ok_or_else(|| Error::Invalid("no take to hold out".into()))?;
    let names = takes.names().to_vec();
    let mut fits: Vec<Option<TakeFit>> = vec![None; count];
    let (mut filled, mut partial, mut interpolated, mut propagation) = (0, 0, 0, None);
    session.revisit(&mut takes, layout, |session, at, take| {
        let projection = session.model.project(take)?;
        (filled, partial, interpolated) = (
            filled + projection.filled_samples,
            partial + projection.partial_fits,
            interpolated + projection.interpolated,
        );
        if at + 1 == count {
            propagation = Some(held_out_check(&trained, take, 0, CHECK_FRAMES)?);
        }
        fits[at] = Some(TakeFit {
            name: names[at].clone(),
            frames: take.frames,
            rate: take.rate,
            region_rmse: projection.region_rmse(),
            head_rms_residual: session.motions[at].rms_residual,
        });
        Ok(())
    })?;
    let fits: Vec<TakeFit> = fits.into_iter().flatten().collect();
    let mut propagation = propagation.ok_or_else(|| Error::Invalid("the last take was not revisited".into()))?;
    propagation.train_frames = session.frames[..count - 1].iter().sum();
    let model = session.model;
    let pooled = |of: &dyn Fn(&TakeFit) -> f64| super::session::pooled_rms(fits.iter().map(|t| (of(t), t.frames)));
    let first = &session.motions[0];
    let analysis = Analysis {
        frames: session.frames.iter().sum(),
        rate: model.rate,
        units: model.units,
        stabilization: StabilizationReport {
            markers: first.labels.clone(),
            rms_residual: pooled(&|t| t.head_rms_residual),
            interpolated_frames: session.motions.iter().map(|m| m.interpolated_frames()).sum(),
        },
        regions: (model.regions.iter().enumerate())
            .map(|(i, r)| SpaceReport::new(r, Some(pooled(&|t| t.region_rmse[i])), None))
            .collect(),
        nodes: (model.nodes.iter().zip(&session.clamped))
            .map(|(n, &c)| SpaceReport::new(&n.space, None, Some(c)))
            .collect(),
        blendshapes: model.blendshape_names().len(),
        orthogonality_error: model.orthogonality_error(),
        filled_samples: filled,
        partial_fits: partial,
        interpolated_region_frames: interpolated,
        propagation,
        takes: fits,
    };
    Ok((model, analysis))
}

/// How well a model fitted before (an asset's) fits new takes of its actor, as
/// `analyze --model` reports it.
#[derive(Debug, Clone, Serialize)]
pub struct ModelFit {
    /// Units of every length.
    pub units: Units,
    /// The model's regions, in its order (the order of every per-region list).
    pub regions: Vec<String>,
    /// Frames the model was fitted on.
    pub model_frames: usize,
    /// The model's own shrinkage ([`Model::shrinkage`]).
    pub shrinkage: f64,
    /// Per new take, its fit.
    pub takes: Vec<NewTakeFit>,
}

/// One new take against a model fitted before.
#[derive(Debug, Clone, Serialize)]
pub struct NewTakeFit {
    /// Its fit: the RMSE of its reconstruction per region, and its head rigidity onto the
    /// model's head reference.
    #[serde(flatten)]
    pub fit: TakeFit,
    /// Per region, the RMSE of a model of this take alone with as many components: the least
    /// the region could cost it, so `region_rmse / own_rmse` is what sharing the model costs.
    pub own_rmse: Vec<f64>,
    /// Propagation on this take with the model.
    pub propagation: PropagationCheck,
}

/// Every take of `takes` against `model`, one take at a time: each stabilized onto the model's
/// head reference, projected onto its blendshapes, and compared with a model of its own.
pub fn fit_new_takes(model: &Model, takes: &mut Takes) -> Result<ModelFit> {
    let names = takes.names().to_vec();
    let model_frames = model.regions.iter().map(|r| r.frames).max().unwrap_or(0);
    let mut fits = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let (take, motion) = super::session::onto(model, takes, i)?;
        let check = || -> Result<NewTakeFit> {
            let own = Model::fit(&take, &model.layout, None)?;
            let mut propagation = held_out_check(model, &take, 0, CHECK_FRAMES)?;
            propagation.train_frames = model_frames;
            let fit = TakeFit {
                name: name.clone(),
                frames: take.frames,
                rate: take.rate,
                region_rmse: model.project(&take)?.region_rmse(),
                head_rms_residual: motion.rms_residual,
            };
            Ok(NewTakeFit { fit, own_rmse: own.project(&take)?.region_rmse(), propagation })
        };
        fits.push(check().map_err(|e| takes.naming(i, e))?);
    }
    let regions = model.regions.iter().map(|r| r.name.clone()).collect();
    Ok(ModelFit { units: model.units, regions, model_frames, shrinkage: model.shrinkage, takes: fits })
}
