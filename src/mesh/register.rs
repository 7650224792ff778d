//! Placing the markers no `[bind]` entry names: non-rigid registration of the actor's marker
//! shape onto the mesh (non-rigid ICP). After the capture-to-mesh similarity, a smooth warp
//! (a thin-plate spline, `phi(r) = r` in 3D) carries the bound markers onto their vertices; every
//! other marker goes to the closest surface point of its warped position, and the warp is refitted
//! to all correspondences, the placed ones held by a stiffness, until nothing moves.

use nalgebra::{DMatrix, DVector, Vector3};
use serde::Serialize;

use crate::error::{Error, Result};

/// Closest point to `p` on triangle `abc` (Ericson, Real-Time Collision Detection, 5.1.5).
pub(crate) fn closest_on_triangle(p: Vector3<f64>, a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>) -> Vector3<f64> {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Triangles in a uniform grid of their bounding boxes, for closest-point queries that look at
/// the cells near the query first.
pub struct SurfaceIndex {
    corners: Vec<[Vector3<f64>; 3]>,
    origin: Vector3<f64>,
    cell: f64,
    dims: [usize; 3],
    /// Per cell (x fastest), the range of `items` holding its triangles.
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl SurfaceIndex {
    /// Indexes `triangles` over `positions` (`vertices x 3`), about four triangles a cell.
    pub fn new(positions: &[f32], triangles: &[[u32; 3]]) -> SurfaceIndex {
        let at = |v: u32| Vector3::from([0, 1, 2].map(|a| positions[v as usize * 3 + a] as f64));
        let corners: Vec<[Vector3<f64>; 3]> = triangles.iter().map(|t| t.map(at)).collect();
        let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
        for c in corners.iter().flatten() {
            lo = lo.inf(c);
            hi = hi.sup(c);
        }
        if corners.is_empty() {
            (lo, hi) = (Vector3::zeros(), Vector3::zeros());
        }
        let size = (hi - lo).map(|x| x.max(f64::MIN_POSITIVE));
        let cells = (corners.len() / 4).clamp(1, 1 << 21) as f64;
        let mut cell = (size.x * size.y * size.z / cells).cbrt().max(size.max() / 256.0);
        // A flat mesh has no volume: its cells come from the longest side alone, and would be
        // 256 x 256 for a handful of triangles.
        let count = |cell: f64| (0..3).map(|a| ((size[a] / cell).ceil()).clamp(1.0, 256.0)).product::<f64>();
        while count(cell) > 2.0 * cells + 8.0 {
            cell *= 1.25;
        }
        // A triangle is listed in every cell its box touches: triangles that span the mesh (a
        // fan, a face of many corners) would be listed millions of times, so the grid coarsens
        // until the lists hold at most a few entries per triangle.
        let most = 8 * corners.len() + (1 << 20);
        let (dims, boxes) = loop {
            let dims = [0, 1, 2].map(|a| ((size[a] / cell).ceil() as usize).clamp(1, 256));
            let index = |p: &Vector3<f64>| [0, 1, 2].map(|a| (((p[a] - lo[a]) / cell) as usize).min(dims[a] - 1));
            let boxes: Vec<[[usize; 3]; 2]> = corners
                .iter()
                .map(|c| [index(&c[0].inf(&c[1]).inf(&c[2])), index(&c[0].sup(&c[1]).sup(&c[2]))])
                .collect();
            let listed: usize = boxes.iter().map(|[a, b]| (0..3).map(|k| b[k] - a[k] + 1).product::<usize>()).sum();
            if listed <= most || dims == [1, 1, 1] {
                break (dims, boxes);
            }
            cell *= 2.0;
        };
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        for (t, [a, b]) in boxes.iter().enumerate() {
            for z in a[2]..=b[2] {
                for y in a[1]..=b[1] {
                    for x in a[0]..=b[0] {
                        lists[(z * dims[1] + y) * dims[0] + x].push(t as u32);
                    }
                }
            }
        }
        let mut starts = Vec::with_capacity(lists.len() + 1);
        let mut items = Vec::new();
        starts.push(0);
        for l in lists {
            items.extend(l);
            starts.push(items.len() as u32);
        }
        SurfaceIndex { corners, origin: lo, cell, dims, starts, items }
    }

    /// The closest surface point to `p` and its distance; `None` for an empty mesh.
    pub fn closest(&self, p: Vector3<f64>) -> Option<(Vector3<f64>, f64)> {
        self.closest_on(p).map(|(q, d, _)| (q, d))
    }

    /// The closest surface point to `p`, its distance and the unit normal of its triangle (by the
    /// triangle's winding).
    pub fn closest_on(&self, p: Vector3<f64>) -> Option<(Vector3<f64>, f64, Vector3<f64>)> {
        self.nearest(p).map(|(q, d, t)| {
            let [a, b, c] = self.corners[t];
            (q, d, (b - a).cross(&(c - a)).try_normalize(0.0).unwrap_or_else(Vector3::zeros))
        })
    }

    fn nearest(&self, p: Vector3<f64>) -> Option<(Vector3<f64>, f64, usize)> {
        let home = [0, 1, 2].map(|a| ((p[a] - self.origin[a]) / self.cell).floor());
        let start = [0, 1, 2].map(|a| home[a].clamp(0.0, self.dims[a] as f64 - 1.0) as i64);
        // Outside the grid the rings start at the nearest cell; every cell is at least as far from
        // `p` as the grid's box is.
        let size = self.dims.map(|d| d as f64 * self.cell);
        let outside = (0..3)
            .map(|a| (self.origin[a] - p[a]).max(p[a] - self.origin[a] - size[a]).max(0.0).powi(2))
            .sum::<f64>()
            .sqrt();
        if self.items.is_empty() {
            return None;
        }
        let mut best: Option<(Vector3<f64>, f64, usize)> = None;
        let dims = self.dims.map(|d| d as i64);
        // Rings past every side of the grid hold no cells.
        let rings = (0..3).map(|a| start[a].max(dims[a] - 1 - start[a])).max().unwrap_or(0);
        for r in 0..=rings {
            // Only the cells of ring `r` inside the grid: its whole faces at z or y = ±r, and
            // the two cells at x = ±r of the rows between.
            let lo = [0, 1, 2].map(|a| (start[a] - r).max(0));
            let hi = [0, 1, 2].map(|a| (start[a] + r).min(dims[a] - 1));
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    let face = (z - start[2]).abs() == r || (y - start[1]).abs() == r;
                    let xs: &mut dyn Iterator<Item = i64> = if face {
                        &mut (lo[0]..=hi[0])
                    } else {
                        &mut [start[0] - r, start[0] + r].into_iter().take(if r == 0 { 1 } else { 2 })
                    };
                    for x in xs {
                        let Some(cell) = self.cell_index(x, y, z) else { continue };
                        let (a, b) = (self.starts[cell] as usize, self.starts[cell + 1] as usize);
                        for &t in &self.items[a..b] {
                            let [u, v, w] = self.corners[t as usize];
                            let q = closest_on_triangle(p, u, v, w);
                            let d = (q - p).norm();
                            if best.is_none_or(|b| d < b.1) {
                                best = Some((q, d, t as usize));
                            }
                        }
                    }
                }
            }
            // Every cell not yet visited is at least this far from `p`: beyond ring `r` of the
            // start cell, and no nearer than the grid's box.
            if best.is_some_and(|b| b.1 <= (r as f64 * self.cell).max(outside)) {
                break;
            }
        }
        best
    }

    fn cell_index(&self, x: i64, y: i64, z: i64) -> Option<usize> {
        let [dx, dy, dz] = self.dims.map(|d| d as i64);
        ((0..dx).contains(&x) && (0..dy).contains(&y) && (0..dz).contains(&z)).then(|| ((z * dy + y) * dx + x) as usize)
    }
}

/// A thin-plate spline in 3D: `f(x) = A x + t + sum_i w_i |x - c_i|`.
struct Warp {
    centres: Vec<Vector3<f64>>,
    weights: Vec<Vector3<f64>>,
    /// Rows: the constant, then the x, y and z coefficients.
    affine: [Vector3<f64>; 4],
}

impl Warp {
    /// The spline through `to` at `from`, each pair relaxed by its `smoothing` (0: exact).
    fn fit(from: &[Vector3<f64>], to: &[Vector3<f64>], smoothing: &[f64]) -> Option<Warp> {
        let n = from.len();
        let mut a = DMatrix::<f64>::zeros(n + 4, n + 4);
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = (from[i] - from[j]).norm();
            }
            a[(i, i)] += smoothing[i];
            let row = [1.0, from[i].x, from[i].y, from[i].z];
            for (k, &x) in row.iter().enumerate() {
                a[(i, n + k)] = x;
                a[(n + k, i)] = x;
            }
        }
        let lu = a.lu();
        let mut out = [DVector::zeros(0), DVector::zeros(0), DVector::zeros(0)];
        for (axis, o) in out.iter_mut().enumerate() {
            let mut b = DVector::zeros(n + 4);
            for i in 0..n {
                b[i] = to[i][axis];
            }
            *o = lu.solve(&b)?;
        }
        let coefficient = |k: usize| Vector3::new(out[0][k], out[1][k], out[2][k]);
        Some(Warp {
            centres: from.to_vec(),
            weights: (0..n).map(coefficient).collect(),
            affine: [coefficient(n), coefficient(n + 1), coefficient(n + 2), coefficient(n + 3)],
        })
    }

    fn apply(&self, p: Vector3<f64>) -> Vector3<f64> {
        let mut q = self.affine[0] + self.affine[1] * p.x + self.affine[2] * p.y + self.affine[3] * p.z;
        for (c, w) in self.centres.iter().zip(&self.weights) {
            q += w * (p - c).norm();
        }
        q
    }
}

/// Where registration put one marker that no `[bind]` entry names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Placement {
    /// Distance of its warped position from where it sits on the mesh, its offset off the surface
    /// (mesh units): how well the warp alone carries the actor's shape onto the mesh there.
    pub distance: f64,
    /// How far the last iteration moved its surface point (mesh units).
    pub last_move: f64,
}

/// One marker after registration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Registered {
    /// Its point on the surface (a bound marker's bound position).
    pub surface: Vector3<f64>,
    /// Where the marker sits relative to that point: its offset along the normal (zero when bound).
    pub lift: Vector3<f64>,
    /// What registration did, for a placed marker.
    pub placement: Option<Placement>,
}

/// A placed marker during registration: its surface point, where it sits, and its distance.
type Candidate = (Vector3<f64>, Vector3<f64>, f64);

/// How stiff the warp is toward placed markers, as a fraction of the markers' RMS spread: their
/// correspondences are relaxed by this, the bound markers' are exact. Measured on the ICT heads
/// with 8 landmarks (docs/method.md, "A few landmarks").
pub const STIFFNESS: f64 = 0.02;
/// Iterations of the closest-point and refit loop at most.
pub const ITERATIONS: usize = 30;

/// Registers the markers at `points` (already mapped onto the mesh by the similarity) to the
/// surface: `bound[i]` is the bound position of marker `i`, or `None` for a marker to place, which
/// sits `heights[i]` off the surface along its normal.
pub fn register(
    index: &SurfaceIndex,
    points: &[Vector3<f64>],
    (bound, heights): (&[Option<Vector3<f64>>], &[f64]),
    stiffness: f64,
) -> Result<Vec<Registered>> {
    let none = || Error::Invalid("the mesh has no faces to place markers on".into());
    let spread = {
        let n = points.len().max(1) as f64;
        let c = points.iter().sum::<Vector3<f64>>() / n;
        (points.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / n).sqrt()
    };
    let smoothing: Vec<f64> = bound.iter().map(|b| if b.is_some() { 0.0 } else { stiffness * spread }).collect();
    let fixed: Vec<usize> = (0..points.len()).filter(|&i| bound[i].is_some()).collect();
    let from: Vec<Vector3<f64>> = fixed.iter().map(|&i| points[i]).collect();
    let to: Vec<Vector3<f64>> = fixed.iter().filter_map(|&i| bound[i]).collect();
    // The first warp carries the bound markers only; too few of them for a spline (or a
    // degenerate set) leave the similarity alone.
    let mut warp = if fixed.len() >= 5 { Warp::fit(&from, &to, &vec![0.0; fixed.len()]) } else { None };
    // Per placed marker: its surface point, and where the marker sits (off the surface).
    let mut surface: Vec<Option<Candidate>> = vec![None; points.len()];
    let mut moved = vec![0.0; points.len()];
    for _ in 0..ITERATIONS {
        let mut largest = 0.0f64;
        for i in (0..points.len()).filter(|&i| bound[i].is_none()) {
            let p = warp.as_ref().map_or(points[i], |w| w.apply(points[i]));
            let (q, _, n) = index.closest_on(p).ok_or_else(none)?;
            let lifted = q + n * heights[i];
            moved[i] = surface[i].map_or(0.0, |s| (s.0 - q).norm());
            largest = largest.max(moved[i]);
            surface[i] = Some((q, lifted, (p - lifted).norm()));
        }
        if largest <= 1e-6 * spread.max(f64::MIN_POSITIVE) && warp.is_some() {
            break;
        }
        let to: Vec<Vector3<f64>> =
            (0..points.len()).map(|i| bound[i].or(surface[i].map(|s| s.1)).unwrap_or(points[i])).collect();
        match Warp::fit(points, &to, &smoothing) {
            Some(w) => warp = Some(w),
            None => break,
        }
    }
    Ok((0..points.len())
        .map(|i| match (bound[i], surface[i]) {
            (Some(b), _) => Registered { surface: b, lift: Vector3::zeros(), placement: None },
            (None, Some((q, lifted, d))) => Registered {
                surface: q,
                lift: lifted - q,
                placement: Some(Placement { distance: d, last_move: moved[i] }),
            },
            (None, None) => Registered { surface: points[i], lift: Vector3::zeros(), placement: None },
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangles_across_the_mesh_coarsen_the_grid_instead_of_filling_it() {
        // A 200 x 200 sheet and 20,000 triangles that span it: the sheet alone lists each
        // triangle in a few cells; the spanning triangles would be listed in every cell.
        let n = 200;
        let positions: Vec<f32> = (0..n * n).flat_map(|i| [(i % n) as f32, (i / n) as f32, 0.0]).collect();
        let at = |x: usize, y: usize| (y * n + x) as u32;
        let mut triangles: Vec<[u32; 3]> = Vec::new();
        for y in 0..n - 1 {
            for x in 0..n - 1 {
                triangles.push([at(x, y), at(x + 1, y), at(x + 1, y + 1)]);
                triangles.push([at(x, y), at(x + 1, y + 1), at(x, y + 1)]);
            }
        }
        let sheet = SurfaceIndex::new(&positions, &triangles);
        assert!(sheet.items.len() < 8 * triangles.len(), "{} listed", sheet.items.len());
        let cells = sheet.dims.iter().product::<usize>();
        let spanning: Vec<[u32; 3]> = (0..20_000u32).map(|i| [i % 7, at(n - 1, n - 1) - i % 5, at(0, n - 1)]).collect();
        triangles.extend(spanning);
        let index = SurfaceIndex::new(&positions, &triangles);
        assert!(index.items.len() <= 8 * triangles.len() + (1 << 20), "{} listed", index.items.len());
        assert!(index.dims.iter().product::<usize>() < cells, "the grid coarsened");
        // Queries stay exact on the coarser grid.
        let p = Vector3::new(57.3, 102.6, 4.0);
        let (q, d) = index.closest(p).unwrap();
        assert!((d - 4.0).abs() < 1e-9 && (q - Vector3::new(57.3, 102.6, 0.0)).norm() < 1e-9, "{q} {d}");
    }

    #[test]
    fn a_far_query_and_an_empty_mesh_end_at_once() {
        // A query far outside a fine grid once walked every ring of the whole cube around it.
        let index = SurfaceIndex::new(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0], &[[0, 1, 2]]);
        let (q, d) = index.closest(Vector3::new(1e6, -1e6, 3e5)).unwrap();
        assert!((q - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-9, "{q}");
        assert!((d - (1e12f64 - 2e6 + 1.0 + 1e12 + 9e10).sqrt()).abs() < 1e-3, "{d}");
        assert!(SurfaceIndex::new(&[], &[]).closest(Vector3::zeros()).is_none());
    }

    #[test]
    fn closest_point_is_on_the_triangle() {
        let (a, b, c) = (Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0));
        let q = closest_on_triangle(Vector3::new(0.2, 0.2, 5.0), a, b, c);
        assert!((q - Vector3::new(0.2, 0.2, 0.0)).norm() < 1e-12);
        assert_eq!(closest_on_triangle(Vector3::new(-1.0, -1.0, 0.0), a, b, c), a);
        assert_eq!(closest_on_triangle(Vector3::new(2.0, 2.0, 0.0), a, b, c), Vector3::new(0.5, 0.5, 0.0));
    }

    /// A bumpy 40 x 40 grid of triangles in the plane z = bump(x, y).
    fn sheet() -> (Vec<f32>, Vec<[u32; 3]>) {
        let n = 40;
        let mut positions = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (i as f32 / 4.0, j as f32 / 4.0);
                positions.extend([x, y, (x * 0.7).sin() * (y * 0.5).cos()]);
            }
        }
        let mut triangles = Vec::new();
        for j in 0..n as u32 - 1 {
            for i in 0..n as u32 - 1 {
                let v = j * n as u32 + i;
                triangles.push([v, v + 1, v + n as u32 + 1]);
                triangles.push([v, v + n as u32 + 1, v + n as u32]);
            }
        }
        (positions, triangles)
    }

    #[test]
    fn the_index_finds_the_same_closest_point_as_every_triangle() {
        let (positions, triangles) = sheet();
        let index = SurfaceIndex::new(&positions, &triangles);
        let at = |v: u32| Vector3::from([0, 1, 2].map(|a| positions[v as usize * 3 + a] as f64));
        let mut rng = crate::sample::Rng::new(3);
        for _ in 0..300 {
            let p = Vector3::new(rng.range(-3.0, 13.0), rng.range(-3.0, 13.0), rng.range(-4.0, 4.0));
            let brute = triangles
                .iter()
                .map(|t| (closest_on_triangle(p, at(t[0]), at(t[1]), at(t[2])) - p).norm())
                .fold(f64::INFINITY, f64::min);
            let (_, d) = index.closest(p).unwrap();
            assert!((d - brute).abs() < 1e-12, "{p:?}: {d} against {brute}");
        }
    }

    #[test]
    fn registration_carries_unbound_markers_onto_the_surface_they_belong_to() {
        let (positions, triangles) = sheet();
        let index = SurfaceIndex::new(&positions, &triangles);
        let at = |v: usize| Vector3::from([0, 1, 2].map(|a| positions[v * 3 + a] as f64));
        // The markers sit on vertices; the "capture" sees them bent away from the sheet by a
        // smooth field the similarity cannot remove, so plain projection lands off the right place.
        let vertices: Vec<usize> = (0..30).map(|k| (4 + (k % 6) * 6) + 40 * (4 + (k / 6) * 7)).collect();
        let bend = |p: Vector3<f64>| p + Vector3::new(0.08 * p.y, -0.05 * p.x, 0.3 + 0.05 * p.x);
        let points: Vec<Vector3<f64>> = vertices.iter().map(|&v| bend(at(v))).collect();
        let bound: Vec<Option<Vector3<f64>>> =
            vertices.iter().enumerate().map(|(k, &v)| (k % 4 == 0).then(|| at(v))).collect();
        let placed = register(&index, &points, (&bound, &vec![0.0; points.len()]), STIFFNESS).unwrap();
        let projected: Vec<f64> = (0..points.len())
            .filter(|&k| bound[k].is_none())
            .map(|k| (index.closest(points[k]).unwrap().0 - at(vertices[k])).norm())
            .collect();
        let registered: Vec<f64> = (0..points.len())
            .filter(|&k| bound[k].is_none())
            .map(|k| (placed[k].surface - at(vertices[k])).norm())
            .collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        assert!(mean(&registered) < 0.25 * mean(&projected), "{} against {}", mean(&registered), mean(&projected));
        for (k, r) in placed.iter().enumerate() {
            assert_eq!(r.placement.is_none(), bound[k].is_some());
            assert!(index.closest(r.surface).unwrap().1 < 1e-9, "every marker ends on the surface");
        }
    }
}
