//! A keyframe track as glTF stores it (key times in f32; STEP, LINEAR or CUBICSPLINE values):
//! the one representation and evaluation of an asset's weight curves and head motion, shared by
//! the model's splines, the glTF reader and writer, the edits and the studio.

/// The cubic Hermite segment between values `v0` and `v1` with out-tangent `b0` and in-tangent
/// `a1` (value per second), at `s` in [0, 1] of a span of `td` seconds: glTF's `CUBICSPLINE`
/// and the Catmull-Rom spline alike.
pub(crate) fn hermite(s: f64, td: f64, v0: f64, b0: f64, v1: f64, a1: f64) -> f64 {
    let (s2, s3) = (s * s, s * s * s);
    (2.0 * s3 - 3.0 * s2 + 1.0) * v0 + td * (s3 - 2.0 * s2 + s) * b0 + (-2.0 * s3 + 3.0 * s2) * v1 + td * (s3 - s2) * a1
}

/// A sampler's interpolation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Hold the previous key.
    Step,
    /// Linear (rotations: spherical).
    Linear,
    /// Cubic Hermite with in- and out-tangents per key.
    CubicSpline,
}

/// A keyframe track of `width` values per key.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Key times (seconds).
    pub times: Vec<f32>,
    /// How to interpolate.
    pub interpolation: Interpolation,
    /// Values per key.
    pub width: usize,
    /// `keys x width`, or `keys x 3 x width` for CUBICSPLINE (in-tangent, value, out-tangent).
    pub values: Vec<f32>,
}

impl Track {
    /// The track at time `t` (held constant outside the keys).
    pub fn eval(&self, t: f64, out: &mut [f64]) {
        let w = self.width;
        let n = self.times.len();
        let cubic = self.interpolation == Interpolation::CubicSpline;
        let value = |k: usize, c: usize| -> f64 {
            if cubic {
                self.values[(k * 3 + 1) * w + c] as f64
            } else {
                self.values[k * w + c] as f64
            }
        };
        if n == 0 {
            out.fill(0.0);
            return;
        }
        let key = |k: usize| self.times[k] as f64;
        if n == 1 || t <= key(0) {
            (0..w).for_each(|c| out[c] = value(0, c));
            return;
        }
        if t >= key(n - 1) {
            (0..w).for_each(|c| out[c] = value(n - 1, c));
            return;
        }
        let k = self.times.partition_point(|&x| x as f64 <= t) - 1;
        // Key times are f32: a time that rounds to a key is that key (frame times of long takes
        // would otherwise land a fraction of a frame off their keys).
        let eps = t.abs() * f32::EPSILON as f64;
        for kk in [k, k + 1] {
            if (t - key(kk)).abs() <= eps {
                (0..w).for_each(|c| out[c] = value(kk, c));
                return;
            }
        }
        let td = key(k + 1) - key(k);
        let s = (t - key(k)) / td;
        for (c, o) in out.iter_mut().enumerate() {
            *o = match self.interpolation {
                Interpolation::Step => value(k, c),
                Interpolation::Linear => value(k, c) + s * (value(k + 1, c) - value(k, c)),
                Interpolation::CubicSpline => {
                    let b = self.values[(k * 3 + 2) * w + c] as f64;
                    let a = self.values[(k + 1) * 3 * w + c] as f64;
                    hermite(s, td, value(k, c), b, value(k + 1, c), a)
                }
            };
        }
    }

    /// A rotation track (x y z w) at time `t`: spherical between LINEAR keys, normalised.
    pub fn eval_rotation(&self, t: f64) -> [f64; 4] {
        let mut q = [0.0; 4];
        if self.interpolation == Interpolation::Linear && self.times.len() > 1 {
            let n = self.times.len();
            let k = self.times.partition_point(|&x| (x as f64) <= t).saturating_sub(1).min(n - 2);
            let (t0, t1) = (self.times[k] as f64, self.times[k + 1] as f64);
            let eps = t.abs() * f32::EPSILON as f64;
            let s = if (t - t0).abs() <= eps {
                0.0
            } else if (t - t1).abs() <= eps {
                1.0
            } else {
                ((t - t0) / (t1 - t0)).clamp(0.0, 1.0)
            };
            let q0 = nalgebra::UnitQuaternion::from_quaternion(quat(&self.values[k * 4..k * 4 + 4]));
            let q1 = nalgebra::UnitQuaternion::from_quaternion(quat(&self.values[(k + 1) * 4..(k + 1) * 4 + 4]));
            let r = q0.slerp(&q1, s);
            return [r.i, r.j, r.k, r.w];
        }
        self.eval(t, &mut q);
        let l = q.iter().map(|x| x * x).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
        q.map(|x| x / l)
    }
}

fn quat(v: &[f32]) -> nalgebra::Quaternion<f64> {
    nalgebra::Quaternion::new(v[3] as f64, v[0] as f64, v[1] as f64, v[2] as f64)
}

/// Editing a track's keys in place: what `edit` and the studio do to a curve.
impl Track {
    /// Whether the track is CUBICSPLINE (tangents beside each value).
    pub fn is_cubic(&self) -> bool {
        self.interpolation == Interpolation::CubicSpline
    }

    /// Index of value `c` of key `k` in [`Track::values`]; on CUBICSPLINE `part` picks the
    /// in-tangent (0), the value (1) or the out-tangent (2).
    pub fn slot(&self, k: usize, part: usize, c: usize) -> usize {
        if self.is_cubic() {
            (k * 3 + part) * self.width + c
        } else {
            k * self.width + c
        }
    }

    /// The derivative (per second) of every channel at `time`.
    fn derivative(&self, time: f64) -> Vec<f64> {
        let h = 1e-4;
        let (mut a, mut b) = (vec![0.0; self.width], vec![0.0; self.width]);
        self.eval(time - h, &mut a);
        self.eval(time + h, &mut b);
        a.iter().zip(&b).map(|(a, b)| (b - a) / (2.0 * h)).collect()
    }

    /// The key at `time` (within a microsecond), inserting one that leaves every curve unchanged
    /// (its value, and for CUBICSPLINE its derivative, taken from the curve).
    pub fn key_at(&mut self, time: f64) -> usize {
        let k = self.times.partition_point(|&x| (x as f64) < time - 1e-6);
        if k < self.times.len() && (self.times[k] as f64 - time).abs() <= 1e-6 {
            return k;
        }
        let mut v = vec![0.0; self.width];
        self.eval(time, &mut v);
        let w = self.width;
        if self.is_cubic() {
            let d = self.derivative(time);
            // The neighbours' tangents are per second, so they stay valid across the split.
            let mut block: Vec<f32> = d.iter().map(|&x| x as f32).collect();
            block.extend(v.iter().map(|&x| x as f32));
            block.extend(d.iter().map(|&x| x as f32));
            let at = k * 3 * w;
            self.values.splice(at..at, block);
        } else {
            let at = k * w;
            self.values.splice(at..at, v.iter().map(|&x| x as f32));
        }
        self.times.insert(k, time as f32);
        k
    }

    /// Catmull-Rom tangents for channel `c` at keys `ks` from the current key values (CUBICSPLINE
    /// only; other tracks have none).
    pub fn retangent(&mut self, c: usize, ks: impl Iterator<Item = usize>) {
        let n = self.times.len();
        if !self.is_cubic() || n < 2 {
            return;
        }
        for k in ks.filter(|&k| k < n) {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            let m =
                (self.values[self.slot(b, 1, c)] - self.values[self.slot(a, 1, c)]) / (self.times[b] - self.times[a]);
            let (i, o) = (self.slot(k, 0, c), self.slot(k, 2, c));
            self.values[i] = m;
            self.values[o] = m;
        }
    }

    /// The value of channel `c` at key `k`'s time on the curve through the other keys: the
    /// neighbours' interpolation (on CUBICSPLINE the Catmull-Rom segment between them), or the
    /// one neighbour's value at either end.
    pub fn without_key(&self, k: usize, c: usize) -> f64 {
        let n = self.times.len();
        let v = |k: usize| self.values[self.slot(k, 1, c)] as f64;
        if n < 2 {
            return v(k);
        }
        if k == 0 || k == n - 1 {
            return v(if k == 0 { 1 } else { n - 2 });
        }
        let (a, b) = (k - 1, k + 1);
        let (ta, tb) = (self.times[a] as f64, self.times[b] as f64);
        let s = (self.times[k] as f64 - ta) / (tb - ta);
        match self.interpolation {
            Interpolation::Step => v(a),
            Interpolation::Linear => v(a) + s * (v(b) - v(a)),
            Interpolation::CubicSpline => {
                // The neighbours' Catmull-Rom tangents as if key k were not there.
                let (pa, nb) = (a.saturating_sub(1), (b + 1).min(n - 1));
                let slope = |i: usize, j: usize| (v(j) - v(i)) / (self.times[j] as f64 - self.times[i] as f64);
                hermite(s, tb - ta, v(a), slope(pa, b), v(b), slope(a, nb))
            }
        }
    }
}
