//! Small dense solves of the projection's inner loop: one region-frame at a time, a system of
//! a region's component count (3 to about 30).
//!
//! Written here rather than taken from faer, whose dense Cholesky the rest of the crate uses
//! for large systems: with faer's `llt` and its in-place solve in [`solve_spd`], `analyze` on a
//! 300,000-frame take with gaps that do not repeat took 1.39 s against 1.31 s (medians of 5,
//! alternated in one run), and the weights changed in their last bits, which would move every
//! asset built. At these sizes a plain unblocked factorisation is as fast and keeps the bits.

/// Components above which [`Model::project`] solves partial frames as low-rank updates.
pub(super) const LOW_RANK_FROM: usize = 12;

/// The inverse of a symmetric positive definite `n x n` matrix, or `None` when it is not.
pub(crate) fn inverse_spd(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut f = a.to_vec();
    if !cholesky(&mut f, n) {
        return None;
    }
    let mut inv = vec![0.0; n * n];
    let mut e = vec![0.0; n];
    for j in 0..n {
        e.iter_mut().enumerate().for_each(|(i, v)| *v = f64::from(u8::from(i == j)));
        solve_factored(&f, &mut e);
        (0..n).for_each(|i| inv[i * n + j] = e[i]);
    }
    inv.iter().all(|v| v.is_finite()).then_some(inv)
}

/// Solves `(A - U U^T) x = y` in place (`y` becomes `x`) given `inv = A^-1` (`k x k`), where
/// `U`'s columns are the basis columns `cols` (`basis` is `k x d`, one component per row): the
/// Woodbury identity, `O(k^2 q)` for `q` columns instead of a new `O(k^3)` factorization.
/// `work` is scratch. False when the update leaves the system singular.
pub(super) fn solve_low_rank(
    inv: &[f64],
    basis: &[f64],
    d: usize,
    cols: &[usize],
    y: &mut [f64],
    work: &mut Vec<f64>,
) -> bool {
    let (k, q) = (y.len(), cols.len());
    work.clear();
    work.resize(k + k * q + q * q + q, 0.0);
    let (z, rest) = work.split_at_mut(k);
    let (v, rest) = rest.split_at_mut(k * q);
    let (s, r) = rest.split_at_mut(q * q);
    let u = |j: usize, t: usize| basis[j * d + cols[t]];
    // z = A^-1 y, V = A^-1 U (k x q, row-major).
    for i in 0..k {
        let row = &inv[i * k..(i + 1) * k];
        z[i] = row.iter().zip(y.iter()).map(|(a, b)| a * b).sum();
        for t in 0..q {
            v[i * q + t] = (0..k).map(|j| row[j] * u(j, t)).sum();
        }
    }
    // S = I - U^T V, r = U^T z; S s = r.
    for t in 0..q {
        for t2 in 0..q {
            let ut_v: f64 = (0..k).map(|j| u(j, t) * v[j * q + t2]).sum();
            s[t * q + t2] = f64::from(u8::from(t == t2)) - ut_v;
        }
        r[t] = (0..k).map(|j| u(j, t) * z[j]).sum();
    }
    if !solve_spd(s, r) {
        return false;
    }
    // x = z + V s.
    for i in 0..k {
        y[i] = z[i] + (0..q).map(|t| v[i * q + t] * r[t]).sum::<f64>();
    }
    y.iter().all(|v| v.is_finite())
}

/// Solves `a x = b` in place (`b` becomes `x`) for a symmetric positive definite `a`
/// (`n x n` row-major, overwritten by its Cholesky factor): false when `a` is not.
pub(crate) fn solve_spd(a: &mut [f64], b: &mut [f64]) -> bool {
    cholesky(a, b.len()) && {
        solve_factored(a, b);
        b.iter().all(|v| v.is_finite())
    }
}

/// Overwrites the lower triangle of `a` (`n x n` row-major) with its Cholesky factor: false when
/// `a` is not positive definite.
pub(crate) fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut diag = a[j * n + j];
        for p in 0..j {
            diag -= a[j * n + p] * a[j * n + p];
        }
        if !(diag > 0.0 && diag.is_finite()) {
            return false;
        }
        let l = diag.sqrt();
        a[j * n + j] = l;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for p in 0..j {
                v -= a[i * n + p] * a[j * n + p];
            }
            a[i * n + j] = v / l;
        }
    }
    true
}

/// Solves `L L^T x = b` in place with `L` from [`cholesky`].
pub(crate) fn solve_factored(a: &[f64], b: &mut [f64]) {
    let n = b.len();
    for i in 0..n {
        let v = b[i] - (0..i).map(|p| a[i * n + p] * b[p]).sum::<f64>();
        b[i] = v / a[i * n + i];
    }
    for i in (0..n).rev() {
        let v = b[i] - (i + 1..n).map(|p| a[p * n + i] * b[p]).sum::<f64>();
        b[i] = v / a[i * n + i];
    }
}
