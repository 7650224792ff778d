//! Head-motion removal: the rigid transform of each frame that maps a reference head shape onto
//! the frame's stabilization markers, and its inverse applied to every marker.
//!
//! Per frame, the least-squares rotation and translation (Kabsch; Arun, Huang and Blostein 1987,
//! by SVD of the 3x3 cross-covariance) from the reference shape to the frame's valid
//! stabilization markers. The reference is the mean aligned shape of generalized Procrustes
//! analysis: start from the first complete frame, align every frame, average, repeat until the
//! mean stops moving. The reference stays in the capture's coordinates (near the head pose of the
//! first complete frame), so stabilized data is where the face was, minus the motion. Frames with
//! fewer than 3 valid, non-collinear stabilization markers get a transform interpolated from the
//! nearest solved frames (rotation by slerp, translation linearly).
//!
//! Transforms map reference to capture: `p_capture = R p_reference + t`. Rotations are stored as
//! unit quaternions `[x, y, z, w]` (glTF's order), translations in the take's units.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::take::{Take, Units};
use crate::error::{Error, Result};

/// Frames used to estimate the reference shape; enough for a stable mean, few enough that the
/// Procrustes iterations cost little next to the one pass over the whole take.
const REFERENCE_FRAMES: usize = 4096;
const MAX_ITERATIONS: usize = 20;

/// The head motion of a take: one rigid transform per frame, and the reference head shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadMotion {
    /// Labels of the stabilization markers.
    pub labels: Vec<String>,
    /// Reference positions of the stabilization markers, `markers x 3`.
    pub reference: Vec<f32>,
    /// Units of `reference` and `translations`.
    pub units: Units,
    /// Per frame, reference-to-capture rotation as a unit quaternion `[x, y, z, w]`.
    pub rotations: Vec<[f32; 4]>,
    /// Per frame, reference-to-capture translation.
    pub translations: Vec<[f32; 3]>,
    /// Per frame, whether the transform was interpolated rather than solved.
    pub interpolated: Vec<bool>,
    /// Root-mean-square distance of the valid stabilization markers from the transformed
    /// reference, over all solved frames (how rigid the head markers really were).
    pub rms_residual: f64,
}

impl HeadMotion {
    /// Number of frames whose transform was interpolated.
    pub fn interpolated_frames(&self) -> usize {
        self.interpolated.iter().filter(|i| **i).count()
    }

    fn rotation(&self, f: usize) -> Matrix3<f64> {
        let [x, y, z, w] = self.rotations[f].map(f64::from);
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)).to_rotation_matrix().into_inner()
    }
}

/// A rigid fit: rotation, translation and the sum of squared residuals.
type Fit = (UnitQuaternion<f64>, Vector3<f64>, f64);

/// Least-squares rigid fit of `reference` onto `frame` over the markers where `valid`; `None` when
/// fewer than three valid markers or they are collinear.
///
/// Horn's quaternion method with the largest eigenvalue found by Newton's method on the
/// characteristic polynomial (Theobald 2005, "QCP"): a few hundred flops per frame, against a
/// 3x3 SVD's few thousand. The SVD (Kabsch) takes over where the eigenvector is ill-conditioned.
fn fit(reference: &[Vector3<f64>], frame: &[Vector3<f64>], valid: &[bool]) -> Option<Fit> {
    let n = valid.iter().filter(|v| **v).count();
    if n < 3 {
        return None;
    }
    let pairs = || reference.iter().zip(frame).zip(valid).filter(|(_, v)| **v).map(|(p, _)| p);
    let (mut ca, mut cb) = (Vector3::zeros(), Vector3::zeros());
    for (a, b) in pairs() {
        ca += a;
        cb += b;
    }
    ca /= n as f64;
    cb /= n as f64;
    let mut h = Matrix3::zeros();
    let mut g = Matrix3::zeros();
    let mut e = 0.0;
    for (a, b) in pairs() {
        let (da, db) = (a - ca, b - cb);
        h += da * db.transpose();
        g += da * da.transpose();
        e += da.norm_squared() + db.norm_squared();
    }
    // Collinear reference markers leave the rotation about their line free: the second
    // elementary symmetric function of the spread's eigenvalues (l1 l2 + l1 l3 + l2 l3) vanishes.
    let tr = g.trace();
    let s2 = 0.5 * (tr * tr - (g * g).trace());
    if tr.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || s2 <= 1e-10 * tr * tr {
        return None;
    }
    let (sxx, sxy, sxz) = (h[(0, 0)], h[(0, 1)], h[(0, 2)]);
    let (syx, syy, syz) = (h[(1, 0)], h[(1, 1)], h[(1, 2)]);
    let (szx, szy, szz) = (h[(2, 0)], h[(2, 1)], h[(2, 2)]);
    let k = nalgebra::Matrix4::new(
        sxx + syy + szz,
        syz - szy,
        szx - sxz,
        sxy - syx,
        syz - szy,
        sxx - syy - szz,
        sxy + syx,
        szx + sxz,
        szx - sxz,
        sxy + syx,
        -sxx + syy - szz,
        syz + szy,
        sxy - syx,
        szx + sxz,
        syz + szy,
        -sxx - syy + szz,
    );
    // det(K - l I) = l^4 + c2 l^2 + c1 l + c0 (K is traceless).
    let c2 = -2.0 * h.norm_squared();
    let c1 = -8.0 * h.determinant();
    let c0 = k.determinant();
    let mut l = 0.5 * e;
    for _ in 0..50 {
        let l2 = l * l;
        let p = (l2 + c2) * l2 + c1 * l + c0;
        let dp = 4.0 * l2 * l + 2.0 * c2 * l + c1;
        if dp == 0.0 {
            break;
        }
        let step = p / dp;
        l -= step;
        if step.abs() <= 1e-13 * l.abs() {
            break;
        }
    }
    // The eigenvector: the largest column of the adjugate of K - l I (each column is a multiple
    // of it, as K - l I has rank 3).
    let m = k - nalgebra::Matrix4::identity() * l;
    let mut best = nalgebra::Vector4::zeros();
    let mut best_norm = 0.0;
    for col in 0..4 {
        let v = nalgebra::Vector4::from_fn(|row, _| cofactor(&m, col, row));
        let nv = v.norm_squared();
        if nv > best_norm {
            best_norm = nv;
            best = v;
        }
    }
    let scale = e * e * e;
    let q = if best_norm > 1e-20 * scale * scale && best_norm.is_finite() {
        let v = best / best_norm.sqrt();
        UnitQuaternion::from_quaternion(Quaternion::new(v[0], v[1], v[2], v[3]))
    } else {
        kabsch(&h)?
    };
    let t = cb - q * ca;
    Some((q, t, (e - 2.0 * l).max(0.0)))
}

/// The cofactor of `m` at (`row`, `col`): the signed determinant of `m` without that row and column.
#[inline]
fn cofactor(m: &nalgebra::Matrix4<f64>, row: usize, col: usize) -> f64 {
    let r: [usize; 3] = match row {
        0 => [1, 2, 3],
        1 => [0, 2, 3],
        2 => [0, 1, 3],
        _ => [0, 1, 2],
    };
    let c: [usize; 3] = match col {
        0 => [1, 2, 3],
        1 => [0, 2, 3],
        2 => [0, 1, 3],
        _ => [0, 1, 2],
    };
    let a = |i: usize, j: usize| m[(r[i], c[j])];
    let det = a(0, 0) * (a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1)) - a(0, 1) * (a(1, 0) * a(2, 2) - a(1, 2) * a(2, 0))
        + a(0, 2) * (a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0));
    if (row + col).is_multiple_of(2) {
        det
    } else {
        -det
    }
}

/// The rotation of an SVD of the cross-covariance `h` (Kabsch), for the rare ill-conditioned frame.
fn kabsch(h: &Matrix3<f64>) -> Option<UnitQuaternion<f64>> {
    let svd = h.svd(true, true);
    let (u, vt, sv) = (svd.u?, svd.v_t?, svd.singular_values);
    let v = vt.transpose();
    let smallest = (0..3).min_by(|&i, &j| sv[i].total_cmp(&sv[j]))?;
    let mut d = Matrix3::identity();
    d[(smallest, smallest)] = (v * u.transpose()).determinant().signum();
    Some(UnitQuaternion::from_matrix(&(v * d * u.transpose())))
}

fn gather(take: &Take, markers: &[usize], f: usize, pos: &mut [Vector3<f64>], valid: &mut [bool]) {
    for (k, &m) in markers.iter().enumerate() {
        let p = take.position(f, m);
        pos[k] = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        valid[k] = take.is_valid(f, m);
    }
}

/// Estimates the head motion of `take` from the markers at `markers` (indices into the take).
pub fn estimate(take: &Take, markers: &[usize]) -> Result<HeadMotion> {
    let k = markers.len();
    if k < 3 {
        return Err(Error::Invalid(format!("head-motion removal needs at least 3 markers, got {k}")));
    }
    if let Some(&m) = markers.iter().find(|&&m| m >= take.markers()) {
        return Err(Error::Invalid(format!("stabilization marker index {m} is out of range")));
    }
    // Reference: generalized Procrustes over an even subsample of the complete frames.
    let complete: Vec<usize> = (0..take.frames).filter(|&f| markers.iter().all(|&m| take.is_valid(f, m))).collect();
    let Some(&start) = complete.first() else {
        return Err(Error::Invalid(format!(
            "no frame has all {k} stabilization markers; head motion cannot be estimated"
        )));
    };
    // The motion is fitted onto the reference as it is stored (f32), so that a later take
    // fitted onto the stored reference, or this take again, gets exactly this motion.
    let reference = reference_shape(take, markers, &complete, start)?;
    let stored: Vec<Vector3<f64>> = reference.iter().map(|p| p.map(|x| x as f32 as f64)).collect();
    Ok(motion_onto(take, markers, &stored))
}

/// Estimates the head motion of `take` onto a reference shape found before (another take's,
/// `markers x 3` in the order of `markers`), so that takes of one session share one head frame.
pub fn estimate_onto(take: &Take, markers: &[usize], reference: &[f32]) -> Result<HeadMotion> {
    let k = markers.len();
    if k < 3 || reference.len() != k * 3 {
        return Err(Error::Invalid(format!(
            "head-motion removal onto a reference of {} points needs as many markers (at least 3), got {k}",
            reference.len() / 3
        )));
    }
    if let Some(&m) = markers.iter().find(|&&m| m >= take.markers()) {
        return Err(Error::Invalid(format!("stabilization marker index {m} is out of range")));
    }
    let reference: Vec<Vector3<f64>> =
        reference.chunks_exact(3).map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
    Ok(motion_onto(take, markers, &reference))
}

/// The head motion of every frame onto `reference`.
fn motion_onto(take: &Take, markers: &[usize], reference: &[Vector3<f64>]) -> HeadMotion {
    let FrameFits { mut rotations, mut translations, interpolated, err, count } = fit_frames(take, markers, reference);
    fill_unsolved(&mut rotations, &mut translations, &interpolated);
    HeadMotion {
        labels: markers.iter().map(|&m| take.labels[m].clone()).collect(),
        reference: reference.iter().flat_map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect(),
        units: take.units,
        rotations,
        translations,
        interpolated,
        rms_residual: if count > 0 { (err / count as f64).sqrt() } else { 0.0 },
    }
}

/// The head's reference shape: generalized Procrustes over an even subsample of the `complete`
/// frames, started from frame `start` and kept where it began (the mean aligned back onto it).
fn reference_shape(take: &Take, markers: &[usize], complete: &[usize], start: usize) -> Result<Vec<Vector3<f64>>> {
    let k = markers.len();
    let step = complete.len().div_ceil(REFERENCE_FRAMES).max(1);
    let sample: Vec<usize> = complete.iter().step_by(step).copied().collect();
    let mut pos = vec![Vector3::zeros(); k];
    let mut valid = vec![true; k];
    gather(take, markers, start, &mut pos, &mut valid);
    let mut reference = pos.clone();
    let scale: f64 = {
        let c = reference.iter().sum::<Vector3<f64>>() / k as f64;
        (reference.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / k as f64).sqrt().max(f64::MIN_POSITIVE)
    };
    const SUM_CHUNK: usize = 64;
    for _ in 0..MAX_ITERATIONS {
        // Fixed chunks summed in order, so the mean is the same bits on any thread count.
        let parts: Vec<Vec<Vector3<f64>>> = sample
            .par_chunks(SUM_CHUNK)
            .map(|chunk| {
                let (mut pos, mut valid) = (vec![Vector3::zeros(); k], vec![true; k]);
                let mut acc = vec![Vector3::zeros(); k];
                for &f in chunk {
                    gather(take, markers, f, &mut pos, &mut valid);
                    if let Some((q, t, _)) = fit(&reference, &pos, &valid) {
                        let inv = q.inverse();
                        for (a, p) in acc.iter_mut().zip(pos.iter()) {
                            *a += inv * (p - t);
                        }
                    }
                }
                acc
            })
            .collect();
        let mut sums = vec![Vector3::zeros(); k];
        for part in &parts {
            sums.iter_mut().zip(part).for_each(|(x, y)| *x += y);
        }
        let mean: Vec<Vector3<f64>> = sums.iter().map(|s| s / sample.len() as f64).collect();
        // Keep the mean where the first reference was: align it back onto the starting shape.
        let all = vec![true; k];
        let (q, t, _) = fit(&mean, &reference, &all).ok_or_else(|| {
            Error::Invalid("the stabilization markers are collinear; choose at least 3 that span a plane".into())
        })?;
        let next: Vec<Vector3<f64>> = mean.iter().map(|p| q * p + t).collect();
        let change = next.iter().zip(&reference).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
        reference = next;
        if change < 1e-7 * scale {
            break;
        }
    }
    Ok(reference)
}

/// The head's pose at every frame, as fitted.
struct FrameFits {
    /// Quaternions `[x, y, z, w]`, in one hemisphere from frame to frame.
    rotations: Vec<[f32; 4]>,
    translations: Vec<[f32; 3]>,
    /// Frames too few markers could fit, left for [`fill_unsolved`].
    interpolated: Vec<bool>,
    /// The fits' summed squared error, and the count of markers it is over.
    err: f64,
    count: usize,
}

/// The head's pose onto `reference` at every frame: one pass over the take, straight into the
/// output arrays.
fn fit_frames(take: &Take, markers: &[usize], reference: &[Vector3<f64>]) -> FrameFits {
    let k = markers.len();
    let mut rotations = vec![[0.0f32, 0.0, 0.0, 1.0]; take.frames];
    let mut translations = vec![[0.0f32; 3]; take.frames];
    let mut interpolated = vec![true; take.frames];
    const CHUNK: usize = 4096;
    let (err, count) = rotations
        .par_chunks_mut(CHUNK)
        .zip(translations.par_chunks_mut(CHUNK))
        .zip(interpolated.par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(c, ((rot, tr), interp))| {
            let (mut pos, mut valid) = (vec![Vector3::zeros(); k], vec![true; k]);
            let (mut err, mut count) = (0.0, 0usize);
            for (i, ((r, t), unsolved)) in rot.iter_mut().zip(tr.iter_mut()).zip(interp.iter_mut()).enumerate() {
                gather(take, markers, c * CHUNK + i, &mut pos, &mut valid);
                if let Some((q, tv, e)) = fit(reference, &pos, &valid) {
                    *r = [q.i as f32, q.j as f32, q.k as f32, q.w as f32];
                    *t = [tv.x as f32, tv.y as f32, tv.z as f32];
                    *unsolved = false;
                    err += e;
                    count += valid.iter().filter(|v| **v).count();
                }
            }
            (err, count)
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    // Keep consecutive quaternions in one hemisphere so interpolation takes the short way.
    let mut last: Option<[f32; 4]> = None;
    for (r, _) in rotations.iter_mut().zip(&interpolated).filter(|(_, i)| !**i) {
        if let Some(p) = last {
            if p[0] * r[0] + p[1] * r[1] + p[2] * r[2] + p[3] * r[3] < 0.0 {
                *r = r.map(|c| -c);
            }
        }
        last = Some(*r);
    }
    FrameFits { rotations, translations, interpolated, err, count }
}

/// Fills the frames left unsolved (`interpolated`) from their nearest solved neighbours: slerp
/// and a straight line between two, the one neighbour's pose past either end.
fn fill_unsolved(rotations: &mut [[f32; 4]], translations: &mut [[f32; 3]], interpolated: &[bool]) {
    let frames = interpolated.len();
    let solved: Vec<usize> = (0..frames).filter(|&f| !interpolated[f]).collect();
    let mut next_solved = solved.iter().peekable();
    let mut prev: Option<usize> = None;
    for f in 0..frames {
        if !interpolated[f] {
            prev = Some(f);
            next_solved.next();
            continue;
        }
        let next = next_solved.peek().copied().copied();
        let (q, t) = match (prev, next) {
            (Some(a), Some(b)) => {
                let s = (f - a) as f32 / (b - a) as f32;
                let qa = to_unit(rotations[a]);
                let qb = to_unit(rotations[b]);
                let q = qa.slerp(&qb, s as f64);
                let (ta, tb) = (translations[a], translations[b]);
                ([q.i as f32, q.j as f32, q.k as f32, q.w as f32], std::array::from_fn(|i| ta[i] + s * (tb[i] - ta[i])))
            }
            (Some(a), None) => (rotations[a], translations[a]),
            (None, Some(b)) => (rotations[b], translations[b]),
            // Only when no frame is solved, which the caller rules out: left as they are.
            (None, None) => continue,
        };
        rotations[f] = q;
        translations[f] = t;
    }
}

fn to_unit(q: [f32; 4]) -> UnitQuaternion<f64> {
    let [x, y, z, w] = q.map(f64::from);
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
}

fn check(take: &Take, motion: &HeadMotion) -> Result<()> {
    if motion.rotations.len() != take.frames || motion.translations.len() != take.frames {
        return Err(Error::Invalid(format!(
            "head motion has {} frames, the take {}",
            motion.rotations.len(),
            take.frames
        )));
    }
    if motion.units != take.units {
        return Err(Error::Invalid(format!("head motion is in {}, the take in {}", motion.units, take.units)));
    }
    Ok(())
}

/// Removes head motion: every valid sample becomes `R^T (p - t)`, in the reference head frame.
pub fn remove(take: &mut Take, motion: &HeadMotion) -> Result<()> {
    check(take, motion)?;
    transform(take, motion, true);
    Ok(())
}

/// Re-applies head motion to a stabilized take: every valid sample becomes `R p + t`.
pub fn apply(take: &mut Take, motion: &HeadMotion) -> Result<()> {
    check(take, motion)?;
    transform(take, motion, false);
    Ok(())
}

fn transform(take: &mut Take, motion: &HeadMotion, inverse: bool) {
    let m = take.markers();
    if m == 0 {
        return;
    }
    take.positions.par_chunks_mut(m * 3).zip(take.valid.par_chunks(m)).enumerate().for_each(|(f, (pos, valid))| {
        let r = motion.rotation(f);
        let t = Vector3::from(motion.translations[f].map(f64::from));
        let (r, t) = if inverse { (r.transpose(), -(r.transpose() * t)) } else { (r, t) };
        let r = r.map(|x| x as f32);
        let t = t.map(|x| x as f32);
        for (p, _) in pos.chunks_exact_mut(3).zip(valid).filter(|(_, v)| **v) {
            let q = r * Vector3::new(p[0], p[1], p[2]) + t;
            p.copy_from_slice(q.as_slice());
        }
    });
}

/// Estimates and removes head motion in one step; returns the motion for later re-application.
pub fn stabilize(take: &mut Take, markers: &[usize]) -> Result<HeadMotion> {
    let motion = estimate(take, markers)?;
    remove(take, &motion)?;
    Ok(motion)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rigid 4-marker head plus one marker moving on its own, under a known motion.
    fn moving_head(frames: usize) -> (Take, Vec<Matrix3<f64>>, Vec<Vector3<f64>>) {
        let shape = [[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 120.0, 0.0], [10.0, 20.0, 90.0], [50.0, 50.0, 50.0]];
        let labels = (0..5).map(|i| format!("M{i}")).collect();
        let mut take = Take::empty(labels, 100.0, Units::Millimeters, frames);
        let (mut rs, mut ts) = (Vec::new(), Vec::new());
        for f in 0..frames {
            let a = f as f64 * 0.01;
            let r = *nalgebra::Rotation3::from_euler_angles(0.3 * a.sin(), 0.2 * a, -0.1 * a.cos()).matrix();
            let t = Vector3::new(10.0 * a, -5.0 * a.sin(), 300.0);
            for (m, s) in shape.iter().enumerate() {
                let mut p = Vector3::from(*s);
                if m == 4 {
                    p.z += 10.0 * (a * 3.0).sin();
                }
                let q = r * p + t;
                let i = (f * 5 + m) * 3;
                take.positions[i..i + 3].copy_from_slice(&[q.x as f32, q.y as f32, q.z as f32]);
                take.valid[f * 5 + m] = true;
            }
            rs.push(r);
            ts.push(t);
        }
        (take, rs, ts)
    }

    #[test]
    fn stabilized_head_markers_stand_still() {
        let (mut take, _, _) = moving_head(200);
        let motion = stabilize(&mut take, &[0, 1, 2, 3]).unwrap();
        assert!(motion.rms_residual < 1e-3, "{}", motion.rms_residual);
        for f in 0..take.frames {
            for m in 0..4 {
                let (p, q) = (take.position(f, m), take.position(0, m));
                for a in 0..3 {
                    assert!((p[a] - q[a]).abs() < 2e-3, "frame {f} marker {m}: {p:?} vs {q:?}");
                }
            }
        }
        // The free marker keeps its own motion: 10 mm along the head's z.
        let z: Vec<f32> = (0..take.frames).map(|f| take.position(f, 4)[2]).collect();
        let range = z.iter().cloned().fold(f32::MIN, f32::max) - z.iter().cloned().fold(f32::MAX, f32::min);
        assert!((range - 20.0).abs() < 0.1, "{range}");
    }

    #[test]
    fn apply_undoes_remove() {
        let (take, _, _) = moving_head(50);
        let mut t = take.clone();
        let motion = stabilize(&mut t, &[0, 1, 2, 3]).unwrap();
        apply(&mut t, &motion).unwrap();
        for (a, b) in t.positions.iter().zip(&take.positions) {
            assert!((a - b).abs() < 1e-3, "{a} vs {b}");
        }
    }

    #[test]
    fn frames_with_too_few_markers_are_interpolated() {
        let (mut take, rs, ts) = moving_head(100);
        // Frames 40..50 see only two head markers; frame 60 sees three collinear-free ones.
        for f in 40..50 {
            take.valid[f * 5 + 1] = false;
            take.valid[f * 5 + 2] = false;
        }
        take.valid[60 * 5 + 3] = false;
        take.normalize_gaps();
        let motion = estimate(&take, &[0, 1, 2, 3]).unwrap();
        assert_eq!(motion.interpolated_frames(), 10);
        assert!(!motion.interpolated[60]);
        // The interpolated motion is close to the true (smooth) motion, relative to frame 0.
        let r0 = motion.rotation(0).transpose() * rs[0];
        let f = 45;
        let rf = motion.rotation(f).transpose() * rs[f];
        assert!((rf - r0).norm() < 1e-3, "{}", (rf - r0).norm());
        let t = Vector3::from(motion.translations[f].map(f64::from));
        let expect =
            rs[f] * (rs[0].transpose() * (Vector3::from(motion.translations[0].map(f64::from)) - ts[0])) + ts[f];
        assert!((t - expect).norm() < 0.5, "{t} vs {expect}");
    }

    #[test]
    fn quaternion_fit_agrees_with_the_svd() {
        let mut rng = crate::sample::Rng::new(3);
        for case in 0..200 {
            let n = 3 + case % 6;
            let a: Vec<Vector3<f64>> =
                (0..n).map(|_| Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 50.0).collect();
            let axis = nalgebra::Unit::new_normalize(Vector3::new(rng.normal(), rng.normal(), rng.normal()));
            let r = UnitQuaternion::from_axis_angle(&axis, rng.range(-3.1, 3.1));
            let t = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 100.0;
            let noise = if case % 2 == 0 { 0.0 } else { 2.0 };
            let b: Vec<Vector3<f64>> =
                a.iter().map(|p| r * p + t + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * noise).collect();
            let valid = vec![true; n];
            let (q, _, err) = fit(&a, &b, &valid).unwrap();
            let ca = a.iter().sum::<Vector3<f64>>() / n as f64;
            let cb = b.iter().sum::<Vector3<f64>>() / n as f64;
            let h: Matrix3<f64> = a.iter().zip(&b).map(|(p, q)| (p - ca) * (q - cb).transpose()).sum();
            let k = kabsch(&h).unwrap();
            assert!(q.angle_to(&k) < 1e-6, "case {case}: {} rad apart", q.angle_to(&k));
            let direct: f64 = a.iter().zip(&b).map(|(p, w)| (q * (p - ca) - (w - cb)).norm_squared()).sum();
            assert!((err - direct).abs() <= 1e-6 * direct.max(1.0), "{err} vs {direct}");
        }
    }

    #[test]
    fn collinear_or_missing_markers_are_an_error() {
        let (mut take, _, _) = moving_head(10);
        assert!(estimate(&take, &[0, 1]).is_err());
        let line = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 1.0, 1.0), Vector3::new(2.0, 2.0, 2.0)];
        assert!(fit(&line, &line, &[true; 3]).is_none(), "collinear markers do not fix a rotation");
        take.valid.iter_mut().for_each(|v| *v = false);
        let e = estimate(&take, &[0, 1, 2, 3]).unwrap_err().to_string();
        assert!(e.contains("no frame"), "{e}");
    }
}
