//! `--smooth` on a rig. A real face's weight curves carry its tracker's jitter, so their fourth
//! differences cannot tell the capture's noise from the face's own motion: measured there, the
//! noise is overestimated and real motion is smoothed away. The solve's residual can tell them
//! apart, since what no shape explains at the markers is the markers' noise (and the rig's
//! misfit, which changes slowly). So:
//!
//! 1. the frames are solved, and the markers' noise is measured in the residual;
//! 2. each marker coordinate is smoothed within that noise between its gaps, and the fraction
//!    of the noise left is worked out from the smoothers;
//! 3. the frames are solved again, with the sparsity threshold scaled by the square of that
//!    fraction (measured on the real and synthetic performances against the fraction itself:
//!    the square is closer to the truth on every real one), so that fewer shapes switch on for
//!    noise alone;
//! 4. each solved curve is smoothed within its noise level measured on the first solve
//!    ([`crate::model::smooth`]), and clamped back into its bounds. That level is the whole
//!    noise, not the part left: scaled by the fraction left, the curves came out closer on the
//!    real performances but with twice to three times the jitter and keys on smooth captures
//!    (docs/rig.md, "Smoothing").

use std::ops::Range;

use rayon::prelude::*;
use serde::Serialize;

use crate::error::Result;
use crate::model::smooth::{noise_level_known, smooth_at, smooth_runs};
use crate::rig::{RigBasis, Solved};

/// What `--smooth` measured and did on a rig.
#[derive(Debug, Clone, Serialize)]
pub struct RigSmoothing {
    /// The markers' noise per coordinate (the capture's mm), measured in the residual of the
    /// unsmoothed solve.
    pub marker_noise_mm: f64,
    /// The fraction of that noise left on the markers once their curves are smoothed.
    pub noise_left: f64,
    /// The sparsity threshold the smoothed markers were solved with (mm): the layout's scaled
    /// by the square of `noise_left`.
    pub sparsity_mm: f64,
    /// RMS over every marker and frame of the distance smoothing moved a fitted marker from
    /// the unsmoothed solve's (mm).
    pub moved_rms_mm: f64,
    /// The largest such distance (mm).
    pub moved_max_mm: f64,
}

/// The frames solved, with `--smooth` or without.
pub(super) struct Solve {
    /// Weights and residual (against the markers as captured).
    pub solved: Solved,
    /// Frames without a face marker, whose weights run straight between their neighbours.
    pub empty_frames: usize,
    /// With `--smooth`, what it did.
    pub smoothing: Option<RigSmoothing>,
}

/// Marker coordinates smoothed at a time: their curves are held in f64 while smoothed.
const BLOCK: usize = 16;

/// Solves every frame of `d` (as [`RigBasis::solve`] takes it); with `smooth`, measures the
/// markers' noise, smooths them, solves again and smooths the curves (see the module's doc).
pub(super) fn solve(basis: &RigBasis, d: &[f32], valid: &[bool], frames: usize, smooth: bool) -> Result<Solve> {
    let mut solved = basis.solve(d, valid, frames)?;
    let empty_frames = fill_empty(basis, &mut solved);
    if !smooth {
        return Ok(Solve { solved, empty_frames, smoothing: None });
    }
    let noise = marker_noise(basis, &solved.weights, d, valid);
    let known: Vec<bool> = solved.residual.iter().map(|r| r.is_finite()).collect();
    let levels = curve_noise(basis, &solved.weights, &known);
    let (mut again, left, sparsity) = if noise > 0.0 {
        let mut quiet = d.to_vec();
        let left = smooth_markers(&mut quiet, valid, basis.markers, noise);
        let quieter = RigBasis { sparsity: basis.sparsity * left * left, ..basis.clone() };
        let mut again = quieter.solve(&quiet, valid, frames)?;
        fill_empty(basis, &mut again);
        again.iterations += solved.iterations;
        (again, left, quieter.sparsity)
    } else {
        (solved.clone(), 1.0, basis.sparsity)
    };
    smooth_curves(basis, &mut again.weights, &levels);
    let [moved_rms_mm, moved_max_mm] = moved(basis, &solved.weights, &again.weights);
    again.residual = basis.residuals(&again.weights, d, valid);
    let smoothing =
        RigSmoothing { marker_noise_mm: noise, noise_left: left, sparsity_mm: sparsity, moved_rms_mm, moved_max_mm };
    Ok(Solve { solved: again, empty_frames, smoothing: Some(smoothing) })
}

/// Runs the weights of frames without a marker straight between the frames around them, not to
/// the rig's rest; returns how many there were.
fn fill_empty(basis: &RigBasis, solved: &mut Solved) -> usize {
    let residual = &solved.residual;
    crate::mocap::straight::fill(&mut solved.weights, basis.shapes(), |f| residual[f].is_finite())
}

/// The markers' noise per coordinate, from the residual `B w - d` of the solved frames: each
/// coordinate's level over its frames ([`noise_level_known`], from fourth differences, which
/// leave out the rig's slowly changing misfit), averaged in variance and scaled up by
/// `rows / (rows - shapes)` for the part of the noise the shapes took. 0 when too few frames
/// or markers tell.
fn marker_noise(basis: &RigBasis, weights: &[f64], d: &[f32], valid: &[bool]) -> f64 {
    let (n, m) = (basis.shapes(), basis.markers);
    let rows = 3 * m;
    if rows <= n {
        return 0.0;
    }
    let frames = valid.len() / m;
    let levels: Vec<f64> = (0..rows)
        .into_par_iter()
        .map(|r| {
            let row = &basis.b[r * n..(r + 1) * n];
            let seen: Vec<bool> = (0..frames).map(|f| valid[f * m + r / 3]).collect();
            let e: Vec<f64> = (0..frames)
                .map(|f| match seen[f] {
                    true => {
                        row.iter().zip(&weights[f * n..(f + 1) * n]).map(|(b, w)| b * w).sum::<f64>()
                            - d[f * rows + r] as f64
                    }
                    false => 0.0,
                })
                .collect();
            noise_level_known(&e, f64::NEG_INFINITY, f64::INFINITY, Some(&seen))
        })
        .filter(|&level| level > 0.0)
        .collect();
    if levels.is_empty() {
        return 0.0;
    }
    let variance = levels.iter().map(|l| l * l).sum::<f64>() / levels.len() as f64;
    (variance * rows as f64 / (rows - n) as f64).sqrt()
}

/// The runs of frames `seen` holds, in order.
fn runs(frames: usize, seen: impl Fn(usize) -> bool) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut f = 0;
    while f < frames {
        if !seen(f) {
            f += 1;
            continue;
        }
        let start = f;
        while f < frames && seen(f) {
            f += 1;
        }
        out.push(start..f);
    }
    out
}

/// Smooths each marker coordinate of `d` (`frames x markers x 3`) within `noise` between its
/// gaps ([`smooth_runs`]); returns the RMS fraction of the noise left, over every sample.
fn smooth_markers(d: &mut [f32], valid: &[bool], markers: usize, noise: f64) -> f64 {
    let rows = 3 * markers;
    let frames = valid.len() / markers.max(1);
    let (mut left, mut samples) = (0.0, 0usize);
    for block in (0..rows).step_by(BLOCK) {
        let smoothed: Vec<(Vec<f64>, f64, usize)> = (block..(block + BLOCK).min(rows))
            .into_par_iter()
            .map(|r| {
                let runs = runs(frames, |f| valid[f * markers + r / 3]);
                let mut y: Vec<f64> = (0..frames).map(|f| d[f * rows + r] as f64).collect();
                let left = smooth_runs(&mut y, &runs, noise);
                (y, left, runs.iter().map(|r| r.len()).sum())
            })
            .collect();
        for (i, (y, l, count)) in smoothed.into_iter().enumerate() {
            for (f, v) in y.into_iter().enumerate() {
                d[f * rows + block + i] = v as f32;
            }
            left += l * l * count as f64;
            samples += count;
        }
    }
    if samples == 0 {
        return 1.0;
    }
    (left / samples as f64).sqrt()
}

/// Per solved curve, its noise level, measured where the curve is inside its bounds and `known`
/// (frames with a marker; the others were filled) ([`noise_level_known`]).
fn curve_noise(basis: &RigBasis, weights: &[f64], known: &[bool]) -> Vec<f64> {
    let (n, frames) = (basis.shapes(), known.len());
    (0..n)
        .into_par_iter()
        .map(|c| {
            let y: Vec<f64> = (0..frames).map(|f| weights[f * n + c]).collect();
            noise_level_known(&y, basis.lo[c], basis.hi[c], Some(known))
        })
        .collect()
}

/// Smooths every solved curve within its noise level `levels` ([`smooth_at`]), and back into
/// its bounds.
fn smooth_curves(basis: &RigBasis, weights: &mut [f64], levels: &[f64]) {
    let n = basis.shapes();
    let frames = weights.len() / n.max(1);
    let mut curves: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map(|c| {
            let mut y: Vec<f64> = (0..frames).map(|f| weights[f * n + c]).collect();
            smooth_at(&mut y, levels[c]);
            y.iter_mut().for_each(|x| *x = x.clamp(basis.lo[c], basis.hi[c]));
            y
        })
        .collect();
    // An exclusive pair is one signed motion (a side, or the lid up against down): the
    // difference of its smoothed curves, split back by sign, is as smooth and stays exclusive.
    for &(a, b) in &basis.exclusive {
        let u: Vec<f64> = curves[a].iter().zip(&curves[b]).map(|(x, y)| x - y).collect();
        curves[a] = u.iter().map(|&x| x.max(0.0).clamp(basis.lo[a], basis.hi[a])).collect();
        curves[b] = u.iter().map(|&x| (-x).max(0.0).clamp(basis.lo[b], basis.hi[b])).collect();
    }
    for (c, y) in curves.iter().enumerate() {
        for (f, v) in y.iter().enumerate() {
            weights[f * n + c] = *v;
        }
    }
}

/// The RMS and largest distance (mm) between the markers fitted by `before` and by `after`.
fn moved(basis: &RigBasis, before: &[f64], after: &[f64]) -> [f64; 2] {
    let n = basis.shapes();
    let frames = before.len() / n.max(1);
    let per_frame: Vec<(f64, f64)> = (0..frames)
        .into_par_iter()
        .map(|f| {
            let dw: Vec<f64> = (0..n).map(|c| after[f * n + c] - before[f * n + c]).collect();
            let (mut sum, mut max) = (0.0, 0f64);
            for k in 0..basis.markers {
                let d2: f64 = (0..3)
                    .map(|a| {
                        let row = &basis.b[(k * 3 + a) * n..(k * 3 + a + 1) * n];
                        row.iter().zip(&dw).map(|(b, w)| b * w).sum::<f64>().powi(2)
                    })
                    .sum();
                sum += d2;
                max = max.max(d2);
            }
            (sum, max)
        })
        .collect();
    let count = (frames * basis.markers).max(1) as f64;
    let rms = (per_frame.iter().map(|m| m.0).sum::<f64>() / count).sqrt();
    [rms, per_frame.iter().map(|m| m.1).fold(0.0, f64::max).sqrt()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_are_the_stretches_between_gaps() {
        let seen = [true, true, false, false, true, false, true, true, true];
        assert_eq!(runs(seen.len(), |f| seen[f]), vec![0..2, 4..5, 6..9]);
        assert!(runs(3, |_| false).is_empty());
    }
}
