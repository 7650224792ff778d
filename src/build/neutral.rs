//! The actor's neutral face: the marker shape at a frame (or averaged over a still span) where
//! the actor holds a neutral expression, as every facial pipeline asks for a calibration pose.
//! With it, marker displacements from the neutral carry the actor's motion onto a character
//! without the actor's face shape.

use serde::Serialize;

use crate::error::{Error, Result};
use crate::layout::Neutral;
use crate::mocap::Take;
use crate::model::{Model, Weights};

/// The neutral the build used.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NeutralReport {
    /// As asked for.
    pub asked: Neutral,
    /// The frames averaged, first and last (inclusive).
    pub frames: [usize; 2],
    /// Markers with no valid sample there, taken from the model's reconstruction of those frames.
    pub filled: Vec<String>,
}

/// The neutral marker shape in the stabilized capture frame (model order, model units): per
/// marker, the mean of its valid samples over the neutral frames, or of the model's
/// reconstruction from `weights` where it has none.
pub(super) fn neutral_shape(
    take: &Take,
    model: &Model,
    weights: &Weights,
    neutral: Neutral,
) -> Result<(Vec<[f64; 3]>, NeutralReport)> {
    let (from, to) = match neutral {
        Neutral::At(t) => (t, t),
        Neutral::Span(a, b) => (a, b),
    };
    let last = take.frames.checked_sub(1).ok_or_else(|| Error::Invalid("the take has no frames".into()))?;
    if to > take.duration() {
        return Err(Error::Invalid(format!(
            "the neutral at {neutral} is past the end of the take ({:.3} s)",
            take.duration()
        )));
    }
    let frames = match neutral {
        Neutral::At(t) => {
            let f = ((t * take.rate).round() as usize).min(last);
            [f, f]
        }
        Neutral::Span(..) => {
            [((from * take.rate).ceil() as usize).min(last), ((to * take.rate).floor() as usize).min(last)]
        }
    };
    if frames[1] < frames[0] {
        return Err(Error::Invalid(format!("the neutral span {neutral} holds no frame of the take")));
    }
    let idx = model.marker_indices(take)?;
    let m = take.markers();
    let mut sum = vec![[0.0f64; 3]; idx.len()];
    let mut count = vec![0usize; idx.len()];
    for f in frames[0]..=frames[1] {
        for (i, &k) in idx.iter().enumerate() {
            if take.valid[f * m + k] {
                let p = take.position(f, k);
                (0..3).for_each(|a| sum[i][a] += p[a] as f64);
                count[i] += 1;
            }
        }
    }
    let mut filled = Vec::new();
    if count.contains(&0) {
        let mut recon = vec![[0.0f64; 3]; idx.len()];
        let n = frames[1] - frames[0] + 1;
        for f in frames[0]..=frames[1] {
            let w: Vec<f64> = weights.frame(f).iter().map(|&x| if x.is_finite() { x as f64 } else { 0.0 }).collect();
            for (r, p) in recon.iter_mut().zip(model.shape(&w).chunks_exact(3)) {
                (0..3).for_each(|a| r[a] += p[a] / n as f64);
            }
        }
        for (i, c) in count.iter_mut().enumerate().filter(|(_, c)| **c == 0) {
            sum[i] = recon[i];
            *c = 1;
            filled.push(model.markers[i].clone());
        }
    }
    let shape = sum.iter().zip(&count).map(|(s, &c)| s.map(|x| x / c as f64)).collect();
    Ok((shape, NeutralReport { asked: neutral, frames, filled }))
}
