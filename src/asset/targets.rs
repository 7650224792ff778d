//! Which of an asset's morph targets shows which blendshape of its model: matched by name, once,
//! when the asset is read, so that every stage of the way back uses the same matching.

use std::collections::HashMap;

/// The matching of a model's blendshapes and an asset's targets, both ways. A name that occurs
/// twice matches its first occurrence.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TargetMap {
    /// Per blendshape (model order), the asset target of the same name.
    pub of_blendshape: Vec<Option<usize>>,
    /// Per asset target, the blendshape of the same name.
    pub of_target: Vec<Option<usize>>,
}

impl TargetMap {
    /// Matches `blendshapes` (model order) with `targets` (asset order) by name.
    pub fn new(blendshapes: &[String], targets: &[String]) -> TargetMap {
        fn first(names: &[String]) -> HashMap<&str, usize> {
            let mut at = HashMap::with_capacity(names.len());
            for (i, n) in names.iter().enumerate() {
                at.entry(n.as_str()).or_insert(i);
            }
            at
        }
        let (in_targets, in_blendshapes) = (first(targets), first(blendshapes));
        TargetMap {
            of_blendshape: blendshapes.iter().map(|n| in_targets.get(n.as_str()).copied()).collect(),
            of_target: targets.iter().map(|n| in_blendshapes.get(n.as_str()).copied()).collect(),
        }
    }

    /// Model-order values from asset-order ones: 0 for a blendshape the asset has no target for.
    pub fn to_model<T: Copy + Default>(&self, asset: &[T], out: &mut [T]) {
        for (o, i) in out.iter_mut().zip(&self.of_blendshape) {
            *o = i.map_or(T::default(), |i| asset[i]);
        }
    }

    /// Asset-order values from model-order ones: 0 for a target that shows no blendshape.
    pub fn to_targets<T: Copy + Default>(&self, model: &[T], out: &mut [T]) {
        for (o, j) in out.iter_mut().zip(&self.of_target) {
            *o = j.map_or(T::default(), |j| model[j]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_match_blendshapes_by_name_both_ways() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let m = TargetMap::new(&s(&["jaw_1", "jaw_2", "lip_1"]), &s(&["lip_1", "extra", "jaw_1", "lip_1"]));
        assert_eq!(m.of_blendshape, vec![Some(2), None, Some(0)]);
        assert_eq!(m.of_target, vec![Some(2), None, Some(0), Some(2)]);
        let mut out = [9.0; 3];
        m.to_model(&[1.0, 2.0, 3.0, 4.0], &mut out);
        assert_eq!(out, [3.0, 0.0, 1.0]);
        let mut back = [9.0; 4];
        m.to_targets(&[1.0, 2.0, 3.0], &mut back);
        assert_eq!(back, [3.0, 0.0, 1.0, 3.0]);
    }
}
