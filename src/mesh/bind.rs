//! Binding markers to the mesh: the similarity from the capture's (stabilized) marker shape to
//! the mesh, from the markers bound to vertices (Umeyama 1991), then every unbound marker
//! projected to its closest point on the surface.
//!
//! The similarity (rotation, uniform scale, translation) absorbs different units (mocap mm, mesh
//! cm) and axes (mocap Z up, mesh Y up).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use super::obj::Mesh;
use crate::error::{Error, Result};

/// A similarity transform `q = scale * rotation * p + translation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Similarity {
    /// Uniform scale.
    pub scale: f64,
    /// Rotation, row-major.
    pub rotation: [[f64; 3]; 3],
    /// Translation.
    pub translation: [f64; 3],
}

impl Similarity {
    /// Applies the transform to a point.
    pub fn point(&self, p: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| {
            self.scale * (0..3).map(|j| self.rotation[i][j] * p[j]).sum::<f64>() + self.translation[i]
        })
    }

    /// Applies the linear part (rotation and scale) to a displacement.
    pub fn vector(&self, v: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| self.scale * (0..3).map(|j| self.rotation[i][j] * v[j]).sum::<f64>())
    }

    /// The least-squares similarity mapping `from` onto `to` (Umeyama 1991).
    pub fn fit(from: &[[f64; 3]], to: &[[f64; 3]]) -> Result<Similarity> {
        let n = from.len();
        if n < 3 || to.len() != n {
            return Err(Error::Invalid(format!("a similarity needs 3 or more point pairs, got {n}")));
        }
        let mx = from.iter().map(|p| Vector3::from(*p)).sum::<Vector3<f64>>() / n as f64;
        let my = to.iter().map(|p| Vector3::from(*p)).sum::<Vector3<f64>>() / n as f64;
        let mut cov = Matrix3::zeros();
        let mut var = 0.0;
        for (a, b) in from.iter().zip(to) {
            let (da, db) = (Vector3::from(*a) - mx, Vector3::from(*b) - my);
            cov += db * da.transpose();
            var += da.norm_squared();
        }
        cov /= n as f64;
        var /= n as f64;
        let svd = cov.svd(true, true);
        let (u, vt) = (
            svd.u.ok_or_else(|| Error::Invalid("SVD failed".into()))?,
            svd.v_t.ok_or_else(|| Error::Invalid("SVD failed".into()))?,
        );
        let d = svd.singular_values;
        let mut order = [0usize, 1, 2];
        order.sort_by(|&i, &j| d[j].total_cmp(&d[i]));
        if var <= 0.0 || d[order[1]] <= 1e-12 * d[order[0]].max(f64::MIN_POSITIVE) {
            return Err(Error::Invalid(
                "the bound markers are collinear or coincide; bind markers that span the face".into(),
            ));
        }
        let mut s = Matrix3::identity();
        s[(order[2], order[2])] = (u.determinant() * vt.determinant()).signum();
        let r = u * s * vt;
        let scale = (0..3).map(|i| d[i] * s[(i, i)]).sum::<f64>() / var;
        let t = my - r * mx * scale;
        Ok(Similarity {
            scale,
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
            translation: [t.x, t.y, t.z],
        })
    }
}

/// Where one marker sits on the mesh.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundMarker {
    /// The marker.
    pub label: String,
    /// Its feature-point vertex.
    pub vertex: u32,
    /// Whether `[bind]` named the vertex (otherwise it was projected to the closest surface point).
    pub bound: bool,
    /// Distance of the mapped mean marker from the surface (mesh units).
    pub distance: f64,
}

/// The markers on the mesh and the map from the capture to the mesh.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Binding {
    /// Capture (stabilized, model units) to mesh (mesh units).
    pub similarity: Similarity,
    /// One per marker, in the given order.
    pub markers: Vec<BoundMarker>,
}

/// Closest point to `p` on triangle `abc` (Ericson, Real-Time Collision Detection, 5.1.5).
fn closest_on_triangle(p: Vector3<f64>, a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>) -> Vector3<f64> {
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

/// Binds markers (`labels`, their mean positions in the capture) to `mesh` using the `[bind]`
/// vertices; needs at least 4 bound markers.
pub fn bind(mesh: &Mesh, labels: &[String], mean: &[[f64; 3]], vertices: &BTreeMap<String, usize>) -> Result<Binding> {
    let bound: Vec<(usize, usize)> =
        labels.iter().enumerate().filter_map(|(i, l)| vertices.get(l).map(|&v| (i, v))).collect();
    if bound.len() < 4 {
        return Err(Error::Invalid(format!(
            "binding needs at least 4 markers bound to vertices in [bind], the layout binds {}",
            bound.len()
        )));
    }
    if let Some(&(i, v)) = bound.iter().find(|(_, v)| *v >= mesh.vertices()) {
        return Err(Error::Invalid(format!(
            "marker '{}' is bound to vertex {v}, but the mesh has {} vertices",
            labels[i],
            mesh.vertices()
        )));
    }
    let at = |v: usize| mesh.position(v).map(f64::from);
    let from: Vec<[f64; 3]> = bound.iter().map(|&(i, _)| mean[i]).collect();
    let to: Vec<[f64; 3]> = bound.iter().map(|&(_, v)| at(v)).collect();
    let similarity = Similarity::fit(&from, &to)?;
    let triangles = mesh.triangles();
    // Vertices already taken as feature points: a projected marker takes the nearest free one.
    let mut taken: std::collections::HashSet<u32> = bound.iter().map(|&(_, v)| v as u32).collect();
    let mut markers = Vec::with_capacity(labels.len());
    for (i, label) in labels.iter().enumerate() {
        let p = Vector3::from(similarity.point(mean[i]));
        match vertices.get(label) {
            Some(&v) => markers.push(BoundMarker {
                label: label.clone(),
                vertex: v as u32,
                bound: true,
                distance: (p - Vector3::from(at(v))).norm(),
            }),
            None => {
                let mut best = (f64::INFINITY, Vector3::zeros());
                for t in &triangles {
                    let [a, b, c] = t.map(|v| Vector3::from(at(v as usize)));
                    let q = closest_on_triangle(p, a, b, c);
                    let d = (q - p).norm();
                    if d < best.0 {
                        best = (d, q);
                    }
                }
                // The feature point is the free vertex nearest the surface point.
                let q = best.1;
                let dist = |v: u32| (Vector3::from(at(v as usize)) - q).norm();
                let vertex = (0..mesh.vertices() as u32)
                    .filter(|v| !taken.contains(v))
                    .min_by(|&x, &y| dist(x).total_cmp(&dist(y)))
                    .ok_or_else(|| Error::Invalid("the mesh has fewer vertices than markers".into()))?;
                taken.insert(vertex);
                markers.push(BoundMarker { label: label.clone(), vertex, bound: false, distance: best.0 });
            }
        }
    }
    Ok(Binding { similarity, markers })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn umeyama_recovers_a_similarity() {
        let s = Similarity {
            scale: 0.1,
            rotation: [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],
            translation: [1.0, 2.0, 3.0],
        };
        let from: Vec<[f64; 3]> = (0..10).map(|i| [i as f64 * 3.0, (i * i) as f64, (i % 3) as f64 * 7.0]).collect();
        let to: Vec<[f64; 3]> = from.iter().map(|p| s.point(*p)).collect();
        let fit = Similarity::fit(&from, &to).unwrap();
        assert!((fit.scale - 0.1).abs() < 1e-12);
        for i in 0..3 {
            for j in 0..3 {
                assert!((fit.rotation[i][j] - s.rotation[i][j]).abs() < 1e-9);
            }
            assert!((fit.translation[i] - s.translation[i]).abs() < 1e-9);
        }
        assert!(Similarity::fit(&from[..2], &to[..2]).is_err());
    }

    #[test]
    fn closest_point_is_on_the_triangle() {
        let (a, b, c) = (Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0));
        let q = closest_on_triangle(Vector3::new(0.2, 0.2, 5.0), a, b, c);
        assert!((q - Vector3::new(0.2, 0.2, 0.0)).norm() < 1e-12);
        assert_eq!(closest_on_triangle(Vector3::new(-1.0, -1.0, 0.0), a, b, c), a);
        assert_eq!(closest_on_triangle(Vector3::new(2.0, 2.0, 0.0), a, b, c), Vector3::new(0.5, 0.5, 0.0));
    }
}
