//! The head set: the markers that move rigidly together. Rigid markers keep their distances to
//! one another on every frame but for the tracker's noise, which averages out over half a
//! second, while skin markers stray from theirs whenever the face moves them. Each pair's
//! figure is how far its smoothed distance strays over how far noise alone would take it. Sets
//! grow greedily from the most rigid pairs, one marker at a time while every pair stays rigid.
//! A skin patch that moves as one passes that test, so each set is then fitted rigidly over the
//! take, and a member whose residual is slow (lasting longer than the noise's frame-to-frame
//! jitter: the face moved it) leaves. Of the sets left, the largest wins (the skull, with any
//! skin that never moved in the take), and of sets as large, the stillest. A skin marker that no
//! expression of the take moves cannot be told from the skull by that take alone.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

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
const RIGID: f64 = 2.0;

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
    /// Per marker, how slow its residual from the set's rigid fit is: its variance smoothed over
    /// half a second over what the tracker's noise alone leaves (1 for a rigid marker).
    pub slow: Vec<f64>,
    /// The marker that would join next, with its slow residual in the set: the margin of the
    /// choice.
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
    let window = window(take);
    let spread = distance_spread(take, &measured_runs(take.frames, window), window);
    let at = |i: usize, j: usize| spread[i * m + j];
    let mut pairs: Vec<(f64, usize, usize)> =
        (0..m).flat_map(|i| (i + 1..m).map(move |j| (i, j))).filter_map(|(i, j)| at(i, j).map(|s| (s, i, j))).collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let Some(&(least, i0, j0)) = pairs.first() else {
        return Err(Error::Invalid("no two markers of the take are seen together on half its frames".into()));
    };
    let limit = RIGID * least.max(1.0);
    // Each seed grown into a set whose every pair is rigid. A patch of skin that moves as one
    // (the forehead under a brow raise) can be such a set too, and so can a head marker with
    // it: the rigid fit of each set then says which members move, however little (their slow
    // residual), and they leave it.
    let runs = measured_runs(take.frames, window);
    let mut tried: Vec<Vec<usize>> = Vec::new();
    let mut best: Option<Still> = None;
    for &(_, i, j) in pairs.iter().take(SEEDS).filter(|p| p.0 <= limit) {
        let (mut set, _, _) = grow(vec![i, j], m, &at, limit);
        set.sort_unstable();
        if set.len() < 3 || tried.contains(&set) {
            continue;
        }
        tried.push(set.clone());
        let Some(still) = prune(take, set, &runs, window)? else { continue };
        // Rigid sets are the skull, the jaw, and patches of skin that never moved in the take:
        // the skull, with the skin that stayed with it, is the largest; of sets as large, the
        // stillest.
        let better = best.as_ref().is_none_or(|b| {
            still.markers.len() > b.markers.len() || (still.markers.len() == b.markers.len() && still.mean < b.mean)
        });
        if better {
            best = Some(still);
        }
    }
    let Some(Still { markers: set, .. }) = best else {
        return Err(Error::Invalid(format!(
            "no three markers move rigidly together: {} and {} keep their distance best, but no third marker \
             keeps its distance to both",
            take.labels[i0], take.labels[j0]
        )));
    };
    describe_with(take, set, &at, &runs, window)
}

/// The evidence for `set` as the head set of `take` (indices into it, at least 3): the slow
/// residuals of its members, the next marker's, and the rigid fit's residual. For a set found
/// otherwise (the markers still in every take of a session).
pub fn describe(take: &Take, set: Vec<usize>) -> Result<HeadSet> {
    let window = window(take);
    let spread = distance_spread(take, &measured_runs(take.frames, window), window);
    let m = take.markers();
    describe_with(take, set, &|i, j| spread[i * m + j], &measured_runs(take.frames, window), window)
}

/// Half a second, or less on a short take, so that the smoothed figures still rest on a hundred
/// windows.
fn window(take: &Take) -> usize {
    ((SMOOTH * take.rate).round() as usize).min(take.frames / 100).max(1)
}

fn describe_with(
    take: &Take,
    mut set: Vec<usize>,
    at: &dyn Fn(usize, usize) -> Option<f64>,
    runs: &[std::ops::Range<usize>],
    window: usize,
) -> Result<HeadSet> {
    set.sort_unstable();
    let m = take.markers();
    let motion = stabilize::estimate(take, &set)?;
    let slow = slow_residuals(take, &set, runs, window)?;
    // The margin: the marker that would join next, and how slow its residual would be.
    let runner_up = (0..m)
        .filter(|c| !set.contains(c))
        .filter_map(|c| set.iter().map(|&s| at(c, s)).try_fold(0.0f64, |w, x| x.map(|x| w.max(x))).map(|w| (w, c)))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| -> Result<(usize, f64)> {
            let mut with = set.clone();
            with.push(c);
            Ok((c, *slow_residuals(take, &with, runs, window)?.last().unwrap_or(&f64::INFINITY)))
        })
        .transpose()?;
    Ok(HeadSet { markers: set, slow, runner_up, rms_residual: motion.rms_residual })
}

/// Per member of `set`, how much of its rigid-fit residual is slow: the variance of the residual
/// smoothed over `window` frames over what the tracker's noise alone would leave there (its
/// frame-to-frame steps say how large that noise is). About 1 for a rigid marker; more for one
/// that the face moves, however little, since that motion lasts longer than a frame.
fn slow_residuals(take: &Take, set: &[usize], runs: &[std::ops::Range<usize>], window: usize) -> Result<Vec<f64>> {
    let motion = stabilize::estimate(take, set)?;
    let rotation = |f: usize| {
        let [x, y, z, w] = motion.rotations[f].map(f64::from);
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
    };
    let mut out = Vec::with_capacity(set.len());
    let (mut e, mut smooth) = (Vec::new(), Vec::new());
    for (k, &m) in set.iter().enumerate() {
        let r = &motion.reference[k * 3..k * 3 + 3];
        let reference = Vector3::new(r[0] as f64, r[1] as f64, r[2] as f64);
        let (mut steps, mut step2) = (0usize, 0.0f64);
        let (mut n, mut sum, mut sum2) = (0usize, 0.0f64, 0.0f64);
        for axis in 0..3 {
            for run in runs {
                e.clear();
                smooth.clear();
                for f in run.clone() {
                    if !take.is_valid(f, m) || motion.interpolated[f] {
                        averages(&e, window, &mut smooth);
                        e.clear();
                        continue;
                    }
                    let t = Vector3::from(motion.translations[f].map(f64::from));
                    let expected = rotation(f) * reference + t;
                    let x = take.position(f, m)[axis] as f64 - expected[axis];
                    if let Some(&prev) = e.last() {
                        steps += 1;
                        step2 += (x - prev) * (x - prev);
                    }
                    e.push(x);
                }
                averages(&e, window, &mut smooth);
                n += smooth.len();
                sum += smooth.iter().sum::<f64>();
                sum2 += smooth.iter().map(|x| x * x).sum::<f64>();
            }
        }
        let ratio = if n > 1 && steps > 0 {
            let var = (sum2 - sum * sum / n as f64) / (n - 1) as f64;
            let noise = step2 / steps as f64 / 2.0;
            var / (noise / window as f64).max(f64::MIN_POSITIVE)
        } else {
            f64::INFINITY
        };
        out.push(ratio);
    }
    Ok(out)
}

/// A member whose slow residual is past this leaves a candidate set (1 is noise alone; the
/// estimate's own spread on a minute of capture is under 0.1).
const SLOW: f64 = 1.3;

/// A candidate set after its moving members left: its members and the mean of their slow
/// residuals.
struct Still {
    markers: Vec<usize>,
    mean: f64,
}

/// Takes the members whose residual is slow out of `set`, the slowest first and one at a time
/// (the fit changes without it): the still set, or `None` when fewer than three are left.
fn prune(take: &Take, mut set: Vec<usize>, runs: &[std::ops::Range<usize>], window: usize) -> Result<Option<Still>> {
    while set.len() >= 3 {
        let slow = slow_residuals(take, &set, runs, window)?;
        let (worst, &ratio) = slow.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
        if ratio <= SLOW {
            let mean = slow.iter().sum::<f64>() / slow.len() as f64;
            return Ok(Some(Still { markers: set, mean }));
        }
        set.remove(worst);
    }
    Ok(None)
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
        assert!(h.slow.iter().all(|&s| s <= SLOW) && h.rms_residual < 0.3, "{h:?}");
        // The next marker would bring a residual that moves with the face.
        let (next, slow) = h.runner_up.unwrap();
        assert!(next >= 4 && slow > 3.0, "{h:?}");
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
