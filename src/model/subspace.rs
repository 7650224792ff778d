//! A truncated PCA space (a region or a node of the hierarchy) and its fits to partial data.

use serde::{Deserialize, Serialize};

use super::linalg::{cholesky, solve_factored};
use crate::layout::Components;

/// A truncated PCA space: of one region (a leaf) or of a node of the hierarchy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Subspace {
    /// Region or node name.
    pub name: String,
    /// The leaf regions it covers (indices into [`Model::regions`](super::Model::regions)), in model order.
    pub regions: Vec<usize>,
    /// Mean of its coordinates.
    pub mean: Vec<f64>,
    /// Kept eigenvectors, `components x dims`, row-major, orthonormal rows.
    pub basis: Vec<f64>,
    /// Standard deviation of each kept component (square root of its eigenvalue).
    pub sigmas: Vec<f64>,
    /// All eigenvalues, descending (for variance explained and truncation error).
    pub eigenvalues: Vec<f64>,
    /// Frames the covariance came from.
    pub frames: usize,
}

impl Subspace {
    /// Number of coordinates.
    pub fn dims(&self) -> usize {
        self.mean.len()
    }

    /// Number of kept components.
    pub fn components(&self) -> usize {
        self.sigmas.len()
    }

    /// Eigenvector `j`.
    pub fn vector(&self, j: usize) -> &[f64] {
        let d = self.dims();
        &self.basis[j * d..(j + 1) * d]
    }

    /// Variance of the components beyond the kept ones, per coordinate: the noise level of the
    /// probabilistic PCA model, used to regularise fits to partial data.
    pub fn residual_variance(&self) -> f64 {
        let (d, k) = (self.dims(), self.components());
        let dropped: f64 = self.eigenvalues[k..].iter().sum();
        let floor = 1e-9 * self.eigenvalues.first().copied().unwrap_or(1.0).max(f64::MIN_POSITIVE);
        if d > k {
            (dropped / (d - k) as f64).max(floor)
        } else {
            floor
        }
    }

    /// The RMSE (3D distance per marker sample) of its kept components against the frames it
    /// was fitted to: the square root of the dropped variance per marker. What a take of the
    /// session costs the region, to compare a new take's fit with.
    pub fn own_rmse(&self) -> f64 {
        let dropped: f64 = self.eigenvalues[self.components().min(self.eigenvalues.len())..].iter().sum();
        (dropped.max(0.0) / (self.dims() / 3).max(1) as f64).sqrt()
    }

    /// Fraction of the variance explained by the first `k` components.
    pub fn explained(&self, k: usize) -> f64 {
        let total: f64 = self.eigenvalues.iter().sum();
        if total > 0.0 {
            self.eigenvalues[..k.min(self.eigenvalues.len())].iter().sum::<f64>() / total
        } else {
            1.0
        }
    }

    /// `B B^T` (`k x k`, row-major; the identity up to rounding).
    pub(super) fn gram(&self) -> Vec<f64> {
        let k = self.components();
        let mut g = vec![0.0; k * k];
        for i in 0..k {
            for j in 0..=i {
                let v: f64 = self.vector(i).iter().zip(self.vector(j)).map(|(x, y)| x * y).sum();
                g[i * k + j] = v;
                g[j * k + i] = v;
            }
        }
        g
    }

    /// The regulariser `s2 / lambda_j` of each component in a partial fit, with the space's
    /// covariance shrunk by `shrinkage` (0 to 1) toward a multiple of the identity of the same
    /// trace, as Ledoit and Wolf do: `(1 - r) C + r (tr C / d) I` has components of variance
    /// `(1 - r) lambda_j` over a noise of `(1 - r) s2 + r tr C / d`.
    pub(super) fn prior(&self, shrinkage: f64) -> Vec<f64> {
        let s2 = self.residual_variance();
        let r = shrinkage.clamp(0.0, 1.0);
        let level = self.eigenvalues.iter().sum::<f64>() / self.dims().max(1) as f64;
        let noise = (1.0 - r) * s2 + r * level;
        self.sigmas.iter().map(|s| noise / ((1.0 - r) * (s * s)).max(s2 * 1e-12).max(f64::MIN_POSITIVE)).collect()
    }

    /// The normal matrix of a fit to all coordinates, `B B^T + s2 diag(1 / lambda)` (`k x k`,
    /// row-major): see [`Subspace::fit_partial`]. Removing a coordinate `c` subtracts
    /// `b_c b_c^T` ([`Subspace::drop_coordinate`]).
    pub(super) fn normal_matrix(&self) -> Vec<f64> {
        let k = self.components();
        let mut a = self.gram();
        for (j, p) in self.prior(0.0).iter().enumerate() {
            a[j * k + j] += p;
        }
        a
    }

    /// Subtracts coordinate `c`'s part `b_c b_c^T` from a normal matrix.
    pub(super) fn drop_coordinate(&self, a: &mut [f64], c: usize) {
        let (d, k) = (self.dims(), self.components());
        for i in 0..k {
            let bi = self.basis[i * d + c];
            for j in 0..k {
                a[i * k + j] -= bi * self.basis[j * d + c];
            }
        }
    }

    /// The most likely component coefficients (not yet in sigmas) given the coordinates at
    /// `known` with values `x` (deviations from the mean): least squares regularised by the
    /// eigenvalues (the posterior mean of probabilistic PCA),
    /// `(B_K B_K^T + s2 diag(1 / lambda)) c = B_K x` with `s2` the residual variance. `None` when
    /// the system cannot be solved, which only non-finite input causes.
    pub fn fit_partial(&self, known: &[usize], x: &[f64]) -> Option<Vec<f64>> {
        self.fit_partial_shrunk(known, x, 0.0)
    }

    /// [`Subspace::fit_partial`] under the space's covariance shrunk by `shrinkage` (0 to 1)
    /// toward a multiple of the identity: the larger it is, the less the known coordinates say
    /// of the others, and at 1 the fit is zero.
    pub fn fit_partial_shrunk(&self, known: &[usize], x: &[f64], shrinkage: f64) -> Option<Vec<f64>> {
        self.partial_solve(&self.partial_factor(known, shrinkage)?, known, x)
    }

    /// The Cholesky factor of [`Subspace::fit_partial_shrunk`]'s system, which depends on which
    /// coordinates are known and not on their values: one factor serves every frame edited alike.
    pub(super) fn partial_factor(&self, known: &[usize], shrinkage: f64) -> Option<Vec<f64>> {
        let (d, k) = (self.dims(), self.components());
        let mut a = vec![0.0; k * k];
        for &col in known {
            for i in 0..k {
                let bi = self.basis[i * d + col];
                for j in 0..=i {
                    a[i * k + j] += bi * self.basis[j * d + col];
                }
            }
        }
        for (i, p) in self.prior(shrinkage).iter().enumerate() {
            for j in 0..i {
                a[j * k + i] = a[i * k + j];
            }
            a[i * k + i] += p;
        }
        cholesky(&mut a, k).then_some(a)
    }

    /// [`Subspace::fit_partial_shrunk`] of `x` at `known` through the `factor` of
    /// [`Subspace::partial_factor`] for the same `known`.
    pub(super) fn partial_solve(&self, factor: &[f64], known: &[usize], x: &[f64]) -> Option<Vec<f64>> {
        let (d, k) = (self.dims(), self.components());
        let mut c = vec![0.0; k];
        for (&col, &v) in known.iter().zip(x) {
            for (i, c) in c.iter_mut().enumerate() {
                *c += self.basis[i * d + col] * v;
            }
        }
        solve_factored(factor, &mut c);
        c.iter().all(|v| v.is_finite()).then_some(c)
    }
}

/// How many components a count or variance setting keeps for these eigenvalues.
fn keep(c: Components, eigenvalues: &[f64]) -> usize {
    match c {
        Components::Count(n) => n.min(eigenvalues.len()),
        Components::Variance(v) => {
            let total: f64 = eigenvalues.iter().sum();
            let mut acc = 0.0;
            for (i, e) in eigenvalues.iter().enumerate() {
                acc += e;
                if total <= 0.0 || acc >= v * total * (1.0 - 1e-12) {
                    return i + 1;
                }
            }
            eigenvalues.len()
        }
    }
}

/// A truncated PCA space of a decomposition (eigenvalues, eigenvectors, clamped variance), and
/// the share of its covariance's variance that sat in negative eigenvalues and was set to zero.
pub(super) fn subspace(
    name: &str,
    regions: Vec<usize>,
    mean: Vec<f64>,
    decomposition: &(Vec<f64>, Vec<f64>, f64),
    frames: usize,
    c: Components,
) -> (Subspace, f64) {
    let d = mean.len();
    let (eigenvalues, vectors, clamped) = decomposition;
    let k = keep(c, eigenvalues);
    let total: f64 = eigenvalues.iter().sum();
    let space = Subspace {
        name: name.to_string(),
        regions,
        mean,
        basis: vectors[..k * d].to_vec(),
        sigmas: eigenvalues[..k].iter().map(|e| e.sqrt()).collect(),
        eigenvalues: eigenvalues.clone(),
        frames,
    };
    (space, if total > 0.0 { clamped / total } else { 0.0 })
}
