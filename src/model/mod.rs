//! The orthogonal blendshape model (Li and Deng 2007): region PCA of the stabilized marker motion,
//! a hierarchy of PCA spaces above the regions for weight propagation, and weight curves.
//!
//! Model coordinates are the x, y, z of every modelled marker, region by region, in the take's
//! units, in the stabilized (head) frame. Region `i` keeps `k_i` eigenvectors `b_ij` with
//! standard deviations `sigma_ij`; blendshape `<region>_<j>` is the displacement
//! `sigma_ij * b_ij`, so a frame is
//!
//! ```text
//! markers = mean + sum_i sum_j w_ij * sigma_ij * b_ij
//! ```
//!
//! with weights `w` in standard deviations of the capture (1.0 = one sigma). Regions share no
//! markers and each region's eigenvectors are orthonormal, so all blendshapes are orthogonal.

mod analyze;
mod check;
mod curves;
mod leakage;
pub(crate) mod linalg;
mod pca;
mod projection;
mod propagate;
pub mod session;
mod shrinkage;
pub mod smooth;
mod subspace;
mod track;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use analyze::{
    analyze, analyze_takes, fit_new_takes, Analysis, ModelFit, NewTakeFit, SpaceReport, StabilizationReport, TakeFit,
};
pub(crate) use curves::worst_ratio;
pub use curves::CatmullRom;
pub use leakage::{leakage, Leak, Moved};
pub use pca::Moments;
pub use projection::{Projection, TruncationError};
pub use propagate::{
    held_out_check, holdout_split, propagation_check, Estimate, Estimator, PropagationCheck, RegionCheck,
};
pub use shrinkage::{checked_shrinkage, choose as choose_shrinkage, ShrinkageChoice, CHECK_FRAMES, SHRINKAGES};
use subspace::subspace;
pub use subspace::Subspace;
pub use track::{Interpolation, Track};

use crate::error::{Error, Result};
use crate::layout::Layout;
use crate::mocap::stabilize::HeadMotion;
use crate::mocap::{Take, Units};

/// A child in the hierarchy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Child {
    /// A leaf region (index into [`Model::regions`]).
    Region(usize),
    /// A node (index into [`Model::nodes`]).
    Node(usize),
}

/// An internal node of the hierarchy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    /// Its PCA space.
    pub space: Subspace,
    /// Its children.
    pub children: Vec<Child>,
}

/// The stabilization reference the model was built in: head markers and their reference shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stabilization {
    /// Labels of the stabilization markers.
    pub labels: Vec<String>,
    /// Their reference positions, `markers x 3`, in the model's units.
    pub reference: Vec<f32>,
}

impl From<&HeadMotion> for Stabilization {
    fn from(m: &HeadMotion) -> Self {
        Stabilization { labels: m.labels.clone(), reference: m.reference.clone() }
    }
}

/// The whole model: what a glTF asset carries so that it can be turned back into mocap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// The layout it was built from.
    pub layout: Layout,
    /// Modelled marker labels in model order (region by region).
    pub markers: Vec<String>,
    /// Start of each region's coordinates in model coordinates (`regions + 1` entries).
    pub offsets: Vec<usize>,
    /// Leaf regions, in layout order.
    pub regions: Vec<Subspace>,
    /// Hierarchy nodes, children before parents.
    pub nodes: Vec<Node>,
    /// Frame rate of the capture (Hz).
    pub rate: f64,
    /// Units of the capture and of every mean and basis.
    pub units: Units,
    /// The head-motion reference, when the take was stabilized.
    pub stabilization: Option<Stabilization>,
    /// The conditional estimator's shrinkage when an edit names none: a build chooses it on
    /// held-out frames ([`choose_shrinkage`]); 0 (none) for a model fitted otherwise and in
    /// assets that predate it.
    #[serde(default)]
    pub shrinkage: f64,
}

/// Per-frame blendshape weights, `frames x blendshapes`, in sigmas.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// Blendshape names, `<region>_<k>`.
    pub names: Vec<String>,
    /// Number of frames.
    pub frames: usize,
    /// `frames x names.len()` weights.
    pub values: Vec<f32>,
}

impl Weights {
    /// The weights of frame `f`.
    pub fn frame(&self, f: usize) -> &[f32] {
        let n = self.names.len();
        &self.values[f * n..(f + 1) * n]
    }
}

/// A model fitted on all frames of a take and one fitted on its first frames only, from one pass.
#[derive(Debug, Clone)]
pub struct Holdout {
    /// The model of all frames.
    pub all: Model,
    /// The model of the frames before the split.
    pub first: Model,
    /// Per node of `all`, the share of its covariance's variance that sat in negative
    /// eigenvalues and was set to zero. A node's covariance is assembled from pairwise-complete
    /// blocks (each pair of regions over the frames where both are complete), which need not be
    /// positive semi-definite when regions miss markers in different frames; clamping is the
    /// nearest positive semi-definite matrix, and this says how far that was.
    pub clamped: Vec<f64>,
}

impl Model {
    /// Fits the model to a stabilized take over the frames `train` (all frames when `None`).
    pub fn fit(take: &Take, layout: &Layout, train: Option<std::ops::Range<usize>>) -> Result<Model> {
        let resolved = layout.resolve(take)?;
        let range = train.unwrap_or(0..take.frames);
        let range = range.start.min(take.frames)..range.end.min(take.frames);
        let moments = pca::moments(take, &resolved.regions, &[range]);
        Ok(Model::from_moments(&moments[0], (take.rate, take.units), layout)?.0)
    }

    /// The moments of a stabilized take over all its frames (`regions` from [`Layout::resolve`]),
    /// about `centre` (an earlier take's [`Moments::centre`]) when given, to be summed over the
    /// takes of a session and fitted with [`Model::from_sum`].
    pub fn moments(take: &Take, regions: &[Vec<usize>], centre: Option<&[f64]>) -> Moments {
        // One range in, one set of moments out.
        let all = 0..take.frames;
        pca::moments_about(take, regions, &[all], centre).swap_remove(0)
    }

    /// The model of moments summed over takes, at the first take's `rate` and `units`, and per
    /// node the share of variance clamped (see [`Holdout::clamped`]).
    pub fn from_sum(moments: &Moments, rate: f64, units: Units, layout: &Layout) -> Result<(Model, Vec<f64>)> {
        Model::from_moments(moments, (rate, units), layout)
    }

    /// Fits the model on all frames and, from the same pass, on the first `split` frames only
    /// (for checks on the frames after it).
    pub fn fit_with_holdout(take: &Take, layout: &Layout, split: usize) -> Result<Holdout> {
        let resolved = layout.resolve(take)?;
        let (first, all) = pca::split_moments(take, &resolved.regions, split, None);
        let (first, all) = rayon::join(
            || Model::from_moments(&first, (take.rate, take.units), layout),
            || Model::from_moments(&all, (take.rate, take.units), layout),
        );
        let ((all, clamped), (first, _)) = (all?, first?);
        Ok(Holdout { all, first, clamped })
    }

    /// The model of these moments, and per node the share of variance clamped (see [`Holdout`]).
    fn from_moments(moments: &Moments, (rate, units): (f64, Units), layout: &Layout) -> Result<(Model, Vec<f64>)> {
        for (i, r) in layout.regions.iter().enumerate() {
            let n = moments.frames(i);
            if n < 2 {
                return Err(Error::Invalid(format!(
                    "region '{}' has {n} frames with all its markers; PCA needs at least 2",
                    r.name
                )));
            }
        }
        // The hierarchy first: each node's children and the leaves under it, in model order.
        let mut structure: Vec<(Vec<Child>, Vec<usize>)> = Vec::new();
        for n in &layout.nodes {
            let mut children = Vec::new();
            let mut leaves = Vec::new();
            for c in &n.children {
                if let Some(i) = layout.regions.iter().position(|r| &r.name == c) {
                    children.push(Child::Region(i));
                    leaves.push(i);
                } else if let Some(j) = layout.nodes.iter().take(structure.len()).position(|m| &m.name == c) {
                    children.push(Child::Node(j));
                    leaves.extend(structure[j].1.iter().copied());
                }
            }
            leaves.sort_unstable();
            structure.push((children, leaves));
        }
        // Then the eigendecomposition of every distinct set of regions, each on one core, in
        // parallel: a node over the same regions as a region or another node (a chain of
        // single-child nodes) has the same covariance, so it shares that decomposition.
        let mut sets: Vec<Vec<usize>> = (0..layout.regions.len()).map(|i| vec![i]).collect();
        let mut index: std::collections::HashMap<Vec<usize>, usize> =
            sets.iter().cloned().enumerate().map(|(k, s)| (s, k)).collect();
        let node_set: Vec<usize> = structure
            .iter()
            .map(|(_, leaves)| {
                *index.entry(leaves.clone()).or_insert_with(|| {
                    sets.push(leaves.clone());
                    sets.len() - 1
                })
            })
            .collect();
        let decompositions: Vec<(Vec<f64>, Vec<f64>, f64)> = sets
            .par_iter()
            .map(|set| {
                let d = set.iter().map(|&i| moments.mean(i).len()).sum();
                pca::eigen(&moments.covariance(set), d)
            })
            .collect();
        let spaces: Vec<(Subspace, f64)> = (0..layout.regions.len() + layout.nodes.len())
            .map(|s| match s.checked_sub(layout.regions.len()) {
                None => {
                    let r = &layout.regions[s];
                    subspace(&r.name, vec![s], moments.mean(s), &decompositions[s], moments.frames(s), r.components)
                }
                Some(j) => {
                    let (n, leaves) = (&layout.nodes[j], &structure[j].1);
                    let mean: Vec<f64> = leaves.iter().flat_map(|&i| moments.mean(i)).collect();
                    let frames = leaves.iter().map(|&i| moments.frames(i)).min().unwrap_or(0);
                    subspace(&n.name, leaves.clone(), mean, &decompositions[node_set[j]], frames, n.components)
                }
            })
            .collect();
        let mut spaces = spaces.into_iter();
        let regions: Vec<Subspace> = spaces.by_ref().take(layout.regions.len()).map(|(s, _)| s).collect();
        let (nodes, clamped): (Vec<Node>, Vec<f64>) =
            spaces.zip(structure).map(|((space, share), (children, _))| (Node { space, children }, share)).unzip();
        let model = Model {
            layout: layout.clone(),
            markers: layout.modelled_markers().iter().map(|s| s.to_string()).collect(),
            offsets: moments.offsets.clone(),
            regions,
            nodes,
            rate,
            units,
            stabilization: None,
            shrinkage: 0.0,
        };
        Ok((model, clamped))
    }

    /// Number of model coordinates.
    pub fn dims(&self) -> usize {
        *self.offsets.last().unwrap_or(&0)
    }

    /// Blendshape names, `<region>_<k>` with k from 1, region by region.
    pub fn blendshape_names(&self) -> Vec<String> {
        self.regions.iter().flat_map(|r| (1..=r.components()).map(move |k| format!("{}_{k}", r.name))).collect()
    }

    /// Start of each region's weights in a frame's weight vector (`regions + 1` entries).
    pub fn weight_offsets(&self) -> Vec<usize> {
        let mut o = vec![0];
        for r in &self.regions {
            o.push(o.last().copied().unwrap_or(0) + r.components());
        }
        o
    }

    /// The full mean shape in model coordinates.
    pub fn mean(&self) -> Vec<f64> {
        self.regions.iter().flat_map(|r| r.mean.iter().copied()).collect()
    }

    /// How much each marker moves (model order): its blendshape displacements' squares summed
    /// over the blendshapes, the take's variance about the mean that the model keeps.
    pub fn marker_motion(&self) -> Vec<f64> {
        let (shapes, d) = (self.blendshapes(), self.dims());
        (0..self.markers.len())
            .map(|m| shapes.chunks_exact(d.max(1)).map(|s| (0..3).map(|a| s[m * 3 + a].powi(2)).sum::<f64>()).sum())
            .collect()
    }

    /// Blendshape displacements, `blendshapes x dims` row-major: `sigma_ij * b_ij` embedded in
    /// model coordinates.
    pub fn blendshapes(&self) -> Vec<f64> {
        let d = self.dims();
        let mut out = Vec::new();
        for (i, r) in self.regions.iter().enumerate() {
            for j in 0..r.components() {
                let mut row = vec![0.0; d];
                for (c, v) in r.vector(j).iter().enumerate() {
                    row[self.offsets[i] + c] = v * r.sigmas[j];
                }
                out.extend(row);
            }
        }
        out
    }

    /// Largest `|B^T B - I|` over the unit eigenvectors of all regions together.
    pub fn orthogonality_error(&self) -> f64 {
        let d = self.dims();
        let mut unit: Vec<Vec<f64>> = Vec::new();
        for (i, r) in self.regions.iter().enumerate() {
            for j in 0..r.components() {
                let mut row = vec![0.0; d];
                row[self.offsets[i]..self.offsets[i + 1]].copy_from_slice(r.vector(j));
                unit.push(row);
            }
        }
        let mut worst = 0.0f64;
        for a in 0..unit.len() {
            for b in 0..=a {
                let dot: f64 = unit[a].iter().zip(&unit[b]).map(|(x, y)| x * y).sum();
                worst = worst.max((dot - if a == b { 1.0 } else { 0.0 }).abs());
            }
        }
        worst
    }

    /// Marker coordinates (model order) of one frame's weights.
    pub fn shape(&self, weights: &[f64]) -> Vec<f64> {
        let mut x = Vec::with_capacity(self.dims());
        self.shape_into(weights, &mut x);
        x
    }

    /// [`Model::shape`] into a buffer (cleared first), for loops over frames.
    pub fn shape_into(&self, weights: &[f64], x: &mut Vec<f64>) {
        x.clear();
        let mut at = 0;
        for r in &self.regions {
            let (d, start) = (r.dims(), x.len());
            x.extend_from_slice(&r.mean);
            for (j, s) in r.sigmas.iter().enumerate() {
                let s = weights[at + j] * s;
                for (xc, b) in x[start..start + d].iter_mut().zip(r.vector(j)) {
                    *xc += s * b;
                }
            }
            at += r.components();
        }
    }

    /// Indices into `take` of the modelled markers, in model order.
    pub fn marker_indices(&self, take: &Take) -> Result<Vec<usize>> {
        self.markers.iter().map(|m| take.marker(m)).collect()
    }
}
