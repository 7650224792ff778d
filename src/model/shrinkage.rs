//! The conditional estimator's shrinkage, chosen on held-out frames: a model fitted on the first
//! part of a capture predicts the rest, and the shrinkage whose propagation comes nearest to the
//! truth there is the one a build stores with the model. A long capture's correlations hold on
//! new frames and want little shrinkage; a short one's are partly noise and want more.

use rayon::prelude::*;
use serde::Serialize;

use super::{Estimate, Estimator, Model, Weights};
use crate::error::{Error, Result};
use crate::mocap::Take;

/// The shrinkages tried on held-out frames.
pub const SHRINKAGES: [f64; 9] = [0.0, 0.01, 0.03, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9];

/// Held-out frames tested at most, evenly spread.
pub const CHECK_FRAMES: usize = 240;

/// Checks a shrinkage given by a user: a number from 0 to 1.
pub fn checked_shrinkage(shrinkage: f64) -> Result<f64> {
    if (0.0..=1.0).contains(&shrinkage) {
        Ok(shrinkage)
    } else {
        Err(Error::Invalid(format!("a shrinkage is from 0 to 1, not {shrinkage}")))
    }
}

/// The conditional estimator on held-out frames at each of [`SHRINKAGES`], and the best.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShrinkageChoice {
    /// The shrinkages tried.
    pub tried: Vec<f64>,
    /// Per shrinkage, the mean over the regions of the other regions' marker RMSE when one
    /// region takes its true weights and the edit propagates (capture units).
    pub rmse: Vec<f64>,
    /// The shrinkage with the lowest of them (the smaller on a tie).
    pub best: f64,
    /// Held-out frames tested.
    pub test_frames: usize,
}

impl ShrinkageChoice {
    /// The choice from the RMSE at each of [`SHRINKAGES`].
    pub(super) fn of(rmse: Vec<f64>, test_frames: usize) -> ShrinkageChoice {
        let best = (0..rmse.len()).fold(0, |b, j| if rmse[j] < rmse[b] { j } else { b });
        ShrinkageChoice { tried: SHRINKAGES.to_vec(), best: SHRINKAGES[best], rmse, test_frames }
    }
}

/// The shrinkage of `model` (fitted on the frames of `take` before `split`) that propagates
/// best on at most [`CHECK_FRAMES`] frames after it.
pub fn choose(model: &Model, take: &Take, split: usize) -> Result<ShrinkageChoice> {
    let (take, truth) = held_out(model, take, split, CHECK_FRAMES)?;
    let ways = SHRINKAGES.map(|s| Estimate { estimator: Estimator::Conditional, shrinkage: Some(s) });
    let mut sum = vec![0.0; ways.len()];
    for rmse in by_region(model, &take, &truth, &ways)? {
        sum.iter_mut().zip(&rmse[1..]).for_each(|(s, r)| *s += r);
    }
    let n = model.regions.len().max(1) as f64;
    Ok(ShrinkageChoice::of(sum.iter().map(|s| s / n).collect(), take.frames))
}

/// At most `max_test_frames` evenly spread frames of `take` after `split`, and their weights.
pub(super) fn held_out(model: &Model, take: &Take, split: usize, max_test_frames: usize) -> Result<(Take, Weights)> {
    if split >= take.frames {
        return Err(Error::Invalid(format!("no held-out frames after frame {split} of {}", take.frames)));
    }
    let step = ((take.frames - split) / max_test_frames.max(1)).max(1);
    let test: Vec<usize> = (split..take.frames).step_by(step).collect();
    let take = take.select_frames(&test);
    let truth = model.project(&take)?.weights;
    Ok((take, truth))
}

/// [`region_check`] of every region, in the model's order. The regions run in parallel; each
/// one's figures are its own, so they are the same on any thread count.
pub(super) fn by_region(model: &Model, take: &Take, truth: &Weights, ways: &[Estimate]) -> Result<Vec<Vec<f64>>> {
    (0..model.regions.len()).into_par_iter().map(|i| region_check(model, take, truth, i, ways)).collect()
}

/// The RMSE of the markers outside region `i` over the frames of `take`, when region `i` takes
/// its `truth` weights and the others are left at the mean (first) or propagated each of `ways`.
pub(super) fn region_check(
    model: &Model,
    take: &Take,
    truth: &Weights,
    i: usize,
    ways: &[Estimate],
) -> Result<Vec<f64>> {
    let idx = model.marker_indices(take)?;
    let wo = model.weight_offsets();
    let zeros = vec![0.0; model.blendshape_names().len()];
    let free = vec![false; model.regions.len()];
    let mut sq = vec![0.0f64; ways.len() + 1];
    let mut count = 0usize;
    let mut factors = vec![super::propagate::Factors::default(); ways.len()];
    for f in 0..take.frames {
        let mut after = zeros.clone();
        for (a, &t) in after[wo[i]..wo[i + 1]].iter_mut().zip(&truth.frame(f)[wo[i]..wo[i + 1]]) {
            *a = t as f64;
        }
        let mut shapes = vec![model.shape(&after)];
        for (&how, factors) in ways.iter().zip(&mut factors) {
            shapes.push(model.shape(&model.propagate_with(&zeros, &after, &free, how, 0.0, factors)?));
        }
        for (mi, &k) in idx.iter().enumerate() {
            let region = model.offsets.partition_point(|&o| o <= mi * 3) - 1;
            if region == i || !take.is_valid(f, k) {
                continue;
            }
            let p = take.position(f, k);
            for (s, shape) in sq.iter_mut().zip(&shapes) {
                *s += (0..3).map(|a| (shape[mi * 3 + a] - p[a] as f64).powi(2)).sum::<f64>();
            }
            count += 1;
        }
    }
    Ok(sq.iter().map(|&s| if count > 0 { (s / count as f64).sqrt() } else { 0.0 }).collect())
}
