//! Projecting a take to weights (complete frames, partial fits, gaps interpolated in time),
//! reconstructing markers from weights, and the truncation error.

use rayon::prelude::*;
use serde::Serialize;

use super::linalg::{inverse_spd, solve_low_rank, solve_spd, LOW_RANK_FROM};
use super::{Model, Subspace, Weights};
use crate::error::{Error, Result};
use crate::mocap::Take;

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

impl Model {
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

    /// Projects a (stabilized) take to weights. Incomplete region-frames get the most likely
    /// weights given their valid markers; region-frames with none are interpolated in time.
    pub fn project(&self, take: &Take) -> Result<Projection> {
        if take.units != self.units {
            return Err(Error::Invalid(format!("the take is in {}, the model in {}", take.units, self.units)));
        }
        let solvers = Solvers::new(self, take)?;
        let n = solvers.weights;
        // Every entry is written below (a weight, or NaN where a region-frame has no valid marker);
        // zeros come from the system untouched, and each task's first writes map its own pages.
        let mut values = vec![0.0f32; take.frames * n];
        let tasks: Vec<TaskCounts> = values
            .par_chunks_mut((n * FRAMES_PER_TASK).max(1))
            .enumerate()
            .map_init(|| Scratch::new(self), |scratch, (task, chunk)| solvers.task(take, task, chunk, scratch))
            .collect();
        // Summed in task order: the same on any thread count.
        let mut squared_error = vec![(0.0f64, 0usize); self.regions.len()];
        for t in &tasks {
            add_sums(&mut squared_error, &t.squared);
        }
        let counts = tasks.iter().fold((0, 0, 0), |a, t| (a.0 + t.partial, a.1 + t.missing, a.2 + t.filled));
        if counts.1 > 0 {
            interpolate_gaps(&mut values, n, &solvers.offsets, take.frames);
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

/// Frames each projection task fits.
const FRAMES_PER_TASK: usize = 128;

/// What projecting a take needs of the model, computed once: where its markers are in the take,
/// its mean and, per region, the normal matrix, its inverse (for regions with many components,
/// where a partial frame is solved as a low-rank update of the missing coordinates instead of a
/// new factorization) and the basis' Gram matrix.
struct Solvers<'a> {
    model: &'a Model,
    /// Weights per frame.
    weights: usize,
    /// Each region's first weight, and the total at the end.
    offsets: Vec<usize>,
    /// Indices into the take of the modelled markers, in model order.
    markers: Vec<usize>,
    mean: Vec<f64>,
    normal: Vec<Vec<f64>>,
    inverse: Vec<Option<Vec<f64>>>,
    gram: Vec<Vec<f64>>,
}

/// Scratch one worker reuses for every task it runs.
struct Scratch {
    /// Deviations from the mean, frames x dims, zero at gaps.
    deviations: Vec<f64>,
    /// Per region, the deviations times its basis: frames x components.
    products: Vec<faer::Mat<f64>>,
    /// The system of a partial fit.
    system: Vec<f64>,
    /// A region-frame's coefficients.
    coefficients: Vec<f64>,
    /// The missing coordinates of a partial fit.
    columns: Vec<usize>,
}

impl Scratch {
    fn new(model: &Model) -> Scratch {
        Scratch {
            deviations: vec![0.0; FRAMES_PER_TASK * model.dims()],
            products: model.regions.iter().map(|r| faer::Mat::zeros(FRAMES_PER_TASK, r.components())).collect(),
            system: Vec::new(),
            coefficients: Vec::new(),
            columns: Vec::new(),
        }
    }
}

/// How one region-frame was fitted.
enum Fit {
    /// All its markers valid: the residual energy and the markers it counts over.
    Complete(f64, usize),
    /// Some markers valid: the residual energy over them, their number.
    Partial(f64, usize),
    /// No marker valid, or a partial system that was singular: weights left NaN.
    Missing,
}

impl<'a> Solvers<'a> {
    fn new(model: &'a Model, take: &Take) -> Result<Solvers<'a>> {
        let normal: Vec<Vec<f64>> = model.regions.iter().map(Subspace::normal_matrix).collect();
        let inverse = normal
            .iter()
            .zip(&model.regions)
            .map(|(a, r)| (r.components() > LOW_RANK_FROM).then(|| inverse_spd(a, r.components())).flatten())
            .collect();
        Ok(Solvers {
            model,
            weights: model.blendshape_names().len(),
            offsets: model.weight_offsets(),
            markers: model.marker_indices(take)?,
            mean: model.mean(),
            normal,
            inverse,
            gram: model.regions.iter().map(Subspace::gram).collect(),
        })
    }

    /// Fits the frames of one task (`chunk` holds their weights) and counts what it filled.
    fn task(&self, take: &Take, task: usize, chunk: &mut [f32], s: &mut Scratch) -> TaskCounts {
        let (model, n) = (self.model, self.weights);
        let first = task * FRAMES_PER_TASK;
        let rows = chunk.len() / n.max(1);
        self.deviations(take, first, rows, s);
        // One matrix product per region: rows x components.
        let d = model.dims();
        let xc = faer::MatRef::from_row_major_slice(&s.deviations[..rows * d], rows, d);
        for (i, (r, w)) in model.regions.iter().zip(s.products.iter_mut()).enumerate() {
            let (o, di, k) = (model.offsets[i], r.dims(), r.components());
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
        let m = take.markers();
        let mut counts = TaskCounts { partial: 0, missing: 0, filled: 0, squared: vec![(0.0, 0); model.regions.len()] };
        for (row, out) in chunk.chunks_exact_mut(n.max(1)).enumerate() {
            let f = first + row;
            let valid = &take.valid[f * m..(f + 1) * m];
            for i in 0..model.regions.len() {
                let out = &mut out[self.offsets[i]..self.offsets[i + 1]];
                let (fit, hidden) = self.fit(i, row, valid, out, s);
                match fit {
                    Fit::Complete(e, c) | Fit::Partial(e, c) => {
                        counts.squared[i].0 += e.max(0.0);
                        counts.squared[i].1 += c;
                        counts.partial += usize::from(hidden > 0);
                    }
                    Fit::Missing => {
                        counts.missing += 1;
                        out.fill(f32::NAN);
                    }
                }
                counts.filled += hidden;
            }
        }
        counts
    }

    /// Deviations from the mean of frames `first..first + rows`, zero at gaps: `x B^T` is then
    /// `B_K x_K`, what both complete and partial fits need.
    fn deviations(&self, take: &Take, first: usize, rows: usize, s: &mut Scratch) {
        let (d, m) = (self.model.dims(), take.markers());
        for (r, row) in s.deviations[..rows * d].chunks_exact_mut(d.max(1)).enumerate() {
            let f = first + r;
            let pos = &take.positions[f * m * 3..(f + 1) * m * 3];
            let valid = &take.valid[f * m..(f + 1) * m];
            for ((x, &k), mu) in row.chunks_exact_mut(3).zip(&self.markers).zip(self.mean.chunks_exact(3)) {
                if valid[k] {
                    let p = &pos[k * 3..k * 3 + 3];
                    x.iter_mut().zip(p).zip(mu).for_each(|((x, &p), mu)| *x = p as f64 - mu);
                } else {
                    x.fill(0.0);
                }
            }
        }
    }

    /// Fits region `i` of task row `row` into `out`. Complete: w = B x / sigma. Incomplete: the
    /// most likely coefficients, one small solve with the missing coordinates taken out of the
    /// normal matrix. The residual energy is |x_K - c B_K|^2 = |x_K|^2 - 2 c.(B_K x_K) +
    /// c^T B_K B_K^T c, with B_K B_K^T = B B^T less the missing coordinates' parts.
    /// Returns the fit and how many of the region's markers are hidden.
    fn fit(&self, i: usize, row: usize, valid: &[bool], out: &mut [f32], s: &mut Scratch) -> (Fit, usize) {
        let markers = &self.markers[self.model.offsets[i] / 3..self.model.offsets[i + 1] / 3];
        let hidden = markers.iter().filter(|&&k| !valid[k]).count();
        if hidden == markers.len() {
            return (Fit::Missing, hidden);
        }
        let (model, r) = (self.model, &self.model.regions[i]);
        let d = model.dims();
        let xr = &s.deviations[row * d + model.offsets[i]..row * d + model.offsets[i + 1]];
        let energy: f64 = xr.iter().map(|v| v * v).sum();
        let (g, w, k) = (&self.gram[i], &s.products[i], out.len());
        let quad = |c: &[f64]| -> f64 { (0..k).map(|p| c[p] * (0..k).map(|q| g[p * k + q] * c[q]).sum::<f64>()).sum() };
        let c = &mut s.coefficients;
        c.clear();
        c.extend((0..k).map(|j| w[(row, j)]));
        if hidden == 0 {
            for ((o, &cj), s) in out.iter_mut().zip(c.iter()).zip(&r.sigmas) {
                *o = (cj / s.max(f64::MIN_POSITIVE)) as f32;
            }
            let e = energy - 2.0 * c.iter().map(|v| v * v).sum::<f64>() + quad(c);
            return (Fit::Complete(e, markers.len()), 0);
        }
        let hidden_markers = || markers.iter().enumerate().filter(|(_, &k)| !valid[k]).map(|(mi, _)| mi);
        let solved = match &self.inverse[i] {
            Some(inv) if 9 * hidden < k => {
                s.columns.clear();
                hidden_markers().for_each(|mi| s.columns.extend(mi * 3..mi * 3 + 3));
                solve_low_rank(inv, &r.basis, r.dims(), &s.columns, c, &mut s.system)
            }
            _ => {
                s.system.clone_from(&self.normal[i]);
                for mi in hidden_markers() {
                    (mi * 3..mi * 3 + 3).for_each(|col| r.drop_coordinate(&mut s.system, col));
                }
                solve_spd(&mut s.system, c)
            }
        };
        if !solved {
            return (Fit::Missing, hidden);
        }
        let mut e = energy + quad(c);
        for ((o, &cj), (j, s)) in out.iter_mut().zip(c.iter()).zip(r.sigmas.iter().enumerate()) {
            *o = (cj / s.max(f64::MIN_POSITIVE)) as f32;
            e -= 2.0 * cj * w[(row, j)];
        }
        for mi in hidden_markers() {
            for col in mi * 3..mi * 3 + 3 {
                let v: f64 = (0..k).map(|j| c[j] * r.basis[j * r.dims() + col]).sum();
                e -= v * v;
            }
        }
        (Fit::Partial(e, markers.len() - hidden), hidden)
    }
}

/// Region-frames with no valid marker (NaN in `values`, frames x `n`): linear in time between
/// the nearest fitted frames (held at the ends; zero when the region is never seen), one run of
/// NaN at a time. `offsets` are each region's first weight.
fn interpolate_gaps(values: &mut [f32], n: usize, offsets: &[usize], frames: usize) {
    for w in offsets.windows(2) {
        let cols = w[0]..w[1];
        let nan = |values: &[f32], f: usize| values[f * n + cols.start].is_nan();
        let mut f = 0;
        let mut last: Option<usize> = None;
        while f < frames {
            if !nan(values, f) {
                last = Some(f);
                f += 1;
                continue;
            }
            let end = (f..frames).find(|&g| !nan(values, g));
            for g in f..end.unwrap_or(frames) {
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
            f = end.unwrap_or(frames);
        }
    }
}
