//! Removing frame-to-frame capture noise from weight curves before key reduction, and from a
//! rig solve's marker curves before the solve.
//!
//! Each curve is smoothed with the Whittaker-Eilers smoother: `z` minimises
//! `|y - z|^2 + lambda |D z|^2` with `D` the second difference, so `(I + lambda D^T D) z = y`, a
//! pentadiagonal system solved in O(frames). `lambda` minimises the expected error against the
//! noise-free curve (Stein's unbiased risk estimate, with the curve's noise level), and the part
//! removed never exceeds the noise level: what is taken out is no larger than what the capture's
//! noise puts in. The noise level is estimated from the curve's fourth
//! differences (median absolute deviation), which white noise multiplies by `sqrt(70)` while a
//! face's motion at 120 Hz leaves them almost empty, so a fast, strong curve is not mistaken for
//! noise.

use std::ops::Range;

/// A curve's noise level: the standard deviation of white noise that explains its fourth
/// differences (robustly, by their median absolute deviation).
pub fn noise_level(y: &[f64]) -> f64 {
    noise_level_inside(y, f64::NEG_INFINITY, f64::INFINITY)
}

/// [`noise_level`] over the stretches of five samples strictly inside `(lo, hi)` only: a
/// bounded curve (a rig's weight) rests exactly on its bounds for long stretches, where it has
/// no noise to measure. 0 when fewer than 16 such stretches exist.
pub fn noise_level_inside(y: &[f64], lo: f64, hi: f64) -> f64 {
    noise_level_known(y, lo, hi, None)
}

/// [`noise_level_inside`] over the stretches whose five samples are all `known` as well: a
/// curve filled across frames without data runs straight there, with no noise to measure.
pub fn noise_level_known(y: &[f64], lo: f64, hi: f64, known: Option<&[bool]>) -> f64 {
    if y.len() < 5 {
        return 0.0;
    }
    let slack = |b: f64| if b.is_finite() { 1e-9 * (1.0 + b.abs()) } else { 0.0 };
    let (lo, hi) = (lo + slack(lo), hi - slack(hi));
    let inside = |w: &[f64]| w.iter().all(|&x| x > lo && x < hi);
    let seen = |i: usize| known.is_none_or(|k| k[i..i + 5].iter().all(|&k| k));
    let mut d: Vec<f64> = y
        .windows(5)
        .enumerate()
        .filter(|(i, w)| inside(w) && seen(*i))
        .map(|(_, w)| w)
        .map(|w| (w[0] - 4.0 * w[1] + 6.0 * w[2] - 4.0 * w[3] + w[4]).abs())
        .collect();
    if d.len() < 16 {
        return 0.0;
    }
    let mid = d.len() / 2;
    let median = *d.select_nth_unstable_by(mid, f64::total_cmp).1;
    // MAD of a normal variable is 0.6745 of its deviation; the fourth difference's is sqrt(70).
    median / 0.674_489_75 / 70f64.sqrt()
}

/// Solves `(I + lambda D^T D) z = y` for the second difference `D` (LDL^T of the band); curves
/// of fewer than 4 samples are left as they are.
pub fn whittaker(y: &[f64], lambda: f64, z: &mut [f64]) {
    let n = y.len();
    z.copy_from_slice(y);
    if n < 4 || lambda <= 0.0 {
        return;
    }
    // Bands of D^T D: main 1 5 6 .. 6 5 1, first -2 -4 .. -4 -2, second 1 .. 1.
    let main = |i: usize| {
        1.0 + lambda
            * if i == 0 || i == n - 1 {
                1.0
            } else if i == 1 || i == n - 2 {
                5.0
            } else {
                6.0
            }
    };
    let first = |i: usize| lambda * if i == 0 || i == n - 2 { -2.0 } else { -4.0 };
    let second = lambda;
    // A = L D L^T with unit L of bandwidth 2: l1[i] = L[i+1][i], l2[i] = L[i+2][i].
    let (mut d, mut l1, mut l2) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for i in 0..n {
        let mut di = main(i);
        if i >= 1 {
            di -= l1[i - 1] * l1[i - 1] * d[i - 1];
        }
        if i >= 2 {
            di -= l2[i - 2] * l2[i - 2] * d[i - 2];
        }
        d[i] = di;
        if i + 1 < n {
            let mut a = first(i);
            if i >= 1 {
                a -= l2[i - 1] * l1[i - 1] * d[i - 1];
            }
            l1[i] = a / di;
        }
        if i + 2 < n {
            l2[i] = second / di;
        }
    }
    for i in 1..n {
        z[i] -= l1[i - 1] * z[i - 1] + if i >= 2 { l2[i - 2] * z[i - 2] } else { 0.0 };
    }
    for i in 0..n {
        z[i] /= d[i];
    }
    for i in (0..n - 1).rev() {
        z[i] -= l1[i] * z[i + 1] + if i + 2 < n { l2[i] * z[i + 2] } else { 0.0 };
    }
}

/// The eigenvalues of `D^T D` for `n` samples, `(2 - 2 cos(pi k / n))^2` (its cosine modes;
/// exact up to the boundary), from which the smoother's traces follow.
fn modes(n: usize) -> Vec<f64> {
    (0..n).map(|k| (2.0 - 2.0 * (std::f64::consts::PI * k as f64 / n as f64).cos()).powi(2)).collect()
}

/// The trace of the smoother `(I + lambda D^T D)^-1`, from its [`modes`].
fn trace(modes: &[f64], lambda: f64) -> f64 {
    modes.iter().map(|e| 1.0 / (1.0 + lambda * e)).sum()
}

/// Samples of the windows on which a long curve's `lambda` is chosen.
const WINDOW: usize = 4096;

/// The `log10(lambda)` minimising Stein's unbiased risk estimate for `y` with white noise of
/// deviation `noise`: `|y - z|^2 + 2 noise^2 tr(H) - n noise^2` (the constant left out).
fn best_log_lambda(y: &[f64], noise: f64) -> f64 {
    let n = y.len();
    let mut z = vec![0.0; n];
    let modes = modes(n);
    let mut sure = |log_lambda: f64| {
        whittaker(y, 10f64.powf(log_lambda), &mut z);
        let removed: f64 = y.iter().zip(&z).map(|(a, b)| (a - b).powi(2)).sum();
        removed + 2.0 * noise * noise * trace(&modes, 10f64.powf(log_lambda))
    };
    // A coarse scan over twelve decades, then golden-section refinement around the best (each
    // step keeps one of its two points, to a thousandth of a decade).
    let mut best = (f64::INFINITY, 0.0);
    for i in 0..=24 {
        let g = -2.0 + 0.5 * i as f64;
        let e = sure(g);
        if e < best.0 {
            best = (e, g);
        }
    }
    let (mut a, mut b) = (best.1 - 0.5, best.1 + 0.5);
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - phi * (b - a), a + phi * (b - a));
    let (mut sc, mut sd) = (sure(c), sure(d));
    for _ in 0..16 {
        if sc < sd {
            (b, d, sd) = (d, c, sc);
            c = b - phi * (b - a);
            sc = sure(c);
        } else {
            (a, c, sc) = (c, d, sd);
            d = a + phi * (b - a);
            sd = sure(d);
        }
    }
    0.5 * (a + b)
}

/// Smooths `y` in place; returns its noise level. `lambda` minimises Stein's unbiased estimate of
/// the error against the noise-free curve (on a long curve, the median over eight evenly spaced
/// windows of 4,096 samples), and is lowered if need be so that the removed part's RMS stays
/// within the noise level.
pub fn smooth(y: &mut [f64]) -> f64 {
    let noise = noise_level(y);
    smooth_at(y, noise);
    noise
}

/// [`smooth`] with the noise level given (for a curve whose level is measured otherwise, as
/// [`noise_level_inside`] does for a bounded one).
pub fn smooth_at(y: &mut [f64], noise: f64) {
    smooth_lambda(y, noise);
}

/// [`smooth_at`] for a curve in runs (a marker's coordinate between its gaps): each run of 5
/// samples or more is smoothed on its own, with its own `lambda`, so that a quiet stretch and a
/// fast one are each smoothed as they need. Returns the RMS, over the runs' samples, of white
/// noise of unit deviation left after smoothing (1 where nothing was smoothed).
pub fn smooth_runs(y: &mut [f64], runs: &[Range<usize>], noise: f64) -> f64 {
    let mut left = 0.0;
    let mut all = 0;
    for r in runs {
        all += r.len();
        left += match smooth_lambda(&mut y[r.clone()], noise) {
            Some(lambda) => trace_squared(r.len(), lambda),
            None => r.len() as f64,
        };
    }
    if all == 0 {
        return 1.0;
    }
    (left / all as f64).sqrt()
}

/// Smooths `y` in place as [`smooth_at`] does; returns the `lambda` used, `None` where nothing
/// was smoothed.
fn smooth_lambda(y: &mut [f64], noise: f64) -> Option<f64> {
    let n = y.len();
    if noise <= 0.0 || n < 5 {
        return None;
    }
    let mut log_lambda = if n <= 2 * WINDOW {
        best_log_lambda(y, noise)
    } else {
        let mut picks: Vec<f64> =
            (0..8).map(|k| k * (n - WINDOW) / 7).map(|at| best_log_lambda(&y[at..at + WINDOW], noise)).collect();
        picks.sort_by(f64::total_cmp);
        0.5 * (picks[3] + picks[4])
    };
    let mut z = vec![0.0; n];
    let removed = |log_lambda: f64, z: &mut [f64]| {
        whittaker(y, 10f64.powf(log_lambda), z);
        y.iter().zip(z.iter()).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
    };
    // Never take out more than the noise: bisect down to the discrepancy limit if needed.
    let limit = noise * noise * n as f64;
    if removed(log_lambda, &mut z) > limit {
        let (mut lo, mut hi) = (-4.0, log_lambda);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if removed(mid, &mut z) <= limit {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        log_lambda = lo;
        removed(log_lambda, &mut z);
    }
    y.copy_from_slice(&z);
    Some(10f64.powf(log_lambda))
}

/// The trace of the square of the smoother `(I + lambda D^T D)^-1` of `n` samples: the variance
/// that white noise of unit deviation keeps after smoothing, summed over the samples.
fn trace_squared(n: usize, lambda: f64) -> f64 {
    modes(n).iter().map(|e| (1.0 + lambda * e).powi(-2)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        // Sum of 12 uniforms: close enough to a unit normal for these tests.
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }

    fn normal(seed: &mut u64) -> f64 {
        (0..12).map(|_| lcg(seed)).sum()
    }

    #[test]
    fn the_solve_satisfies_the_system() {
        let y: Vec<f64> = (0..50).map(|i| ((i * 7919) % 13) as f64).collect();
        let lambda = 3.7;
        let mut z = vec![0.0; y.len()];
        whittaker(&y, lambda, &mut z);
        // (I + lambda D^T D) z = y, with D^T D applied as the transpose of second differences.
        let d: Vec<f64> = z.windows(3).map(|w| w[0] - 2.0 * w[1] + w[2]).collect();
        let mut a = z.clone();
        for (i, di) in d.iter().enumerate() {
            a[i] += lambda * di;
            a[i + 1] -= 2.0 * lambda * di;
            a[i + 2] += lambda * di;
        }
        for (a, y) in a.iter().zip(&y) {
            assert!((a - y).abs() < 1e-9, "{a} vs {y}");
        }
    }

    #[test]
    fn noise_is_measured_and_removed_but_motion_is_kept() {
        let mut seed = 7;
        let sigma = 0.3;
        let truth: Vec<f64> =
            (0..1200).map(|f| 3.0 * (f as f64 / 120.0 * 2.0 * std::f64::consts::PI * 2.0).sin()).collect();
        let mut y: Vec<f64> = truth.iter().map(|t| t + sigma * normal(&mut seed)).collect();
        let noise = smooth(&mut y);
        assert!((noise / sigma - 1.0).abs() < 0.1, "estimated {noise} for {sigma}");
        let err = (y.iter().zip(&truth).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / 1200.0).sqrt();
        assert!(err < sigma / 3.0, "smoothed error {err} for noise {sigma}");
        // A strong 2 Hz motion alone reads as almost no noise, so it is left as it is.
        let mut clean = truth.clone();
        assert!(noise_level(&clean) < 1e-3);
        smooth(&mut clean);
        let moved = clean.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(moved < 1e-3, "a clean curve moved {moved}");
    }

    #[test]
    fn a_long_curve_is_smoothed_as_well_as_a_short_one() {
        let mut seed = 11;
        let truth: Vec<f64> =
            (0..40_000).map(|f| 2.0 * (f as f64 / 120.0 * 3.0).sin() + (f as f64 / 700.0).cos()).collect();
        let mut y: Vec<f64> = truth.iter().map(|t| t + 0.2 * normal(&mut seed)).collect();
        let rms =
            |a: &[f64], b: &[f64]| (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
        let mut short = y[..1200].to_vec();
        smooth(&mut short);
        smooth(&mut y);
        let (long, short) = (rms(&y, &truth), rms(&short, &truth[..1200]));
        assert!(long < 0.2 / 3.0 && long < short * 1.5, "long {long}, short {short}");
    }
}
