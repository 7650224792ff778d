//! The Cholesky factor of a principal submatrix of a symmetric positive definite matrix, kept
//! while the submatrix's indices change one at a time: an index joins by one triangular solve
//! (a new row), and leaves by a sweep of plane rotations over the rows after it, instead of a new
//! factorisation each time, as a bounded solve's held or free weights change from step to step.

use super::solve::dot;

/// Updates after which the factor is made anew, so that the rotations' rounding cannot grow.
const REFRESH: usize = 256;

/// Columns of a new factor made together ([`Principal::anew`]).
const PANEL: usize = 4;

/// `L` with `L L^T = M[order, order]` for the `n x n` matrix `M` it was fitted to. `L` is
/// lower triangular, row-major with a row stride of `n`, so a new row needs no copying.
#[derive(Debug, Clone, Default)]
pub(super) struct Principal {
    /// The indices of `M` in the factor's order.
    order: Vec<usize>,
    l: Vec<f64>,
    /// `1 / L[t, t]` per position: the solves multiply where they would divide, which keeps a
    /// division's latency out of their chains of dependent steps.
    recip: Vec<f64>,
    /// The rows below a panel of a new factor, their entries in the panel's columns (scratch).
    below: Vec<[f64; PANEL]>,
    n: usize,
    /// Updates since the factor was last made from nothing.
    updates: usize,
    /// Per index of `M`, whether the wanted set holds it (scratch).
    wanted: Vec<bool>,
    /// Per index of `M`, whether `order` holds it (scratch).
    present: Vec<bool>,
}

impl Principal {
    /// Forgets the factor: the next [`Principal::fit`] makes one from nothing.
    pub(super) fn clear(&mut self) {
        self.order.clear();
        self.updates = REFRESH;
    }

    /// The indices in the factor's order, as [`Principal::solve`] takes and gives vectors.
    pub(super) fn order(&self) -> &[usize] {
        &self.order
    }

    /// Brings the factor to `M[want, want]` (`m` is `n x n` row-major, the matrix of every
    /// earlier fit since [`Principal::clear`]): by updates when few indices change, anew when
    /// many do. False when the submatrix is not positive definite.
    pub(super) fn fit(&mut self, m: &[f64], n: usize, want: &[usize]) -> bool {
        if self.n != n {
            (self.n, self.order) = (n, Vec::new());
            (self.l, self.recip) = (vec![0.0; n * n], vec![0.0; n]);
            self.updates = REFRESH;
        }
        self.wanted.clear();
        self.wanted.resize(n, false);
        want.iter().for_each(|&i| self.wanted[i] = true);
        self.present.clear();
        self.present.resize(n, false);
        self.order.iter().for_each(|&i| self.present[i] = true);
        let leave = self.order.iter().filter(|&&i| !self.wanted[i]).count();
        let join = want.iter().filter(|&&i| !self.present[i]).count();
        if leave + join == 0 {
            return true;
        }
        // A change of more than a third of the indices costs about as much as a new factor.
        if self.updates + leave + join > REFRESH || 3 * (leave + join) > want.len() + 2 {
            return self.anew(m, want);
        }
        self.updates += leave + join;
        for t in (0..self.order.len()).rev() {
            if !self.wanted[self.order[t]] {
                self.remove(t);
            }
        }
        for &i in want {
            if !self.present[i] && !self.append(m, i) {
                return self.anew(m, want);
            }
        }
        true
    }

    /// Solves `M[order, order] x = b` in place, `b` in the factor's order. [`PANEL`] rows at a
    /// time, so that a solve has a few loops of lengths that repeat rather than one of a new
    /// length per row, whose ends the CPU mispredicted.
    pub(super) fn solve(&self, b: &mut [f64]) {
        let (k, n) = (self.order.len(), self.n);
        debug_assert_eq!(b.len(), k);
        let whole = k - k % PANEL;
        for start in (0..whole).step_by(PANEL) {
            self.forward_panel(b, start);
        }
        for i in whole..k {
            let row = &self.l[i * n..i * n + i];
            b[i] = (b[i] - dot(row, &b[..i])) * self.recip[i];
        }
        // `L^T x = y` by rows of `L`: once `x_i` is known, it leaves every earlier equation.
        for i in (whole..k).rev() {
            let x = b[i] * self.recip[i];
            b[i] = x;
            for (b, l) in b[..i].iter_mut().zip(&self.l[i * n..i * n + i]) {
                *b -= x * l;
            }
        }
        for start in (0..whole).step_by(PANEL).rev() {
            self.backward_panel(b, start);
        }
    }

    /// The forward solve's rows `start..start + PANEL` (`start` a multiple of [`PANEL`]): their
    /// dot products with the solved entries before them in one loop, in four running sums
    /// each, then the small triangle.
    fn forward_panel(&self, b: &mut [f64], start: usize) {
        let n = self.n;
        let rows: [&[f64]; PANEL] = std::array::from_fn(|r| &self.l[(start + r) * n..(start + r) * n + start + r]);
        let mut sums = [[0.0f64; 4]; PANEL];
        for (t, x) in b[..start].chunks_exact(4).enumerate() {
            for (sum, row) in sums.iter_mut().zip(&rows) {
                let l = &row[t * 4..t * 4 + 4];
                for c in 0..4 {
                    sum[c] += l[c] * x[c];
                }
            }
        }
        for r in 0..PANEL {
            let s = &sums[r];
            let tail: f64 = rows[r][start..].iter().zip(&b[start..start + r]).map(|(l, x)| l * x).sum();
            let i = start + r;
            b[i] = (b[i] - ((s[0] + s[1]) + (s[2] + s[3]) + tail)) * self.recip[i];
        }
    }

    /// The backward solve's rows `start..start + PANEL`, last first: the small triangle, then
    /// their four solved entries leave every earlier equation in one loop, in the order a row
    /// at a time takes them out.
    fn backward_panel(&self, b: &mut [f64], start: usize) {
        let n = self.n;
        let rows: [&[f64]; PANEL] = std::array::from_fn(|r| &self.l[(start + r) * n..(start + r) * n + start + r]);
        let mut x = [0.0f64; PANEL];
        for r in (0..PANEL).rev() {
            let i = start + r;
            x[r] = b[i] * self.recip[i];
            b[i] = x[r];
            for (b, l) in b[start..i].iter_mut().zip(&rows[r][start..]) {
                *b -= x[r] * l;
            }
        }
        let columns = rows[0].iter().zip(rows[1]).zip(rows[2]).zip(rows[3]);
        for (b, (((l0, l1), l2), l3)) in b[..start].iter_mut().zip(columns) {
            *b = (((*b - x[3] * l3) - x[2] * l2) - x[1] * l1) - x[0] * l0;
        }
    }

    /// A new factor of `M[want, want]` in `want`'s order, [`PANEL`] columns at a time: each
    /// panel is factored ([`Principal::factor_panel`]), then leaves the columns after it in
    /// one pass ([`Principal::leave_panel`]).
    fn anew(&mut self, m: &[f64], want: &[usize]) -> bool {
        let (k, n) = (want.len(), self.n);
        self.order.clear();
        self.updates = 0;
        for (r, &i) in want.iter().enumerate() {
            let source = &m[i * n..(i + 1) * n];
            for (x, &j) in self.l[r * n..=r * n + r].iter_mut().zip(&want[..=r]) {
                *x = source[j];
            }
        }
        for start in (0..k).step_by(PANEL) {
            let end = (start + PANEL).min(k);
            if !self.factor_panel(m, want, start, end) {
                self.updates = REFRESH;
                return false;
            }
            // Only the last panel can be narrower, and nothing follows it.
            if end < k {
                self.leave_panel(start, k);
            }
        }
        self.order.extend_from_slice(want);
        true
    }

    /// Factors columns `start..end` of the matrix being made anew, whose earlier panels have
    /// already left them: the diagonal block by rows, then each row below it by a triangular
    /// solve with the block. False when a pivot is not positive.
    fn factor_panel(&mut self, m: &[f64], want: &[usize], start: usize, end: usize) -> bool {
        let (k, n) = (want.len(), self.n);
        let l = &mut self.l;
        for i in start..end {
            for c in start..=i {
                let mut x = l[i * n + c];
                for t in start..c {
                    x -= l[i * n + t] * l[c * n + t];
                }
                if c < i {
                    l[i * n + c] = x * self.recip[c];
                } else if positive_left(x, m[want[i] * n + want[i]]) {
                    let d = x.sqrt();
                    (l[i * n + i], self.recip[i]) = (d, 1.0 / d);
                } else {
                    return false;
                }
            }
        }
        // Only the last panel can be narrower, and no rows follow it.
        if end - start < PANEL {
            return true;
        }
        let block: [[f64; PANEL]; PANEL] =
            std::array::from_fn(|c| std::array::from_fn(|t| l[(start + c) * n + start + t]));
        let recip: [f64; PANEL] = std::array::from_fn(|c| self.recip[start + c]);
        self.below.clear();
        for row in l[end * n..k * n].chunks_exact_mut(n) {
            let r = &mut row[start..end];
            let x0 = r[0] * recip[0];
            let x1 = (r[1] - x0 * block[1][0]) * recip[1];
            let x2 = (r[2] - x0 * block[2][0] - x1 * block[2][1]) * recip[2];
            let x3 = (r[3] - x0 * block[3][0] - x1 * block[3][1] - x2 * block[3][2]) * recip[3];
            r.copy_from_slice(&[x0, x1, x2, x3]);
            self.below.push([x0, x1, x2, x3]);
        }
        true
    }

    /// The factored panel of [`PANEL`] columns from `start` leaves every column after it: each
    /// entry of the rows below it, up to the diagonal, loses the dot product of its row's and
    /// its column's panel entries, four products summed at once where a pass per column spent
    /// more on its loops than on the arithmetic.
    fn leave_panel(&mut self, start: usize, k: usize) {
        let (n, end) = (self.n, start + PANEL);
        let dot4 = |a: &[f64; PANEL], r: &[f64; PANEL]| (a[0] * r[0] + a[1] * r[1]) + (a[2] * r[2] + a[3] * r[3]);
        for (i, a) in (end..k).zip(&self.below) {
            // Row `i`'s entries from column `end` to its diagonal, against the rows below the
            // panel, whose panel entries `below` holds in order.
            let row = &mut self.l[i * n + end..=i * n + i];
            for (x, r) in row.iter_mut().zip(&self.below) {
                *x -= dot4(a, r);
            }
        }
    }

    /// Adds index `i` as the factor's last: its row `l` solves `L l = M[order, i]`, and its
    /// diagonal is what `M[i, i]` has left. False when nothing is left (not positive definite).
    fn append(&mut self, m: &[f64], i: usize) -> bool {
        let (k, n) = (self.order.len(), self.n);
        let (done, rest) = self.l.split_at_mut(k * n);
        let row = &mut rest[..n];
        for (t, &j) in self.order.iter().enumerate() {
            let lt = &done[t * n..t * n + t];
            row[t] = (m[j * n + i] - dot(lt, &row[..t])) * self.recip[t];
        }
        let diag = m[i * n + i] - dot(&row[..k], &row[..k]);
        if !positive_left(diag, m[i * n + i]) {
            return false;
        }
        row[k] = diag.sqrt();
        self.recip[k] = 1.0 / row[k];
        self.order.push(i);
        true
    }

    /// Takes out the factor's `t`-th index: its row goes, and the rows after it, which then
    /// reach one column past the diagonal, are turned back to triangular by rotations of
    /// neighbouring columns (which leave `L L^T` as it is).
    fn remove(&mut self, t: usize) {
        let (k, n) = (self.order.len(), self.n);
        self.order.remove(t);
        self.l.copy_within((t + 1) * n..k * n, t * n);
        for j in t..k - 1 {
            let (a, b) = (self.l[j * n + j], self.l[j * n + j + 1]);
            // No overflow to guard against: the entries are square roots of `M`'s.
            let r = (a * a + b * b).sqrt();
            self.recip[j] = 1.0 / r;
            let (c, s) = (a * self.recip[j], b * self.recip[j]);
            for i in j..k - 1 {
                let (x, y) = (self.l[i * n + j], self.l[i * n + j + 1]);
                self.l[i * n + j] = c * x + s * y;
                self.l[i * n + j + 1] = c * y - s * x;
            }
            self.l[j * n + j + 1] = 0.0;
        }
    }
}

/// Whether a pivot `diag` left of the diagonal entry `m_ii` is a pivot at all: below a
/// millionth of a millionth of it, the index is, to rounding, a combination of the others.
fn positive_left(diag: f64, m_ii: f64) -> bool {
    diag > 1e-12 * m_ii.abs() && diag.is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::Rng;

    fn spd(rng: &mut Rng, n: usize) -> Vec<f64> {
        let a: Vec<f64> = (0..n * n).map(|_| rng.normal()).collect();
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                m[i * n + j] = (0..n).map(|r| a[r * n + i] * a[r * n + j]).sum::<f64>() + f64::from(u8::from(i == j));
            }
        }
        m
    }

    #[test]
    fn updated_factors_solve_as_new_ones_through_many_changes() {
        let mut rng = Rng::new(8);
        let n = 20;
        let m = spd(&mut rng, n);
        let mut kept = Principal::default();
        kept.clear();
        let mut set: Vec<bool> = (0..n).map(|i| i % 2 == 0).collect();
        for step in 0..400 {
            // One to three indices change side each step.
            for _ in 0..1 + step % 3 {
                let i = rng.below(n);
                set[i] = !set[i];
            }
            let want: Vec<usize> = (0..n).filter(|&i| set[i]).collect();
            assert!(kept.fit(&m, n, &want), "step {step}");
            let order = kept.order().to_vec();
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, want, "step {step}");
            let b: Vec<f64> = order.iter().map(|&i| 1.0 + i as f64).collect();
            let mut x = b.clone();
            kept.solve(&mut x);
            // `M[order, order] x = b`.
            for (r, &i) in order.iter().enumerate() {
                let lhs: f64 = order.iter().zip(&x).map(|(&j, x)| m[i * n + j] * x).sum();
                assert!((lhs - b[r]).abs() < 1e-9 * (1.0 + b[r].abs()), "step {step}: {lhs} against {}", b[r]);
            }
        }
    }

    #[test]
    fn a_singular_submatrix_is_refused_and_the_factor_made_anew_after() {
        // `M[{0, 1}]` is singular: the second index is the first again.
        let m = [1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 2.0];
        let mut f = Principal::default();
        assert!(f.fit(&m, 3, &[0]));
        assert!(!f.fit(&m, 3, &[0, 1]));
        assert!(f.fit(&m, 3, &[1, 2]));
        let mut x = vec![1.0, 4.0];
        f.solve(&mut x);
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12, "{x:?}");
    }
}
