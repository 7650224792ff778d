//! Bounded least squares for a rig's weights: minimise `|B w - d|^2 + lambda |w|^2` with
//! `lo <= w <= hi`, written as the box-constrained convex quadratic
//! `1/2 w^T H w - g^T w` (`H = B^T B + lambda I`, `g = B^T d`).
//!
//! Block principal pivoting (Judice and Pires's method for bounded quadratics, as Kim and Park
//! use it for non-negative least squares): each weight is free or held at one of its bounds;
//! the free ones solve their subsystem exactly; then every weight on the wrong side of its
//! condition (a free one outside its bounds, a held one whose gradient points inward) changes
//! side at once, until none is (the Karush-Kuhn-Tucker conditions hold). Where exchanging them
//! all stops lowering their number, only the last changes (Murty's rule), so the method cannot
//! cycle. Started from the previous frame's partition, a frame of a smooth performance needs a
//! few subsystem solves even when noise moves many weights on and off their bounds, where a
//! method that frees one weight per step (Stark and Parker's bounded-variable least squares)
//! needed twenty. The free subsystem is solved with the steady free weights (well inside
//! their range) eliminated once for many subsystems (`core`), so that only the block of the
//! weights that come and go is factored; that factor is kept from step to step and from frame
//! to frame and brought to the next subsystem by adding and removing rows (`factor`).

use super::core::Core;
use super::factor::Principal;

/// Where a weight is at the end of a solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Held {
    /// Strictly between its bounds, or at one without being held there.
    #[default]
    Free,
    /// Held at its lower bound.
    Low,
    /// Held at its upper bound.
    High,
}

/// A box-constrained convex quadratic `1/2 w^T H w - g^T w`, `lo <= w <= hi`, with `H`
/// symmetric positive definite (`n x n`, row-major).
#[derive(Debug, Clone, Copy)]
pub struct BoxQp<'a> {
    /// `H`, `n x n` row-major.
    pub h: &'a [f64],
    /// `g`, `n`.
    pub g: &'a [f64],
    /// Lower bounds, `n`.
    pub lo: &'a [f64],
    /// Upper bounds, `n` (each at least its lower bound).
    pub hi: &'a [f64],
}

impl BoxQp<'_> {
    /// Unknowns.
    pub fn len(&self) -> usize {
        self.g.len()
    }

    /// True when there are no unknowns.
    pub fn is_empty(&self) -> bool {
        self.g.is_empty()
    }

    /// The objective at `w`.
    pub fn objective(&self, w: &[f64]) -> f64 {
        let n = self.len();
        let quad: f64 = (0..n).map(|i| w[i] * (0..n).map(|j| self.h[i * n + j] * w[j]).sum::<f64>()).sum();
        0.5 * quad - self.g.iter().zip(w).map(|(g, w)| g * w).sum::<f64>()
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outcome {
    /// Subsystem solves it took.
    pub iterations: usize,
    /// False when the iteration limit stopped it before the optimality conditions held (the
    /// weights are then the last iterate put within the bounds).
    pub converged: bool,
}

/// Reusable scratch for solves of one size. It keeps the steady free weights eliminated from
/// `H` and the Cholesky factor of the other free weights' block of what remains, and brings
/// both to the next subsystem by rank-one changes: from step to step, and from frame to frame
/// of a smooth performance, only a few weights change side.
#[derive(Debug, Clone, Default)]
pub struct Solver {
    free: Vec<usize>,
    held_at: Vec<usize>,
    /// The held weights that are not at 0, the only ones the free subsystem's right-hand side
    /// needs (most are held at a lower bound of 0).
    held_away: Vec<usize>,
    /// The subsystem's right-hand side, then its solution, in the factor's order (the rest's
    /// part where there is a core).
    rhs: Vec<f64>,
    /// Per weight, the objective's gradient (kept for the held weights only).
    grad: Vec<f64>,
    wrong: Vec<bool>,
    /// The factor of the block of the free weights outside the core, of the core's `Z` (of
    /// `H` itself while there is no core).
    factor: Principal,
    /// The steady free weights eliminated from `H`.
    core: Core,
    /// Whether `core` and `factor` are of the `H` of `factored_h`.
    fitted: bool,
    /// The free weights outside the core.
    rest: Vec<usize>,
    /// The core's weights held since (scratch).
    leaving: Vec<usize>,
    /// The free subsystem's right-hand side by weight, where there is a core.
    r: Vec<f64>,
    /// The `H` of `core` and `factor`.
    factored_h: Vec<f64>,
    /// Whether the last solve ended at the minimum, where `grad` holds the held weights'
    /// multipliers.
    at_minimum: bool,
}

impl Solver {
    /// Solves `qp` in place: `w` and `held` come in as the start (the previous frame's, or
    /// anything: they are first made consistent with the bounds) and leave as the minimum.
    /// `None` when a free subsystem is not positive definite (`H` was not).
    pub fn solve(&mut self, qp: &BoxQp, w: &mut [f64], held: &mut [Held]) -> Option<Outcome> {
        if self.factored_h != qp.h {
            self.new_h(qp.h);
        }
        self.solve_same_h(qp, w, held)
    }

    /// Tells the solver that the next solves are on `h`: what it kept of another `H` goes.
    pub fn new_h(&mut self, h: &[f64]) {
        self.fitted = false;
        self.factored_h.clear();
        self.factored_h.extend_from_slice(h);
    }

    /// Tells the solver that the next solves are on `h`, which is the last `H` with the markers
    /// `changes` (each its three rows of `B`) added (`+1.0`) or taken out (`-1.0`): what it kept
    /// follows by a rank-three change a marker where it can, instead of starting again (a
    /// marker's gap beginning or ending).
    pub fn change_h<'r>(&mut self, h: &[f64], changes: impl IntoIterator<Item = (f64, [&'r [f64]; 3])>) {
        self.factored_h.clear();
        self.factored_h.extend_from_slice(h);
        if self.fitted {
            self.factor.clear();
            for (sigma, rows) in changes {
                if !self.core.follow(sigma, rows) {
                    self.fitted = false;
                    return;
                }
            }
        }
    }

    /// [`Solver::solve`] on the `H` of the last solve or [`Solver::new_h`], without comparing
    /// `H` again (an `n x n` comparison a frame, a fifth of a frame's time at 53 shapes).
    pub fn solve_same_h(&mut self, qp: &BoxQp, w: &mut [f64], held: &mut [Held]) -> Option<Outcome> {
        let n = qp.len();
        debug_assert!(w.len() == n && held.len() == n && qp.h.len() == n * n);
        debug_assert!(self.factored_h == qp.h, "solve_same_h on another H");
        for i in 0..n {
            match held[i] {
                Held::Low => w[i] = qp.lo[i],
                Held::High => w[i] = qp.hi[i],
                Held::Free => w[i] = w[i].clamp(qp.lo[i], qp.hi[i]),
            }
            // A weight whose bounds meet is held there; so is one that came in not a number.
            if !w[i].is_finite() || qp.lo[i] == qp.hi[i] {
                (w[i], held[i]) = (qp.lo[i], Held::Low);
            }
        }
        self.at_minimum = false;
        self.grad.resize(n, 0.0);
        // Multipliers below this are rounding, not a reason to free a weight.
        let scale = qp.g.iter().fold(1.0f64, |m, g| m.max(g.abs()));
        let tolerance = 1e-11 * scale;
        let limit = 10 * n + 20;
        // Block principal pivoting: every weight on the wrong side of its condition changes
        // side at once while that lowers their count (or did within the last three tries);
        // otherwise only the last of them (Murty's rule, which cannot cycle).
        let (mut fewest, mut tries) = (usize::MAX, 0);
        for iteration in 1..=limit {
            self.subsystem(qp, w, held)?;
            self.wrong.clear();
            // Every condition is formed and the weight's own chosen without a branch: which one
            // applies follows no pattern the CPU could predict.
            let weights = w.iter().zip(&self.grad).zip(held.iter());
            self.wrong.extend(weights.zip(qp.lo.iter().zip(qp.hi)).map(|(((&w, &grad), &held), (&lo, &hi))| {
                let slack = 1e-12 * (1.0 + lo.abs().max(hi.abs()));
                let outside = (w < lo - slack) | (w > hi + slack);
                let (inward_low, inward_high) = (grad < -tolerance, grad > tolerance);
                let wrong = ((held == Held::Free) & outside)
                    | ((held == Held::Low) & inward_low)
                    | ((held == Held::High) & inward_high);
                wrong & (lo != hi)
            }));
            let count = self.wrong.iter().filter(|&&x| x).count();
            if count == 0 {
                clamp(qp, w);
                self.at_minimum = true;
                return Some(Outcome { iterations: iteration, converged: true });
            }
            let every = if count < fewest {
                (fewest, tries) = (count, 3);
                true
            } else if tries > 0 {
                tries -= 1;
                true
            } else {
                false
            };
            let last = self.wrong.iter().rposition(|&x| x);
            for i in (0..n).filter(|&i| self.wrong[i] && (every || Some(i) == last)) {
                held[i] = match held[i] {
                    Held::Free if w[i] < qp.lo[i] => Held::Low,
                    Held::Free => Held::High,
                    Held::Low | Held::High => Held::Free,
                };
                match held[i] {
                    Held::Low => w[i] = qp.lo[i],
                    Held::High => w[i] = qp.hi[i],
                    Held::Free => {}
                }
            }
        }
        // Out of steps: the nearest feasible weights to the last iterate.
        clamp(qp, w);
        Some(Outcome { iterations: limit, converged: false })
    }

    /// `w^T H w` at the minimum the last solve reached (its `w` and `held`), in `O(n)` from the
    /// optimality conditions instead of `O(n^2)`: `(H w)_i` is `g_i` at a free weight and `g_i`
    /// plus its multiplier at a held one. `None` when that solve stopped short of the minimum.
    pub fn quadratic_at_minimum(&self, qp: &BoxQp, w: &[f64], held: &[Held]) -> Option<f64> {
        if !self.at_minimum {
            return None;
        }
        let multipliers: f64 = (0..qp.len()).filter(|&i| held[i] != Held::Free).map(|i| w[i] * self.grad[i]).sum();
        Some(dot(w, qp.g) + multipliers)
    }

    /// The minimum over the free weights with the held ones fixed, into `w`, and the gradient
    /// at the held ones, into `self.grad`. The core is brought to the free weights
    /// ([`Solver::fit_core`]) and the factor to the rest of them; the right-hand side leaves out
    /// the held weights at 0.
    fn subsystem(&mut self, qp: &BoxQp, w: &mut [f64], held: &[Held]) -> Option<()> {
        let n = qp.len();
        split(n, |i| held[i] == Held::Free, &mut self.free, &mut self.held_at);
        if !self.free.is_empty() {
            self.fit_core(qp, w, held);
            let core = !self.core.members().is_empty();
            if !self.factor.fit(if core { self.core.z() } else { qp.h }, n, &self.rest) {
                return None;
            }
            keep(&self.held_at, |a| w[a] != 0.0, &mut self.held_away);
            let rhs = |i: usize| qp.g[i] - gather_dot(&qp.h[i * n..(i + 1) * n], w, &self.held_away);
            if core {
                self.r.resize(n, 0.0);
                for &i in &self.free {
                    self.r[i] = rhs(i);
                }
                self.core.solve(&self.factor, &self.r, &mut self.rhs, w);
            } else {
                self.rhs.clear();
                self.rhs.extend(self.factor.order().iter().map(|&i| rhs(i)));
                self.factor.solve(&mut self.rhs);
                for (&i, &x) in self.factor.order().iter().zip(&self.rhs) {
                    w[i] = x;
                }
            }
        }
        for &a in &self.held_at {
            self.grad[a] = dot(&qp.h[a * n..(a + 1) * n], w) - qp.g[a];
        }
        w.iter().all(|v| v.is_finite()).then_some(())
    }

    /// Brings the core to the weights free now: the ones held since leave it, and the steady
    /// free ones (at least [`STEADY`] of their range inside it) outside it join. A change of
    /// the core changes `Z`, whose factor is then made anew. Then `rest` is the free weights
    /// outside the core.
    fn fit_core(&mut self, qp: &BoxQp, w: &[f64], held: &[Held]) {
        let n = qp.len();
        let mut changed = !self.fitted || self.core.stale();
        if changed {
            self.core.reset(qp.h, n);
            self.fitted = true;
        }
        keep(self.core.members(), |i| held[i] != Held::Free, &mut self.leaving);
        for &i in &self.leaving {
            self.core.leave(i);
            changed = true;
        }
        for &i in &self.free {
            let margin = STEADY * (qp.hi[i] - qp.lo[i]);
            let steady = w[i] > qp.lo[i] + margin && w[i] < qp.hi[i] - margin;
            // A weight that cannot join (a combination of the core's, to rounding) stays out.
            if steady && !self.core.holds(i) && self.core.join(i, qp.h[i * n + i]) {
                changed = true;
            }
        }
        if changed {
            self.factor.clear();
        }
        let core = &self.core;
        keep(&self.free, |i| !core.holds(i), &mut self.rest);
    }
}

/// A free weight this far inside its range (a share of it) is steady enough for the core.
const STEADY: f64 = 0.1;

/// `sum_k a[k] b[k]` in eight running sums. One running sum makes every addition wait for the
/// one before: at the rig's sizes that wait, not the arithmetic, was most of a frame's time;
/// eight keep two additions a cycle going through their four cycles of latency.
#[inline]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (a[..n].chunks_exact(8), b[..n].chunks_exact(8));
    let mut s = [0.0f64; 8];
    for (k, (x, y)) in a.remainder().iter().zip(b.remainder()).enumerate() {
        s[k] = x * y;
    }
    for (x, y) in a.zip(b) {
        for k in 0..8 {
            s[k] += x[k] * y[k];
        }
    }
    ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]))
}

/// `y += a_0 x_0 + a_1 x_1 + a_2 x_2` (the slices of one length): three rank-one changes of a
/// row in one pass, as a marker's `x`, `y` and `z` rows come and go together.
#[inline]
pub(super) fn axpy3(y: &mut [f64], a: [f64; 3], [x0, x1, x2]: [&[f64]; 3]) {
    for ((y, &x0), (&x1, &x2)) in y.iter_mut().zip(x0).zip(x1.iter().zip(x2)) {
        *y += a[0] * x0 + a[1] * x1 + a[2] * x2;
    }
}

/// `sum_k a[at[k]] b[at[k]]` in four running sums (its lists are short).
#[inline]
fn gather_dot(a: &[f64], b: &[f64], at: &[usize]) -> f64 {
    let at = at.chunks_exact(4);
    let tail: f64 = at.remainder().iter().map(|&i| a[i] * b[i]).sum();
    let mut s = [0.0f64; 4];
    for i in at {
        for k in 0..4 {
            s[k] += a[i[k]] * b[i[k]];
        }
    }
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

/// Splits `0..n` into the indices where `test` holds (`yes`) and the rest (`no`), in order,
/// without a branch on `test`: which weights are free follows no pattern the CPU could predict.
fn split(n: usize, test: impl Fn(usize) -> bool, yes: &mut Vec<usize>, no: &mut Vec<usize>) {
    for list in [&mut *yes, &mut *no] {
        list.clear();
        list.resize(n, 0);
    }
    let (mut y, mut x) = (0, 0);
    for i in 0..n {
        let t = test(i);
        (yes[y], no[x]) = (i, i);
        (y, x) = (y + usize::from(t), x + usize::from(!t));
    }
    yes.truncate(y);
    no.truncate(x);
}

/// The indices of `from` where `test` holds, in order, into `to`, without a branch on `test`.
fn keep(from: &[usize], test: impl Fn(usize) -> bool, to: &mut Vec<usize>) {
    to.clear();
    to.resize(from.len(), 0);
    let mut y = 0;
    for &i in from {
        to[y] = i;
        y += usize::from(test(i));
    }
    to.truncate(y);
}

/// Puts every weight within its bounds (the last iterate's rounding, or an unfinished solve).
fn clamp(qp: &BoxQp, w: &mut [f64]) {
    for ((w, &lo), &hi) in w.iter_mut().zip(qp.lo).zip(qp.hi) {
        *w = w.clamp(lo, hi);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::Rng;

    /// A random symmetric positive definite `H = A^T A + 0.01 I` and `g`.
    fn problem(rng: &mut Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
        let rows = n + 3;
        let a: Vec<f64> = (0..rows * n).map(|_| rng.normal()).collect();
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                h[i * n + j] =
                    (0..rows).map(|r| a[r * n + i] * a[r * n + j]).sum::<f64>() + if i == j { 0.01 } else { 0.0 };
            }
        }
        let g = (0..n).map(|_| 3.0 * rng.normal()).collect();
        (h, g)
    }

    /// The exact minimum by trying every assignment of free and held weights (3^n of them).
    fn brute_force(qp: &BoxQp) -> Vec<f64> {
        let n = qp.len();
        let mut best: Option<(f64, Vec<f64>)> = None;
        for code in 0..3usize.pow(n as u32) {
            let held: Vec<Held> =
                (0..n).map(|i| [Held::Free, Held::Low, Held::High][code / 3usize.pow(i as u32) % 3]).collect();
            let mut w: Vec<f64> = (0..n)
                .map(|i| match held[i] {
                    Held::Low => qp.lo[i],
                    Held::High => qp.hi[i],
                    Held::Free => 0.0,
                })
                .collect();
            let mut s = Solver::default();
            s.new_h(qp.h);
            s.grad.resize(n, 0.0);
            if s.subsystem(qp, &mut w, &held).is_none() {
                continue;
            }
            if (0..n).all(|i| w[i] >= qp.lo[i] - 1e-12 && w[i] <= qp.hi[i] + 1e-12) {
                let f = qp.objective(&w);
                if best.as_ref().is_none_or(|b| f < b.0) {
                    best = Some((f, w));
                }
            }
        }
        best.map(|b| b.1).unwrap_or_default()
    }

    #[test]
    fn the_minimum_is_the_exhaustive_one_from_any_start() {
        let mut rng = Rng::new(3);
        for trial in 0..300 {
            let n = 1 + trial % 6;
            let (h, g) = problem(&mut rng, n);
            let lo: Vec<f64> = (0..n).map(|i| if i % 3 == 2 { -1.0 } else { 0.0 }).collect();
            let hi = vec![1.0; n];
            let qp = BoxQp { h: &h, g: &g, lo: &lo, hi: &hi };
            let exact = brute_force(&qp);
            for start in 0..3 {
                let mut w: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
                let mut held: Vec<Held> =
                    (0..n).map(|i| [Held::Free, Held::Low, Held::High][(i + start) % 3]).collect();
                let out = Solver::default().solve(&qp, &mut w, &mut held).unwrap();
                assert!(out.converged, "trial {trial}: {out:?}");
                for i in 0..n {
                    assert!((w[i] - exact[i]).abs() < 1e-8, "trial {trial} start {start}: {w:?} against {exact:?}");
                    assert!(w[i] >= lo[i] && w[i] <= hi[i]);
                }
            }
        }
    }

    /// The optimality conditions at `w`: no free weight's gradient is off 0 and no held
    /// one's points inward.
    fn assert_optimal(qp: &BoxQp, w: &[f64], held: &[Held]) {
        let n = qp.len();
        for i in 0..n {
            let grad: f64 = (0..n).map(|j| qp.h[i * n + j] * w[j]).sum::<f64>() - qp.g[i];
            assert!(w[i] >= qp.lo[i] && w[i] <= qp.hi[i], "{i}: {}", w[i]);
            match held[i] {
                Held::Free => assert!(grad.abs() < 1e-8, "free {i}: {grad}"),
                Held::Low => assert!(grad >= -1e-8, "low {i}: {grad}"),
                Held::High => assert!(grad <= 1e-8, "high {i}: {grad}"),
            }
        }
    }

    #[test]
    fn a_core_kept_over_a_long_performance_still_reaches_every_minimum() {
        // Weights that rise and fall through both bounds, with noise, on one `H` whose
        // columns are close to each other: the core gains and loses weights hundreds of times
        // and is made anew every so often, and every frame's answer is still the minimum, in
        // few subsystem solves.
        let mut rng = Rng::new(6);
        let n = 30;
        let (mut h, _) = problem(&mut rng, n);
        let mean: Vec<f64> = (0..n).map(|j| h[j * n + j]).collect();
        for i in 0..n {
            for j in 0..n {
                h[i * n + j] += 0.9 * (mean[i] * mean[j]).sqrt();
            }
        }
        let lo: Vec<f64> = (0..n).map(|j| if j % 5 == 4 { -1.0 } else { 0.0 }).collect();
        let hi = vec![1.0; n];
        let (mut w, mut held) = (vec![0.0; n], vec![Held::Low; n]);
        let mut solver = Solver::default();
        let (mut iterations, mut largest_core) = (0, 0);
        for frame in 0..2000 {
            let t = frame as f64 / 60.0;
            let target: Vec<f64> = (0..n)
                .map(|j| (t * (0.5 + 0.1 * j as f64) + j as f64).sin() * 0.9 + 0.3 + 0.02 * rng.normal())
                .collect();
            let g: Vec<f64> = (0..n).map(|i| (0..n).map(|j| h[i * n + j] * target[j]).sum()).collect();
            let qp = BoxQp { h: &h, g: &g, lo: &lo, hi: &hi };
            let out = solver.solve(&qp, &mut w, &mut held).unwrap();
            assert!(out.converged, "frame {frame}: {out:?}");
            assert_optimal(&qp, &w, &held);
            iterations += out.iterations;
            largest_core = largest_core.max(solver.core.members().len());
        }
        assert!(largest_core >= n / 3, "a core of {largest_core}");
        assert!(iterations < 2000 * 4, "{iterations} subsystem solves");
    }

    #[test]
    fn the_branchless_lists_are_the_filtered_ones_in_order() {
        let mut rng = Rng::new(7);
        let (mut yes, mut no, mut kept) = (vec![9; 3], Vec::new(), vec![4; 70]);
        for n in [0, 1, 5, 53] {
            let state: Vec<bool> = (0..n).map(|_| rng.below(3) == 0).collect();
            split(n, |i| state[i], &mut yes, &mut no);
            assert_eq!(yes, (0..n).filter(|&i| state[i]).collect::<Vec<_>>());
            assert_eq!(no, (0..n).filter(|&i| !state[i]).collect::<Vec<_>>());
            keep(&no, |i| i % 2 == 1, &mut kept);
            assert_eq!(kept, no.iter().copied().filter(|i| i % 2 == 1).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_solver_kept_across_problems_answers_as_a_fresh_one() {
        // The kept factor must never serve an `H` it was not made from.
        let mut rng = Rng::new(4);
        let mut kept = Solver::default();
        for trial in 0..60 {
            let n = 2 + trial % 5;
            let (h, g) = problem(&mut rng, n);
            let (lo, hi) = (vec![0.0; n], vec![1.0; n]);
            let qp = BoxQp { h: &h, g: &g, lo: &lo, hi: &hi };
            let (mut a, mut held_a) = (vec![0.0; n], vec![Held::Free; n]);
            let (mut b, mut held_b) = (vec![0.0; n], vec![Held::Free; n]);
            kept.solve(&qp, &mut a, &mut held_a).unwrap();
            Solver::default().solve(&qp, &mut b, &mut held_b).unwrap();
            assert_eq!(a, b, "trial {trial}");
        }
    }

    #[test]
    fn an_interior_minimum_is_the_unconstrained_one_in_one_solve() {
        let mut rng = Rng::new(5);
        let n = 8;
        let (h, _) = problem(&mut rng, n);
        let inside: Vec<f64> = (0..n).map(|i| 0.1 + 0.1 * i as f64).collect();
        let g: Vec<f64> = (0..n).map(|i| (0..n).map(|j| h[i * n + j] * inside[j]).sum()).collect();
        let (lo, hi) = (vec![0.0; n], vec![1.0; n]);
        let mut w = vec![0.5; n];
        let mut held = vec![Held::Free; n];
        let out = Solver::default().solve(&BoxQp { h: &h, g: &g, lo: &lo, hi: &hi }, &mut w, &mut held).unwrap();
        assert_eq!(out, Outcome { iterations: 1, converged: true });
        assert!(w.iter().zip(&inside).all(|(a, b)| (a - b).abs() < 1e-9), "{w:?}");
    }

    #[test]
    fn a_warm_start_from_the_answer_takes_one_solve_at_rig_size() {
        let mut rng = Rng::new(9);
        let n = 53;
        let (h, g) = problem(&mut rng, n);
        let (lo, hi) = (vec![0.0; n], vec![1.0; n]);
        let qp = BoxQp { h: &h, g: &g, lo: &lo, hi: &hi };
        let (mut w, mut held) = (vec![0.0; n], vec![Held::Low; n]);
        let mut solver = Solver::default();
        let cold = solver.solve(&qp, &mut w, &mut held).unwrap();
        assert!(cold.converged && held.iter().any(|h| *h != Held::Free), "{cold:?}");
        let first = w.clone();
        let warm = solver.solve(&qp, &mut w, &mut held).unwrap();
        assert_eq!(warm, Outcome { iterations: 1, converged: true });
        assert_eq!(w, first);
        assert_optimal(&qp, &w, &held);
        // `w^T H w` from the optimality conditions is the one from `H`.
        let quad: f64 = (0..n).map(|i| w[i] * (0..n).map(|j| h[i * n + j] * w[j]).sum::<f64>()).sum();
        let fast = solver.quadratic_at_minimum(&qp, &w, &held).unwrap();
        assert!((fast - quad).abs() < 1e-9 * quad.abs().max(1.0), "{fast} against {quad}");
        // Stopped short of the minimum, the solver does not claim one.
        let mut stuck = solver.clone();
        stuck.at_minimum = false;
        assert_eq!(stuck.quadratic_at_minimum(&qp, &w, &held), None);
    }
}
