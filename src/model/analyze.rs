//! The `analyze` report: what the model explains, how orthogonal it is, what it filled in, and
//! whether propagation helps on held-out frames.

use serde::Serialize;

use super::{held_out_check, holdout_split, Model, PropagationCheck, Subspace};
use crate::error::Result;
use crate::layout::Layout;
use crate::mocap::{stabilize, Take, Units};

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
    /// Propagation on held-out frames.
    pub propagation: PropagationCheck,
}

/// Held-out frames the propagation check tests at most (evenly spread).
const CHECK_FRAMES: usize = 240;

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
    };
    Ok((model, analysis))
}
