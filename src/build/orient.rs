//! A fresh model's blendshapes turned to point the way a user expects. PCA fixes an
//! eigenvector's sign only by a convention of its numbers, so the same mouth opening came out
//! plus on one face and minus on another. Each blendshape whose plus breaks the rule of
//! [`motion::expected`] is flipped, with its weights and curve keys: the reconstruction is the
//! same, and plus opens the jaw on every face.

use crate::asset::motion;
use crate::asset::Clip;
use crate::mesh::Similarity;
use crate::model::Model;

/// Flips the blendshapes of `model` whose + breaks the rule; returns their indices in the
/// weights, for [`flip`] to turn the clips with.
pub(super) fn orient(model: &mut Model, similarity: &Similarity) -> Vec<usize> {
    let flipped: Vec<usize> = motion::shape_motions(model, similarity)
        .iter()
        .enumerate()
        .filter(|(_, m)| !motion::expected(m))
        .map(|(i, _)| i)
        .collect();
    let offsets = model.weight_offsets();
    for &i in &flipped {
        let r = offsets.partition_point(|&o| o <= i) - 1;
        let region = &mut model.regions[r];
        let d = region.dims();
        let k = i - offsets[r];
        region.basis[k * d..(k + 1) * d].iter_mut().for_each(|x| *x = -*x);
    }
    flipped
}

/// Negates the weights (frames and curve keys) of the `flipped` blendshapes in `clip`.
pub(super) fn flip(clip: &mut Clip, flipped: &[usize]) {
    if flipped.is_empty() {
        return;
    }
    let w = clip.weights.names.len();
    for row in clip.weights.values.chunks_exact_mut(w.max(1)) {
        flipped.iter().for_each(|&i| row[i] = -row[i]);
    }
    if let Some(c) = clip.curve.as_mut() {
        let n = c.channels.max(1);
        for v in [&mut c.values, &mut c.slopes, &mut c.out_slopes] {
            for row in v.chunks_exact_mut(n) {
                flipped.iter().for_each(|&i| row[i] = -row[i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oriented_blendshapes_follow_the_rule_and_reconstruct_the_same() {
        let sample = crate::sample::generate(7).unwrap();
        let model = Model::fit(&sample.take, &sample.layout, None).unwrap();
        let weights = model.project(&sample.take).unwrap().weights;
        let s = Similarity {
            scale: 1.0,
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation: [0.0; 3],
        };
        let clip = Clip { name: "take".into(), weights: weights.clone(), curve: None, rate: 60.0, head: None };
        let (mut oriented, mut clip) = (model.clone(), clip);
        let flipped = orient(&mut oriented, &s);
        flip(&mut clip, &flipped);
        assert!(!flipped.is_empty(), "PCA's own signs break the rule somewhere on the sample");
        // Every blendshape now follows the rule, and orienting again changes nothing.
        assert!(motion::shape_motions(&oriented, &s).iter().all(motion::expected));
        assert!(orient(&mut oriented.clone(), &s).is_empty());
        // Flipped or not, the markers of every frame are the same.
        let a = model.reconstruct(&weights).unwrap();
        let b = oriented.reconstruct(&clip.weights).unwrap();
        let worst = a.positions.iter().zip(&b.positions).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max);
        assert!(worst < 1e-3, "the reconstruction moved by {worst} mm");
    }
}
