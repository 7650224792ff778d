//! Every frame of a take solved for the rig's weights: the rows of the markers a frame lacks are
//! dropped, and each frame starts from the one before it. The sparsity term is a shift of the
//! right-hand side (a shape whose range ends at 0 has `|w_j| = ±w_j` there), so every frame stays
//! one bounded quadratic for [`super::solve`].

use rayon::prelude::*;

use super::solve::{axpy3, dot, BoxQp, Held, Outcome, Solver};
use crate::error::{Error, Result};

/// Frames solved in sequence, each warm-started from the one before; the chunks are solved in
/// parallel, and since their bounds do not depend on the thread count neither do the weights.
const CHUNK: usize = 256;

/// The rig's shapes at the bound markers and what the solve may do with them.
#[derive(Debug, Clone)]
pub struct RigBasis {
    /// Shape names, one per column.
    pub names: Vec<String>,
    /// Bound markers; `B` has three rows (x, y, z) per marker.
    pub markers: usize,
    /// `B`, `(markers x 3) x shapes` row-major: each shape's displacement at each marker (at
    /// weight 1), in the units of the marker displacements.
    pub b: Vec<f64>,
    /// Lower bound per shape (the rig's range, 0 by default).
    pub lo: Vec<f64>,
    /// Upper bound per shape (1 by default).
    pub hi: Vec<f64>,
    /// Ridge weight `lambda` on `|w|^2`, in squared displacement units.
    pub lambda: f64,
    /// Sparsity threshold `tau` (displacement units): each shape whose range ends at 0 adds
    /// `2 tau |b_j| |w_j|` to `|B w - d|^2`, so it leaves 0 only where the residual along its
    /// own displacement `b_j / |b_j|` exceeds `tau`. 0: none.
    pub sparsity: f64,
    /// Pairs of shapes that never act together: when a frame solves both above their lower
    /// bounds, the weaker is held at 0 (or the bound nearest it) and the frame solved again.
    pub exclusive: Vec<(usize, usize)>,
}

/// Markers whose change (a gap beginning or ending) `H` and the solver follow by rank-three
/// changes; more, and `H` is formed anew.
const FOLLOW: usize = 4;

/// Followed changes of markers after which `H` is formed anew.
const FOLLOW_ANEW: usize = 64;

/// A weight this far above its lower bound is active, for exclusive pairs.
const ACTIVE: f64 = 1e-6;

/// Solved weights, `frames x shapes`, and how hard the solve was.
#[derive(Debug, Clone, PartialEq)]
pub struct Solved {
    /// Weights, frame-major.
    pub weights: Vec<f64>,
    /// Per frame, the marker residual RMS (displacement units; NaN for a frame with no marker).
    pub residual: Vec<f64>,
    /// Frames where the iteration limit stopped the solve (their weights are feasible).
    pub unconverged: usize,
    /// Subsystem solves over all frames.
    pub iterations: usize,
    /// Frames solved again because an exclusive pair came out active together.
    pub exclusive_frames: usize,
}

fn dependent() -> Error {
    Error::Invalid("the rig's shapes at the markers are not independent".into())
}

/// How hard a run of frames was, for [`Solved`].
#[derive(Debug, Clone, Copy, Default)]
struct Effort {
    unconverged: usize,
    iterations: usize,
    exclusive_frames: usize,
}

impl RigBasis {
    /// Shapes.
    pub fn shapes(&self) -> usize {
        self.names.len()
    }

    fn check(&self) -> Result<()> {
        let n = self.shapes();
        let ok = n > 0
            && self.b.len() == self.markers * 3 * n
            && self.lo.len() == n
            && self.hi.len() == n
            && self.lo.iter().zip(&self.hi).all(|(l, h)| l.is_finite() && h.is_finite() && l <= h)
            && self.b.iter().all(|x| x.is_finite())
            && self.lambda.is_finite()
            && self.lambda > 0.0
            && self.sparsity.is_finite()
            && self.sparsity >= 0.0
            && self.exclusive.iter().all(|&(a, b)| a < n && b < n && a != b);
        if !ok {
            return Err(Error::Invalid(format!(
                "a rig basis of {n} shapes and {} markers needs a shape, {} finite displacements, bounds with lo <= hi, \
                 a positive ridge and exclusive pairs of two of its shapes",
                self.markers,
                self.markers * 3 * n
            )));
        }
        Ok(())
    }

    /// Marker `k`'s `x`, `y` and `z` rows of `B`.
    fn marker_rows(&self, k: usize) -> [&[f64]; 3] {
        let n = self.shapes();
        std::array::from_fn(|a| &self.b[(k * 3 + a) * n..(k * 3 + a + 1) * n])
    }

    /// `H = B^T B + lambda I` over every marker.
    fn normal_matrix(&self) -> Vec<f64> {
        let n = self.shapes();
        let mut h = vec![0.0; n * n];
        for k in 0..self.markers {
            add_outer(&mut h, 1.0, self.marker_rows(k));
        }
        (0..n).for_each(|i| h[i * n + i] += self.lambda);
        h
    }

    /// Solves `frames` frames of marker displacements `d` (`frames x markers x 3`, from the
    /// neutral) where `valid` (`frames x markers`) says which markers each frame has.
    pub fn solve(&self, d: &[f32], valid: &[bool], frames: usize) -> Result<Solved> {
        self.check()?;
        let (m, n) = (self.markers, self.shapes());
        if d.len() != frames * m * 3 || valid.len() != frames * m {
            return Err(Error::Invalid(format!(
                "{frames} frames of {m} markers need {} displacements and {} validity flags, got {} and {}",
                frames * m * 3,
                frames * m,
                d.len(),
                valid.len()
            )));
        }
        let full = self.normal_matrix();
        // Each chunk writes its frames in place: no chunk's weights are copied again.
        let (mut weights, mut residual) = (vec![0.0; frames * n], vec![0.0; frames]);
        let efforts: Vec<Result<Effort>> = weights
            .par_chunks_mut(CHUNK * n.max(1))
            .zip(residual.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (weights, residual))| {
                let range = c * CHUNK..c * CHUNK + residual.len();
                self.solve_chunk(
                    &full,
                    (&d[range.start * m * 3..range.end * m * 3], &valid[range.start * m..range.end * m]),
                    (weights, residual),
                )
            })
            .collect();
        let mut out = Solved { weights, residual, unconverged: 0, iterations: 0, exclusive_frames: 0 };
        for effort in efforts {
            let effort = effort?;
            out.unconverged += effort.unconverged;
            out.iterations += effort.iterations;
            out.exclusive_frames += effort.exclusive_frames;
        }
        Ok(out)
    }

    /// A run of frames in order, each from the previous one's weights (the first from all
    /// shapes at their lower bounds).
    fn solve_chunk(
        &self,
        full: &[f64],
        (d, valid): (&[f32], &[bool]),
        (weights, residual): (&mut [f64], &mut [f64]),
    ) -> Result<Effort> {
        let (m, n) = (self.markers, self.shapes());
        let frames = residual.len();
        let mut out = Effort::default();
        let (mut w, mut held) = (self.lo.clone(), vec![Held::Low; n]);
        // `g` of this frame and the next, formed together ([`normal_rhs`] takes one or two).
        let (mut h, mut pair) = (vec![0.0; n * n], vec![0.0; 2 * n]);
        let (mut pull, mut pulled) = (vec![0.0; n], vec![0.0; n]);
        let mut solver = Solver::default();
        let mut markers_of_h: Option<&[bool]> = None;
        let mut followed = 0;
        for f in 0..frames {
            let (df, vf) = (&d[f * m * 3..(f + 1) * m * 3], &valid[f * m..(f + 1) * m]);
            if markers_of_h != Some(vf) {
                // A missing marker's rows leave the normal equations; the same markers as the
                // frame before keep its `H` (and the solver what it kept of it).
                self.change_markers(full, (markers_of_h, vf), &mut followed, &mut h, &mut solver);
                markers_of_h = Some(vf);
                self.sparsity_pull(&h, &mut pull);
            }
            if f % 2 == 0 {
                let end = (f + 2).min(frames);
                normal_rhs(
                    &self.b,
                    n,
                    (&d[f * m * 3..end * m * 3], &valid[f * m..end * m]),
                    &mut pair[..(end - f) * n],
                );
            }
            let g = &pair[(f % 2) * n..(f % 2 + 1) * n];
            pulled.iter_mut().zip(g).zip(&pull).for_each(|((p, g), u)| *p = g - u);
            let qp = BoxQp { h: &h, g: &pulled, lo: &self.lo, hi: &self.hi };
            let mut outcome = solver.solve_same_h(&qp, &mut w, &mut held).ok_or_else(dependent)?;
            if self.clash(&w, &self.lo).is_some() {
                outcome = self.exclusive_solve(&mut solver, (&h, &pulled), &mut w, &mut held, outcome)?;
                out.exclusive_frames += 1;
            }
            out.unconverged += usize::from(!outcome.converged);
            out.iterations += outcome.iterations;
            weights[f * n..(f + 1) * n].copy_from_slice(&w);
            let quad = solver.quadratic_at_minimum(&qp, &w, &held);
            residual[f] = self.residual((&h, g), quad, (df, vf), &w);
        }
        Ok(out)
    }

    /// Brings `h` (and what the solver kept of it) from the markers `before` (none: the
    /// chunk's first frame) to the markers `now`. A few changed markers are followed by their
    /// rows added or taken out, `O(n^2)` a marker; otherwise, and after [`FOLLOW_ANEW`] followed
    /// changes, so that rounding cannot build up, `H` is formed anew from `full` and the
    /// solver starts again on it.
    fn change_markers(
        &self,
        full: &[f64],
        (before, now): (Option<&[bool]>, &[bool]),
        followed: &mut usize,
        h: &mut [f64],
        solver: &mut Solver,
    ) {
        match before {
            Some(before) if *followed < FOLLOW_ANEW && changed(before, now).count() <= FOLLOW => {
                for (k, sigma) in changed(before, now) {
                    add_outer(h, sigma, self.marker_rows(k));
                }
                *followed += 1;
                solver.change_h(h, changed(before, now).map(|(k, sigma)| (sigma, self.marker_rows(k))));
            }
            _ => {
                h.copy_from_slice(full);
                for k in (0..self.markers).filter(|&k| !now[k]) {
                    add_outer(h, -1.0, self.marker_rows(k));
                }
                *followed = 0;
                solver.new_h(h);
            }
        }
    }

    /// Per shape, what the sparsity term takes from `g` on this `H`: `tau |b_j|` (the column's
    /// norm over the frame's markers, `H_jj - lambda`) toward the range's end at 0. None for a
    /// range without an end at 0: across 0 `|w_j|` is not linear, and away from 0 the term
    /// would only pull the shape toward a bound it cannot leave the face at.
    fn sparsity_pull(&self, h: &[f64], pull: &mut [f64]) {
        let n = self.shapes();
        for (j, p) in pull.iter_mut().enumerate() {
            let size = self.sparsity * (h[j * n + j] - self.lambda).max(0.0).sqrt();
            *p = if self.lo[j] == 0.0 {
                size
            } else if self.hi[j] == 0.0 {
                -size
            } else {
                0.0
            };
        }
    }

    /// The first exclusive pair that `w` has active together.
    fn clash(&self, w: &[f64], lo: &[f64]) -> Option<(usize, usize)> {
        self.exclusive.iter().copied().find(|&(a, b)| w[a] > lo[a] + ACTIVE && w[b] > lo[b] + ACTIVE)
    }

    /// Solves a frame again with the weaker of each clashing exclusive pair held at 0 (within
    /// its bounds), until no pair clashes; returns the last solve's outcome with the
    /// iterations of all of them.
    fn exclusive_solve(
        &self,
        solver: &mut Solver,
        (h, g): (&[f64], &[f64]),
        w: &mut [f64],
        held: &mut [Held],
        first: Outcome,
    ) -> Result<Outcome> {
        let (mut lo, mut hi) = (self.lo.clone(), self.hi.clone());
        let mut outcome = first;
        let mut iterations = first.iterations;
        while let Some((a, b)) = self.clash(w, &lo) {
            let weaker = if w[a] < w[b] { a } else { b };
            let zero = 0f64.clamp(self.lo[weaker], self.hi[weaker]);
            (lo[weaker], hi[weaker]) = (zero, zero);
            outcome = solver.solve_same_h(&BoxQp { h, g, lo: &lo, hi: &hi }, w, held).ok_or_else(dependent)?;
            iterations += outcome.iterations;
        }
        Ok(Outcome { iterations, ..outcome })
    }

    /// Per frame, the RMS over its markers of `|B_k w - d_k|` for weights from elsewhere (the
    /// solve's own, smoothed), `weights` and `d` as [`RigBasis::solve`] gives and takes them;
    /// NaN for a frame with no marker.
    pub fn residuals(&self, weights: &[f64], d: &[f32], valid: &[bool]) -> Vec<f64> {
        let (m, n) = (self.markers, self.shapes());
        (0..valid.len() / m.max(1))
            .into_par_iter()
            .map(|f| {
                let w = &weights[f * n..(f + 1) * n];
                let (mut sum, mut count) = (0.0, 0usize);
                for k in (0..m).filter(|&k| valid[f * m + k]) {
                    for (a, row) in self.b[k * 3 * n..(k + 1) * 3 * n].chunks_exact(n).enumerate() {
                        let e = row.iter().zip(w).map(|(b, w)| b * w).sum::<f64>() - d[(f * m + k) * 3 + a] as f64;
                        sum += e * e;
                    }
                    count += 1;
                }
                if count == 0 {
                    f64::NAN
                } else {
                    (sum / count as f64).sqrt()
                }
            })
            .collect()
    }

    /// RMS over the frame's markers of `|B_k w - d_k|`, from the normal equations already
    /// formed: `|B w - d|^2 = w^T (H - lambda I) w - 2 w^T g + |d|^2` over the markers present,
    /// with `w^T H w` from the solver where it has it (`quad`).
    fn residual(&self, (h, g): (&[f64], &[f64]), quad: Option<f64>, (d, valid): (&[f32], &[bool]), w: &[f64]) -> f64 {
        let n = self.shapes();
        let count = valid.iter().filter(|&&ok| ok).count();
        if count == 0 {
            return f64::NAN;
        }
        let quad = quad.unwrap_or_else(|| (0..n).map(|i| w[i] * dot(&h[i * n..(i + 1) * n], w)).sum());
        let ridge = self.lambda * dot(w, w);
        let cross = dot(w, g);
        let dd: f64 = valid
            .iter()
            .enumerate()
            .filter(|(_, &ok)| ok)
            .flat_map(|(k, _)| &d[k * 3..k * 3 + 3])
            .map(|&x| x as f64 * x as f64)
            .sum();
        ((quad - ridge - 2.0 * cross + dd).max(0.0) / count as f64).sqrt()
    }
}

/// The markers whose validity differs between `before` and `now`, each with `1.0` where it
/// came back and `-1.0` where it went missing.
fn changed<'a>(before: &'a [bool], now: &'a [bool]) -> impl Iterator<Item = (usize, f64)> + 'a {
    let pairs = before.iter().zip(now).enumerate().filter(|(_, (was, is))| was != is);
    pairs.map(|(k, (_, &is))| (k, if is { 1.0 } else { -1.0 }))
}

/// `h += sigma (x x^T + y y^T + z z^T)` (`n x n` row-major, `rows` a marker's `x`, `y` and `z`
/// rows of `n`), in one pass over `h`: a marker joining the normal equations (`sigma = 1`) or
/// leaving them (`-1`).
fn add_outer(h: &mut [f64], sigma: f64, [x, y, z]: [&[f64]; 3]) {
    for (i, line) in h.chunks_exact_mut(x.len()).enumerate() {
        axpy3(line, [sigma * x[i], sigma * y[i], sigma * z[i]], [x, y, z]);
    }
}

/// `g = B^T d` for one frame or for two at once (`B` as [`RigBasis::b`]; `d`, `valid` and `g`
/// the frames', one after the other), over the markers each frame has. Two frames read each
/// entry of `B` once for both, half the loads of a frame at a time. Where the CPU has AVX2 the
/// same loops run four lanes wide instead of two: it is the one product a frame that no warm
/// start saves. The lanes hold different shapes and each `g_i` is summed in the same order
/// either way (Rust never fuses a multiply and an add), so the weights are the same to the
/// bit on any x86-64 CPU, and alone or in pairs.
fn normal_rhs(b: &[f64], shapes: usize, frames: (&[f32], &[bool]), g: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `normal_rhs_avx2` needs only AVX2, which the CPU was just seen to have.
        unsafe { normal_rhs_avx2(b, shapes, frames, g) };
        return;
    }
    normal_rhs_portable(b, shapes, frames, g);
}

/// [`normal_rhs_portable`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn normal_rhs_avx2(b: &[f64], shapes: usize, frames: (&[f32], &[bool]), g: &mut [f64]) {
    normal_rhs_portable(b, shapes, frames, g);
}

/// [`normal_rhs`] in portable code: a marker's three rows at once, so that `g` is read and
/// written once a marker rather than once a row.
#[inline(always)]
fn normal_rhs_portable(b: &[f64], n: usize, (d, valid): (&[f32], &[bool]), g: &mut [f64]) {
    debug_assert!(g.len() == n || g.len() == 2 * n, "one frame or two");
    g.iter_mut().for_each(|x| *x = 0.0);
    if g.len() == 2 * n {
        return normal_rhs_pair(b, (d, valid), g);
    }
    for (rows, (d, _)) in b.chunks_exact(3 * n).zip(d.chunks_exact(3).zip(valid)).filter(|(_, (_, &ok))| ok) {
        let (x, rest) = rows.split_at(n);
        let (y, z) = rest.split_at(n);
        let [dx, dy, dz] = [0, 1, 2].map(|a| f64::from(d[a]));
        for (((g, x), y), z) in g.iter_mut().zip(x).zip(y).zip(z) {
            *g += x * dx + y * dy + z * dz;
        }
    }
}

/// [`normal_rhs_portable`] of two frames. A marker that one of them lacks adds `0` there,
/// which leaves its `g` as it was (`g` starts at `+0`, so it is never `-0`).
#[inline(always)]
fn normal_rhs_pair(b: &[f64], (d, valid): (&[f32], &[bool]), g: &mut [f64]) {
    let (m, n) = (valid.len() / 2, g.len() / 2);
    let (first, second) = g.split_at_mut(n);
    for (k, rows) in b.chunks_exact(3 * n).enumerate() {
        let at = |f: usize| {
            let ok = valid[f * m + k];
            [0, 1, 2].map(|a| if ok { f64::from(d[(f * m + k) * 3 + a]) } else { 0.0 })
        };
        let ([ax, ay, az], [bx, by, bz]) = (at(0), at(1));
        let (x, rest) = rows.split_at(n);
        let (y, z) = rest.split_at(n);
        for ((((g0, g1), x), y), z) in first.iter_mut().zip(second.iter_mut()).zip(x).zip(y).zip(z) {
            *g0 += x * ax + y * ay + z * az;
            *g1 += x * bx + y * by + z * bz;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::Rng;

    /// A rig of `n` shapes seen by `m` markers, and a performance of known weights in [0, 1]
    /// (many at 0, as a face's expressions are) with noise and gaps.
    fn performance(rng: &mut Rng, m: usize, n: usize, frames: usize) -> (RigBasis, Vec<f64>, Vec<f32>, Vec<bool>) {
        performance_of(rng, (m, n, frames), n, 1e-4)
    }

    /// [`performance`] where only the first `used` shapes act, with noise of `noise` per
    /// coordinate (a shape moves a marker by about 1 per unit weight).
    fn performance_of(
        rng: &mut Rng,
        (m, n, frames): (usize, usize, usize),
        used: usize,
        noise: f64,
    ) -> (RigBasis, Vec<f64>, Vec<f32>, Vec<bool>) {
        let b: Vec<f64> = (0..m * 3 * n).map(|_| rng.normal()).collect();
        let basis = RigBasis {
            names: (0..n).map(|j| format!("shape{j}")).collect(),
            markers: m,
            b,
            lo: vec![0.0; n],
            hi: vec![1.0; n],
            lambda: 1e-6,
            sparsity: 0.0,
            exclusive: Vec::new(),
        };
        let truth: Vec<f64> = (0..frames * n)
            .map(|i| {
                let (f, j) = (i / n, i % n);
                if j < used {
                    (((f as f64 / 40.0) + j as f64).sin() * 0.8).max(0.0)
                } else {
                    0.0
                }
            })
            .collect();
        let mut d = vec![0f32; frames * m * 3];
        let mut valid = vec![true; frames * m];
        for f in 0..frames {
            for r in 0..m * 3 {
                let row = &basis.b[r * n..(r + 1) * n];
                let x: f64 = row.iter().zip(&truth[f * n..(f + 1) * n]).map(|(b, w)| b * w).sum();
                d[f * m * 3 + r] = (x + noise * rng.normal()) as f32;
            }
            if f % 7 == 3 {
                valid[f * m + rng.below(m)] = false;
            }
        }
        (basis, truth, d, valid)
    }

    #[test]
    fn the_normal_rhs_is_b_transpose_d_and_the_same_to_the_bit_on_any_cpu_alone_or_in_pairs() {
        // On a CPU with AVX2, `normal_rhs` takes the wide path and `normal_rhs_portable` the
        // two-lane one, and frames go in pairs: the weights must depend on neither.
        let mut rng = Rng::new(21);
        let (m, n) = (37, 53);
        let b: Vec<f64> = (0..m * 3 * n).map(|_| 4.0 * rng.normal()).collect();
        let mut d: Vec<f32> = (0..2 * m * 3).map(|_| rng.normal() as f32).collect();
        let valid: Vec<bool> = (0..2 * m).map(|k| k % 7 != 3 && k % 11 != 5).collect();
        // A marker a frame lacks may hold anything.
        d[3 * 3] = f32::NAN;
        let bits = |g: &[f64]| g.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (mut fast, mut plain) = (vec![1.0; 2 * n], vec![2.0; 2 * n]);
        normal_rhs(&b, n, (&d, &valid), &mut fast);
        normal_rhs_portable(&b, n, (&d, &valid), &mut plain);
        assert_eq!(bits(&fast), bits(&plain));
        for f in 0..2 {
            let (df, vf) = (&d[f * m * 3..(f + 1) * m * 3], &valid[f * m..(f + 1) * m]);
            let (mut alone, mut plain) = (vec![3.0; n], vec![4.0; n]);
            normal_rhs(&b, n, (df, vf), &mut alone);
            normal_rhs_portable(&b, n, (df, vf), &mut plain);
            assert_eq!(bits(&alone), bits(&plain), "frame {f}");
            assert_eq!(bits(&alone), bits(&fast[f * n..(f + 1) * n]), "frame {f}");
            for (i, g) in alone.iter().enumerate() {
                let expect: f64 = (0..m * 3).filter(|r| vf[r / 3]).map(|r| b[r * n + i] * f64::from(df[r])).sum();
                assert!((g - expect).abs() < 1e-9 * (1.0 + expect.abs()), "frame {f} shape {i}: {g} against {expect}");
            }
        }
    }

    #[test]
    fn known_weights_come_back_within_the_noise_and_the_bounds() {
        let mut rng = Rng::new(21);
        let (m, n, frames) = (30, 12, 700);
        let (basis, truth, d, valid) = performance(&mut rng, m, n, frames);
        let solved = basis.solve(&d, &valid, frames).unwrap();
        assert_eq!(solved.unconverged, 0);
        let worst = solved.weights.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-3, "worst weight error {worst}");
        assert!(solved.weights.iter().all(|w| (0.0..=1.0).contains(w)));
        assert!(solved.residual.iter().all(|r| *r < 1e-3), "residual");
        // The residual from the normal equations is the one measured at the markers.
        let direct = basis.residuals(&solved.weights, &d, &valid);
        assert_eq!(direct.len(), frames);
        for (f, (r, x)) in solved.residual.iter().zip(&direct).enumerate() {
            assert!((r - x).abs() < 1e-7, "frame {f}: {r} against {x}");
        }
    }

    #[test]
    fn markers_that_come_and_go_give_each_frame_the_weights_it_has_alone() {
        // Gaps that begin and end on most frames, one to several markers at once: `H` and
        // the solver follow them by rank-three changes, or start again, and every frame's
        // weights and residual are those of the frame solved on its own.
        let mut rng = Rng::new(26);
        let (m, n, frames) = (30, 12, CHUNK + 60);
        let (mut basis, _, d, mut valid) = performance_of(&mut rng, (m, n, frames), 9, 0.05);
        basis.sparsity = 0.05;
        let mut left = vec![0usize; m];
        for f in 0..frames {
            for k in 0..m {
                if left[k] == 0 && rng.below(if f % 50 < 5 { 4 } else { 25 }) == 0 {
                    left[k] = 1 + rng.below(12);
                }
                valid[f * m + k] = left[k] == 0;
                left[k] = left[k].saturating_sub(1);
            }
        }
        let changes: Vec<usize> =
            (1..frames).map(|f| (0..m).filter(|&k| valid[f * m + k] != valid[(f - 1) * m + k]).count()).collect();
        let followed = changes.iter().filter(|&&c| (1..=FOLLOW).contains(&c)).count();
        assert!(followed > FOLLOW_ANEW && changes.iter().any(|&c| c > FOLLOW), "{changes:?}");
        let solved = basis.solve(&d, &valid, frames).unwrap();
        for f in 0..frames {
            let (df, vf) = (&d[f * m * 3..(f + 1) * m * 3], &valid[f * m..(f + 1) * m]);
            let alone = basis.solve(df, vf, 1).unwrap();
            let w = &solved.weights[f * n..(f + 1) * n];
            let worst = w.iter().zip(&alone.weights).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(worst < 1e-9, "frame {f}: {w:?} against {:?}", alone.weights);
            assert!((solved.residual[f] - alone.residual[0]).abs() < 1e-9, "frame {f}");
        }
    }

    #[test]
    fn the_sparsity_keeps_shapes_the_face_does_not_use_at_0_at_little_cost() {
        let mut rng = Rng::new(24);
        let (m, n, frames, used, noise) = (30, 12, 700, 8, 0.15);
        let (mut basis, truth, d, valid) = performance_of(&mut rng, (m, n, frames), used, noise);
        let mut solve = |sparsity: f64| {
            basis.sparsity = sparsity;
            let solved = basis.solve(&d, &valid, frames).unwrap();
            // The residual is the fit's, without the sparsity's cost.
            let direct = basis.residuals(&solved.weights, &d, &valid);
            assert!(solved.residual.iter().zip(&direct).all(|(r, x)| (r - x).abs() < 1e-7));
            assert!(solved.weights.iter().all(|w| (0.0..=1.0).contains(w)));
            let unused = solved.weights.chunks_exact(n).flat_map(|w| &w[used..]);
            let zero = unused.filter(|&&w| w == 0.0).count() as f64 / (frames * (n - used)) as f64;
            // The face's error: the solved weights' displacement against the true weights'.
            let mut sum = 0.0;
            for f in 0..frames {
                let diff: Vec<f64> = (0..n).map(|j| solved.weights[f * n + j] - truth[f * n + j]).collect();
                sum += basis.b.chunks_exact(n).map(|row| dot(row, &diff).powi(2)).sum::<f64>();
            }
            (zero, (sum / (frames * m * 3) as f64).sqrt())
        };
        let (zero_without, error_without) = solve(0.0);
        let (zero_with, error_with) = solve(noise);
        eprintln!("unused at 0: {zero_without:.3} -> {zero_with:.3}; error {error_without:.4} -> {error_with:.4}");
        assert!(zero_without < 0.6 && zero_with > 0.8, "unused at 0: {zero_without} -> {zero_with}");
        // On a rig whose shapes are this distinct the bias it adds to the acting shapes costs a
        // little (on the ICT rig's overlapping shapes the noise it keeps out outweighs it).
        assert!(error_with < 1.1 * error_without, "error {error_without} -> {error_with}");
    }

    #[test]
    fn the_sparsity_pulls_only_toward_a_range_end_at_0() {
        let mut rng = Rng::new(25);
        let (mut basis, ..) = performance(&mut rng, 5, 4, 1);
        (basis.lo, basis.hi, basis.sparsity) = (vec![0.0, -1.0, -1.0, 0.2], vec![1.0, 0.0, 1.0, 1.0], 0.5);
        let n = 4;
        let h = basis.normal_matrix();
        let size: Vec<f64> =
            (0..n).map(|j| 0.5 * basis.b.chunks_exact(n).map(|row| row[j] * row[j]).sum::<f64>().sqrt()).collect();
        let mut pull = vec![f64::NAN; n];
        basis.sparsity_pull(&h, &mut pull);
        let expected = [size[0], -size[1], 0.0, 0.0];
        assert!(pull.iter().zip(&expected).all(|(p, e)| (p - e).abs() < 1e-9), "{pull:?} against {expected:?}");
    }

    #[test]
    fn the_weights_are_the_same_bits_on_any_thread_count() {
        let mut rng = Rng::new(22);
        let (m, n, frames) = (20, 9, 3 * CHUNK + 17);
        let (basis, _, d, valid) = performance(&mut rng, m, n, frames);
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| basis.solve(&d, &valid, frames).unwrap())
        };
        assert_eq!(on(1), on(2));
    }

    #[test]
    fn a_frame_without_markers_holds_the_ridge_minimum_and_bad_bases_are_refused() {
        let mut rng = Rng::new(23);
        let (basis, _, d, mut valid) = performance(&mut rng, 6, 4, 3);
        valid[6..12].iter_mut().for_each(|v| *v = false);
        let solved = basis.solve(&d, &valid, 3).unwrap();
        assert_eq!(&solved.weights[4..8], &[0.0; 4]);
        assert!(solved.residual[1].is_nan());
        let mut bad = basis.clone();
        bad.lo[0] = 2.0;
        assert!(bad.solve(&d, &valid, 3).is_err());
        assert!(basis.solve(&d[1..], &valid, 3).is_err());
    }
}
