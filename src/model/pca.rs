//! Covariance of the modelled coordinates in one pass, and symmetric eigendecomposition.
//!
//! Coordinates are the concatenated x, y, z of every region's markers, region by region. A
//! region's covariance uses the frames where all its markers are valid; the cross-covariance of
//! two regions uses the frames where both are complete. So every node's covariance (a principal
//! sub-block over its regions) comes from the same pass. Per chunk of frames, `X` holds the
//! centred coordinates with the columns of incomplete regions zeroed and `M` says which regions
//! are complete (0 or 1); then `X^T X` has every pair's products over the frames where both are
//! complete, `X^T M` every region's sums over the frames where another is complete, and
//! `M^T M` their counts: one triangular matrix product (faer) per block of a few hundred frames,
//! small enough to stay in the core's cache, whatever the gaps.
//! Sums are taken in f64 about a provisional centre (the first complete sample of each region)
//! to keep the products well conditioned.

use faer::linalg::matmul::triangular::{matmul, BlockStructure};
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;
use std::ops::Range;

use crate::mocap::Take;

/// Frames per parallel task; the tasks' sums are merged in task order.
const CHUNK: usize = 8192;
/// Frames filled and multiplied at once within a chunk (a few hundred kB of coordinates).
const BLOCK: usize = 256;
/// Chunks computed in parallel before their sums are merged.
const BATCH: usize = 8;

/// Accumulated second moments of the modelled coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Moments {
    /// Offsets of each region's coordinates (region `i` is `offsets[i]..offsets[i + 1]`).
    pub offsets: Vec<usize>,
    /// Provisional centre of every coordinate.
    pub centre: Vec<f64>,
    /// `d x d` (lower triangle filled) sums of centred products over frames where both regions
    /// of the pair are complete.
    pub products: Vec<f64>,
    /// `d x regions`: coordinate `c`'s centred sum over the frames where its region and region
    /// `j` are both complete, at `c * regions + j`.
    pub sums: Vec<f64>,
    /// `regions x regions`: the number of frames where both regions are complete.
    pub counts: Vec<usize>,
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
        self.counts[i * self.regions() + i]
    }

    /// Mean of region `i`'s coordinates over its complete frames.
    pub fn mean(&self, i: usize) -> Vec<f64> {
        let (n, r) = (self.frames(i).max(1) as f64, self.regions());
        (self.offsets[i]..self.offsets[i + 1]).map(|c| self.centre[c] + self.sums[c * r + i] / n).collect()
    }

    /// Adds the moments of other frames taken about the same centre.
    pub fn add(&mut self, other: &Moments) {
        debug_assert!(self.offsets == other.offsets && self.centre == other.centre);
        self.products.iter_mut().zip(&other.products).for_each(|(a, b)| *a += b);
        self.sums.iter_mut().zip(&other.sums).for_each(|(a, b)| *a += b);
        self.counts.iter_mut().zip(&other.counts).for_each(|(a, b)| *a += b);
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
                let n = self.counts[ri * r + rj];
                let v = if n == 0 {
                    0.0
                } else {
                    let nf = n as f64;
                    let (hi, lo) = if ci >= cj { (ci, cj) } else { (cj, ci) };
                    let sij = self.products[hi * d + lo];
                    let (si, sj) = (self.sums[ci * r + rj], self.sums[cj * r + ri]);
                    sij / nf - (si / nf) * (sj / nf)
                };
                out[a * m + b] = v;
                out[b * m + a] = v;
            }
        }
        out
    }
}

/// One chunk's sums.
struct ChunkSums {
    /// `d x d` column-major, lower triangle.
    products: Mat<f64>,
    /// `d x regions` row-major.
    sums: Vec<f64>,
    counts: Vec<usize>,
}

/// Accumulates the moments of `take` over the markers of each region (`regions[i]` lists take
/// marker indices), separately over each of the frame ranges `ranges`, all about the same
/// centre (so they can be added). Chunks of frames run in parallel and are merged in chunk
/// order, so the result does not depend on the number of threads.
pub fn moments(take: &Take, regions: &[Vec<usize>], ranges: &[Range<usize>]) -> Vec<Moments> {
    moments_about(take, regions, ranges, None)
}

/// The moments of the frames of `take` before `split` and of all of them, in one pass, about
/// `centre` when given ([`moments_about`]): a model fitted on the first part is tested on the
/// rest.
pub fn split_moments(take: &Take, regions: &[Vec<usize>], split: usize, centre: Option<&[f64]>) -> (Moments, Moments) {
    let split = split.min(take.frames);
    let mut parts = moments_about(take, regions, &[0..split, split..take.frames], centre);
    let rest = parts.pop();
    let first = parts.swap_remove(0);
    let mut all = first.clone();
    rest.iter().for_each(|r| all.add(r));
    (first, all)
}

/// As [`moments`], about `centre` when given (another take's, so that the moments of the takes of
/// one session add up): the moments of a take are then the same whichever take came first.
pub fn moments_about(
    take: &Take,
    regions: &[Vec<usize>],
    ranges: &[Range<usize>],
    centre_given: Option<&[f64]>,
) -> Vec<Moments> {
    let r = regions.len();
    let mut offsets = vec![0usize];
    for reg in regions {
        offsets.push(offsets.last().copied().unwrap_or(0) + 3 * reg.len());
    }
    let d = offsets[r];
    let centre = match centre_given {
        Some(given) if given.len() == d => given.to_vec(),
        _ => provisional_centre(take, regions, &offsets, ranges),
    };
    let process = |frames: Range<usize>| chunk_sums(take, (regions, &offsets), &centre, frames);
    ranges
        .iter()
        .map(|range| {
            let mut out = Moments {
                offsets: offsets.clone(),
                centre: centre.clone(),
                products: vec![0.0; d * d],
                sums: vec![0.0; d * r],
                counts: vec![0; r * r],
            };
            // Chunks run in parallel a batch at a time and are merged in chunk order, so the
            // result does not depend on the thread count and only a batch of sums is held at once.
            let chunks: Vec<Range<usize>> =
                range.clone().step_by(CHUNK).map(|start| start..(start + CHUNK).min(range.end)).collect();
            for batch in chunks.chunks(BATCH) {
                let done: Vec<ChunkSums> = batch.par_iter().map(|c| process(c.clone())).collect();
                for c in &done {
                    for b in 0..d {
                        for a in b..d {
                            out.products[a * d + b] += c.products[(a, b)];
                        }
                    }
                    out.sums.iter_mut().zip(&c.sums).for_each(|(a, b)| *a += b);
                    out.counts.iter_mut().zip(&c.counts).for_each(|(a, b)| *a += b);
                }
            }
            out
        })
        .collect()
}

/// The first complete sample of each region among the frames of `ranges` (zero for a region
/// with none): a centre near the data, so that the sums about it lose no precision.
fn provisional_centre(take: &Take, regions: &[Vec<usize>], offsets: &[usize], ranges: &[Range<usize>]) -> Vec<f64> {
    let m = take.markers();
    let mut centre = vec![0.0; offsets[regions.len()]];
    let used = |f: usize| ranges.iter().any(|rg| rg.contains(&f));
    for (i, reg) in regions.iter().enumerate() {
        let complete = |f: usize| reg.iter().all(|&k| take.valid[f * m + k]);
        if let Some(f) = (0..take.frames).find(|&f| used(f) && complete(f)) {
            let coords = reg.iter().flat_map(|&k| [k * 3, k * 3 + 1, k * 3 + 2]);
            for (c, source) in (offsets[i]..offsets[i + 1]).zip(coords) {
                centre[c] = take.positions[f * m * 3 + source] as f64;
            }
        }
    }
    centre
}

/// The sums of one chunk of frames about `centre`: products of the coordinates, per region the
/// coordinates' sums over the frames where it is complete, and the counts of frames where two
/// regions are both complete.
fn chunk_sums(
    take: &Take,
    (regions, offsets): (&[Vec<usize>], &[usize]),
    centre: &[f64],
    frames: Range<usize>,
) -> ChunkSums {
    let (r, m) = (regions.len(), take.markers());
    let d = offsets[r];
    let complete = |f: usize, i: usize| regions[i].iter().all(|&k| take.valid[f * m + k]);
    // Blocks of frames small enough for the core's cache, filled and multiplied in turn
    // into the chunk's sums, so the product reads its operands from cache, not memory.
    let block = BLOCK.min(frames.len().max(1));
    let mut x = vec![0.0f64; block * d];
    let mut mask = vec![0.0f64; block * r];
    let mut products = Mat::<f64>::zeros(d, d);
    let mut sums = Mat::<f64>::zeros(d, r);
    let mut both = Mat::<f64>::zeros(r, r);
    for start in frames.clone().step_by(block) {
        let rows = block.min(frames.end - start);
        for row in 0..rows {
            let f = start + row;
            let frame = &take.positions[f * m * 3..(f + 1) * m * 3];
            let out = &mut x[row * d..(row + 1) * d];
            for (i, reg) in regions.iter().enumerate() {
                let out = &mut out[offsets[i]..offsets[i + 1]];
                if complete(f, i) {
                    mask[row * r + i] = 1.0;
                    let centre = &centre[offsets[i]..offsets[i + 1]];
                    for ((o, c), &k) in out.chunks_exact_mut(3).zip(centre.chunks_exact(3)).zip(reg) {
                        let p = &frame[k * 3..k * 3 + 3];
                        o[0] = p[0] as f64 - c[0];
                        o[1] = p[1] as f64 - c[1];
                        o[2] = p[2] as f64 - c[2];
                    }
                } else {
                    mask[row * r + i] = 0.0;
                    out.fill(0.0);
                }
            }
        }
        let xm = MatRef::from_row_major_slice(&x[..rows * d], rows, d);
        let mm = MatRef::from_row_major_slice(&mask[..rows * r], rows, r);
        matmul(
            products.as_mut(),
            BlockStructure::TriangularLower,
            Accum::Add,
            xm.transpose(),
            BlockStructure::Rectangular,
            xm,
            BlockStructure::Rectangular,
            1.0,
            Par::Seq,
        );
        faer::linalg::matmul::matmul(sums.as_mut(), Accum::Add, xm.transpose(), mm, 1.0, Par::Seq);
        faer::linalg::matmul::matmul(both.as_mut(), Accum::Add, mm.transpose(), mm, 1.0, Par::Seq);
    }
    // Sums of zeros and ones below 2^53: exact.
    let counts = (0..r * r).map(|p| both[(p / r, p % r)] as usize).collect();
    let sums = (0..d * r).map(|p| sums[(p / r, p % r)]).collect();
    ChunkSums { products, sums, counts }
}

/// Eigenvalues (descending, negatives clamped to 0), eigenvectors (one per row, each with its
/// largest-magnitude entry positive, so the same data always gives the same signs) of a
/// symmetric `d x d` row-major matrix, and the sum of the negative eigenvalues' magnitudes that
/// were clamped (rounding, or a covariance assembled from pairwise-complete blocks, which need not
/// be positive semi-definite).
pub fn eigen(cov: &[f64], d: usize) -> (Vec<f64>, Vec<f64>, f64) {
    if d == 0 {
        return (Vec::new(), Vec::new(), 0.0);
    }
    let m = nalgebra::DMatrix::from_row_slice(d, d, cov);
    let e = nalgebra::SymmetricEigen::new(m);
    let mut order: Vec<usize> = (0..d).collect();
    order.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]).then(a.cmp(&b)));
    let values = order.iter().map(|&i| e.eigenvalues[i].max(0.0)).collect();
    let clamped = e.eigenvalues.iter().filter(|v| **v < 0.0).map(|v| -v).sum();
    let mut vectors = Vec::with_capacity(d * d);
    for &i in &order {
        let v = e.eigenvectors.column(i);
        let big = (0..d).max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs()).then(b.cmp(&a))).unwrap_or(0);
        let sign = if v[big] < 0.0 { -1.0 } else { 1.0 };
        vectors.extend(v.iter().map(|x| x * sign));
    }
    (values, vectors, clamped)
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
        let all = 0..500;
        let mo = moments(&t, &regions, std::slice::from_ref(&all)).remove(0);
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
        let (vals, vecs, _) = eigen(&cov, 2);
        assert!((vals[0] - 3.0).abs() < 1e-12 && (vals[1] - 1.0).abs() < 1e-12);
        assert!(vecs[0] > 0.0 && vecs[1] > 0.0);
        let (_, again, _) = eigen(&cov.map(|x| x), 2);
        assert_eq!(vecs, again);
    }
}
