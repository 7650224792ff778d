//! Binding markers to the mesh: the similarity from the capture's (stabilized) marker shape to
//! the mesh, from the markers bound to vertices (Umeyama 1991), then every unbound marker placed
//! on the surface by non-rigid registration ([`super::register`]).
//!
//! The similarity (rotation, uniform scale, translation) absorbs different units (mocap mm, mesh
//! cm) and axes (mocap Z up, mesh Y up).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use super::obj::Mesh;
use super::register::{register, Placement, Registered, SurfaceIndex, STIFFNESS};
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

    /// The inverse of [`Similarity::point`]: `R^T (q - t) / s`.
    pub fn inverse_point(&self, q: [f64; 3]) -> [f64; 3] {
        let d: [f64; 3] = std::array::from_fn(|i| q[i] - self.translation[i]);
        std::array::from_fn(|j| (0..3).map(|i| self.rotation[i][j] * d[i]).sum::<f64>() / self.scale)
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
    /// Distance of the marker's shape from the surface (mesh units): a bound marker's from its
    /// vertex after the similarity, a placed one's after the registration's warp.
    pub distance: f64,
    /// For a marker `[bind]` does not name: what the registration did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub placed: Option<Placement>,
    /// Where the marker sits relative to its vertex (mesh units): its `[offset]` along the
    /// surface normal, zero for a marker on the skin.
    #[serde(skip)]
    pub lift: [f64; 3],
}

/// Which markers the capture-to-mesh similarity was fitted to, and how well it fits them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BindFit {
    /// `"rigid"`: the bound `[stabilize]` markers, which carry no expression; `"stillest"`: the
    /// bound face markers that move least over the take (fewer than 3 rigid markers are bound);
    /// `"neutral"`: every bound face marker at the actor's neutral pose.
    pub source: String,
    /// The markers fitted.
    pub markers: Vec<String>,
    /// RMS distance of the mapped markers from their vertices (mesh units).
    pub rms_residual: f64,
    /// The largest of those distances (mesh units).
    pub max_residual: f64,
    /// Why the rigid markers were not used, when they were bound but disagree with the mesh.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// The markers on the mesh and the map from the capture to the mesh.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Binding {
    /// Capture (stabilized, model units) to mesh (mesh units).
    pub similarity: Similarity,
    /// One per marker, in the given order.
    pub markers: Vec<BoundMarker>,
    /// What the similarity was fitted to.
    pub fit: BindFit,
}

/// The capture as binding sees it: the modelled markers' mean shape and how much each moves,
/// and the rigid head markers, all in the stabilized frame.
#[derive(Clone, Copy)]
pub struct BindInput<'a> {
    /// Modelled marker labels.
    pub labels: &'a [String],
    /// Their mean positions.
    pub mean: &'a [[f64; 3]],
    /// Their RMS motion about the mean (any unit; only the order matters).
    pub motion: &'a [f64],
    /// Rigid (`[stabilize]`) marker labels and positions; those not bound are ignored.
    pub rigid: &'a [(String, [f64; 3])],
    /// `mean` is the actor's neutral pose, free of expression: the similarity is fitted to every
    /// bound face marker.
    pub neutral: bool,
    /// How far each marker sits off the skin along the surface normal (mesh units), by label.
    pub offsets: &'a dyn Fn(&str) -> f64,
}

/// `labels` for a message: the first few, and how many more.
pub fn list_labels(labels: &[String]) -> String {
    const SHOWN: usize = 6;
    let mut s = labels.iter().take(SHOWN).cloned().collect::<Vec<_>>().join(", ");
    if labels.len() > SHOWN {
        s.push_str(&format!(" and {} more", labels.len() - SHOWN));
    }
    s
}

/// The rigid markers are not used when their fit's RMS residual exceeds this fraction of their
/// RMS spread on the mesh.
const RIGID_TOLERANCE: f64 = 0.1;

/// Euclidean distance of two points.
pub(crate) fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// RMS distance of points from their centroid.
pub(crate) fn rms_spread(points: &[[f64; 3]]) -> f64 {
    let n = points.len().max(1) as f64;
    let c = points.iter().fold([0.0; 3], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]);
    (points.iter().map(|p| distance(*p, c).powi(2)).sum::<f64>() / n).sqrt()
}

/// Fewest stillest face markers the similarity is fitted to when too few rigid markers are bound.
const STILLEST_MIN: usize = 8;

/// Binds markers to `mesh` using the `[bind]` vertices; needs at least 4 bound face markers.
///
/// The similarity from the capture to the mesh is fitted to markers that carry no expression, so
/// the capture's mean expression (an open mouth, say) is not absorbed into it: every bound face
/// marker when `mean` is a neutral pose, else the bound rigid head markers when there are 3 or
/// more, else the stillest half of the bound face markers (at least 8, or all of
/// them). Unbound markers are then projected to the surface.
pub fn bind(mesh: &Mesh, input: BindInput, vertices: &BTreeMap<String, usize>) -> Result<Binding> {
    let BindInput { labels, mean, motion, rigid, neutral, offsets } = input;
    let bound: Vec<(usize, usize)> =
        labels.iter().enumerate().filter_map(|(i, l)| vertices.get(l).map(|&v| (i, v))).collect();
    if bound.len() < 4 {
        return Err(Error::Invalid(format!(
            "binding needs at least 4 markers bound to vertices in [bind], the layout binds {}",
            bound.len()
        )));
    }
    let past = |label: &str, v: usize| {
        Error::Invalid(format!(
            "marker '{label}' is bound to vertex {v}, but the mesh has {} vertices",
            mesh.vertices()
        ))
    };
    if let Some(&(i, v)) = bound.iter().find(|(_, v)| *v >= mesh.vertices()) {
        return Err(past(&labels[i], v));
    }
    // Where a marker bound to vertex `v` sits: off the skin along the normal by its offset.
    let lifted = Lift::new(mesh, labels.iter().map(String::as_str).chain(rigid.iter().map(|r| r.0.as_str())), offsets);
    let at = |label: &str, v: usize| lifted.at(label, v);
    let rigid_bound: Vec<(&str, [f64; 3], usize)> =
        rigid.iter().filter_map(|(l, p)| vertices.get(l).map(|&v| (l.as_str(), *p, v))).collect();
    if let Some(&(l, _, v)) = rigid_bound.iter().find(|r| r.2 >= mesh.vertices()) {
        return Err(past(l, v));
    }
    let fit_to = |source: &str, pairs: &[(&str, [f64; 3], usize)]| -> Result<(Similarity, BindFit)> {
        let from: Vec<[f64; 3]> = pairs.iter().map(|p| p.1).collect();
        let to: Vec<[f64; 3]> = pairs.iter().map(|p| at(p.0, p.2)).collect();
        let similarity = Similarity::fit(&from, &to)?;
        let residuals: Vec<f64> = from.iter().zip(&to).map(|(a, b)| distance(similarity.point(*a), *b)).collect();
        let fit = BindFit {
            source: source.into(),
            markers: pairs.iter().map(|p| p.0.to_string()).collect(),
            rms_residual: (residuals.iter().map(|r| r * r).sum::<f64>() / residuals.len() as f64).sqrt(),
            max_residual: residuals.iter().copied().fold(0.0, f64::max),
            note: None,
        };
        Ok((similarity, fit))
    };
    let stillest = || {
        let mut still = bound.clone();
        still.sort_by(|a, b| motion[a.0].total_cmp(&motion[b.0]).then(a.0.cmp(&b.0)));
        let keep = (still.len() / 2).max(STILLEST_MIN).min(still.len());
        still.truncate(keep);
        still.sort_unstable();
        fit_to("stillest", &still.iter().map(|&(i, v)| (labels[i].as_str(), mean[i], v)).collect::<Vec<_>>())
    };
    let (similarity, fit) = if neutral {
        fit_to("neutral", &bound.iter().map(|&(i, v)| (labels[i].as_str(), mean[i], v)).collect::<Vec<_>>())?
    } else if rigid_bound.len() >= 3 {
        let (similarity, fit) = fit_to("rigid", &rigid_bound)?;
        // Rigid markers whose vertices disagree with their shape (a head band off the skin, a
        // careless binding) would tilt the whole face: fall back to the face markers.
        let spread = rms_spread(&rigid_bound.iter().map(|r| at(r.0, r.2)).collect::<Vec<_>>());
        if fit.rms_residual > RIGID_TOLERANCE * spread {
            let (similarity, mut still) = stillest()?;
            still.note = Some(format!(
                "the bound rigid markers {} fit the mesh only to {:.3} RMS ({:.0}% of their spread); \
                 fitted to the stillest face markers instead",
                list_labels(&fit.markers),
                fit.rms_residual,
                100.0 * fit.rms_residual / spread
            ));
            (similarity, still)
        } else {
            (similarity, fit)
        }
    } else {
        stillest()?
    };
    let markers = place(mesh, &similarity, (labels, mean), vertices, &lifted)?;
    Ok(Binding { similarity, markers, fit })
}

/// Every marker on the mesh: the bound ones at their vertices; the others registered onto the
/// surface ([`register`]), each given the free vertex nearest its surface point.
fn place(
    mesh: &Mesh,
    similarity: &Similarity,
    (labels, mean): (&[String], &[[f64; 3]]),
    vertices: &BTreeMap<String, usize>,
    lifted: &Lift,
) -> Result<Vec<BoundMarker>> {
    let at = |v: usize| Vector3::from(mesh.position(v).map(f64::from));
    let points: Vec<Vector3<f64>> = mean.iter().map(|p| Vector3::from(similarity.point(*p))).collect();
    let bound: Vec<Option<Vector3<f64>>> =
        labels.iter().map(|l| vertices.get(l).map(|&v| Vector3::from(lifted.at(l, v)))).collect();
    let surface = if bound.iter().all(Option::is_some) {
        let on = |(b, p): (&Option<Vector3<f64>>, &Vector3<f64>)| Registered {
            surface: b.unwrap_or(*p),
            lift: Vector3::zeros(),
            placement: None,
        };
        bound.iter().zip(&points).map(on).collect()
    } else {
        let index = SurfaceIndex::new(&mesh.positions, &mesh.triangles());
        let heights: Vec<f64> = labels.iter().map(|l| (lifted.offset)(l)).collect();
        register(&index, &points, (&bound, &heights), STIFFNESS)?
    };
    // Vertices already taken as feature points: a placed marker takes the nearest free one.
    let mut taken: std::collections::HashSet<u32> =
        labels.iter().filter_map(|l| vertices.get(l)).map(|&v| v as u32).collect();
    let mut markers = Vec::with_capacity(labels.len());
    for (i, label) in labels.iter().enumerate() {
        let Registered { surface: q, lift, placement: placed } = surface[i];
        let marker = match vertices.get(label) {
            Some(&v) => {
                let sits = lifted.at(label, v);
                let distance = (points[i] - Vector3::from(sits)).norm();
                let lift = [0, 1, 2].map(|a| sits[a] - at(v)[a]);
                BoundMarker { label: label.clone(), vertex: v as u32, bound: true, distance, placed: None, lift }
            }
            None => {
                let dist = |v: u32| (at(v as usize) - q).norm();
                let vertex = (0..mesh.vertices() as u32)
                    .filter(|v| !taken.contains(v))
                    .min_by(|&x, &y| dist(x).total_cmp(&dist(y)))
                    .ok_or_else(|| Error::Invalid("the mesh has fewer vertices than markers".into()))?;
                taken.insert(vertex);
                let distance = placed.map_or(0.0, |p| p.distance);
                BoundMarker { label: label.clone(), vertex, bound: false, distance, placed, lift: lift.into() }
            }
        };
        markers.push(marker);
    }
    Ok(markers)
}

/// Marker positions off the skin: a bound vertex lifted along its normal by the marker's offset.
struct Lift<'a> {
    mesh: &'a Mesh,
    offset: &'a dyn Fn(&str) -> f64,
    /// Vertex normals, when any marker is off the skin.
    normals: Option<Vec<f32>>,
}

impl<'a> Lift<'a> {
    fn new<'l>(mesh: &'a Mesh, mut labels: impl Iterator<Item = &'l str>, offset: &'a dyn Fn(&str) -> f64) -> Lift<'a> {
        let lifted = labels.any(|l| offset(l) != 0.0);
        let normals = lifted.then(|| super::vertex_normals(&mesh.positions, &mesh.triangles()));
        Lift { mesh, offset, normals }
    }

    /// Where marker `label` bound to vertex `v` sits.
    fn at(&self, label: &str, v: usize) -> [f64; 3] {
        let p = self.mesh.position(v).map(f64::from);
        match &self.normals {
            Some(n) => {
                let h = (self.offset)(label);
                [0, 1, 2].map(|a| p[a] + h * n[v * 3 + a] as f64)
            }
            None => p,
        }
    }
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
}
