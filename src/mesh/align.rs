//! The capture placed on a mesh with no marker bound to a vertex: the capture's axes (its
//! left/right symmetry plane, up from where the face moves most, forward from the midline that
//! stands out), the mesh's (up +Y, its own symmetry plane about that), the rotation between
//! them at the scale of the two files' units, refined by trimmed ICP of the marker shape onto
//! the surface from several starts.
//!
//! The starts differ in height and in which way the mesh faces; the fit kept is the one whose
//! markers lie closest to the surface. Another fit almost as close elsewhere makes the placement
//! ambiguous, and it is refused rather than guessed.

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use super::bind::Similarity;
use super::obj::Mesh;
use super::register::SurfaceIndex;
use crate::error::{Error, Result};

/// Three orthonormal directions of a face: its left, its up and its forward (`left = up x
/// forward`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Axes {
    /// Toward the face's own left, across its symmetry plane.
    pub left: [f64; 3],
    /// From the chin toward the forehead.
    pub up: [f64; 3],
    /// The way the face looks.
    pub forward: [f64; 3],
}

/// How the capture sits on the mesh, and the evidence for it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Alignment {
    /// Capture (its units) to mesh (mesh units).
    pub similarity: Similarity,
    /// The capture's axes found from its marker shape and motion.
    pub capture: Axes,
    /// The mesh's axes.
    pub mesh: Axes,
    /// Mean distance of the mirrored markers from the nearest marker, over the markers' mean
    /// distance to their nearest neighbour: 0 for a perfectly symmetric marker set.
    pub asymmetry: f64,
    /// RMS distance of the fitted markers (all but the farthest tenth) from the surface, mesh units.
    pub rms: f64,
    /// The same figure for the best fit found elsewhere on the mesh, when any start found one.
    pub runner_up: Option<f64>,
}

/// Share of the markers farthest from the surface that each ICP step leaves out: markers off the
/// mesh (on a hat, an ear the mesh does not have) must not pull the face off it.
const TRIM: f64 = 0.1;
/// ICP iterations at most.
const ITERATIONS: usize = 40;
/// ICP iterations from each start, before the closest few are run on to the end.
const FIRST_ITERATIONS: usize = 10;
/// Starts run on to the end.
const FINISHED: usize = 4;
/// Another fit this close (rms ratio) in another place makes the placement ambiguous.
const AMBIGUOUS: f64 = 1.25;
/// A fit that leaves this share of the markers' relief (their RMS depth about their centre, along
/// the capture's forward) as distance from the surface does not lie on it: a face's markers fit
/// its own face to a few hundredths of it and another face (the ICT head's onto MediaPipe's
/// mask) to a quarter, a flat sheet to about half.
const OFF_SURFACE: f64 = 0.4;

fn v3(p: [f64; 3]) -> Vector3<f64> {
    Vector3::from(p)
}

fn centroid(points: &[Vector3<f64>]) -> Vector3<f64> {
    points.iter().sum::<Vector3<f64>>() / points.len().max(1) as f64
}

/// Directions spread evenly over the half sphere z >= 0 (a Fibonacci lattice).
fn hemisphere(count: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..count)
        .map(|i| {
            let z = (i as f64 + 0.5) / count as f64;
            let r = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            Vector3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// Mean distance of the points mirrored in the plane through `c` with normal `n` from the
/// nearest point.
fn mirror_distance(points: &[Vector3<f64>], c: Vector3<f64>, n: Vector3<f64>) -> f64 {
    let mut sum = 0.0;
    for p in points {
        let m = p - 2.0 * (p - c).dot(&n) * n;
        sum += points.iter().map(|q| (q - m).norm_squared()).fold(f64::INFINITY, f64::min).sqrt();
    }
    sum / points.len() as f64
}

/// The unit normal of the plane the points are most nearly mirror-symmetric in (through their
/// centroid), and its mirror distance: a coarse search over the half sphere, then a finer one
/// about the best.
fn symmetry_normal(points: &[Vector3<f64>]) -> (Vector3<f64>, f64) {
    let c = centroid(points);
    let score = |n: Vector3<f64>| mirror_distance(points, c, n);
    let mut best = hemisphere(800).into_iter().map(|n| (n, score(n))).min_by(|a, b| a.1.total_cmp(&b.1));
    for spread in [0.08, 0.02] {
        let Some((n0, _)) = best else { break };
        let (a, b) = perpendiculars(n0);
        let finer = (-6..=6).flat_map(|i| (-6..=6).map(move |j| (i, j))).map(|(i, j)| {
            let n = (n0 + a * (i as f64 * spread / 6.0) + b * (j as f64 * spread / 6.0)).normalize();
            (n, score(n))
        });
        best = finer.chain(best).min_by(|a, b| a.1.total_cmp(&b.1));
    }
    best.unwrap_or((Vector3::x(), f64::INFINITY))
}

/// Two unit vectors perpendicular to `n` and to each other.
fn perpendiculars(n: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let other = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let a = n.cross(&other).normalize();
    (a, n.cross(&a))
}

/// The capture's axes from its marker `shape` (one pose, any units) and each marker's `motion`
/// over the take: left/right is the normal of the symmetry plane; up and forward lie in it,
/// forward the way the midline stands out from the sides (the face is convex, the nose and lips
/// in front), up away from where the face moves most (the jaw). Also the asymmetry figure of
/// [`Alignment`].
pub fn capture_axes(shape: &[[f64; 3]], motion: &[f64]) -> Result<(Axes, f64)> {
    if shape.len() < 6 {
        return Err(Error::Invalid(format!("the capture has {} face markers; its axes need 6 or more", shape.len())));
    }
    let points: Vec<Vector3<f64>> = shape.iter().map(|p| v3(*p)).collect();
    let c = centroid(&points);
    let (normal, mirror) = symmetry_normal(&points);
    let spacing = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let near = points.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, q)| (q - p).norm());
            near.fold(f64::INFINITY, f64::min)
        })
        .sum::<f64>()
        / points.len() as f64;
    // In the plane: the long way is up/down, the short way front/back.
    let (a, b) = perpendiculars(normal);
    let mut cov = [[0.0; 2]; 2];
    for p in &points {
        let d = [(p - c).dot(&a), (p - c).dot(&b)];
        (0..2).for_each(|i| (0..2).for_each(|j| cov[i][j] += d[i] * d[j]));
    }
    let angle = 0.5 * (2.0 * cov[0][1]).atan2(cov[0][0] - cov[1][1]);
    let mut vertical = a * angle.cos() + b * angle.sin();
    let mut depth = normal.cross(&vertical);
    let side: Vec<f64> = points.iter().map(|p| (p - c).dot(&normal).abs()).collect();
    let mean_side = side.iter().sum::<f64>() / side.len() as f64;
    let stands_out: f64 = points.iter().zip(&side).map(|(p, s)| (p - c).dot(&depth) * (mean_side - s)).sum();
    if stands_out < 0.0 {
        depth = -depth;
    }
    let mean_motion = motion.iter().sum::<f64>() / motion.len().max(1) as f64;
    let moves_low: f64 = points.iter().zip(motion).map(|(p, m)| (p - c).dot(&vertical) * (m - mean_motion)).sum();
    if moves_low > 0.0 {
        vertical = -vertical;
    }
    let left = vertical.cross(&depth);
    let axes = Axes { left: left.into(), up: vertical.into(), forward: depth.into() };
    Ok((axes, mirror / spacing.max(f64::MIN_POSITIVE)))
}

/// Points hashed into cubes of one size, for the nearest point within that distance.
struct PointGrid {
    cell: f64,
    cells: std::collections::HashMap<[i64; 3], Vec<Vector3<f64>>>,
}

impl PointGrid {
    fn new(points: &[Vector3<f64>], cell: f64) -> PointGrid {
        let mut cells: std::collections::HashMap<[i64; 3], Vec<Vector3<f64>>> = std::collections::HashMap::new();
        for p in points {
            cells.entry(Self::key(p, cell)).or_default().push(*p);
        }
        PointGrid { cell, cells }
    }

    fn key(p: &Vector3<f64>, cell: f64) -> [i64; 3] {
        [0, 1, 2].map(|a| (p[a] / cell).floor() as i64)
    }

    /// Distance from `p` to the nearest point, at most the cell size.
    fn near(&self, p: &Vector3<f64>) -> f64 {
        let k = Self::key(p, self.cell);
        let mut best = self.cell;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = self.cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else { continue };
                    best = list.iter().map(|q| (q - p).norm()).fold(best, f64::min);
                }
            }
        }
        best
    }
}

/// The mesh's axes: up is +Y (glTF's and most OBJ exporters' convention); left/right is the
/// normal, about +Y, of the plane the vertices are most nearly mirror-symmetric in; forward is
/// +Z turned by the same angle (which of the two ways the face looks, [`align`] tries both).
pub fn mesh_axes(mesh: &Mesh) -> Axes {
    let step = (mesh.vertices() / 1000).max(1);
    let points: Vec<Vector3<f64>> =
        (0..mesh.vertices()).step_by(step).map(|v| v3(mesh.position(v).map(f64::from))).collect();
    let c = centroid(&points);
    let size = points.iter().map(|p| (p - c).norm()).fold(0.0, f64::max);
    // Mirrored vertices farther than this from any vertex count as this far: a mirror image
    // that misses the mesh by a little scores better than one that misses it by a lot.
    let grid = PointGrid::new(&points, 0.03 * size.max(f64::MIN_POSITIVE));
    let score = |angle: f64| {
        let n = Vector3::new(angle.cos(), 0.0, angle.sin());
        points.iter().map(|p| grid.near(&(p - 2.0 * (p - c).dot(&n) * n))).sum::<f64>()
    };
    let coarse = (0..90).map(|i| i as f64 * std::f64::consts::PI / 90.0);
    let mut best = coarse.map(|a| (a, score(a))).min_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((0.0, 0.0));
    let fine = (-8..=8).map(|i| best.0 + i as f64 * std::f64::consts::PI / 720.0);
    best = fine.map(|a| (a, score(a))).chain([best]).min_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or(best);
    let left = Vector3::new(best.0.cos(), 0.0, best.0.sin());
    let forward = left.cross(&Vector3::y());
    Axes { left: left.into(), up: [0.0, 1.0, 0.0], forward: forward.into() }
}

/// An ICP pair: the distance, the mapped point, its closest surface point and that point's normal.
type Pair = (f64, Vector3<f64>, Vector3<f64>, Vector3<f64>);

/// Weight of the point-to-point term beside the point-to-plane one in an ICP step: enough to
/// keep the step well posed where the surface is flat, little enough to let the markers slide.
const POINT_WEIGHT: f64 = 0.05;

/// Trimmed point-to-plane ICP of `points` onto the surface from `start`: each step takes the
/// closest surface point and normal of every mapped point, leaves out the farthest tenth, and
/// solves the linearised rotation and translation that bring the rest onto their tangent planes.
/// The scale stays `start`'s: freed, it traded size for distance from the surface and slid the
/// markers of one ICT face a millimetre farther from their vertices on another. Returns the
/// closest iterate and the rms distance of its kept points from the surface.
pub fn refine(index: &SurfaceIndex, points: &[[f64; 3]], start: Similarity) -> (Similarity, f64) {
    refine_for(index, points, start, ITERATIONS)
}

/// [`refine`] for at most `iterations` steps.
fn refine_for(index: &SurfaceIndex, points: &[[f64; 3]], start: Similarity, iterations: usize) -> (Similarity, f64) {
    let mut s = start;
    let mut rms = f64::INFINITY;
    // The closest iterate: a step of the linearised problem can overshoot.
    let mut best = (start, f64::INFINITY);
    let keep = ((points.len() as f64) * (1.0 - TRIM)).ceil() as usize;
    for _ in 0..iterations {
        let mut pairs: Vec<Pair> = points
            .iter()
            .filter_map(|p| {
                let x = v3(s.point(*p));
                index.closest_on(x).map(|(q, d, n)| (d, x, q, n))
            })
            .collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        pairs.truncate(keep);
        let now = (pairs.iter().map(|p| p.0 * p.0).sum::<f64>() / pairs.len().max(1) as f64).sqrt();
        let done = rms.is_finite() && (rms - now).abs() <= 1e-7 * (1.0 + rms);
        rms = now;
        if now < best.1 {
            best = (s, now);
        }
        if done || pairs.len() < 3 {
            break;
        }
        let mean = centroid(&pairs.iter().map(|p| p.1).collect::<Vec<_>>());
        let mut a = nalgebra::SMatrix::<f64, 6, 6>::zeros();
        let mut b = nalgebra::SVector::<f64, 6>::zeros();
        for (_, x, q, n) in &pairs {
            let r = x - mean;
            let mut j = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-r.cross_matrix()));
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
            let m = n * n.transpose() + Matrix3::identity() * POINT_WEIGHT;
            let jm = j.transpose() * m;
            a += jm * j;
            b -= jm * (x - q);
        }
        let Some(step) = a.lu().solve(&b) else { break };
        let omega = Vector3::new(step[0], step[1], step[2]);
        let shift = Vector3::new(step[3], step[4], step[5]);
        // x' = mean + turn (x - mean) + shift, with x = s R p + t.
        let turn = nalgebra::Rotation3::new(omega).into_inner();
        let rotation = turn * Matrix3::from_fn(|i, j| s.rotation[i][j]);
        let t = mean + turn * (v3(s.translation) - mean) + shift;
        s = Similarity {
            scale: s.scale,
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| rotation[(i, j)])),
            translation: t.into(),
        };
    }
    best
}

/// The rotation taking the `from` axes onto the `to` axes.
fn rotation_between(from: &Axes, to: &Axes) -> [[f64; 3]; 3] {
    let f = [from.left, from.up, from.forward];
    let t = [to.left, to.up, to.forward];
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| t[k][i] * f[k][j]).sum()))
}

/// Places the marker `shape` (one pose of the face markers, the capture's units) on `mesh` with no
/// marker bound: the similarity from the two faces' axes, `scale` mesh units per capture unit,
/// refined by ICP from starts over the mesh's height and both ways the mesh may face. `motion` is
/// each marker's motion over the take (any unit), which tells up from down.
pub fn align(mesh: &Mesh, index: &SurfaceIndex, shape: &[[f64; 3]], motion: &[f64], scale: f64) -> Result<Alignment> {
    let (capture, asymmetry) = capture_axes(shape, motion)?;
    let facing = mesh_axes(mesh);
    let turned = Axes { left: facing.left.map(|x| -x), up: facing.up, forward: facing.forward.map(|x| -x) };
    let points: Vec<Vector3<f64>> = shape.iter().map(|p| v3(*p)).collect();
    let c = centroid(&points);
    let spread = super::bind::rms_spread(shape);
    let forward = v3(capture.forward);
    let relief = (points.iter().map(|p| (p - c).dot(&forward).powi(2)).sum::<f64>() / points.len() as f64).sqrt();
    let vertices: Vec<Vector3<f64>> = (0..mesh.vertices()).map(|v| v3(mesh.position(v).map(f64::from))).collect();
    let mesh_centre = centroid(&vertices);
    let mut fits: Vec<(Similarity, f64)> = Vec::new();
    for axes in [facing, turned] {
        let rotation = rotation_between(&capture, &axes);
        let (up, forward) = (v3(axes.up), v3(axes.forward));
        let heights = vertices.iter().map(|v| (v - mesh_centre).dot(&up));
        let (low, high) = heights.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| (l.min(x), h.max(x)));
        let front = vertices.iter().map(|v| (v - mesh_centre).dot(&forward)).fold(f64::NEG_INFINITY, f64::max);
        let step = (0.4 * spread * scale).max((high - low) / 16.0);
        let mut h = low;
        while h <= high {
            let at = mesh_centre + up * h + forward * front;
            let mut s = Similarity { scale, rotation, translation: [0.0; 3] };
            let mapped = v3(s.point(c.into()));
            s.translation = (at - mapped).into();
            fits.push(refine_for(index, shape, s, FIRST_ITERATIONS));
            h += step;
        }
    }
    fits.sort_by(|a, b| a.1.total_cmp(&b.1));
    for fit in fits.iter_mut().take(FINISHED) {
        *fit = refine(index, shape, fit.0);
    }
    fits.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (similarity, rms) =
        *fits.first().ok_or_else(|| Error::Invalid("the mesh has no faces to place markers on".into()))?;
    let placed = v3(similarity.point(c.into()));
    // Another place: the face's centre a quarter of its spread away, or turned by 30 degrees.
    let turn = |s: &Similarity| {
        let trace: f64 =
            (0..3).map(|i| (0..3).map(|k| s.rotation[k][i] * similarity.rotation[k][i]).sum::<f64>()).sum();
        ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
    };
    let elsewhere = |s: &Similarity| {
        (v3(s.point(c.into())) - placed).norm() > 0.25 * spread * scale || turn(s) > 30f64.to_radians()
    };
    let runner_up = fits.iter().filter(|(s, _)| elsewhere(s)).map(|f| f.1).next();
    if rms > OFF_SURFACE * relief * scale {
        return Err(Error::Invalid(format!(
            "the capture's markers do not lie on the mesh: the best fit leaves them {:.0}% of the face's relief \
             from its surface; is the mesh a face with +Y up, and the capture a face?",
            100.0 * rms / (relief * scale)
        )));
    }
    if let Some(r) = runner_up.filter(|&r| r < AMBIGUOUS * rms) {
        return Err(Error::Invalid(format!(
            "the capture fits the mesh in two places almost equally well ({rms:.3} and {r:.3} RMS from the \
             surface): bind a few markers to vertices in [bind]"
        )));
    }
    Ok(Alignment { similarity, capture, mesh: facing, asymmetry, rms, runner_up })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Corner;

    /// A face-like height field (cm, +Y up, facing +Z): a dome with a nose and a chin.
    fn height(x: f64, y: f64) -> f64 {
        let dome = 6.0 * (1.0 - (x / 9.0).powi(2) - (y / 12.0).powi(2)).max(0.0).sqrt();
        dome + 2.5 * (-(x * x + (y - 1.0).powi(2)) / 2.0).exp() + 1.0 * (-(x * x / 8.0 + (y + 8.0).powi(2))).exp()
    }

    fn face() -> Mesh {
        let n = 61;
        let at = |i: usize| -9.0 + 18.0 * i as f64 / (n - 1) as f64;
        let mut mesh = Mesh::default();
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (at(i), at(j) * 12.0 / 9.0);
                mesh.positions.extend([x as f32, y as f32, height(x, y) as f32]);
            }
        }
        let corner = |v: usize| Corner { v: v as u32, vt: u32::MAX, vn: u32::MAX };
        let mut corners = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let v = j * n + i;
                corners.extend([
                    corner(v),
                    corner(v + 1),
                    corner(v + n + 1),
                    corner(v),
                    corner(v + n + 1),
                    corner(v + n),
                ]);
            }
        }
        mesh.groups.push(crate::mesh::Group { material: None, corners });
        mesh
    }

    #[test]
    fn a_face_capture_in_other_axes_and_units_lands_on_the_face_where_it_was_taken() {
        let mesh = face();
        let index = SurfaceIndex::new(&mesh.positions, &mesh.triangles());
        // Markers on a symmetric pattern over the face, in a capture that is millimetres, +Z up
        // and facing -Y, somewhere in the room; the jaw's move most.
        let on_face: Vec<[f64; 3]> = (-3..=3)
            .flat_map(|i| (-4..=4).map(move |j| (i as f64 * 2.2, j as f64 * 2.3)))
            .filter(|(x, y)| (x / 8.0).powi(2) + (y / 10.5).powi(2) < 1.0)
            .map(|(x, y)| [x, y, height(x, y)])
            .collect();
        let capture = Similarity {
            scale: 10.0,
            rotation: [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
            translation: [310.0, -120.0, 1650.0],
        };
        let shape: Vec<[f64; 3]> = on_face.iter().map(|p| capture.point(*p)).collect();
        let motion: Vec<f64> = on_face.iter().map(|p| 1.0 + (6.0 - p[1]).max(0.0)).collect();
        let found = align(&mesh, &index, &shape, &motion, 0.1).unwrap();
        let worst = on_face
            .iter()
            .zip(&shape)
            .map(|(truth, p)| v3(found.similarity.point(*p)) - v3(*truth))
            .map(|d| d.norm())
            .fold(0.0, f64::max);
        assert!(worst < 0.05, "a marker lands {worst} cm from where it was: {found:?}");
        assert!(found.asymmetry < 0.05, "{found:?}");
        assert!((found.capture.up[2] - 1.0).abs() < 1e-3 && (found.capture.forward[1] + 1.0).abs() < 1e-3, "{found:?}");
        // A flat sheet is no face: the markers cannot lie on it, and the fit says so.
        let mut sheet = mesh.clone();
        sheet.positions.chunks_exact_mut(3).for_each(|p| p[2] = 0.0);
        let index = SurfaceIndex::new(&sheet.positions, &sheet.triangles());
        let err = align(&sheet, &index, &shape, &motion, 0.1).unwrap_err().to_string();
        assert!(err.contains("do not lie on the mesh"), "{err}");
    }
}
