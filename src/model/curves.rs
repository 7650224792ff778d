//! Weight curves as Catmull-Rom splines (Li and Deng 2007, Section VI), with keyframe reduction
//! and the exact conversion to glTF `CUBICSPLINE` keyframes.
//!
//! Keys have non-uniform times `t_k` and values `v_k` for several channels at once (a glTF weights
//! sampler animates all morph targets of a mesh with one set of key times). The tangent at a key
//! is the Catmull-Rom (finite difference) slope `m_k = (v_{k+1} - v_{k-1}) / (t_{k+1} - t_{k-1})`,
//! one-sided at the ends, unless the key carries its own; between keys the curve is the cubic
//! Hermite segment. glTF's `CUBICSPLINE` is the same Hermite form with in- and out-tangents per
//! key in value per second (the spec multiplies them by the key interval), so writing
//! `a_k = b_k = m_k` reproduces the spline exactly.
//!
//! Keyframe reduction ([`CatmullRom::fit_with`]) keeps keys on captured frames and gives each the
//! capture's own slope there, so every span depends on its two keys alone and keys can be placed
//! by farthest reach. Given bounds ([`CatmullRom::fit_within`], a rig's weight ranges), each
//! span's end tangents are limited so that its Bezier control points stay inside them: the curve
//! then stays inside at every time, not only at the captured frames, and a key where a tangent
//! was limited has different in- and out-tangents (glTF's `CUBICSPLINE` stores both). The
//! spline is the reduction's exact result in double precision, kept so
//! until the weights are encoded for the file; the glTF writer writes it as a [`Track`]
//! ([`CatmullRom::to_cubic_spline`]), the one keyframe curve that the glTF reader, edit and the
//! studio evaluate and edit.

use serde::{Deserialize, Serialize};

use super::track::{hermite, Interpolation, Track};
use crate::error::{Error, Result};

/// A Catmull-Rom spline of several channels through shared key times (keys may carry their own
/// tangents).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CatmullRom {
    /// Key times (seconds), strictly increasing.
    pub times: Vec<f64>,
    /// Channels per key.
    pub channels: usize,
    /// `keys x channels` values.
    pub values: Vec<f64>,
    /// `keys x channels` tangents (value per second) where they are not Catmull-Rom's; empty:
    /// every tangent is Catmull-Rom's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub slopes: Vec<f64>,
    /// `keys x channels` out-tangents where they differ from the in-tangents (`slopes`); empty:
    /// each key leaves with the tangent it arrives with.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub out_slopes: Vec<f64>,
}

/// Refuses times that are not finite and strictly increasing.
fn increasing(times: &[f64]) -> Result<()> {
    if times.windows(2).any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
        || times.iter().any(|t| !t.is_finite())
    {
        return Err(Error::Invalid("key times must be finite and strictly increasing".into()));
    }
    Ok(())
}

impl CatmullRom {
    /// A spline through the given keys.
    pub fn new(times: Vec<f64>, channels: usize, values: Vec<f64>) -> Result<CatmullRom> {
        if times.is_empty() || channels == 0 || values.len() != times.len() * channels {
            return Err(Error::Invalid(format!(
                "a spline needs keys and {} values per key, got {} times and {} values",
                channels,
                times.len(),
                values.len()
            )));
        }
        increasing(&times)?;
        Ok(CatmullRom { times, channels, values, slopes: Vec::new(), out_slopes: Vec::new() })
    }

    /// Number of keys.
    pub fn keys(&self) -> usize {
        self.times.len()
    }

    fn value(&self, k: usize, c: usize) -> f64 {
        self.values[k * self.channels + c]
    }

    /// The tangent (value per second) with which channel `c` leaves key `k`.
    pub fn out_tangent(&self, k: usize, c: usize) -> f64 {
        match self.out_slopes.get(k * self.channels + c) {
            Some(&m) => m,
            None => self.tangent(k, c),
        }
    }

    /// The tangent (value per second) with which channel `c` reaches key `k`: Catmull-Rom's
    /// unless the key carries its own.
    pub fn tangent(&self, k: usize, c: usize) -> f64 {
        if !self.slopes.is_empty() {
            return self.slopes[k * self.channels + c];
        }
        let n = self.keys();
        if n < 2 {
            return 0.0;
        }
        let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
        (self.value(b, c) - self.value(a, c)) / (self.times[b] - self.times[a])
    }

    /// Evaluates every channel at time `t` (held constant outside the keys).
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        debug_assert_eq!(out.len(), self.channels);
        let n = self.keys();
        if n == 1 || t <= self.times[0] {
            out.copy_from_slice(&self.values[..self.channels]);
            return;
        }
        if t >= self.times[n - 1] {
            out.copy_from_slice(&self.values[(n - 1) * self.channels..]);
            return;
        }
        let k = self.times.partition_point(|&x| x <= t) - 1;
        let td = self.times[k + 1] - self.times[k];
        let s = (t - self.times[k]) / td;
        for (c, o) in out.iter_mut().enumerate() {
            *o = hermite(s, td, self.value(k, c), self.out_tangent(k, c), self.value(k + 1, c), self.tangent(k + 1, c));
        }
    }

    /// Fits keys to samples (`times.len() x channels`) so that every sample is within `tolerance`
    /// of the curve.
    pub fn fit(times: &[f64], samples: &[f64], channels: usize, tolerance: f64) -> Result<CatmullRom> {
        Self::fit_each(times, samples, channels, &vec![tolerance; channels])
    }

    /// As [`CatmullRom::fit`] with a tolerance per channel.
    pub fn fit_each(times: &[f64], samples: &[f64], channels: usize, tolerances: &[f64]) -> Result<CatmullRom> {
        if tolerances.len() != channels {
            return Err(Error::Invalid("a fit needs a tolerance for every channel".into()));
        }
        if let Some(t) = tolerances.iter().find(|t| t.is_nan() || **t <= 0.0) {
            return Err(Error::Invalid(format!("a curve tolerance must be positive, got {t}")));
        }
        let fit = Self::fit_with(times, samples, channels, |_, dev| worst_ratio(dev, |c| tolerances[c]))?;
        Ok(fit.0)
    }

    /// Fits keys on samples (`times.len() x channels`), where `error(sample, deviation)` measures
    /// the curve's deviation from a sample (curve minus sample, per channel) relative to what is
    /// allowed (at most 1) and names the channel most to blame.
    ///
    /// Every key takes the samples' own slope (their central difference), so a span's shape
    /// depends on its two keys alone, and each key is placed as far after the previous one as
    /// the span between them stays within bounds (found by doubling, then bisection). Where
    /// validity is monotone (a span within bounds has every sub-span within bounds) this farthest
    /// reach is the fewest keys; on the sample's smoothed curves it is within 2% of an exhaustive
    /// search. Returns, per key, the channel that stopped its span from reaching farther (`None`
    /// for the first key and where the samples ran out).
    pub fn fit_with(
        times: &[f64],
        samples: &[f64],
        channels: usize,
        error: impl Fn(usize, &[f64]) -> (f64, usize),
    ) -> Result<(CatmullRom, Vec<Option<usize>>)> {
        Self::fit_within(times, samples, channels, None, error)
    }

    /// As [`CatmullRom::fit_with`], with every channel `c` kept within `bounds[c]` (`[lo, hi]`)
    /// at every time when bounds are given: each span's end tangents are limited so that its
    /// Bezier control points `v_i + m_i td / 3` and `v_j - m_j td / 3` lie inside, and the
    /// cubic lies in their hull. Samples outside their bounds are clamped into them first.
    pub fn fit_within(
        times: &[f64],
        samples: &[f64],
        channels: usize,
        bounds: Option<&[[f64; 2]]>,
        error: impl Fn(usize, &[f64]) -> (f64, usize),
    ) -> Result<(CatmullRom, Vec<Option<usize>>)> {
        let n = times.len();
        if n == 0 || samples.len() != n * channels || channels == 0 {
            return Err(Error::Invalid("a fit needs samples for every channel".into()));
        }
        if bounds.is_some_and(|b| {
            b.len() != channels || b.iter().any(|[lo, hi]| lo.partial_cmp(hi).is_none_or(|o| o.is_gt()))
        }) {
            return Err(Error::Invalid("a bounded fit needs a range lo <= hi for every channel".into()));
        }
        increasing(times)?;
        let inside = |v: f64, c: usize| bounds.map_or(v, |b| v.clamp(b[c][0], b[c][1]));
        let y = |i: usize, c: usize| inside(samples[i * channels + c], c);
        let slope = |i: usize, c: usize| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            if a == b {
                0.0
            } else {
                (y(b, c) - y(a, c)) / (times[b] - times[a])
            }
        };
        // The tangents of span (i, j) at its ends, limited to the bounds: (out of i, into j).
        let ends = |i: usize, j: usize, c: usize| {
            let (mi, mj) = (slope(i, c), slope(j, c));
            let Some(b) = bounds else { return (mi, mj) };
            let k = 3.0 / (times[j] - times[i]);
            let [lo, hi] = b[c];
            let out = mi.clamp(k * (lo - y(i, c)), k * (hi - y(i, c)));
            let into = mj.clamp(k * (y(j, c) - hi), k * (y(j, c) - lo));
            (out, into)
        };
        let mut buf = vec![0.0; channels];
        // The first sample of span (i, j) out of bounds, with the channel to blame.
        let violation = |i: usize, j: usize| -> Option<usize> {
            let td = times[j] - times[i];
            for f in i + 1..j {
                let s = (times[f] - times[i]) / td;
                for (c, d) in buf.iter_mut().enumerate() {
                    let (mi, mj) = ends(i, j, c);
                    *d = hermite(s, td, y(i, c), mi, y(j, c), mj) - y(f, c);
                }
                let (e, c) = error(f, &buf);
                if e > 1.0 || e.is_nan() {
                    return Some(c);
                }
            }
            None
        };
        let (keys, blame) = farthest_keys(n, violation);
        let each = |i: usize| (0..channels).map(move |c| (i, c));
        let values = keys.iter().flat_map(|&i| each(i)).map(|(i, c)| y(i, c)).collect();
        let (mut slopes, mut out_slopes) = (Vec::with_capacity(keys.len() * channels), Vec::new());
        if bounds.is_some() {
            out_slopes.reserve(keys.len() * channels);
            // Key k arrives with span (k-1, k)'s tangent and leaves with span (k, k+1)'s; the
            // ends take the one span they have.
            for (k, &i) in keys.iter().enumerate() {
                for c in 0..channels {
                    let into = k.checked_sub(1).map(|p| ends(keys[p], i, c).1);
                    let out = keys.get(k + 1).map(|&j| ends(i, j, c).0);
                    let fallback = slope(i, c);
                    slopes.push(into.or(out).unwrap_or(fallback));
                    out_slopes.push(out.or(into).unwrap_or(fallback));
                }
            }
        } else {
            slopes.extend(keys.iter().flat_map(|&i| each(i)).map(|(i, c)| slope(i, c)));
        }
        let times = keys.iter().map(|&i| times[i]).collect();
        Ok((CatmullRom { times, channels, values, slopes, out_slopes }, blame))
    }

    /// The glTF `CUBICSPLINE` keyframes that reproduce this spline exactly.
    pub fn to_cubic_spline(&self) -> Track {
        let c = self.channels;
        let mut data = Vec::with_capacity(self.keys() * 3 * c);
        for k in 0..self.keys() {
            data.extend((0..c).map(|ch| self.tangent(k, ch) as f32));
            data.extend((0..c).map(|ch| self.value(k, ch) as f32));
            data.extend((0..c).map(|ch| self.out_tangent(k, ch) as f32));
        }
        Track {
            times: self.times.iter().map(|&t| t as f32).collect(),
            interpolation: Interpolation::CubicSpline,
            width: c,
            values: data,
        }
    }
}

/// Keys on `n` samples, each placed as far after the last as `violation(i, j)` allows (the
/// channel to blame when span `(i, j)` is out of bounds, `None` when it holds): the span is
/// doubled while it holds, then bisected between the last good and the first bad end.
fn farthest_keys(
    n: usize,
    mut violation: impl FnMut(usize, usize) -> Option<usize>,
) -> (Vec<usize>, Vec<Option<usize>>) {
    let (mut keys, mut blame) = (vec![0usize], vec![None]);
    let mut i = 0;
    while i + 1 < n {
        // Double the span while it holds, then bisect between the last good and first bad.
        let (mut good, mut bad, mut culprit) = (i + 1, None, None);
        let mut step = 2;
        while good + 1 < n && bad.is_none() {
            let j = (i + step).min(n - 1);
            match violation(i, j) {
                None => good = j,
                Some(c) => (bad, culprit) = (Some(j), Some(c)),
            }
            step *= 2;
        }
        if let Some(mut hi) = bad {
            while hi > good + 1 {
                let mid = good + (hi - good) / 2;
                match violation(i, mid) {
                    None => good = mid,
                    Some(c) => (hi, culprit) = (mid, Some(c)),
                }
            }
        }
        keys.push(good);
        blame.push(culprit);
        i = good;
    }
    (keys, blame)
}

/// The largest `|dev[c]| / tolerance(c)` over the channels, and its channel (the first on ties;
/// `(0, 0)` when every deviation is zero): the error measure of a per-channel tolerance.
pub(crate) fn worst_ratio(dev: &[f64], tolerance: impl Fn(usize) -> f64) -> (f64, usize) {
    dev.iter().enumerate().fold((0.0, 0), |w, (c, d)| {
        let r = d.abs() / tolerance(c);
        if r > w.0 {
            (r, c)
        } else {
            w
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples() -> (Vec<f64>, Vec<f64>) {
        let times: Vec<f64> = (0..600).map(|i| i as f64 / 120.0).collect();
        let values =
            times.iter().flat_map(|&t| [(3.0 * t).sin() + 0.3 * (11.0 * t).cos(), (t * 1.7).cos() * 2.0]).collect();
        (times, values)
    }

    #[test]
    fn keys_are_interpolated_and_tangents_are_catmull_rom() {
        let s = CatmullRom::new(vec![0.0, 1.0, 3.0], 1, vec![0.0, 2.0, 0.0]).unwrap();
        let mut out = [0.0];
        for (t, v) in [(0.0, 0.0), (1.0, 2.0), (3.0, 0.0)] {
            s.eval(t, &mut out);
            assert!((out[0] - v).abs() < 1e-12);
        }
        assert_eq!(s.tangent(1, 0), 0.0);
        assert_eq!(s.tangent(0, 0), 2.0);
    }

    #[test]
    fn reduction_meets_the_tolerance_with_few_keys() {
        let (times, values) = samples();
        let mut counts = Vec::new();
        for tol in [0.1, 0.01, 0.001] {
            let s = CatmullRom::fit(&times, &values, 2, tol).unwrap();
            let mut out = [0.0; 2];
            for (i, &t) in times.iter().enumerate() {
                s.eval(t, &mut out);
                for c in 0..2 {
                    assert!((out[c] - values[i * 2 + c]).abs() <= tol + 1e-12, "tol {tol} at {t}");
                }
            }
            counts.push(s.keys());
        }
        // Catmull-Rom tangents are second-order accurate: about 3x the keys per decade.
        assert!(counts[0] < counts[1] && counts[1] < counts[2], "{counts:?}");
        assert!(counts[1] * 8 < times.len(), "{counts:?} keys for {} samples", times.len());
    }

    #[test]
    fn a_bounded_fit_stays_inside_its_bounds_between_the_frames_too() {
        // Curves resting on their bounds and leaving them steeply, as a rig's weights do: an
        // unbounded Catmull-Rom tangent at the last resting frame dips below 0.
        let times: Vec<f64> = (0..600).map(|i| i as f64 / 120.0).collect();
        let values: Vec<f64> = times
            .iter()
            .flat_map(|&t| [(2.0 * (t * 1.3).sin()).clamp(0.0, 1.0), ((t * 2.9).cos() * 3.0 - 1.0).clamp(0.0, 1.0)])
            .collect();
        let bounds = [[0.0, 1.0]; 2];
        let tol = 0.01;
        let error = |_: usize, dev: &[f64]| worst_ratio(dev, |_| tol);
        let (free, _) = CatmullRom::fit_with(&times, &values, 2, error).unwrap();
        let (s, _) = CatmullRom::fit_within(&times, &values, 2, Some(&bounds), error).unwrap();
        let track = s.to_cubic_spline();
        let (mut a, mut b, mut c) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let mut free_outside = 0.0f64;
        for i in 0..50_000 {
            let t = i as f64 * 5.0 / 50_000.0;
            s.eval(t, &mut a);
            track.eval(t, &mut b);
            free.eval(t, &mut c);
            for ch in 0..2 {
                assert!((0.0..=1.0).contains(&a[ch]), "channel {ch} at {t}: {}", a[ch]);
                assert!((a[ch] - b[ch]).abs() < 1e-5, "glTF keys at {t}: {} vs {}", b[ch], a[ch]);
                free_outside = free_outside.max(-c[ch]).max(c[ch] - 1.0);
            }
        }
        assert!(free_outside > 1e-3, "the unbounded fit leaves the bounds ({free_outside}): the test means something");
        for (i, &t) in times.iter().enumerate() {
            s.eval(t, &mut a);
            for ch in 0..2 {
                assert!((a[ch] - values[i * 2 + ch]).abs() <= tol + 1e-12, "tolerance at {t}");
            }
        }
        assert!(s.keys() < free.keys() * 2, "{} keys bounded, {} free", s.keys(), free.keys());
    }

    #[test]
    fn gltf_cubic_spline_reproduces_the_spline() {
        let (times, values) = samples();
        let s = CatmullRom::fit(&times, &values, 2, 0.01).unwrap();
        let g = s.to_cubic_spline();
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        for i in 0..2000 {
            let t = i as f64 * 5.0 / 2000.0;
            s.eval(t, &mut a);
            g.eval(t, &mut b);
            for c in 0..2 {
                assert!((a[c] - b[c]).abs() < 1e-5, "{t}: {} vs {}", a[c], b[c]);
            }
        }
    }
}
