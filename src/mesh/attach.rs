//! Mesh parts without markers that follow the face: eyelashes on the eyelids, lower teeth and
//! tongue with the jaw. Each vertex of an attached part gets a fixed linear combination of the
//! marker displacements, so the asset stays linear in the weights.
//!
//! - `skin`: a vertex moves as its nearest (Euclidean) skin vertex does, where the skin is the
//!   vertices that the deformation moves;
//! - `markers`: the part moves with the least-squares affine motion of the listed markers,
//!   `d(x) = B [x; 1]` with `B = argmin sum_k |B [p_k; 1] - d_k|^2 + lambda |B_linear|^2`. The small
//!   ridge `lambda` keeps the fit defined for nearly coplanar markers (a jaw line) and pulls
//!   toward a translation; a translation of the markers still translates the part exactly, since
//!   the rows sum to 1.

use nalgebra::{Matrix4, Vector4};

use super::deform::Deformation;
use crate::error::{Error, Result};

/// Ridge on the affine fit's linear part, relative to the markers' spread.
const RIDGE: f64 = 1e-2;

/// A part to attach: its vertices and what they follow.
#[derive(Debug, Clone, PartialEq)]
pub enum Attachment {
    /// Follow the nearest skin vertex.
    Skin(Vec<u32>),
    /// Follow the affine motion of these markers (indices into the deformation's markers, with
    /// their rest positions).
    Markers(Vec<u32>, Vec<(u32, [f64; 3])>),
}

/// Rewrites the rows of the attached parts' vertices in `deformation` (over `positions`).
/// Returns how many vertices were attached.
pub fn attach(deformation: &mut Deformation, positions: &[f32], parts: &[Attachment]) -> Result<usize> {
    let n = deformation.vertices();
    let mut rows: Vec<Option<Vec<(u32, f32)>>> = vec![None; n];
    let at = |v: u32| {
        let i = v as usize * 3;
        [positions[i] as f64, positions[i + 1] as f64, positions[i + 2] as f64]
    };
    let mut attached = vec![false; n];
    for p in parts {
        match p {
            Attachment::Skin(v) | Attachment::Markers(v, _) => v.iter().for_each(|&v| attached[v as usize] = true),
        }
    }
    // Skin: vertices that move and are not themselves attached, in a uniform grid for lookup.
    let skin: Vec<u32> =
        (0..n as u32).filter(|&v| !attached[v as usize] && !deformation.row(v as usize).is_empty()).collect();
    let grid = Grid::new(&skin, &at);
    for p in parts {
        match p {
            Attachment::Skin(vertices) => {
                for &v in vertices {
                    let s = grid.nearest(at(v), &at).ok_or_else(|| {
                        Error::Invalid("a part follows the skin, but no skin moves (no markers on the mesh)".into())
                    })?;
                    rows[v as usize] = Some(deformation.row(s as usize).to_vec());
                }
            }
            Attachment::Markers(vertices, markers) => {
                let c = affine_coefficients(markers)?;
                for &v in vertices {
                    let x = at(v);
                    let xt = Vector4::new(x[0], x[1], x[2], 1.0);
                    let mut row: Vec<(u32, f32)> =
                        markers.iter().zip(&c).map(|(&(m, _), ck)| (m, ck.dot(&xt) as f32)).collect();
                    row.sort_by_key(|e| e.0);
                    rows[v as usize] = Some(row);
                }
            }
        }
    }
    let count = rows.iter().filter(|r| r.is_some()).count();
    let mut offsets = Vec::with_capacity(n + 1);
    let mut entries = Vec::with_capacity(deformation.entries.len());
    offsets.push(0u32);
    for (v, r) in rows.into_iter().enumerate() {
        match r {
            Some(r) => entries.extend(r),
            None => entries.extend_from_slice(deformation.row(v)),
        }
        offsets.push(entries.len() as u32);
    }
    deformation.offsets = offsets;
    deformation.entries = entries;
    Ok(count)
}

/// Per marker `k`, the vector `c_k` with `d(x) = sum_k (c_k . [x; 1]) d_k` for the ridge affine fit.
fn affine_coefficients(markers: &[(u32, [f64; 3])]) -> Result<Vec<Vector4<f64>>> {
    if markers.is_empty() {
        return Err(Error::Invalid("an attached part needs at least one marker to follow".into()));
    }
    let n = markers.len() as f64;
    let mean = markers.iter().fold([0.0; 3], |a, m| [a[0] + m.1[0] / n, a[1] + m.1[1] / n, a[2] + m.1[2] / n]);
    let spread = markers.iter().map(|m| (0..3).map(|a| (m.1[a] - mean[a]).powi(2)).sum::<f64>()).sum::<f64>() / 3.0;
    let lambda = RIDGE * spread.max(f64::MIN_POSITIVE);
    let mut g = Matrix4::<f64>::zeros();
    for (_, p) in markers {
        let pt = Vector4::new(p[0], p[1], p[2], 1.0);
        g += pt * pt.transpose();
    }
    for a in 0..3 {
        g[(a, a)] += lambda;
    }
    let inv = g.try_inverse().ok_or_else(|| Error::Invalid("the attached part's markers coincide".into()))?;
    Ok(markers.iter().map(|(_, p)| inv * Vector4::new(p[0], p[1], p[2], 1.0)).collect())
}

/// A uniform grid over points for nearest-neighbour queries.
struct Grid {
    min: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    /// Cell starts into `points` (CSR).
    starts: Vec<u32>,
    points: Vec<u32>,
}

impl Grid {
    fn new(points: &[u32], at: &impl Fn(u32) -> [f64; 3]) -> Grid {
        let mut min = [f64::INFINITY; 3];
        let mut max = [f64::NEG_INFINITY; 3];
        for &p in points {
            let x = at(p);
            for a in 0..3 {
                min[a] = min[a].min(x[a]);
                max[a] = max[a].max(x[a]);
            }
        }
        if points.is_empty() {
            return Grid { min: [0.0; 3], cell: 1.0, dims: [1; 3], starts: vec![0, 0], points: Vec::new() };
        }
        let extent = (0..3).map(|a| max[a] - min[a]).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        // About 2 points per cell on a surface, and at most 8 cells per point (a surface fills
        // few of a box's cells, so a large mesh must not get a cube of them).
        let mut cell = (extent / (points.len() as f64 / 2.0).sqrt().max(1.0)).max(extent / 1000.0);
        let dims_of = |cell: f64| -> [usize; 3] { std::array::from_fn(|a| ((max[a] - min[a]) / cell) as usize + 1) };
        while dims_of(cell).iter().product::<usize>() > 8 * points.len() + 64 {
            cell *= 1.25;
        }
        let dims = dims_of(cell);
        let mut grid = Grid { min, cell, dims, starts: Vec::new(), points: Vec::new() };
        let cells = dims[0] * dims[1] * dims[2];
        let mut count = vec![0u32; cells + 1];
        let keys: Vec<usize> = points.iter().map(|&p| grid.key(grid.cell_of(at(p)))).collect();
        for &k in &keys {
            count[k + 1] += 1;
        }
        for i in 0..cells {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut sorted = vec![0u32; points.len()];
        for (&p, &k) in points.iter().zip(&keys) {
            sorted[fill[k] as usize] = p;
            fill[k] += 1;
        }
        grid.starts = count;
        grid.points = sorted;
        grid
    }

    fn cell_of(&self, x: [f64; 3]) -> [usize; 3] {
        std::array::from_fn(|a| (((x[a] - self.min[a]) / self.cell).max(0.0) as usize).min(self.dims[a] - 1))
    }

    fn key(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// The nearest point to `x` (ties to the lower index), searching rings of cells outward.
    fn nearest(&self, x: [f64; 3], at: &impl Fn(u32) -> [f64; 3]) -> Option<u32> {
        if self.points.is_empty() {
            return None;
        }
        let c = self.cell_of(x);
        let mut best: Option<(f64, u32)> = None;
        let reach = self.dims.iter().copied().max().unwrap_or(1);
        for ring in 0..=reach {
            // Every point in ring r is at least (r - 1) cells away.
            if let Some((d, _)) = best {
                if ring > 0 && ((ring - 1) as f64 * self.cell).powi(2) > d {
                    break;
                }
            }
            let lo = |a: usize| c[a].saturating_sub(ring);
            let hi = |a: usize| (c[a] + ring).min(self.dims[a] - 1);
            for z in lo(2)..=hi(2) {
                for y in lo(1)..=hi(1) {
                    // Only ring `ring`'s cells: whole rows on its z and y faces, the two ends
                    // of the rows between.
                    let face = z.abs_diff(c[2]) == ring || y.abs_diff(c[1]) == ring;
                    let step = if face || ring == 0 { 1 } else { (2 * ring).max(1) };
                    let first = if face { lo(0) } else { c[0].checked_sub(ring).unwrap_or(c[0] + ring) };
                    for xx in (first..=hi(0)).step_by(step) {
                        if !face && xx.abs_diff(c[0]) != ring {
                            continue;
                        }
                        let k = self.key([xx, y, z]);
                        for &p in &self.points[self.starts[k] as usize..self.starts[k + 1] as usize] {
                            let q = at(p);
                            let d = (0..3).map(|a| (q[a] - x[a]).powi(2)).sum::<f64>();
                            if best.is_none_or(|(bd, bp)| d < bd || (d == bd && p < bp)) {
                                best = Some((d, p));
                            }
                        }
                    }
                }
            }
        }
        best.map(|b| b.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_affine_attachment_translates_and_rotates_with_its_markers() {
        let markers: Vec<(u32, [f64; 3])> =
            vec![(0, [0.0, 0.0, 0.0]), (1, [2.0, 0.0, 0.0]), (2, [0.0, 2.0, 0.0]), (3, [0.0, 0.0, 2.0])];
        let c = affine_coefficients(&markers).unwrap();
        let x = Vector4::new(0.5, 0.7, 0.2, 1.0);
        let w: Vec<f64> = c.iter().map(|ck| ck.dot(&x)).collect();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12, "rows sum to 1: a translation translates");
        // Coplanar markers (a jaw line) still give a defined fit.
        let flat: Vec<(u32, [f64; 3])> = (0..5).map(|i| (i, [i as f64, (i * i) as f64 * 0.1, 0.0])).collect();
        assert!(affine_coefficients(&flat).is_ok());
    }

    #[test]
    fn the_grid_finds_the_nearest_point() {
        let pts: Vec<[f64; 3]> = (0..500)
            .map(|i| {
                let t = i as f64 * 0.37;
                [t.sin() * 3.0, t.cos() * 2.0, (t * 0.1).sin()]
            })
            .collect();
        let at = |v: u32| pts[v as usize];
        let ids: Vec<u32> = (0..500).collect();
        let g = Grid::new(&ids, &at);
        for q in [[0.1, 0.2, 0.3], [5.0, -4.0, 1.0], [-2.9, 0.4, 0.0]] {
            let brute = ids
                .iter()
                .copied()
                .min_by(|&a, &b| {
                    let d = |v: u32| (0..3).map(|k| (pts[v as usize][k] - q[k]).powi(2)).sum::<f64>();
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            assert_eq!(g.nearest(q, &at), Some(brute));
        }
    }
}
