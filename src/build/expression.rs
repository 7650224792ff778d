//! The expression a marker shape carries, fitted together with the capture-to-face similarity.
//! A real actor has no perfectly neutral frame and a take's mean is an expression too, so the
//! marker shape the similarity is fitted to is the face plus some expression. Fitting the
//! similarity and that expression together, in an expression space (the rig's shapes, or the
//! capture's own blendshapes), keeps the expression out of the similarity (a smile taken for a
//! larger scale, an open jaw for a tilt) and leaves a residual that only a different face
//! explains: the evidence for "the actor's own face" that a leftover expression cannot fake.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::error::{Error, Result};
use crate::mesh::Similarity;
use crate::rig::RigBasis;

/// An expression space at the markers.
pub(super) struct Space<'a> {
    /// Its columns at the markers for a similarity, `(markers x 3) x weights` row-major: what a
    /// unit weight moves each marker by in the face's frame, in the capture's millimetres.
    pub columns: &'a dyn Fn(&Similarity) -> Vec<f64>,
    /// Per weight, its range.
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    /// Ridge on the weights (the capture's mm²).
    pub ridge: f64,
}

/// The similarity and the shape's expression fitted together.
#[derive(Debug, Clone)]
pub(super) struct Fitted {
    /// Capture to face, with the expression taken out.
    pub similarity: Similarity,
    /// The expression's weights.
    pub weights: Vec<f64>,
    /// RMS distance (the capture's mm) of the fitted markers from the face with the expression:
    /// what no expression of the space explains.
    pub residual_mm: f64,
}

/// Gauss-Newton rounds: the weights are linear, only the similarity's rotation is not, so a few
/// rounds settle it.
const ROUNDS: usize = 6;

/// Stops the rounds once the similarity's correction moves no marker more than this (the
/// capture's mm).
const SETTLED_MM: f64 = 1e-6;

/// Fitted equations per unknown below which the fit is not tried: with few fitted markers (a
/// handful of landmarks) the space would explain any face as an expression.
const RICHNESS: usize = 2;

/// A range no similarity correction reaches: the correction's columns are unbounded.
const FREE: f64 = 1e6;

/// Fits `shape` (the capture's marker shape, stabilized) onto `target` (each marker's place on
/// the face without expression, in the face's frame) as the face plus an expression of `space`,
/// the similarity corrected from `start` at the same time. Each round solves the weights and a
/// small similarity correction (translation, rotation and scale, linearised) as one bounded
/// least squares over the markers `fitted` marks; `None` when they are too few for the space's
/// columns they see. `to_mm` is the capture's millimetres per unit of the face.
pub(super) fn fit(
    (shape, target, fitted): (&[[f64; 3]], &[[f64; 3]], &[bool]),
    start: Similarity,
    space: &Space,
    to_mm: f64,
) -> Result<Option<Fitted>> {
    let m = shape.len();
    let n = space.lo.len();
    let count = fitted.iter().filter(|f| **f).count();
    let first = (space.columns)(&start);
    let seen =
        (0..n).filter(|&j| (0..m).any(|k| fitted[k] && (0..3).any(|a| first[(k * 3 + a) * n + j] != 0.0))).count();
    if 3 * count < RICHNESS * (seen + 7) {
        return Ok(None);
    }
    let mut similarity = start;
    let mut weights = vec![0.0; n];
    for _ in 0..ROUNDS {
        let q: Vec<[f64; 3]> = shape.iter().map(|p| similarity.point(*p)).collect();
        let c = centroid((0..m).filter(|&k| fitted[k]).map(|k| q[k]));
        let spread = ((0..m).filter(|&k| fitted[k]).map(|k| norm2(sub(q[k], c))).sum::<f64>() / count as f64).sqrt();
        if spread.is_nan() || spread <= 0.0 {
            return Err(Error::Invalid("the fitted markers all sit at one point".into()));
        }
        let columns = (space.columns)(&similarity);
        let mut d = vec![0f32; m * 3];
        let mut b = Vec::with_capacity(m * 3 * (n + 7));
        for k in 0..m {
            let r = sub(q[k], c);
            for a in 0..3 {
                d[k * 3 + a] = ((q[k][a] - target[k][a]) * to_mm) as f32;
                b.extend_from_slice(&columns[(k * 3 + a) * n..(k * 3 + a + 1) * n]);
                // The correction moves the marker by t + omega x r + sigma r; its columns are
                // scaled to move the markers by 1 mm (translation) or 1 mm RMS (rotation, scale)
                // per unit.
                b.extend((0..3).map(|i| -f64::from(u8::from(i == a))));
                b.extend((0..3).map(|i| -cross(axis(i), r)[a] / spread));
                b.push(-r[a] / spread);
            }
        }
        let basis = RigBasis {
            names: (0..n + 7).map(|i| format!("column {i}")).collect(),
            markers: m,
            b,
            lo: space.lo.iter().copied().chain([-FREE; 7]).collect(),
            hi: space.hi.iter().copied().chain([FREE; 7]).collect(),
            lambda: space.ridge,
            sparsity: 0.0,
            exclusive: Vec::new(),
        };
        let solved = basis.solve(&d, fitted, 1)?;
        let (w, x) = solved.weights.split_at(n);
        weights = w.to_vec();
        let t = [x[0], x[1], x[2]].map(|v| v / to_mm);
        let omega = [x[3], x[4], x[5]].map(|v| v / (spread * to_mm));
        let sigma = x[6] / (spread * to_mm);
        similarity = corrected(&similarity, c, t, omega, sigma);
        if x.iter().map(|v| v.abs()).fold(0.0, f64::max) < SETTLED_MM {
            break;
        }
    }
    let columns = (space.columns)(&similarity);
    let sum: f64 = (0..m)
        .filter(|&k| fitted[k])
        .map(|k| {
            let q = similarity.point(shape[k]);
            (0..3)
                .map(|a| {
                    let row = &columns[(k * 3 + a) * n..(k * 3 + a + 1) * n];
                    let moved: f64 = row.iter().zip(&weights).map(|(b, w)| b * w).sum();
                    ((q[a] - target[k][a]) * to_mm - moved).powi(2)
                })
                .sum::<f64>()
        })
        .sum();
    Ok(Some(Fitted { similarity, weights, residual_mm: (sum / count as f64).sqrt() }))
}

/// Whether the face is the actor's, and its shape residual (the capture's mm): what no expression
/// explains once `fitted`, or `plain_mm`, the similarity fit's own, when there was too little to
/// fit. On the actor's face `similarity` becomes the one fitted with the expression taken out
/// and the expression's weights are returned.
pub(super) fn decide(fitted: Option<Fitted>, plain_mm: f64, similarity: &mut Similarity) -> (bool, f64, Vec<f64>) {
    let shape_mm = fitted.as_ref().map_or(plain_mm, |f| f.residual_mm);
    let actor = shape_mm <= super::ACTOR_RESIDUAL_MM;
    match fitted {
        Some(f) if actor => {
            *similarity = f.similarity;
            (actor, shape_mm, f.weights)
        }
        _ => (actor, shape_mm, Vec::new()),
    }
}

/// `s` followed by the correction: scale `1 + sigma` and rotation `omega` about `c`, then `t`.
fn corrected(s: &Similarity, c: [f64; 3], t: [f64; 3], omega: [f64; 3], sigma: f64) -> Similarity {
    let r = Rotation3::new(Vector3::from(omega)).into_inner();
    let rotation = r * Matrix3::from_fn(|i, j| s.rotation[i][j]);
    let c = Vector3::from(c);
    let translation = (1.0 + sigma) * (r * (Vector3::from(s.translation) - c)) + c + Vector3::from(t);
    Similarity {
        scale: s.scale * (1.0 + sigma),
        rotation: std::array::from_fn(|i| std::array::from_fn(|j| rotation[(i, j)])),
        translation: translation.into(),
    }
}

fn axis(i: usize) -> [f64; 3] {
    std::array::from_fn(|a| f64::from(u8::from(a == i)))
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| a[i] - b[i])
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn norm2(a: [f64; 3]) -> f64 {
    a.iter().map(|x| x * x).sum()
}

fn centroid(points: impl Iterator<Item = [f64; 3]>) -> [f64; 3] {
    let (mut sum, mut n) = ([0.0; 3], 0.0);
    for p in points {
        (0..3).for_each(|a| sum[a] += p[a]);
        n += 1.0;
    }
    sum.map(|x| x / n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A face of 12 markers, an expression space of two columns, and a shape that is the face
    /// with some of that expression seen through a similarity: the fit finds both.
    #[test]
    fn the_similarity_and_the_expression_are_recovered_together() {
        let face: Vec<[f64; 3]> = (0..12)
            .map(|i| {
                let a = i as f64 * 0.7;
                [0.05 * a.cos(), 0.04 * a.sin() + 0.01 * (i % 3) as f64, 0.02 * (i % 4) as f64]
            })
            .collect();
        // Column 0 opens the lower half (mm), column 1 widens the first four markers.
        let cols = |_: &Similarity| -> Vec<f64> {
            let mut b = vec![0.0; 12 * 3 * 2];
            for k in 0..12 {
                if face[k][1] < 0.0 {
                    b[(k * 3 + 1) * 2] = -4.0;
                }
                if k < 4 {
                    b[(k * 3) * 2 + 1] = 3.0 * face[k][0].signum();
                }
            }
            b
        };
        let truth = Similarity {
            scale: 0.001,
            rotation: [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],
            translation: [0.01, -0.02, 0.3],
        };
        let w = [0.6, 0.3];
        let b = cols(&truth);
        let posed: Vec<[f64; 3]> = (0..12)
            .map(|k| {
                std::array::from_fn(|a| {
                    face[k][a] + (b[(k * 3 + a) * 2] * w[0] + b[(k * 3 + a) * 2 + 1] * w[1]) / 1000.0
                })
            })
            .collect();
        let shape: Vec<[f64; 3]> = posed.iter().map(|q| truth.inverse_point(*q)).collect();
        let plain = Similarity::fit(&shape, &face).unwrap();
        let space = Space { columns: &cols, lo: vec![0.0; 2], hi: vec![1.0; 2], ridge: 1e-9 };
        let fitted = fit((&shape, &face, &[true; 12]), plain, &space, 1000.0).unwrap().unwrap();
        assert!(fitted.residual_mm < 1e-6, "{}", fitted.residual_mm);
        assert!(
            (fitted.weights[0] - 0.6).abs() < 1e-6 && (fitted.weights[1] - 0.3).abs() < 1e-6,
            "{:?}",
            fitted.weights
        );
        assert!((fitted.similarity.scale - 0.001).abs() < 1e-9);
        assert!((plain.scale - 0.001).abs() > 1e-6, "the plain fit takes the expression for scale");
    }
}
