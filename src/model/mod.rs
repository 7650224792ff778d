//! The orthogonal blendshape model (Li and Deng 2007): region PCA of the stabilized marker motion,
//! a hierarchy of PCA spaces above the regions for weight propagation, and weight curves.
//!
//! Model coordinates are the x, y, z of every modelled marker, region by region, in the take's
//! units, in the stabilized (head) frame. Region `i` keeps `k_i` eigenvectors `b_ij` with
//! standard deviations `sigma_ij`; blendshape `<region>_<j>` is the displacement
//! `sigma_ij * b_ij`, so a frame is
//!
//! ```text
//! markers = mean + sum_i sum_j w_ij * sigma_ij * b_ij
//! ```
//!
//! with weights `w` in standard deviations of the capture (1.0 = one sigma). Regions share no
//! markers and each region's eigenvectors are orthonormal, so all blendshapes are orthogonal.

mod analyze;
mod check;
mod curves;
mod pca;
mod propagate;
pub mod smooth;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use analyze::{analyze, Analysis, SpaceReport, StabilizationReport};
pub(crate) use curves::worst_ratio;
pub use curves::{CatmullRom, CubicSpline};
pub use propagate::{held_out_check, holdout_split, propagation_check, Estimator, PropagationCheck, RegionCheck};

use crate::error::{Error, Result};
use crate::layout::{Components, Layout};
use crate::mocap::stabilize::HeadMotion;
use crate::mocap::{Take, Units};

/// A truncated PCA space: of one region (a leaf) or of a node of the hierarchy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Subspace {
    /// Region or node name.
    pub name: String,
    /// The leaf regions it covers (indices into [`Model::regions`]), in model order.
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
    fn gram(&self) -> Vec<f64> {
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

    /// The regulariser `s2 / lambda_j` of each component in a partial fit.
    fn prior(&self) -> Vec<f64> {
        let s2 = self.residual_variance();
        self.sigmas.iter().map(|s| s2 / (s * s).max(s2 * 1e-12).max(f64::MIN_POSITIVE)).collect()
    }

    /// The normal matrix of a fit to all coordinates, `B B^T + s2 diag(1 / lambda)` (`k x k`,
    /// row-major): see [`Subspace::fit_partial`]. Removing a coordinate `c` subtracts
    /// `b_c b_c^T` ([`Subspace::drop_coordinate`]).
    fn normal_matrix(&self) -> Vec<f64> {
        let k = self.components();
        let mut a = self.gram();
        for (j, p) in self.prior().iter().enumerate() {
            a[j * k + j] += p;
        }
        a
    }

    /// Subtracts coordinate `c`'s part `b_c b_c^T` from a normal matrix.
    fn drop_coordinate(&self, a: &mut [f64], c: usize) {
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
        let (d, k) = (self.dims(), self.components());
        let mut a = vec![0.0; k * k];
        let mut c = vec![0.0; k];
        for (&col, &v) in known.iter().zip(x) {
            for i in 0..k {
                let bi = self.basis[i * d + col];
                c[i] += bi * v;
                for j in 0..=i {
                    a[i * k + j] += bi * self.basis[j * d + col];
                }
            }
        }
        for (i, p) in self.prior().iter().enumerate() {
            for j in 0..i {
                a[j * k + i] = a[i * k + j];
            }
            a[i * k + i] += p;
        }
        solve_spd(&mut a, &mut c).then_some(c)
    }
}

/// Components above which [`Model::project`] solves partial frames as low-rank updates.
const LOW_RANK_FROM: usize = 12;

/// The inverse of a symmetric positive definite `n x n` matrix, or `None` when it is not.
fn inverse_spd(a: &[f64], n: usize) -> Option<Vec<f64>> {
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
fn solve_low_rank(inv: &[f64], basis: &[f64], d: usize, cols: &[usize], y: &mut [f64], work: &mut Vec<f64>) -> bool {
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
fn solve_spd(a: &mut [f64], b: &mut [f64]) -> bool {
    cholesky(a, b.len()) && {
        solve_factored(a, b);
        b.iter().all(|v| v.is_finite())
    }
}

/// Overwrites the lower triangle of `a` (`n x n` row-major) with its Cholesky factor: false when
/// `a` is not positive definite.
fn cholesky(a: &mut [f64], n: usize) -> bool {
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
fn solve_factored(a: &[f64], b: &mut [f64]) {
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

/// A child in the hierarchy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Child {
    /// A leaf region (index into [`Model::regions`]).
    Region(usize),
    /// A node (index into [`Model::nodes`]).
    Node(usize),
}

/// An internal node of the hierarchy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    /// Its PCA space.
    pub space: Subspace,
    /// Its children.
    pub children: Vec<Child>,
}

/// The stabilization reference the model was built in: head markers and their reference shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stabilization {
    /// Labels of the stabilization markers.
    pub labels: Vec<String>,
    /// Their reference positions, `markers x 3`, in the model's units.
    pub reference: Vec<f32>,
}

impl From<&HeadMotion> for Stabilization {
    fn from(m: &HeadMotion) -> Self {
        Stabilization { labels: m.labels.clone(), reference: m.reference.clone() }
    }
}

/// The whole model: what a glTF asset carries so that it can be turned back into mocap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// The layout it was built from.
    pub layout: Layout,
    /// Modelled marker labels in model order (region by region).
    pub markers: Vec<String>,
    /// Start of each region's coordinates in model coordinates (`regions + 1` entries).
    pub offsets: Vec<usize>,
    /// Leaf regions, in layout order.
    pub regions: Vec<Subspace>,
    /// Hierarchy nodes, children before parents.
    pub nodes: Vec<Node>,
    /// Frame rate of the capture (Hz).
    pub rate: f64,
    /// Units of the capture and of every mean and basis.
    pub units: Units,
    /// The head-motion reference, when the take was stabilized.
    pub stabilization: Option<Stabilization>,
}

/// Per-frame blendshape weights, `frames x blendshapes`, in sigmas.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// Blendshape names, `<region>_<k>`.
    pub names: Vec<String>,
    /// Number of frames.
    pub frames: usize,
    /// `frames x names.len()` weights.
    pub values: Vec<f32>,
}

impl Weights {
    /// The weights of frame `f`.
    pub fn frame(&self, f: usize) -> &[f32] {
        let n = self.names.len();
        &self.values[f * n..(f + 1) * n]
    }
}

/// The weights of a take and what projecting it had to fill in.
#[derive(Debug, Clone)]
pub struct Projection {
    /// The weights.
    pub weights: Weights,
    /// Marker samples that were gaps in the take and that reconstruction fills.
    pub filled_samples: usize,
    /// Region-frames fitted to some of their markers only.
    pub partial_fits: usize,
    /// Region-frames with no valid marker, whose weights were interpolated in time.
    pub interpolated: usize,
    /// Per region, the summed squared 3D distance between the model's reconstruction and the
    /// take over its valid marker samples, and their number, measured while projecting.
    pub squared_error: Vec<(f64, usize)>,
}

impl Projection {
    /// Per region, the RMSE (3D distance) of the model's reconstruction against the take's
    /// valid samples: [`TruncationError::regions`] without reconstructing the take again.
    pub fn region_rmse(&self) -> Vec<f64> {
        self.squared_error.iter().map(|&(s, c)| if c > 0 { (s / c as f64).sqrt() } else { 0.0 }).collect()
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
fn subspace(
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

/// A model fitted on all frames of a take and one fitted on its first frames only, from one pass.
#[derive(Debug, Clone)]
pub struct Holdout {
    /// The model of all frames.
    pub all: Model,
    /// The model of the frames before the split.
    pub first: Model,
    /// Per node of `all`, the share of its covariance's variance that sat in negative
    /// eigenvalues and was set to zero. A node's covariance is assembled from pairwise-complete
    /// blocks (each pair of regions over the frames where both are complete), which need not be
    /// positive semi-definite when regions miss markers in different frames; clamping is the
    /// nearest positive semi-definite matrix, and this says how far that was.
    pub clamped: Vec<f64>,
}

impl Model {
    /// Fits the model to a stabilized take over the frames `train` (all frames when `None`).
    pub fn fit(take: &Take, layout: &Layout, train: Option<std::ops::Range<usize>>) -> Result<Model> {
        let resolved = layout.resolve(take)?;
        let range = train.unwrap_or(0..take.frames);
        let range = range.start.min(take.frames)..range.end.min(take.frames);
        let moments = pca::moments(take, &resolved.regions, &[range]);
        Ok(Model::from_moments(&moments[0], take, layout)?.0)
    }

    /// Fits the model on all frames and, from the same pass, on the first `split` frames only
    /// (for checks on the frames after it).
    pub fn fit_with_holdout(take: &Take, layout: &Layout, split: usize) -> Result<Holdout> {
        let resolved = layout.resolve(take)?;
        let split = split.min(take.frames);
        let parts = pca::moments(take, &resolved.regions, &[0..split, split..take.frames]);
        let mut all = parts[0].clone();
        all.add(&parts[1]);
        let (first, all) =
            rayon::join(|| Model::from_moments(&parts[0], take, layout), || Model::from_moments(&all, take, layout));
        let ((all, clamped), (first, _)) = (all?, first?);
        Ok(Holdout { all, first, clamped })
    }

    /// The model of these moments, and per node the share of variance clamped (see [`Holdout`]).
    fn from_moments(moments: &pca::Moments, take: &Take, layout: &Layout) -> Result<(Model, Vec<f64>)> {
        for (i, r) in layout.regions.iter().enumerate() {
            let n = moments.frames(i);
            if n < 2 {
                return Err(Error::Invalid(format!(
                    "region '{}' has {n} frames with all its markers; PCA needs at least 2",
                    r.name
                )));
            }
        }
        // The hierarchy first: each node's children and the leaves under it, in model order.
        let mut structure: Vec<(Vec<Child>, Vec<usize>)> = Vec::new();
        for n in &layout.nodes {
            let mut children = Vec::new();
            let mut leaves = Vec::new();
            for c in &n.children {
                if let Some(i) = layout.regions.iter().position(|r| &r.name == c) {
                    children.push(Child::Region(i));
                    leaves.push(i);
                } else if let Some(j) = layout.nodes.iter().take(structure.len()).position(|m| &m.name == c) {
                    children.push(Child::Node(j));
                    leaves.extend(structure[j].1.iter().copied());
                }
            }
            leaves.sort_unstable();
            structure.push((children, leaves));
        }
        // Then the eigendecomposition of every distinct set of regions, each on one core, in
        // parallel: a node over the same regions as a region or another node (a chain of
        // single-child nodes) has the same covariance, so it shares that decomposition.
        let mut sets: Vec<Vec<usize>> = (0..layout.regions.len()).map(|i| vec![i]).collect();
        let mut index: std::collections::HashMap<Vec<usize>, usize> =
            sets.iter().cloned().enumerate().map(|(k, s)| (s, k)).collect();
        let node_set: Vec<usize> = structure
            .iter()
            .map(|(_, leaves)| {
                *index.entry(leaves.clone()).or_insert_with(|| {
                    sets.push(leaves.clone());
                    sets.len() - 1
                })
            })
            .collect();
        let decompositions: Vec<(Vec<f64>, Vec<f64>, f64)> = sets
            .par_iter()
            .map(|set| {
                let d = set.iter().map(|&i| moments.mean(i).len()).sum();
                pca::eigen(&moments.covariance(set), d)
            })
            .collect();
        let spaces: Vec<(Subspace, f64)> = (0..layout.regions.len() + layout.nodes.len())
            .map(|s| match s.checked_sub(layout.regions.len()) {
                None => {
                    let r = &layout.regions[s];
                    subspace(&r.name, vec![s], moments.mean(s), &decompositions[s], moments.frames(s), r.components)
                }
                Some(j) => {
                    let (n, leaves) = (&layout.nodes[j], &structure[j].1);
                    let mean: Vec<f64> = leaves.iter().flat_map(|&i| moments.mean(i)).collect();
                    let frames = leaves.iter().map(|&i| moments.frames(i)).min().unwrap_or(0);
                    subspace(&n.name, leaves.clone(), mean, &decompositions[node_set[j]], frames, n.components)
                }
            })
            .collect();
        let mut spaces = spaces.into_iter();
        let regions: Vec<Subspace> = spaces.by_ref().take(layout.regions.len()).map(|(s, _)| s).collect();
        let (nodes, clamped): (Vec<Node>, Vec<f64>) =
            spaces.zip(structure).map(|((space, share), (children, _))| (Node { space, children }, share)).unzip();
        let model = Model {
            layout: layout.clone(),
            markers: layout.modelled_markers().iter().map(|s| s.to_string()).collect(),
            offsets: moments.offsets.clone(),
            regions,
            nodes,
            rate: take.rate,
            units: take.units,
            stabilization: None,
        };
        Ok((model, clamped))
    }

    /// Number of model coordinates.
    pub fn dims(&self) -> usize {
        *self.offsets.last().unwrap_or(&0)
    }

    /// Blendshape names, `<region>_<k>` with k from 1, region by region.
    pub fn blendshape_names(&self) -> Vec<String> {
        self.regions.iter().flat_map(|r| (1..=r.components()).map(move |k| format!("{}_{k}", r.name))).collect()
    }

    /// Start of each region's weights in a frame's weight vector (`regions + 1` entries).
    pub fn weight_offsets(&self) -> Vec<usize> {
        let mut o = vec![0];
        for r in &self.regions {
            o.push(o.last().copied().unwrap_or(0) + r.components());
        }
        o
    }

    /// The full mean shape in model coordinates.
    pub fn mean(&self) -> Vec<f64> {
        self.regions.iter().flat_map(|r| r.mean.iter().copied()).collect()
    }

    /// Blendshape displacements, `blendshapes x dims` row-major: `sigma_ij * b_ij` embedded in
    /// model coordinates.
    pub fn blendshapes(&self) -> Vec<f64> {
        let d = self.dims();
        let mut out = Vec::new();
        for (i, r) in self.regions.iter().enumerate() {
            for j in 0..r.components() {
                let mut row = vec![0.0; d];
                for (c, v) in r.vector(j).iter().enumerate() {
                    row[self.offsets[i] + c] = v * r.sigmas[j];
                }
                out.extend(row);
            }
        }
        out
    }

    /// Largest `|B^T B - I|` over the unit eigenvectors of all regions together.
    pub fn orthogonality_error(&self) -> f64 {
        let d = self.dims();
        let mut unit: Vec<Vec<f64>> = Vec::new();
        for (i, r) in self.regions.iter().enumerate() {
            for j in 0..r.components() {
                let mut row = vec![0.0; d];
                row[self.offsets[i]..self.offsets[i + 1]].copy_from_slice(r.vector(j));
                unit.push(row);
            }
        }
        let mut worst = 0.0f64;
        for a in 0..unit.len() {
            for b in 0..=a {
                let dot: f64 = unit[a].iter().zip(&unit[b]).map(|(x, y)| x * y).sum();
                worst = worst.max((dot - if a == b { 1.0 } else { 0.0 }).abs());
            }
        }
        worst
    }

    /// Marker coordinates (model order) of one frame's weights.
    pub fn shape(&self, weights: &[f64]) -> Vec<f64> {
        let mut x = Vec::with_capacity(self.dims());
        self.shape_into(weights, &mut x);
        x
    }

    /// [`Model::shape`] into a buffer (cleared first), for loops over frames.
    pub fn shape_into(&self, weights: &[f64], x: &mut Vec<f64>) {
        x.clear();
        let mut at = 0;
        for r in &self.regions {
            let (d, start) = (r.dims(), x.len());
            x.extend_from_slice(&r.mean);
            for (j, s) in r.sigmas.iter().enumerate() {
                let s = weights[at + j] * s;
                for (xc, b) in x[start..start + d].iter_mut().zip(r.vector(j)) {
                    *xc += s * b;
                }
            }
            at += r.components();
        }
    }

    /// Weights of one region from its coordinates (deviations from nothing: raw positions),
    /// `known` marking which coordinates are valid. `None` when none is.
    fn region_weights(&self, i: usize, x: &[f64], known: &[bool]) -> Option<Vec<f64>> {
        let r = &self.regions[i];
        let d = r.dims();
        if known.iter().all(|k| *k) {
            return Some(
                (0..r.components())
                    .map(|j| {
                        let b = r.vector(j);
                        (0..d).map(|c| b[c] * (x[c] - r.mean[c])).sum::<f64>() / r.sigmas[j].max(f64::MIN_POSITIVE)
                    })
                    .collect(),
            );
        }
        let idx: Vec<usize> = (0..d).filter(|&c| known[c]).collect();
        if idx.is_empty() {
            return None;
        }
        let dev: Vec<f64> = idx.iter().map(|&c| x[c] - r.mean[c]).collect();
        let c = r.fit_partial(&idx, &dev)?;
        Some(c.iter().zip(&r.sigmas).map(|(c, s)| c / s.max(f64::MIN_POSITIVE)).collect())
    }

    /// Weights of a frame's complete model coordinates.
    pub fn weights_of_shape(&self, x: &[f64]) -> Vec<f64> {
        let mut w = Vec::new();
        for i in 0..self.regions.len() {
            let s = &x[self.offsets[i]..self.offsets[i + 1]];
            w.extend(self.region_weights(i, s, &vec![true; s.len()]).unwrap_or_default());
        }
        w
    }

    /// Indices into `take` of the modelled markers, in model order.
    pub fn marker_indices(&self, take: &Take) -> Result<Vec<usize>> {
        self.markers.iter().map(|m| take.marker(m)).collect()
    }

    /// Projects a (stabilized) take to weights. Incomplete region-frames get the most likely
    /// weights given their valid markers; region-frames with none are interpolated in time.
    pub fn project(&self, take: &Take) -> Result<Projection> {
        if take.units != self.units {
            return Err(Error::Invalid(format!("the take is in {}, the model in {}", take.units, self.units)));
        }
        let idx = self.marker_indices(take)?;
        let n = self.blendshape_names().len();
        let wo = self.weight_offsets();
        let m = take.markers();
        // Every entry is written below (a weight, or NaN where a region-frame has no valid marker);
        // zeros come from the system untouched, and each task's first writes map its own pages.
        let mut values = vec![0.0f32; take.frames * n];
        const FRAMES_PER_TASK: usize = 128;
        let d = self.dims();
        let mean = self.mean();
        let normal: Vec<Vec<f64>> = self.regions.iter().map(Subspace::normal_matrix).collect();
        // Inverse normal matrices for regions with many components, where a partial frame is
        // solved as a low-rank update (the missing coordinates) instead of a new factorization.
        let inverse: Vec<Option<Vec<f64>>> = normal
            .iter()
            .zip(&self.regions)
            .map(|(a, r)| (r.components() > LOW_RANK_FROM).then(|| inverse_spd(a, r.components())).flatten())
            .collect();
        let gram: Vec<Vec<f64>> = self.regions.iter().map(Subspace::gram).collect();
        // Scratch reused by every task a worker runs: deviations, products and solver space.
        let scratch = || {
            let products: Vec<faer::Mat<f64>> =
                self.regions.iter().map(|r| faer::Mat::zeros(FRAMES_PER_TASK, r.components())).collect();
            (vec![0.0f64; FRAMES_PER_TASK * d], products, Vec::new(), Vec::new(), Vec::new())
        };
        let tasks: Vec<TaskCounts> = values
            .par_chunks_mut((n * FRAMES_PER_TASK).max(1))
            .enumerate()
            .map_init(scratch, |(deviations, products, a, c, cols), (task, chunk)| {
                let first = task * FRAMES_PER_TASK;
                let rows = chunk.len() / n.max(1);
                // Deviations from the mean, rows x dims, zero at gaps: `x B^T` is then `B_K x_K`,
                // what both complete and partial fits need.
                let deviations = &mut deviations[..rows * d];
                for (r, row) in deviations.chunks_exact_mut(d.max(1)).enumerate() {
                    let f = first + r;
                    let pos = &take.positions[f * m * 3..(f + 1) * m * 3];
                    let valid = &take.valid[f * m..(f + 1) * m];
                    for ((x, &k), mu) in row.chunks_exact_mut(3).zip(&idx).zip(mean.chunks_exact(3)) {
                        if valid[k] {
                            let p = &pos[k * 3..k * 3 + 3];
                            x.iter_mut().zip(p).zip(mu).for_each(|((x, &p), mu)| *x = p as f64 - mu);
                        } else {
                            x.fill(0.0);
                        }
                    }
                }
                let deviations = &*deviations;
                let xc = faer::MatRef::from_row_major_slice(deviations, rows, d);
                // One matrix product per region: rows x components.
                for (i, (r, w)) in self.regions.iter().zip(products.iter_mut()).enumerate() {
                    let (o, di, k) = (self.offsets[i], r.dims(), r.components());
                    let basis = faer::MatRef::from_row_major_slice(&r.basis, k, di);
                    faer::linalg::matmul::matmul(
                        w.as_mut().subrows_mut(0, rows),
                        faer::Accum::Replace,
                        xc.subcols(o, di),
                        basis.transpose(),
                        1.0,
                        faer::Par::Seq,
                    );
                }
                // Complete region-frames: w = B x / sigma. Incomplete ones: the most likely
                // coefficients, one small solve each with the missing coordinates taken out of
                // the normal matrix; none valid: NaN, interpolated below.
                let (mut partial, mut missing, mut filled) = (0, 0, 0);
                let mut squared = vec![(0.0f64, 0usize); self.regions.len()];
                for (row, out) in chunk.chunks_exact_mut(n.max(1)).enumerate() {
                    let f = first + row;
                    let valid = &take.valid[f * m..(f + 1) * m];
                    for (i, r) in self.regions.iter().enumerate() {
                        let markers = &idx[self.offsets[i] / 3..self.offsets[i + 1] / 3];
                        let hidden = markers.iter().filter(|&&k| !valid[k]).count();
                        let out = &mut out[wo[i]..wo[i + 1]];
                        let w = &products[i];
                        if hidden == markers.len() {
                            filled += hidden;
                            missing += 1;
                            out.fill(f32::NAN);
                            continue;
                        }
                        // The residual energy |x_K - c B_K|^2 = |x_K|^2 - 2 c.(B_K x_K) + c^T B_K B_K^T c,
                        // with B_K B_K^T = B B^T less the missing coordinates' parts.
                        let xr = &deviations[row * d + self.offsets[i]..row * d + self.offsets[i + 1]];
                        let energy: f64 = xr.iter().map(|v| v * v).sum();
                        let g = &gram[i];
                        let k = out.len();
                        let quad = |c: &[f64]| -> f64 {
                            (0..k).map(|p| c[p] * (0..k).map(|q| g[p * k + q] * c[q]).sum::<f64>()).sum()
                        };
                        if hidden == 0 {
                            c.clear();
                            c.extend((0..k).map(|j| w[(row, j)]));
                            for ((o, &cj), s) in out.iter_mut().zip(c.iter()).zip(&r.sigmas) {
                                *o = (cj / s.max(f64::MIN_POSITIVE)) as f32;
                            }
                            let e = energy - 2.0 * c.iter().map(|v| v * v).sum::<f64>() + quad(c);
                            squared[i].0 += e.max(0.0);
                            squared[i].1 += markers.len();
                            continue;
                        }
                        filled += hidden;
                        let solved = {
                            c.clear();
                            c.extend((0..k).map(|j| w[(row, j)]));
                            match &inverse[i] {
                                Some(inv) if 9 * hidden < k => {
                                    cols.clear();
                                    for (mi, _) in markers.iter().enumerate().filter(|(_, &k)| !valid[k]) {
                                        cols.extend(mi * 3..mi * 3 + 3);
                                    }
                                    solve_low_rank(inv, &r.basis, r.dims(), cols, c, a)
                                }
                                _ => {
                                    a.clone_from(&normal[i]);
                                    for (mi, _) in markers.iter().enumerate().filter(|(_, &k)| !valid[k]) {
                                        (mi * 3..mi * 3 + 3).for_each(|col| r.drop_coordinate(a, col));
                                    }
                                    solve_spd(a, c)
                                }
                            }
                        };
                        if solved {
                            partial += 1;
                            let mut e = energy + quad(c);
                            for ((o, &cj), (j, s)) in out.iter_mut().zip(c.iter()).zip(r.sigmas.iter().enumerate()) {
                                *o = (cj / s.max(f64::MIN_POSITIVE)) as f32;
                                e -= 2.0 * cj * w[(row, j)];
                            }
                            for (mi, _) in markers.iter().enumerate().filter(|(_, &k)| !valid[k]) {
                                for col in mi * 3..mi * 3 + 3 {
                                    let v: f64 = (0..k).map(|j| c[j] * r.basis[j * r.dims() + col]).sum();
                                    e -= v * v;
                                }
                            }
                            squared[i].0 += e.max(0.0);
                            squared[i].1 += markers.len() - hidden;
                        } else {
                            missing += 1;
                            out.fill(f32::NAN);
                        }
                    }
                }
                TaskCounts { partial, missing, filled, squared }
            })
            .collect();
        // Summed in task order: the same on any thread count.
        let mut squared_error = vec![(0.0f64, 0usize); self.regions.len()];
        for t in &tasks {
            add_sums(&mut squared_error, &t.squared);
        }
        let counts = tasks.iter().fold((0, 0, 0), |a, t| (a.0 + t.partial, a.1 + t.missing, a.2 + t.filled));
        // Region-frames with no valid marker: linear in time between the nearest fitted frames
        // (held at the ends; zero when the region is never seen), one run of NaN at a time.
        for i in (0..self.regions.len()).filter(|_| counts.1 > 0) {
            let cols = wo[i]..wo[i + 1];
            let nan = |values: &[f32], f: usize| values[f * n + cols.start].is_nan();
            let mut f = 0;
            let mut last: Option<usize> = None;
            while f < take.frames {
                if !nan(&values, f) {
                    last = Some(f);
                    f += 1;
                    continue;
                }
                let end = (f..take.frames).find(|&g| !nan(&values, g));
                for g in f..end.unwrap_or(take.frames) {
                    for j in cols.clone() {
                        values[g * n + j] = match (last, end) {
                            (Some(a), Some(b)) => {
                                let s = (g - a) as f32 / (b - a) as f32;
                                values[a * n + j] + s * (values[b * n + j] - values[a * n + j])
                            }
                            (Some(a), None) => values[a * n + j],
                            (None, Some(b)) => values[b * n + j],
                            (None, None) => 0.0,
                        };
                    }
                }
                f = end.unwrap_or(take.frames);
            }
        }
        Ok(Projection {
            weights: Weights { names: self.blendshape_names(), frames: take.frames, values },
            filled_samples: counts.2,
            partial_fits: counts.0,
            interpolated: counts.1,
            squared_error,
        })
    }

    /// The take of the modelled markers that `weights` describe (every sample valid).
    pub fn reconstruct(&self, weights: &Weights) -> Result<Take> {
        let n = self.blendshape_names().len();
        if weights.names.len() != n || weights.values.len() != weights.frames * n {
            return Err(Error::Invalid(format!("weights have {} blendshapes, the model {n}", weights.names.len())));
        }
        let d = self.dims();
        let mut take = Take::empty(self.markers.clone(), self.rate, self.units, weights.frames);
        take.positions.par_chunks_mut(d.max(1)).enumerate().for_each(|(f, out)| {
            let w: Vec<f64> = weights.frame(f).iter().map(|&v| v as f64).collect();
            for (o, v) in out.iter_mut().zip(self.shape(&w)) {
                *o = v as f32;
            }
        });
        take.valid.fill(true);
        Ok(take)
    }
}

/// Reconstruction error of a model on a take: RMSE (3D distance) per region and per marker, over
/// the valid samples.
#[derive(Debug, Clone, Serialize)]
pub struct TruncationError {
    /// Per region, RMSE in the take's units.
    pub regions: Vec<f64>,
    /// Per modelled marker (model order), RMSE.
    pub markers: Vec<f64>,
    /// Per region, what the dropped eigenvalues predict for the complete training frames:
    /// `sqrt(sum of dropped eigenvalues / markers)`.
    pub predicted: Vec<f64>,
}

impl Model {
    /// RMSE of the model's reconstruction of `take` from `weights` against its valid samples
    /// (reconstructed in f64).
    pub fn truncation_error(&self, take: &Take, weights: &Weights) -> Result<TruncationError> {
        let idx = self.marker_indices(take)?;
        let n = self.blendshape_names().len();
        if weights.frames != take.frames || weights.values.len() != take.frames * n {
            return Err(Error::Invalid(format!(
                "{} frames of {} weights for a take of {} frames and a model of {n} blendshapes",
                weights.frames,
                weights.names.len(),
                take.frames
            )));
        }
        // Fixed chunks of frames in parallel, summed in chunk order: the same on any thread count.
        const CHUNK: usize = 4096;
        let chunks: Vec<Vec<(f64, usize)>> = (0..take.frames.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut squared = vec![(0.0f64, 0usize); idx.len()];
                let (mut w, mut x) = (vec![0.0f64; n], Vec::with_capacity(self.dims()));
                for f in c * CHUNK..((c + 1) * CHUNK).min(take.frames) {
                    w.iter_mut().zip(weights.frame(f)).for_each(|(a, &b)| *a = b as f64);
                    self.shape_into(&w, &mut x);
                    for ((j, &k), (s, cnt)) in idx.iter().enumerate().zip(squared.iter_mut()) {
                        if take.is_valid(f, k) {
                            let a = take.position(f, k);
                            *s += (0..3).map(|c| (a[c] as f64 - x[j * 3 + c]).powi(2)).sum::<f64>();
                            *cnt += 1;
                        }
                    }
                }
                squared
            })
            .collect();
        let mut squared = vec![(0.0f64, 0usize); idx.len()];
        for chunk in &chunks {
            add_sums(&mut squared, chunk);
        }
        Ok(TruncationError::from_sums(self, &squared))
    }
}

/// What one projection task fitted, and its residuals per marker.
struct TaskCounts {
    partial: usize,
    missing: usize,
    filled: usize,
    squared: Vec<(f64, usize)>,
}

/// Adds per-marker sums of squares and counts.
fn add_sums(to: &mut [(f64, usize)], from: &[(f64, usize)]) {
    for (a, b) in to.iter_mut().zip(from) {
        a.0 += b.0;
        a.1 += b.1;
    }
}

impl TruncationError {
    /// From per-marker sums of squared distances and their counts.
    fn from_sums(model: &Model, squared: &[(f64, usize)]) -> TruncationError {
        let rmse = |s: f64, c: usize| if c > 0 { (s / c as f64).sqrt() } else { 0.0 };
        let markers = squared.iter().map(|&(s, c)| rmse(s, c)).collect();
        let regions = (0..model.regions.len())
            .map(|i| {
                let (s, c) = squared[model.offsets[i] / 3..model.offsets[i + 1] / 3]
                    .iter()
                    .fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
                rmse(s, c)
            })
            .collect();
        let predicted = model
            .regions
            .iter()
            .map(|r| (r.eigenvalues[r.components()..].iter().sum::<f64>() / (r.dims() / 3) as f64).sqrt())
            .collect();
        TruncationError { regions, markers, predicted }
    }
}
