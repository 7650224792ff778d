//! Weight curves as Catmull-Rom splines (Li and Deng 2007, Section VI), with keyframe reduction
//! and the exact conversion to glTF `CUBICSPLINE` keyframes.
//!
//! Keys have non-uniform times `t_k` and values `v_k` for several channels at once (a glTF weights
//! sampler animates all morph targets of a mesh with one set of key times). The tangent at a key
//! is the Catmull-Rom (finite difference) slope `m_k = (v_{k+1} - v_{k-1}) / (t_{k+1} - t_{k-1})`,
//! one-sided at the ends; between keys the curve is the cubic Hermite segment. glTF's
//! `CUBICSPLINE` is the same Hermite form with in- and out-tangents per key in value per second
//! (the spec multiplies them by the key interval), so writing `a_k = b_k = m_k` reproduces the
//! spline exactly.
//!
//! Keyframe reduction is greedy insertion: start from the first and last sample, then repeatedly
//! insert the sample where the curve is furthest from the data (over all channels) until every
//! sample is within the tolerance. Only the spans whose tangents an insertion changes are
//! re-evaluated.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A Catmull-Rom spline of several channels through shared key times.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CatmullRom {
    /// Key times (seconds), strictly increasing.
    pub times: Vec<f64>,
    /// Channels per key.
    pub channels: usize,
    /// `keys x channels` values.
    pub values: Vec<f64>,
}

/// glTF `CUBICSPLINE` keyframes: per key, `channels` in-tangents, values and out-tangents.
#[derive(Debug, Clone, PartialEq)]
pub struct CubicSpline {
    /// Key times (seconds).
    pub times: Vec<f32>,
    /// Channels per key.
    pub channels: usize,
    /// `keys x 3 x channels`: in-tangents, values, out-tangents.
    pub data: Vec<f32>,
}

fn hermite(s: f64, td: f64, v0: f64, b0: f64, v1: f64, a1: f64) -> f64 {
    let (s2, s3) = (s * s, s * s * s);
    (2.0 * s3 - 3.0 * s2 + 1.0) * v0 + td * (s3 - 2.0 * s2 + s) * b0 + (-2.0 * s3 + 3.0 * s2) * v1 + td * (s3 - s2) * a1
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
        if times.windows(2).any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
            || times.iter().any(|t| !t.is_finite())
        {
            return Err(Error::Invalid("key times must be finite and strictly increasing".into()));
        }
        Ok(CatmullRom { times, channels, values })
    }

    /// Number of keys.
    pub fn keys(&self) -> usize {
        self.times.len()
    }

    fn value(&self, k: usize, c: usize) -> f64 {
        self.values[k * self.channels + c]
    }

    /// The Catmull-Rom tangent (value per second) of channel `c` at key `k`.
    pub fn tangent(&self, k: usize, c: usize) -> f64 {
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
            *o = hermite(s, td, self.value(k, c), self.tangent(k, c), self.value(k + 1, c), self.tangent(k + 1, c));
        }
    }

    /// Inserts a key at time `t` (or replaces the key there) with `values`.
    pub fn insert(&mut self, t: f64, values: &[f64]) -> Result<usize> {
        if values.len() != self.channels || !t.is_finite() {
            return Err(Error::Invalid(format!("a key needs {} finite values", self.channels)));
        }
        let k = self.times.partition_point(|&x| x < t);
        if k < self.keys() && self.times[k] == t {
            self.values[k * self.channels..(k + 1) * self.channels].copy_from_slice(values);
        } else {
            self.times.insert(k, t);
            let at = k * self.channels;
            self.values.splice(at..at, values.iter().copied());
        }
        Ok(k)
    }

    /// Removes key `k` (the last key cannot be removed).
    pub fn remove(&mut self, k: usize) -> Result<()> {
        if k >= self.keys() || self.keys() == 1 {
            return Err(Error::Invalid(format!("cannot remove key {k} of {}", self.keys())));
        }
        self.times.remove(k);
        self.values.drain(k * self.channels..(k + 1) * self.channels);
        Ok(())
    }

    /// Moves key `k` to time `t` with `values`, keeping the keys ordered.
    pub fn move_key(&mut self, k: usize, t: f64, values: &[f64]) -> Result<usize> {
        if k >= self.keys() {
            return Err(Error::Invalid(format!("no key {k} of {}", self.keys())));
        }
        if self.keys() == 1 {
            self.times[0] = t;
            self.values.copy_from_slice(values);
            return Ok(0);
        }
        self.remove(k)?;
        self.insert(t, values)
    }

    /// Fits keys to samples (`times.len() x channels`) so that every sample is within `tolerance`
    /// of the curve, by greedy insertion of the worst sample.
    pub fn fit(times: &[f64], samples: &[f64], channels: usize, tolerance: f64) -> Result<CatmullRom> {
        Self::fit_each(times, samples, channels, &vec![tolerance; channels])
    }

    /// As [`CatmullRom::fit`] with a tolerance per channel: keys are inserted, worst sample first
    /// (the largest error relative to its channel's tolerance), until every channel is within its
    /// own tolerance at every sample.
    pub fn fit_each(times: &[f64], samples: &[f64], channels: usize, tolerances: &[f64]) -> Result<CatmullRom> {
        let n = times.len();
        if n == 0 || samples.len() != n * channels || channels == 0 || tolerances.len() != channels {
            return Err(Error::Invalid("a fit needs samples and a tolerance for every channel".into()));
        }
        if let Some(t) = tolerances.iter().find(|t| t.is_nan() || **t <= 0.0) {
            return Err(Error::Invalid(format!("a curve tolerance must be positive, got {t}")));
        }
        let row = |i: usize| &samples[i * channels..(i + 1) * channels];
        if n == 1 {
            return CatmullRom::new(times.to_vec(), channels, row(0).to_vec());
        }
        let mut keys: Vec<usize> = vec![0, n - 1];
        let build = |keys: &[usize]| CatmullRom {
            times: keys.iter().map(|&i| times[i]).collect(),
            channels,
            values: keys.iter().flat_map(|&i| row(i).iter().copied()).collect(),
        };
        // Worst error and its sample, per span between consecutive keys.
        let span_error = |spline: &CatmullRom, keys: &[usize], s: usize, buf: &mut Vec<f64>| -> (f64, usize) {
            let mut worst = (0.0, keys[s]);
            for (i, &t) in times.iter().enumerate().take(keys[s + 1]).skip(keys[s] + 1) {
                spline.eval(t, buf);
                let e = buf.iter().zip(row(i)).zip(tolerances).map(|((a, b), t)| (a - b).abs() / t).fold(0.0, f64::max);
                if e > worst.0 {
                    worst = (e, i);
                }
            }
            worst
        };
        let mut buf = vec![0.0; channels];
        let mut spline = build(&keys);
        let mut spans = vec![span_error(&spline, &keys, 0, &mut buf)];
        while let Some((s, &(err, at))) = spans.iter().enumerate().max_by(|a, b| a.1 .0.total_cmp(&b.1 .0)) {
            if err <= 1.0 {
                break;
            }
            keys.insert(s + 1, at);
            spline.insert(times[at], row(at))?;
            spans.insert(s + 1, (0.0, 0));
            // The new key changes the tangents of its neighbours: spans s-1 ..= s+2 change.
            let (lo, hi) = (s.saturating_sub(1), (s + 3).min(keys.len() - 1));
            for (t, slot) in spans.iter_mut().enumerate().take(hi).skip(lo) {
                *slot = span_error(&spline, &keys, t, &mut buf);
            }
        }
        Ok(spline)
    }

    /// The glTF `CUBICSPLINE` keyframes that reproduce this spline exactly.
    pub fn to_cubic_spline(&self) -> CubicSpline {
        let c = self.channels;
        let mut data = Vec::with_capacity(self.keys() * 3 * c);
        for k in 0..self.keys() {
            let m: Vec<f32> = (0..c).map(|ch| self.tangent(k, ch) as f32).collect();
            data.extend_from_slice(&m);
            data.extend((0..c).map(|ch| self.value(k, ch) as f32));
            data.extend_from_slice(&m);
        }
        CubicSpline { times: self.times.iter().map(|&t| t as f32).collect(), channels: c, data }
    }
}

impl CubicSpline {
    /// Evaluates every channel at `t` as the glTF specification defines `CUBICSPLINE` (key times
    /// as stored, f32; the time itself in f64, as players evaluate it).
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let c = self.channels;
        let n = self.times.len();
        let at = |k: usize, part: usize, ch: usize| self.data[(k * 3 + part) * c + ch] as f64;
        let key = |k: usize| self.times[k] as f64;
        if n == 1 || t <= key(0) {
            (0..c).for_each(|ch| out[ch] = at(0, 1, ch));
            return;
        }
        if t >= key(n - 1) {
            (0..c).for_each(|ch| out[ch] = at(n - 1, 1, ch));
            return;
        }
        let k = self.times.partition_point(|&x| x as f64 <= t) - 1;
        let td = key(k + 1) - key(k);
        let s = (t - key(k)) / td;
        for (ch, o) in out.iter_mut().enumerate() {
            *o = hermite(s, td, at(k, 1, ch), at(k, 2, ch), at(k + 1, 1, ch), at(k + 1, 0, ch));
        }
    }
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

    #[test]
    fn control_points_move_insert_and_delete() {
        let mut s = CatmullRom::new(vec![0.0, 1.0, 2.0], 1, vec![0.0, 1.0, 0.0]).unwrap();
        let k = s.insert(1.5, &[3.0]).unwrap();
        assert_eq!((k, s.keys()), (2, 4));
        let mut out = [0.0];
        s.eval(1.5, &mut out);
        assert_eq!(out[0], 3.0);
        let k = s.move_key(2, 0.5, &[-1.0]).unwrap();
        assert_eq!((k, s.times.clone()), (1, vec![0.0, 0.5, 1.0, 2.0]));
        s.remove(1).unwrap();
        assert_eq!(s.times, vec![0.0, 1.0, 2.0]);
        assert!(CatmullRom::new(vec![0.0, 0.0], 1, vec![1.0, 2.0]).is_err());
    }
}
