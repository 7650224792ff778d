//! Hierarchical weight propagation (Li and Deng 2007, Algorithm 1, after Zhang et al. 2003,
//! "Geometry-driven photorealistic facial expression synthesis").
//!
//! An edit changes the weights of some regions; its marker displacement `dV` starts as the edit's
//! displacement. Starting at the edited leaves, the nodes above them are visited upward, then the
//! rest of the tree downward, each once. At each node the node's part of `dV` is re-estimated in
//! the node's PCA space and written back to the markers that are free: never to the edited
//! regions (the animator's edit sticks) nor to constrained ones (locks stick). Constrained leaves
//! are skipped. The result is projected back to the region weights.
//!
//! Two estimators at each node:
//! - `projection`: the orthogonal projection of `dV` onto the node's subspace (the paper's
//!   wording);
//! - `conditional`: the node's coefficients fitted to the fixed markers only (edited and
//!   constrained), regularised by the eigenvalues, predicting the free ones: the most likely
//!   completion under the node's Gaussian model. Nodes without fixed markers keep `dV` as is.
//!   The node's covariance can be shrunk toward a multiple of the identity (Ledoit and Wolf's
//!   target): a correlation of one take then carries less of an edit to markers it does not
//!   bind, at 1 none at all.

use rayon::prelude::*;
use serde::Serialize;

use super::{Child, Model, Subspace};
use crate::error::{Error, Result};
use crate::mocap::Take;

/// How a node re-estimates the displacement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Estimator {
    /// Orthogonal projection onto the node's subspace.
    #[default]
    Projection,
    /// Most likely completion of the free markers given the fixed ones.
    Conditional,
}

/// How each node re-estimates an edit's displacement: the estimator and, for the conditional
/// one, how far the nodes' covariances are shrunk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The estimator.
    pub estimator: Estimator,
    /// The conditional estimator's shrinkage, 0 to 1 (ignored by projection); `None` is the
    /// model's own ([`Model::shrinkage`]).
    pub shrinkage: Option<f64>,
}

impl From<Estimator> for Estimate {
    /// The estimator at the model's shrinkage.
    fn from(estimator: Estimator) -> Estimate {
        Estimate { estimator, shrinkage: None }
    }
}

impl std::str::FromStr for Estimator {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "projection" => Ok(Estimator::Projection),
            "conditional" => Ok(Estimator::Conditional),
            _ => Err(format!("unknown estimator '{s}' (expected projection or conditional)")),
        }
    }
}

impl Model {
    /// Index of the region named `name`.
    pub fn region(&self, name: &str) -> Result<usize> {
        self.regions
            .iter()
            .position(|r| r.name == name)
            .ok_or_else(|| Error::Invalid(format!("the model has no region '{name}'")))
    }

    /// Parent node of each region and of each node (`None` for roots).
    fn parents(&self) -> (Vec<Option<usize>>, Vec<Option<usize>>) {
        let mut regions = vec![None; self.regions.len()];
        let mut nodes = vec![None; self.nodes.len()];
        for (n, node) in self.nodes.iter().enumerate() {
            for c in &node.children {
                match *c {
                    Child::Region(i) => regions[i] = Some(n),
                    Child::Node(j) => nodes[j] = Some(n),
                }
            }
        }
        (regions, nodes)
    }

    /// Per region, whether any of its weights differ between `before` and `after` by more
    /// than `tolerance`.
    pub fn edited_regions(&self, before: &[f64], after: &[f64], tolerance: f64) -> Vec<bool> {
        let wo = self.weight_offsets();
        (0..self.regions.len()).map(|i| (wo[i]..wo[i + 1]).any(|j| (after[j] - before[j]).abs() > tolerance)).collect()
    }

    /// Propagates an edit of one frame. `before` are the frame's weights, `after` the same with
    /// the edit applied; regions whose weights differ by more than `tolerance` are the edited
    /// ones, and `constrained` (per region) lock regions in place. Returns the propagated weights.
    pub fn propagate(
        &self,
        before: &[f64],
        after: &[f64],
        constrained: &[bool],
        how: Estimate,
        tolerance: f64,
    ) -> Result<Vec<f64>> {
        self.propagate_with(before, after, constrained, how, tolerance, &mut Factors::default())
    }

    /// [`Model::propagate`] with the conditional estimator's systems kept in `factors` from
    /// one call to the next (frames edited alike share them).
    pub(super) fn propagate_with(
        &self,
        before: &[f64],
        after: &[f64],
        constrained: &[bool],
        how: Estimate,
        tolerance: f64,
        factors: &mut Factors,
    ) -> Result<Vec<f64>> {
        let n = self.weight_offsets()[self.regions.len()];
        if before.len() != n || after.len() != n || constrained.len() != self.regions.len() {
            return Err(Error::Invalid(format!(
                "propagation needs {n} weights and {} region flags",
                self.regions.len()
            )));
        }
        let wo = self.weight_offsets();
        let edited = self.edited_regions(before, after, tolerance);
        let fixed: Vec<bool> = edited.iter().zip(constrained).map(|(e, c)| *e || *c).collect();
        let x0 = self.shape(before);
        let x1 = self.shape(after);
        let mut dv: Vec<f64> = x1.iter().zip(&x0).map(|(a, b)| a - b).collect();
        if !edited.iter().any(|e| *e) {
            return Ok(after.to_vec());
        }
        let how = (how.estimator, how.shrinkage.unwrap_or(self.shrinkage));
        factors.reset_unless(&fixed, how.1, self.regions.len() + self.nodes.len());
        let r = self.regions.len();
        for step in self.visit_order(&edited) {
            match step {
                Child::Node(j) => self.estimate((r + j, &self.nodes[j].space), &mut dv, &fixed, how, factors),
                Child::Region(i) if !fixed[i] && how.0 == Estimator::Projection => {
                    self.estimate((i, &self.regions[i]), &mut dv, &fixed, how, factors)
                }
                Child::Region(_) => {}
            }
        }
        let x: Vec<f64> = x0.iter().zip(&dv).map(|(a, b)| a + b).collect();
        let mut w = self.weights_of_shape(&x);
        // Edited and constrained regions keep exactly their weights.
        for i in (0..self.regions.len()).filter(|&i| fixed[i]) {
            w[wo[i]..wo[i + 1]].copy_from_slice(&after[wo[i]..wo[i + 1]]);
        }
        Ok(w)
    }

    /// Per region, whether it is one of `names` (the regions an edit leaves locked); an unknown
    /// name is refused.
    pub fn constrained_regions(&self, names: &[String]) -> Result<Vec<bool>> {
        let mut constrained = vec![false; self.regions.len()];
        for c in names {
            constrained[self.region(c)?] = true;
        }
        Ok(constrained)
    }

    /// [`Model::propagate`] over many frames: rows of `before` and `after` are frames of weights
    /// (model order). Each frame with an edited region gets its propagated weights in `after`;
    /// the others are left as they are. Returns per frame the edited regions. Frames are
    /// independent, so they run in parallel with the same result on any thread count.
    pub fn propagate_frames(
        &self,
        before: &[f64],
        after: &mut [f64],
        constrained: &[bool],
        how: Estimate,
        tolerance: f64,
    ) -> Result<Vec<Vec<bool>>> {
        let n = self.weight_offsets()[self.regions.len()];
        if before.len() != after.len() || (n == 0 && !before.is_empty()) || !before.len().is_multiple_of(n.max(1)) {
            return Err(Error::Invalid(format!("propagation needs frames of {n} weights")));
        }
        after
            .par_chunks_mut(n.max(1))
            .zip(before.par_chunks(n.max(1)))
            .map_init(Factors::default, |factors, (after, before)| {
                let edited = self.edited_regions(before, after, tolerance);
                if edited.iter().any(|e| *e) {
                    let w = self.propagate_with(before, after, constrained, how, tolerance, factors)?;
                    after.copy_from_slice(&w);
                }
                Ok(edited)
            })
            .collect()
    }

    /// The visiting order: the ancestors of the edited leaves bottom-up, then every other node
    /// and leaf from the roots down, each once.
    fn visit_order(&self, edited: &[bool]) -> Vec<Child> {
        let (region_parent, node_parent) = self.parents();
        let mut seen_nodes = vec![false; self.nodes.len()];
        let mut up = Vec::new();
        for (i, _) in edited.iter().enumerate().filter(|(_, e)| **e) {
            let mut p = region_parent[i];
            while let Some(j) = p {
                if !seen_nodes[j] {
                    seen_nodes[j] = true;
                    up.push(j);
                }
                p = node_parent[j];
            }
        }
        // Children come before parents in `nodes`, so ascending index is bottom-up.
        up.sort_unstable();
        let mut order: Vec<Child> = up.iter().map(|&j| Child::Node(j)).collect();
        let mut stack: Vec<Child> =
            (0..self.nodes.len()).rev().filter(|&j| node_parent[j].is_none()).map(Child::Node).collect();
        stack.extend((0..self.regions.len()).rev().filter(|&i| region_parent[i].is_none()).map(Child::Region));
        let mut seen_regions = edited.to_vec();
        while let Some(c) = stack.pop() {
            match c {
                Child::Node(j) => {
                    if !seen_nodes[j] {
                        seen_nodes[j] = true;
                        order.push(c);
                    }
                    stack.extend(self.nodes[j].children.iter().rev().copied());
                }
                Child::Region(i) => {
                    if !seen_regions[i] {
                        seen_regions[i] = true;
                        order.push(c);
                    }
                }
            }
        }
        order
    }

    /// Re-estimates the part of `dv` in `space` and writes it back to the free regions.
    fn estimate(
        &self,
        (slot, space): (usize, &Subspace),
        dv: &mut [f64],
        fixed: &[bool],
        (estimator, shrinkage): (Estimator, f64),
        factors: &mut Factors,
    ) {
        let d = space.dims();
        let k = space.components();
        // The space's coordinates in model coordinates, and which are fixed.
        let mut coords = Vec::with_capacity(d);
        let mut is_fixed = Vec::with_capacity(d);
        for &i in &space.regions {
            for c in self.offsets[i]..self.offsets[i + 1] {
                coords.push(c);
                is_fixed.push(fixed[i]);
            }
        }
        let x: Vec<f64> = coords.iter().map(|&c| dv[c]).collect();
        let coef: Vec<f64> = match estimator {
            Estimator::Projection => (0..k).map(|j| space.vector(j).iter().zip(&x).map(|(b, v)| b * v).sum()).collect(),
            Estimator::Conditional => {
                let known: Vec<usize> = (0..d).filter(|&c| is_fixed[c]).collect();
                if known.is_empty() {
                    return;
                }
                let xk: Vec<f64> = known.iter().map(|&c| x[c]).collect();
                // Unsolvable only for non-finite edits: leave them as they are.
                let factor = factors.spaces[slot].get_or_insert_with(|| space.partial_factor(&known, shrinkage));
                match factor.as_deref().and_then(|f| space.partial_solve(f, &known, &xk)) {
                    Some(c) => c,
                    None => return,
                }
            }
        };
        for (c, (&mc, &fx)) in coords.iter().zip(&is_fixed).enumerate() {
            if !fx {
                dv[mc] = (0..k).map(|j| coef[j] * space.basis[j * d + c]).sum();
            }
        }
    }
}

/// The conditional estimator's factored systems, kept from one propagation to the next while
/// the fixed regions and the shrinkage stay the same: a node's system depends on which of its
/// markers are fixed, not on where the edit put them, so frames edited alike factor each node
/// once.
#[derive(Debug, Clone, Default)]
pub(super) struct Factors {
    fixed: Vec<bool>,
    shrinkage: f64,
    /// Per space (the regions, then the nodes), its factor once made; `None` inside when it has
    /// none (non-finite input).
    spaces: Vec<Option<Option<Vec<f64>>>>,
}

impl Factors {
    /// Forgets every factor unless they were made for `fixed` and `shrinkage` over `spaces`.
    fn reset_unless(&mut self, fixed: &[bool], shrinkage: f64, spaces: usize) {
        if self.fixed != fixed || self.shrinkage.to_bits() != shrinkage.to_bits() || self.spaces.len() != spaces {
            self.fixed.clear();
            self.fixed.extend_from_slice(fixed);
            self.shrinkage = shrinkage;
            self.spaces.clear();
            self.spaces.resize(spaces, None);
        }
    }
}

/// The propagation check of one edited region on held-out frames.
#[derive(Debug, Clone, Serialize)]
pub struct RegionCheck {
    /// The edited region.
    pub region: String,
    /// RMSE of the other regions' markers against the true frames with them at the mean.
    pub without: f64,
    /// The same after propagating the edit with the projection estimator.
    pub projection: f64,
    /// The same with the conditional estimator at the model's shrinkage.
    pub conditional: f64,
    /// The same with the conditional estimator at each of [`PropagationCheck::shrinkage`]'s.
    pub shrunk: Vec<f64>,
}

/// The paper's claim as a number: editing one region and propagating brings the rest of the face
/// closer to the truth than leaving it at the mean.
#[derive(Debug, Clone, Serialize)]
pub struct PropagationCheck {
    /// Frames the model was trained on (the first part of the take).
    pub train_frames: usize,
    /// Held-out frames tested.
    pub test_frames: usize,
    /// Per edited region.
    pub regions: Vec<RegionCheck>,
    /// The estimator with the lower mean RMSE over all regions (conditional at the model's
    /// shrinkage).
    pub better: Estimator,
    /// The conditional estimator at each shrinkage tried, and the best.
    pub shrinkage: super::ShrinkageChoice,
    /// How far a +1 sigma edit of each blendshape moves the other regions, per estimator.
    pub leaks: Vec<super::Leak>,
}

/// Where a take of `frames` frames splits into training and held-out frames at `train`.
pub fn holdout_split(frames: usize, train: f64) -> Result<usize> {
    let split = ((frames as f64) * train).round() as usize;
    if split < 2 || split >= frames {
        return Err(Error::Invalid(format!("cannot split {frames} frames at {train}")));
    }
    Ok(split)
}

/// Trains on the first `train` fraction of a stabilized take and tests on the rest: for each
/// region and each held-out frame, set that region to the frame's true weights and every other
/// region to its mean, propagate, and compare the other regions' markers with the frame.
pub fn propagation_check(
    take: &Take,
    layout: &crate::layout::Layout,
    train: f64,
    max_test_frames: usize,
) -> Result<PropagationCheck> {
    let split = holdout_split(take.frames, train)?;
    let model = Model::fit(take, layout, Some(0..split))?;
    held_out_check(&model, take, split, max_test_frames)
}

/// The propagation check of `model`, trained on the frames before `split`, on at most
/// `max_test_frames` evenly spread frames after it (only those are projected), with the
/// conditional estimator at the model's shrinkage and at each of [`super::SHRINKAGES`].
pub fn held_out_check(model: &Model, take: &Take, split: usize, max_test_frames: usize) -> Result<PropagationCheck> {
    let (take, truth) = super::shrinkage::held_out(model, take, split, max_test_frames)?;
    let grid = super::SHRINKAGES.map(|s| Estimate { estimator: Estimator::Conditional, shrinkage: Some(s) });
    // The model's own shrinkage is usually one of the grid's (0 for a fresh fit): its column
    // then serves for the conditional estimator as the model stands.
    let own = super::SHRINKAGES.iter().position(|&s| s.to_bits() == model.shrinkage.to_bits());
    let mut ways = vec![Estimator::Projection.into()];
    if own.is_none() {
        ways.push(Estimator::Conditional.into());
    }
    let at = ways.len() + 1;
    ways.extend(grid);
    let mut regions = Vec::new();
    for (i, rmse) in super::shrinkage::by_region(model, &take, &truth, &ways)?.into_iter().enumerate() {
        regions.push(RegionCheck {
            region: model.regions[i].name.clone(),
            without: rmse[0],
            projection: rmse[1],
            conditional: own.map_or(rmse[2], |j| rmse[at + j]),
            shrunk: rmse[at..].to_vec(),
        });
    }
    let mean = |f: &dyn Fn(&RegionCheck) -> f64| regions.iter().map(f).sum::<f64>() / regions.len().max(1) as f64;
    let better =
        if mean(&|r| r.conditional) < mean(&|r| r.projection) { Estimator::Conditional } else { Estimator::Projection };
    let rmse = (0..grid.len()).map(|j| mean(&|r| r.shrunk[j])).collect();
    let shrinkage = super::ShrinkageChoice::of(rmse, take.frames);
    let leaks = super::leakage(model)?;
    Ok(PropagationCheck { train_frames: split, test_frames: take.frames, regions, better, shrinkage, leaks })
}
