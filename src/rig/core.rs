//! A core of steady free weights, eliminated once for many subsystems. From one frame of a
//! performance to the next, noise moves the weights near their bounds on and off them, while
//! the weights well inside their range stay free. Those (the core, `S`) are eliminated from `H`
//! and kept eliminated: with `P = H[S, S]^-1` and, for every other weight `j`, its reach
//! `e_j = P H[S, j]`, the free subsystem over `S` and the rest `V` comes down to the Schur
//! complement `Z[V, V]`, `Z = H - H[., S] E`, a principal submatrix of one matrix for every `V`.
//! A subsystem then factors (or updates) only `Z[V, V]`, of the weights that come and go,
//! instead of the whole free block. A weight joins or leaves the core by a rank-one change of
//! `P`, `E` and `Z` (bordering and its reverse), `O(n^2)` where eliminating anew is `O(n^3)`.

use super::factor::Principal;
use super::solve::{axpy3, dot};

/// Changes after which the core is eliminated anew from `H`, so that rounding cannot build up.
const REFRESH: usize = 64;

/// Marks an index outside the core in [`Core::position`].
const OUTSIDE: usize = usize::MAX;

/// `H` with a core of its indices eliminated ([module](self)).
#[derive(Debug, Clone, Default)]
pub(super) struct Core {
    n: usize,
    /// The core's indices, in the order of `P`'s rows.
    members: Vec<usize>,
    /// Per index of `H`, its row of `P`, or [`OUTSIDE`].
    position: Vec<usize>,
    /// `P = H[S, S]^-1`, row-major with a row stride of `n`.
    p: Vec<f64>,
    /// Row `j` (stride `n`), for an index outside the core: its reach `e_j = P H[S, j]`, in the
    /// core's order.
    e: Vec<f64>,
    /// `Z = H - H[., S] E` over the indices outside the core (`n x n` row-major; the core's
    /// rows and columns are not used).
    z: Vec<f64>,
    /// Joins and departures since the core was last eliminated anew.
    changes: usize,
    /// Scratch: a column of `P` or a row of `Z`, and the core's part of a solve.
    column: Vec<f64>,
    row: Vec<f64>,
    rs: Vec<f64>,
    xs: Vec<f64>,
}

impl Core {
    /// No core, on `h` (`n x n`): `Z` is `H` itself.
    pub(super) fn reset(&mut self, h: &[f64], n: usize) {
        self.n = n;
        self.members.clear();
        self.position.clear();
        self.position.resize(n, OUTSIDE);
        self.p.resize(n * n, 0.0);
        self.e.resize(n * n, 0.0);
        self.z.clear();
        self.z.extend_from_slice(h);
        self.changes = 0;
    }

    /// The core's indices.
    pub(super) fn members(&self) -> &[usize] {
        &self.members
    }

    /// Whether the core holds index `i`.
    pub(super) fn holds(&self, i: usize) -> bool {
        self.position.get(i).is_some_and(|&t| t != OUTSIDE)
    }

    /// `Z`, the matrix the rest's factor is of (only its entries outside the core are used).
    pub(super) fn z(&self) -> &[f64] {
        &self.z
    }

    /// Whether so many joins and departures have passed that the core should be eliminated
    /// anew ([`Core::reset`], then its members joined again).
    pub(super) fn stale(&self) -> bool {
        self.changes >= REFRESH
    }

    /// Follows `H` to `H + sigma U U^T`, `U`'s columns a marker's three rows of `B` (its rows
    /// joining the normal equations, `sigma = 1`, or leaving them, `-1`), in one pass over the
    /// core instead of three. With `Q = P U_S`, `C = I + sigma U_S^T Q = L L^T` and, outside the
    /// core, `D_j = u_j - U_S^T e_j`: `P` loses `sigma Q C^-1 Q^T`, every reach gains
    /// `sigma Q C^-1 D_j` and `Z` gains `sigma D^T C^-1 D` (Woodbury's formula, carried through
    /// the elimination). False (the core is then not to be used) when `H[S, S]` comes near
    /// singular: a pivot of `C` below a millionth. Where the CPU has AVX2 the same loops run
    /// four lanes wide; each entry is summed in the same order either way, so the bits are too.
    pub(super) fn follow(&mut self, sigma: f64, u: [&[f64]; 3]) -> bool {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: `follow_avx2` needs only AVX2, which the CPU was just seen to have.
            return unsafe { self.follow_avx2(sigma, u) };
        }
        self.follow_portable(sigma, u)
    }

    /// [`Core::follow_portable`] compiled for AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn follow_avx2(&mut self, sigma: f64, u: [&[f64]; 3]) -> bool {
        self.follow_portable(sigma, u)
    }

    /// [`Core::follow`] for any CPU.
    #[inline(always)]
    fn follow_portable(&mut self, sigma: f64, u: [&[f64]; 3]) -> bool {
        let (n, s) = (self.n, self.members.len());
        self.rs.clear();
        for row in u {
            self.rs.extend(self.members.iter().map(|&i| row[i]));
        }
        // `Q` as three rows of `s`; `P` is symmetric, so `P U_S` is a sum of its rows.
        self.column.clear();
        self.column.resize(3 * s, 0.0);
        let (q0, q) = self.column.split_at_mut(s);
        let (q1, q2) = q.split_at_mut(s);
        for t in 0..s {
            let (a, b, c) = (self.rs[t], self.rs[s + t], self.rs[2 * s + t]);
            let p = &self.p[t * n..t * n + s];
            for ((q0, q1), (q2, &p)) in q0.iter_mut().zip(q1.iter_mut()).zip(q2.iter_mut().zip(p)) {
                (*q0, *q1, *q2) = (*q0 + a * p, *q1 + b * p, *q2 + c * p);
            }
        }
        let c: [[f64; 3]; 3] = std::array::from_fn(|a| {
            std::array::from_fn(|b| {
                let dot = dot(&self.rs[a * s..(a + 1) * s], &self.column[b * s..(b + 1) * s]);
                f64::from(u8::from(a == b)) + sigma * dot
            })
        });
        let Some(l) = cholesky3(&c) else { return false };
        // `Q L^-T`, in place, and the `P` it takes from.
        for (a, la) in l.iter().enumerate() {
            let (done, rest) = self.column.split_at_mut(a * s);
            let row = &mut rest[..s];
            for (b, done) in done.chunks_exact(s.max(1)).enumerate() {
                row.iter_mut().zip(done).for_each(|(x, &y)| *x -= la[b] * y);
            }
            row.iter_mut().for_each(|x| *x /= la[a]);
        }
        let (q0, q) = self.column.split_at(s);
        let (q1, q2) = q.split_at(s);
        for t in 0..s {
            let a = [-sigma * q0[t], -sigma * q1[t], -sigma * q2[t]];
            axpy3(&mut self.p[t * n..t * n + s], a, [q0, q1, q2]);
        }
        // `L^-1 D`, as three rows of `n`; the core's columns of `Z` are not kept, and zeros
        // leave them as they are.
        self.row.clear();
        self.row.resize(3 * n, 0.0);
        for j in (0..n).filter(|&j| self.position[j] == OUTSIDE) {
            let e = &self.e[j * n..j * n + s];
            let (mut x, mut y, mut z) = (u[0][j], u[1][j], u[2][j]);
            let (r0, r) = self.rs.split_at(s);
            let (r1, r2) = r.split_at(s);
            for ((&e, &r0), (&r1, &r2)) in e.iter().zip(r0).zip(r1.iter().zip(r2)) {
                (x, y, z) = (x - r0 * e, y - r1 * e, z - r2 * e);
            }
            let x = x / l[0][0];
            let y = (y - l[1][0] * x) / l[1][1];
            let z = (z - l[2][0] * x - l[2][1] * y) / l[2][2];
            (self.row[j], self.row[n + j], self.row[2 * n + j]) = (x, y, z);
        }
        let (d0, d) = self.row.split_at(n);
        let (d1, d2) = d.split_at(n);
        for j in (0..n).filter(|&j| self.position[j] == OUTSIDE) {
            let a = [sigma * d0[j], sigma * d1[j], sigma * d2[j]];
            axpy3(&mut self.e[j * n..j * n + s], a, [q0, q1, q2]);
            axpy3(&mut self.z[j * n..(j + 1) * n], a, [d0, d1, d2]);
        }
        self.changes += 1;
        true
    }

    /// Takes index `r` (outside the core) into it, by bordering: with the pivot `z = Z_rr`,
    /// `P` gains `e_r e_r^T / z` and a row and column `-e_r / z`, every other reach `e_j` loses
    /// `e_r Z_rj / z` and gains the entry `Z_rj / z`, and `Z` loses `Z_.r Z_r. / z`. False (and
    /// no change) when the pivot is not positive: `r` is, to rounding, a combination of the
    /// core's weights. `h_rr` is `H_rr`, the pivot's scale.
    pub(super) fn join(&mut self, r: usize, h_rr: f64) -> bool {
        let (n, s) = (self.n, self.members.len());
        let pivot = self.z[r * n + r];
        if !(pivot > 1e-12 * h_rr.abs() && pivot.is_finite()) {
            return false;
        }
        let inverse = 1.0 / pivot;
        self.column.clear();
        self.column.extend_from_slice(&self.e[r * n..r * n + s]);
        self.row.clear();
        self.row.extend_from_slice(&self.z[r * n..(r + 1) * n]);
        // The core's columns of `Z` are not kept: zeros leave them as they are.
        for &i in &self.members {
            self.row[i] = 0.0;
        }
        let (a, b) = (&self.column, &self.row);
        for t in 0..s {
            let scaled = a[t] * inverse;
            for (p, &a) in self.p[t * n..t * n + s].iter_mut().zip(a) {
                *p += scaled * a;
            }
            (self.p[t * n + s], self.p[s * n + t]) = (-scaled, -scaled);
        }
        self.p[s * n + s] = inverse;
        self.position[r] = s;
        self.members.push(r);
        for j in (0..n).filter(|&j| self.position[j] == OUTSIDE) {
            let scaled = b[j] * inverse;
            let e = &mut self.e[j * n..j * n + s + 1];
            for (e, &a) in e.iter_mut().zip(a) {
                *e -= scaled * a;
            }
            e[s] = scaled;
            for (z, &b) in self.z[j * n..(j + 1) * n].iter_mut().zip(b) {
                *z -= scaled * b;
            }
        }
        self.changes += 1;
        true
    }

    /// Lets index `r` (in the core) out of it, the reverse of [`Core::join`]: moved to the
    /// core's last row, with `P`'s last column `p` (diagonal `p_rr`) and each reach's last
    /// entry `c_j`, `P` loses `p p^T / p_rr`, every reach loses `p c_j / p_rr`, `Z` gains
    /// `c c^T / p_rr`, and `r`'s own reach, row and pivot in `Z` are `-p / p_rr`, `c / p_rr`
    /// and `1 / p_rr`.
    pub(super) fn leave(&mut self, r: usize) {
        let (n, s) = (self.n, self.members.len());
        let (t, last) = (self.position[r], s - 1);
        // `r` to the last row of `P` and the last entry of every reach: a symmetric swap.
        if t != last {
            for i in 0..s {
                self.p.swap(i * n + t, i * n + last);
            }
            for i in 0..s {
                self.p.swap(t * n + i, last * n + i);
            }
            for j in (0..n).filter(|&j| self.position[j] == OUTSIDE) {
                self.e.swap(j * n + t, j * n + last);
            }
            let moved = self.members[last];
            self.members.swap(t, last);
            self.position[moved] = t;
        }
        let inverse = 1.0 / self.p[last * n + last];
        self.column.clear();
        self.column.extend((0..last).map(|i| self.p[i * n + last]));
        self.row.clear();
        self.row.resize(n, 0.0);
        for j in (0..n).filter(|&j| self.position[j] == OUTSIDE) {
            self.row[j] = self.e[j * n + last];
        }
        let (p, c) = (&self.column, &self.row);
        for i in 0..last {
            let scaled = p[i] * inverse;
            for (x, &p) in self.p[i * n..i * n + last].iter_mut().zip(p) {
                *x -= scaled * p;
            }
        }
        self.members.pop();
        self.position[r] = OUTSIDE;
        for j in (0..n).filter(|&j| self.position[j] == OUTSIDE) {
            let scaled = c[j] * inverse;
            if j == r {
                for (e, &p) in self.e[j * n..j * n + last].iter_mut().zip(p) {
                    *e = -p * inverse;
                }
            } else {
                for (e, &p) in self.e[j * n..j * n + last].iter_mut().zip(p) {
                    *e -= scaled * p;
                }
            }
            let z = &mut self.z[j * n..(j + 1) * n];
            if j == r {
                z.iter_mut().zip(c).for_each(|(z, &c)| *z = c * inverse);
                z[r] = inverse;
            } else {
                z.iter_mut().zip(c).for_each(|(z, &c)| *z += scaled * c);
                z[r] = scaled;
            }
        }
        self.changes += 1;
    }

    /// Solves `H[F, F] x = r[F]` into `w[F]`, `F` the core and the rest that `rest` is the
    /// factor of (of `Z[V, V]`, in its order); `r` is indexed by weight, `v` scratch:
    /// `x_V = Z[V, V]^-1 (r_V - E_V^T r_S)`, then `x_S = P r_S - E_V x_V`, each product a sum
    /// of rows so that every step runs along a contiguous row.
    pub(super) fn solve(&mut self, rest: &Principal, r: &[f64], v: &mut Vec<f64>, w: &mut [f64]) {
        let (n, s) = (self.n, self.members.len());
        self.rs.clear();
        self.rs.extend(self.members.iter().map(|&i| r[i]));
        v.clear();
        v.extend(rest.order().iter().map(|&i| r[i] - dot(&self.e[i * n..i * n + s], &self.rs)));
        rest.solve(v);
        // `P` is symmetric: `P r_S` is the sum of its rows weighted by `r_S`.
        self.xs.clear();
        self.xs.resize(s, 0.0);
        for (&r, p) in self.rs.iter().zip(self.p.chunks(n)) {
            self.xs.iter_mut().zip(p).for_each(|(x, &p)| *x += r * p);
        }
        for (&j, &x) in rest.order().iter().zip(v.iter()) {
            w[j] = x;
            self.xs.iter_mut().zip(&self.e[j * n..j * n + s]).for_each(|(y, &e)| *y -= x * e);
        }
        for (&i, &x) in self.members.iter().zip(&self.xs) {
            w[i] = x;
        }
    }
}

/// The lower Cholesky factor of a symmetric 3 x 3 matrix (its lower triangle is read), or None
/// when a pivot is below a millionth: the matrix is `I` plus a change, so pivots are near 1.
fn cholesky3(c: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let mut l = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in 0..=a {
            let x = c[a][b] - (0..b).map(|k| l[a][k] * l[b][k]).sum::<f64>();
            if a == b {
                if !(x > 1e-6 && x.is_finite()) {
                    return None;
                }
                l[a][a] = x.sqrt();
            } else {
                l[a][b] = x / l[b][b];
            }
        }
    }
    Some(l)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::Rng;

    /// `h += sigma sum_r row_r row_r^T` over `rows`' rows of `n`: rows joining or leaving `H`.
    fn add_rows(h: &mut [f64], sigma: f64, rows: &[f64], n: usize) {
        for row in rows.chunks_exact(n) {
            for i in 0..n {
                h[i * n..(i + 1) * n].iter_mut().zip(row).for_each(|(h, &x)| *h += sigma * row[i] * x);
            }
        }
    }

    #[test]
    fn joins_departures_and_changes_of_h_keep_the_blocks_of_the_inverse() {
        let mut rng = Rng::new(11);
        let n = 9;
        let a: Vec<f64> = (0..(n + 2) * n).map(|_| rng.normal()).collect();
        let mut h = vec![0.0; n * n];
        add_rows(&mut h, 1.0, &a, n);
        (0..n).for_each(|i| h[i * n + i] += 0.1);
        let mut core = Core::default();
        core.reset(&h, n);
        let mut added: Vec<Vec<f64>> = Vec::new();
        for step in 0..200 {
            // Now and then a marker's three rows join or leave `H`, as its gap ends or begins.
            if step % 7 == 3 || (step % 11 == 5 && !added.is_empty()) {
                let (sigma, u) = match added.pop() {
                    Some(u) if step % 11 == 5 => (-1.0, u),
                    other => {
                        added.extend(other);
                        (1.0, (0..3 * n).map(|_| rng.normal()).collect())
                    }
                };
                add_rows(&mut h, sigma, &u, n);
                assert!(core.follow(sigma, [&u[..n], &u[n..2 * n], &u[2 * n..]]), "step {step}");
                if sigma > 0.0 {
                    added.push(u);
                }
            }
            let i = rng.below(n);
            if core.holds(i) {
                core.leave(i);
            } else if core.members().len() < n - 1 {
                assert!(core.join(i, h[i * n + i]), "step {step}");
            }
            // `P H[S, S] = I`, `E = P H[S, .]` and `Z = H - H[., S] E` outside the core.
            let s = core.members().len();
            let m = core.members().to_vec();
            for t in 0..s {
                for u in 0..s {
                    let x: f64 = (0..s).map(|k| core.p[t * n + k] * h[m[k] * n + m[u]]).sum();
                    assert!((x - f64::from(u8::from(t == u))).abs() < 1e-8, "step {step}: P H ({t}, {u}) = {x}");
                }
            }
            for j in (0..n).filter(|&j| !core.holds(j)) {
                for t in 0..s {
                    let x: f64 = (0..s).map(|k| core.p[t * n + k] * h[m[k] * n + j]).sum();
                    assert!((x - core.e[j * n + t]).abs() < 1e-8, "step {step}: e_{j}[{t}]");
                }
                for k in (0..n).filter(|&k| !core.holds(k)) {
                    let x = h[j * n + k] - (0..s).map(|t| h[j * n + m[t]] * core.e[k * n + t]).sum::<f64>();
                    assert!((x - core.z[j * n + k]).abs() < 1e-8, "step {step}: Z ({j}, {k})");
                }
            }
        }
    }

    #[test]
    fn a_marker_followed_is_the_same_to_the_bit_on_any_cpu() {
        // On a CPU with AVX2, `follow` takes the wide path and `follow_portable` the two-lane
        // one: the core, and so the weights, must not depend on which.
        let mut rng = Rng::new(12);
        let n = 53;
        let a: Vec<f64> = (0..(n + 9) * n).map(|_| rng.normal()).collect();
        let mut h = vec![0.0; n * n];
        add_rows(&mut h, 1.0, &a, n);
        let mut core = Core::default();
        core.reset(&h, n);
        for i in (0..n).filter(|i| i % 3 != 1) {
            assert!(core.join(i, h[i * n + i]));
        }
        let (mut fast, mut plain) = (core.clone(), core);
        for (k, sigma) in [(0, -1.0), (5, -1.0), (9, 1.0)] {
            let u: [&[f64]; 3] = std::array::from_fn(|r| &a[(k + r) * n..(k + r + 1) * n]);
            assert!(fast.follow(sigma, u) && plain.follow_portable(sigma, u));
        }
        let bits = |x: &[f64]| x.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&fast.p), bits(&plain.p));
        assert_eq!(bits(&fast.e), bits(&plain.e));
        assert_eq!(bits(&fast.z), bits(&plain.z));
    }
}
