//! Where the markers a layout does not bind are placed from, without a neutral: the frame of the
//! take whose bound markers sit closest to their vertices. The take's mean is an expression,
//! which moves the markers along the skin (around the mouth by millimetres on an expressive
//! take); the frame most like the mesh at the bound markers is the take's nearest to the mesh's
//! own rest, and its marker shape puts the others where they sit on the skin.

use serde::Serialize;

use crate::layout::Layout;
use crate::mesh::{bind::distance, Mesh, Similarity};
use crate::model::{Model, Weights};

/// The frame the unbound markers were placed from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlacedFrom {
    /// The frame of the first take.
    pub frame: usize,
    /// Its time (s).
    pub time: f64,
    /// RMS distance of its bound markers from their vertices after the similarity (mm).
    pub residual_mm: f64,
}

/// Frames tried at most: a long take is sampled evenly.
const TRIED: usize = 20_000;

/// The frames of `weights` that [`rest_frame`] tries, every `step`th: what a build keeps of the
/// first take's weights (a few megabytes however long the take).
pub(super) fn sampled(weights: &Weights) -> (Weights, usize) {
    let step = weights.frames.div_ceil(TRIED).max(1);
    let values = (0..weights.frames).step_by(step).flat_map(|f| weights.frame(f).iter().copied()).collect();
    let frames = weights.frames.div_ceil(step);
    (Weights { names: weights.names.clone(), frames, values }, step)
}

/// The frame of `weights` (the first take's, sigmas, every `step`th frame of it) whose bound markers, reconstructed by the
/// model, fit their `mesh` vertices best by a similarity, and its whole marker shape (model
/// order); `None` with fewer than 4 bound markers. `to_mm` is millimetres per mesh unit.
pub(super) fn rest_frame(
    model: &Model,
    (weights, step): (&Weights, usize),
    mesh: &Mesh,
    layout: &Layout,
    (rate, to_mm): (f64, f64),
) -> Option<(PlacedFrom, Vec<[f64; 3]>)> {
    let bound: Vec<(usize, usize)> = model
        .markers
        .iter()
        .enumerate()
        .filter_map(|(k, l)| layout.bind.get(l).filter(|&&v| v < mesh.vertices()).map(|&v| (k, v)))
        .collect();
    if bound.len() < 4 || weights.frames == 0 {
        return None;
    }
    let (mean, shapes, d) = (model.mean(), model.blendshapes(), model.dims());
    let n = weights.names.len();
    let at = |f: usize, k: usize| -> [f64; 3] {
        let w = weights.frame(f);
        std::array::from_fn(|a| mean[k * 3 + a] + (0..n).map(|j| w[j] as f64 * shapes[j * d + k * 3 + a]).sum::<f64>())
    };
    let to: Vec<[f64; 3]> = bound.iter().map(|&(_, v)| mesh.position(v).map(f64::from)).collect();
    let residual = |f: usize| -> f64 {
        let from: Vec<[f64; 3]> = bound.iter().map(|&(k, _)| at(f, k)).collect();
        Similarity::fit(&from, &to).map_or(f64::INFINITY, |s| {
            let sum: f64 = from.iter().zip(&to).map(|(p, q)| distance(s.point(*p), *q).powi(2)).sum();
            (sum / from.len() as f64).sqrt()
        })
    };
    let (frame, r) =
        (0..weights.frames).map(|f| (f, residual(f))).min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))?;
    let shape = (0..model.markers.len()).map(|k| at(frame, k)).collect();
    let frame_of_take = frame * step;
    Some((PlacedFrom { frame: frame_of_take, time: frame_of_take as f64 / rate, residual_mm: r * to_mm }, shape))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_take_is_kept_every_so_many_frames() {
        let frames = 45_001;
        let values: Vec<f32> = (0..frames * 2).map(|i| i as f32).collect();
        let w = Weights { names: vec!["a_1".into(), "a_2".into()], frames, values };
        let (kept, step) = sampled(&w);
        assert_eq!((step, kept.frames), (3, 15_001));
        assert_eq!(kept.frame(15_000), w.frame(45_000));
        let short = Weights { names: w.names.clone(), frames: 10, values: w.values[..20].to_vec() };
        assert_eq!(sampled(&short), (short.clone(), 1));
    }
}
