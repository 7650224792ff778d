//! The head set: the markers that move rigidly together. Rigid markers keep their distances to
//! one another on every frame but for the tracker's noise, which averages out over half a
//! second, while skin markers stray from theirs whenever the face moves them. Each pair's
//! figure is how far its smoothed distance strays over how far noise alone would take it. Sets
//! grow greedily from the most rigid pairs, one marker at a time while every pair stays rigid;
//! the largest set wins, and of sets as large, the one the rest of the face moves least against.

use crate::error::{Error, Result};
use crate::mocap::{stabilize, Take};

/// Frames the pairwise distances are measured on: runs of consecutive frames spread evenly over
/// the take, this many in all.
const FRAMES: usize = 8192;

/// The distances are smoothed over this long (s): the tracker's noise, frame to frame, averages
/// out, while any motion of the skin, even a small one, stays.
const SMOOTH: f64 = 1.0;

/// A pair is rigid when its smoothed distance strays at most this many times as far as the
/// tracker's noise alone would take it (times the most rigid pair's own figure, for captures
/// whose trajectories were filtered before export).
const RIGID: f64 = 1.35;

/// The 99.5th percentile of the absolute value of a standard normal variable.
const Z995: f64 = 3.291;

/// Seeds tried: the pairs that are most rigid, each grown into a set.
const SEEDS: usize = 24;

/// A pair seen together on fewer than this share of the measured frames is not measured.
const TOGETHER: f64 = 0.5;

/// The head set found, with its evidence.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadSet {
    /// The rigid markers, as indices into the take, in the take's order.
    pub markers: Vec<usize>,
    /// The figure of its least rigid pair: how far their smoothed distance strayed over how far
    /// the tracker's noise alone would take it (about 1 for rigid markers).
    pub spread: f64,
    /// The marker that came next and did not join, with its figure to the set (its worst pair):
    /// the margin of the choice.
    pub runner_up: Option<(usize, f64)>,
    /// Root-mean-square distance of the set's markers from a rigid fit, over every frame.
    pub rms_residual: f64,
}

/// The frames measured: all of them for a short take, else runs of consecutive frames (each at
/// least four smoothing windows long) spread evenly over the take.
fn measured_runs(frames: usize, window: usize) -> Vec<std::ops::Range<usize>> {
    if frames <= FRAMES {
        return std::iter::once(0..frames).collect();
    }
    let len = (4 * window).max(64).min(frames);
    let runs = (FRAMES / len).max(1);
    (0..runs)
        .map(|k| {
            let start = (frames - len) * k / (runs - 1).max(1);
            start..start + len
        })
        .collect()
}

/// Per pair of markers, how far their distance, smoothed over `window` frames, strays from its
/// median, over how far the tracker's noise alone would take it (`None`: not seen together
/// often enough), as a `markers x markers` matrix: about 1 for a rigid pair, more for skin. The
/// smoothing is a moving average over runs of frames where both are seen; the noise comes from
/// the distance's steps between frames.
fn distance_spread(take: &Take, runs: &[std::ops::Range<usize>], window: usize) -> Vec<Option<f64>> {
    let m = take.markers();
    let total: usize = runs.iter().map(|r| r.len()).sum();
    let need = ((total as f64 * TOGETHER).ceil() as usize).max(window + 2);
    let mut out = vec![None; m * m];
    let mut d = Vec::new();
    let mut smooth = Vec::new();
    for i in 0..m {
        for j in i + 1..m {
            smooth.clear();
            let (mut seen, mut steps, mut step2) = (0, 0usize, 0.0f64);
            for run in runs {
                d.clear();
                for f in run.clone() {
                    if !(take.is_valid(f, i) && take.is_valid(f, j)) {
                        averages(&d, window, &mut smooth);
                        d.clear();
                        continue;
                    }
                    let (a, b) = (take.position(f, i), take.position(f, j));
                    let x = (0..3).map(|k| (a[k] as f64 - b[k] as f64).powi(2)).sum::<f64>().sqrt();
                    if let Some(&prev) = d.last() {
                        steps += 1;
                        step2 += (x - prev) * (x - prev);
                    }
                    d.push(x);
                    seen += 1;
                }
                averages(&d, window, &mut smooth);
            }
            if seen >= need && smooth.len() >= 2 && steps > 0 {
                // Frame-to-frame noise, from the steps: var(step) = 2 var(noise) for white noise.
                let noise = (step2 / steps as f64 / 2.0).sqrt();
                let expected = Z995 * noise / (window as f64).sqrt();
                let s = excursion(&mut smooth) / expected.max(f64::MIN_POSITIVE);
                out[i * m + j] = Some(s);
                out[j * m + i] = Some(s);
            }
        }
    }
    out
}

/// How far the smoothed distance strays from its median: the 99.5th percentile of the
/// deviations. A rarely moving skin marker (a brow raised twice in a take) strays by millimetres
/// on those frames, which a standard deviation over the whole take would average away.
fn excursion(smooth: &mut [f64]) -> f64 {
    let n = smooth.len();
    let mid = n / 2;
    let median = *smooth.select_nth_unstable_by(mid, f64::total_cmp).1;
    for x in smooth.iter_mut() {
        *x = (*x - median).abs();
    }
    let q = ((n as f64 * 0.999) as usize).min(n - 1);
    *smooth.select_nth_unstable_by(q, f64::total_cmp).1
}

/// Appends the moving averages of `d` over `window` values (none when `d` is shorter).
fn averages(d: &[f64], window: usize, out: &mut Vec<f64>) {
    if d.len() < window {
        return;
    }
    let mut sum: f64 = d[..window].iter().sum();
    out.push(sum / window as f64);
    for k in window..d.len() {
        sum += d[k] - d[k - window];
        out.push(sum / window as f64);
    }
}

/// Finds the head set of `take` (at least 3 markers): see the module's comment.
pub fn find(take: &Take) -> Result<HeadSet> {
    let m = take.markers();
    if m < 4 || take.frames < 2 {
        return Err(Error::Invalid(format!(
            "a layout is suggested from a take of at least 4 markers and 2 frames, not {m} and {}",
            take.frames
        )));
    }
    let window = ((SMOOTH * take.rate).round() as usize).clamp(1, take.frames / 4 + 1);
    let spread = distance_spread(take, &measured_runs(take.frames, window), window);
    let at = |i: usize, j: usize| spread[i * m + j];
    let mut pairs: Vec<(f64, usize, usize)> =
        (0..m).flat_map(|i| (i + 1..m).map(move |j| (i, j))).filter_map(|(i, j)| at(i, j).map(|s| (s, i, j))).collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let Some(&(least, i0, j0)) = pairs.first() else {
        return Err(Error::Invalid("no two markers of the take are seen together on half its frames".into()));
    };
    let limit = RIGID * least.max(1.0);
    // Each seed grown into a set whose every pair is rigid. A patch of skin that moves as one can
    // be such a set too, if a smaller one; of sets as large, the skull is the one the rest of the
    // face moves least against, since the face's other parts move on their own and not with a
    // patch: the score is the median, over the other markers, of their mean figure to the set.
    let mut best: Option<(f64, Grown)> = None;
    for &(_, i, j) in pairs.iter().take(SEEDS).filter(|p| p.0 <= limit) {
        let grown = grow(vec![i, j], m, &at, limit);
        let set = &grown.0;
        if set.len() < 3 {
            continue;
        }
        let mut rest: Vec<f64> = (0..m)
            .filter(|c| !set.contains(c))
            .filter_map(|c| {
                let f: Vec<f64> = set.iter().filter_map(|&s| at(c, s)).collect();
                (!f.is_empty()).then(|| f.iter().sum::<f64>() / f.len() as f64)
            })
            .collect();
        rest.sort_by(f64::total_cmp);
        let score = rest.get(rest.len() / 2).copied().unwrap_or(0.0);
        let better =
            best.as_ref().is_none_or(|b| set.len() > b.1 .0.len() || (set.len() == b.1 .0.len() && score < b.0));
        if better {
            best = Some((score, grown));
        }
    }
    let best = best.map(|(_, grown)| grown);
    let (mut set, spread, runner_up) = best.unwrap_or((vec![i0, j0], least, None));
    if set.len() < 3 {
        return Err(Error::Invalid(format!(
            "no three markers move rigidly together: {} and {} keep their distance, but no third marker keeps \
             its distance to both",
            take.labels[set[0]], take.labels[set[1]]
        )));
    }
    set.sort_unstable();
    let motion = stabilize::estimate(take, &set)?;
    Ok(HeadSet { markers: set, spread, runner_up, rms_residual: motion.rms_residual })
}

/// A grown set, its worst pair's figure, and the marker that came next with its figure.
type Grown = (Vec<usize>, f64, Option<(usize, f64)>);

/// Grows `set` one marker at a time, the one whose worst pair with the set is most rigid, while
/// that pair is within `limit`: the set, its worst pair's figure, and the marker that came next
/// with its figure.
fn grow(mut set: Vec<usize>, m: usize, at: &dyn Fn(usize, usize) -> Option<f64>, limit: f64) -> Grown {
    let mut worst_in = at(set[0], set[1]).unwrap_or(f64::INFINITY);
    loop {
        let next = (0..m)
            .filter(|c| !set.contains(c))
            .filter_map(|c| set.iter().map(|&s| at(c, s)).try_fold(0.0f64, |w, x| x.map(|x| w.max(x))).map(|w| (w, c)))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        match next {
            Some((w, c)) if w <= limit => {
                set.push(c);
                worst_in = worst_in.max(w);
            }
            other => return (set, worst_in, other.map(|(w, c)| (c, w))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::Units;

    /// Four rigid markers on a swaying head and four skin markers that move now and then, all with
    /// 0.15 mm of noise, at 60 Hz.
    fn take(frames: usize) -> Take {
        let head = [[0.0, 90.0, 40.0], [80.0, 60.0, 0.0], [-80.0, 60.0, 0.0], [0.0, 110.0, -60.0]];
        let skin = [[30.0, 0.0, 60.0], [-30.0, 0.0, 60.0], [0.0, -40.0, 70.0], [0.0, -60.0, 60.0]];
        let labels = (0..8).map(|i| format!("M{i}")).collect();
        let mut t = Take::empty(labels, 60.0, Units::Millimeters, frames);
        let mut seed = 7u64;
        let mut noise = || {
            // Sum of uniforms: close enough to normal for a test, and deterministic.
            let mut s = 0.0;
            for _ in 0..12 {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                s += (seed >> 11) as f64 / (1u64 << 53) as f64;
            }
            (s - 6.0) * 0.15
        };
        for f in 0..frames {
            let time = f as f64 / 60.0;
            let (a, shift) = (0.2 * (0.3 * time).sin(), [5.0 * (0.2 * time).sin(), 2.0 * time.cos(), 0.0]);
            let (c, s) = (a.cos(), a.sin());
            // A smile or a jaw drop for a second every four, a few millimetres.
            let act = if (time % 4.0) < 1.0 { (std::f64::consts::PI * (time % 4.0)).sin() } else { 0.0 };
            for (m, p) in head.iter().chain(&skin).enumerate() {
                let mut p = *p;
                if m >= 4 {
                    p[1] -= act * (2.0 + m as f64);
                }
                let q = [c * p[0] - s * p[2] + shift[0], p[1] + shift[1], s * p[0] + c * p[2]];
                let i = (f * 8 + m) * 3;
                for (out, x) in t.positions[i..i + 3].iter_mut().zip(q) {
                    *out = (x + noise()) as f32;
                }
                t.valid[f * 8 + m] = true;
            }
        }
        t
    }

    #[test]
    fn the_rigid_markers_are_the_head_set_and_the_skin_is_not() {
        let h = find(&take(1200)).unwrap();
        assert_eq!(h.markers, [0, 1, 2, 3]);
        assert!(h.spread < 1.35 && h.rms_residual < 0.3, "{h:?}");
        let (next, figure) = h.runner_up.unwrap();
        assert!(next >= 4 && figure > 3.0, "{h:?}");
    }

    #[test]
    fn a_take_without_three_rigid_markers_is_refused_saying_so() {
        let mut t = take(600);
        // The head markers stray too: every one moves on its own.
        for f in 0..t.frames {
            for m in 0..4 {
                t.positions[(f * 8 + m) * 3] += (3.0 * (f as f64 * 0.01 * (m + 1) as f64).sin()) as f32;
            }
        }
        let e = find(&t).unwrap_err().to_string();
        assert!(e.contains("rigidly together"), "{e}");
    }
}
