//! Covariance of the modelled coordinates in one pass, and symmetric eigendecomposition.
//!
//! Coordinates are the concatenated x, y, z of every region's markers, region by region. A
//! region's covariance uses the frames where all its markers are valid; the cross-covariance of
//! two regions uses the frames where both are complete. So every node's covariance (a principal
//! sub-block over its regions) comes from the same pass. Frames are grouped by which regions they
//! have complete; each group's `X^T X` is one triangular matrix product (faer) per chunk of
//! frames, accumulated in f64 from the f32 positions. Sums are taken about a provisional centre
//! (the first complete sample of each region) to keep the products well conditioned.

use faer::linalg::matmul::triangular::{matmul, BlockStructure};
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;
use std::collections::HashMap;

use crate::mocap::Take;

/// Frames per matrix product.
const CHUNK: usize = 8192;
/// Chunks computed in parallel before their sums are merged.
const BATCH: usize = 8;

/// Accumulated second moments of the modelled coordinates.
#[derive(Debug, Clone)]
pub struct Moments {
    /// Offsets of each region's coordinates (region `i` is `offsets[i]..offsets[i + 1]`).
    pub offsets: Vec<usize>,
    /// Provisional centre of every coordinate.
    pub centre: Vec<f64>,
    /// `d x d` (lower triangle filled) sums of centred products over frames where both regions
    /// of the pair are complete.
    pub products: Vec<f64>,
    /// Per region pair `(i, j)`, `regions x regions x` region `i`'s centred sums over those frames.
    pub pair_sums: Vec<Vec<f64>>,
    /// Per region pair, the number of those frames.
    pub pair_counts: Vec<usize>,
}

impl Moments {
    /// Number of coordinates.
    pub fn dims(&self) -> usize {
        *self.offsets.last().unwrap_or(&0)
    }

    fn regions(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Frames in which region `i` is complete.
    pub fn frames(&self, i: usize) -> usize {
        self.pair_counts[i * self.regions() + i]
    }

    /// Mean of region `i`'s coordinates over its complete frames.
    pub fn mean(&self, i: usize) -> Vec<f64> {
        let n = self.frames(i).max(1) as f64;
        let s = &self.pair_sums[i * self.regions() + i];
        (self.offsets[i]..self.offsets[i + 1]).zip(s).map(|(c, s)| self.centre[c] + s / n).collect()
    }

    /// Covariance (population, `/ n`) over the coordinates of `regions`, assembled from the
    /// pairwise blocks; `dims x dims` row-major with `dims` the regions' total coordinates.
    pub fn covariance(&self, regions: &[usize]) -> Vec<f64> {
        let d = self.dims();
        let r = self.regions();
        let cols: Vec<(usize, usize)> =
            regions.iter().flat_map(|&i| (self.offsets[i]..self.offsets[i + 1]).map(move |c| (i, c))).collect();
        let m = cols.len();
        let mut out = vec![0.0; m * m];
        for (a, &(ri, ci)) in cols.iter().enumerate() {
            for (b, &(rj, cj)) in cols.iter().enumerate().take(a + 1) {
                let n = self.pair_counts[ri * r + rj];
                let v = if n == 0 {
                    0.0
                } else {
                    let nf = n as f64;
                    let (hi, lo) = if ci >= cj { (ci, cj) } else { (cj, ci) };
                    let sij = self.products[hi * d + lo];
                    let si = self.pair_sums[ri * r + rj][ci - self.offsets[ri]];
                    let sj = self.pair_sums[rj * r + ri][cj - self.offsets[rj]];
                    sij / nf - (si / nf) * (sj / nf)
                };
                out[a * m + b] = v;
                out[b * m + a] = v;
            }
        }
        out
    }
}

/// One chunk's sums for one set of complete regions.
struct GroupSums {
    present: Vec<usize>,
    cols: Vec<usize>,
    /// `cols x cols` column-major, lower triangle.
    products: Mat<f64>,
    col_sums: Vec<f64>,
    frames: usize,
}

/// Accumulates the moments of `take` over the markers of each region (`regions[i]` lists take
/// marker indices), over the frames where `use_frame` is true. Chunks of frames run in parallel
/// and are merged in chunk order, so the result does not depend on the number of threads.
pub fn moments(take: &Take, regions: &[Vec<usize>], use_frame: &(dyn Fn(usize) -> bool + Sync)) -> Moments {
    let r = regions.len();
    let mut offsets = vec![0usize];
    for reg in regions {
        offsets.push(offsets.last().copied().unwrap_or(0) + 3 * reg.len());
    }
    let d = offsets[r];
    let m = take.markers();
    // Where each model coordinate lives in a frame of the take.
    let source: Vec<usize> =
        regions.iter().flat_map(|reg| reg.iter().flat_map(|&k| [k * 3, k * 3 + 1, k * 3 + 2])).collect();
    let complete = |f: usize, i: usize| regions[i].iter().all(|&k| take.valid[f * m + k]);
    // Provisional centre: the first complete sample of each region.
    let mut centre = vec![0.0; d];
    for i in 0..r {
        if let Some(f) = (0..take.frames).find(|&f| use_frame(f) && complete(f, i)) {
            for c in offsets[i]..offsets[i + 1] {
                centre[c] = take.positions[f * m * 3 + source[c]] as f64;
            }
        }
    }
    let process = |start: usize| -> Vec<GroupSums> {
        let end = (start + CHUNK).min(take.frames);
        let mut groups: HashMap<Vec<bool>, Vec<usize>> = HashMap::new();
        for f in (start..end).filter(|&f| use_frame(f)) {
            let key: Vec<bool> = (0..r).map(|i| complete(f, i)).collect();
            if key.iter().any(|c| *c) {
                groups.entry(key).or_default().push(f);
            }
        }
        let mut keys: Vec<Vec<bool>> = groups.keys().cloned().collect();
        keys.sort();
        keys.into_iter()
            .map(|key| {
                let frames = &groups[&key];
                let present: Vec<usize> = (0..r).filter(|&i| key[i]).collect();
                let cols: Vec<usize> = present.iter().flat_map(|&i| offsets[i]..offsets[i + 1]).collect();
                let mut rows = Vec::with_capacity(frames.len() * cols.len());
                for &f in frames {
                    let frame = &take.positions[f * m * 3..(f + 1) * m * 3];
                    rows.extend(cols.iter().map(|&c| frame[source[c]] as f64 - centre[c]));
                }
                let x = MatRef::from_row_major_slice(&rows, frames.len(), cols.len());
                let mut products = Mat::<f64>::zeros(cols.len(), cols.len());
                matmul(
                    products.as_mut(),
                    BlockStructure::TriangularLower,
                    Accum::Replace,
                    x.transpose(),
                    BlockStructure::Rectangular,
                    x,
                    BlockStructure::Rectangular,
                    1.0,
                    Par::Seq,
                );
                let mut col_sums = vec![0.0; cols.len()];
                for row in rows.chunks_exact(cols.len().max(1)) {
                    col_sums.iter_mut().zip(row).for_each(|(s, v)| *s += v);
                }
                GroupSums { present, cols, products, col_sums, frames: frames.len() }
            })
            .collect()
    };
    let mut products = vec![0.0; d * d];
    let mut pair_sums: Vec<Vec<f64>> = (0..r * r).map(|p| vec![0.0; offsets[p / r + 1] - offsets[p / r]]).collect();
    let mut pair_counts = vec![0usize; r * r];
    // Chunks run in parallel a batch at a time and are merged in chunk order, so the result does
    // not depend on the thread count and only a batch of partial sums is held at once.
    let starts: Vec<usize> = (0..take.frames).step_by(CHUNK).collect();
    for batch in starts.chunks(BATCH) {
        let chunks: Vec<Vec<GroupSums>> = batch.par_iter().map(|&start| process(start)).collect();
        for g in chunks.iter().flatten() {
            for (a, &ca) in g.cols.iter().enumerate() {
                for (b, &cb) in g.cols.iter().enumerate().take(a + 1) {
                    products[ca.max(cb) * d + ca.min(cb)] += g.products[(a, b)];
                }
            }
            let mut at = 0;
            for &i in &g.present {
                let len = offsets[i + 1] - offsets[i];
                for &j in &g.present {
                    pair_counts[i * r + j] += g.frames;
                    pair_sums[i * r + j].iter_mut().zip(&g.col_sums[at..at + len]).for_each(|(s, v)| *s += v);
                }
                at += len;
            }
        }
    }
    Moments { offsets, centre, products, pair_sums, pair_counts }
}

/// Eigenvalues (descending, negatives from rounding clamped to 0) and eigenvectors (one per row,
/// each with its largest-magnitude entry positive, so the same data always gives the same signs)
/// of a symmetric `d x d` row-major matrix.
pub fn eigen(cov: &[f64], d: usize) -> (Vec<f64>, Vec<f64>) {
    if d == 0 {
        return (Vec::new(), Vec::new());
    }
    let m = nalgebra::DMatrix::from_row_slice(d, d, cov);
    let e = nalgebra::SymmetricEigen::new(m);
    let mut order: Vec<usize> = (0..d).collect();
    order.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]).then(a.cmp(&b)));
    let values = order.iter().map(|&i| e.eigenvalues[i].max(0.0)).collect();
    let mut vectors = Vec::with_capacity(d * d);
    for &i in &order {
        let v = e.eigenvectors.column(i);
        let big = (0..d).max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs()).then(b.cmp(&a))).unwrap_or(0);
        let sign = if v[big] < 0.0 { -1.0 } else { 1.0 };
        vectors.extend(v.iter().map(|x| x * sign));
    }
    (values, vectors)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mocap::Units;

    #[test]
    fn moments_match_a_direct_covariance() {
        let mut rng = crate::sample::Rng::new(5);
        let mut t = Take::empty(vec!["a".into(), "b".into(), "c".into()], 100.0, Units::Millimeters, 500);
        for f in 0..500 {
            let z = rng.normal();
            for k in 0..3 {
                for a in 0..3 {
                    t.positions[(f * 3 + k) * 3 + a] = (100.0 + z * (k + a) as f64 + rng.normal()) as f32;
                }
                t.valid[f * 3 + k] = !(k == 2 && f % 7 == 0);
            }
        }
        t.normalize_gaps();
        let regions = vec![vec![0, 1], vec![2]];
        let mo = moments(&t, &regions, &|_| true);
        assert_eq!((mo.frames(0), mo.frames(1)), (500, 500 - 72));
        // Region 1 alone, directly, over its complete frames.
        let frames: Vec<usize> = (0..500).filter(|f| f % 7 != 0).collect();
        let xs: Vec<[f64; 3]> = frames.iter().map(|&f| t.position(f, 2).map(f64::from)).collect();
        let mean: Vec<f64> = (0..3).map(|a| xs.iter().map(|x| x[a]).sum::<f64>() / xs.len() as f64).collect();
        let cov = mo.covariance(&[1]);
        for a in 0..3 {
            assert!((mo.mean(1)[a] - mean[a]).abs() < 1e-9);
            for b in 0..3 {
                let direct = xs.iter().map(|x| (x[a] - mean[a]) * (x[b] - mean[b])).sum::<f64>() / xs.len() as f64;
                assert!((cov[a * 3 + b] - direct).abs() < 1e-9, "{} vs {direct}", cov[a * 3 + b]);
            }
        }
    }

    #[test]
    fn eigenvectors_have_a_fixed_sign() {
        let cov = [2.0, 1.0, 1.0, 2.0];
        let (vals, vecs) = eigen(&cov, 2);
        assert!((vals[0] - 3.0).abs() < 1e-12 && (vals[1] - 1.0).abs() < 1e-12);
        assert!(vecs[0] > 0.0 && vecs[1] > 0.0);
        let (_, again) = eigen(&cov.map(|x| x), 2);
        assert_eq!(vecs, again);
    }
}
