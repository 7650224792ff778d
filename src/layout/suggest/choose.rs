//! The number of regions and their components, chosen on held-out frames: for each count, the
//! clustering's regions with a budget of components spread where they carry the most variance,
//! fitted on the take's first 80% and scored on the rest. Fewer, larger regions always fit a
//! budget better (one region is the whole face's PCA); regions are what an animator edits, so
//! the count chosen is the largest whose held-out error is within [`TOLERANCE`] of the best.

use crate::error::Result;
use crate::layout::{Components, Layout, Region};
use crate::mocap::Take;

use super::regions::Clustering;
use super::score;

/// How much worse than the best count's held-out error the chosen count may be.
pub const TOLERANCE: f64 = 0.05;

/// The paper's components: ten regions of three.
pub const PAPER_BUDGET: usize = 30;

/// One count of regions tried.
#[derive(Debug, Clone, PartialEq)]
pub struct Tried {
    /// Regions.
    pub count: usize,
    /// Held-out truncation RMSE (take units, per marker).
    pub rmse: f64,
}

/// The regions chosen, with the evidence.
#[derive(Debug, Clone, PartialEq)]
pub struct Chosen {
    /// Per region, its markers (indices into the take).
    pub regions: Vec<Vec<usize>>,
    /// Per region, its components.
    pub components: Vec<usize>,
    /// Held-out truncation RMSE of the choice.
    pub rmse: f64,
    /// Every count tried.
    pub tried: Vec<Tried>,
}

/// A layout of `regions` (indices into `take`) with `components`, stabilized by `head`, named
/// `region_1`, `region_2`, ... in order.
pub fn layout(take: &Take, head: &[usize], regions: &[Vec<usize>], components: &[usize]) -> Layout {
    let labels = |m: &[usize]| m.iter().map(|&i| take.labels[i].clone()).collect::<Vec<_>>();
    Layout {
        mocap_units: None,
        mesh_units: None,
        stabilize: labels(head),
        regions: regions
            .iter()
            .zip(components)
            .enumerate()
            .map(|(i, (r, &k))| Region {
                name: format!("region_{}", i + 1),
                markers: labels(r),
                components: Components::Count(k),
            })
            .collect(),
        nodes: Vec::new(),
        bind: Default::default(),
        deform: Default::default(),
        attach: Vec::new(),
        transfer: Default::default(),
        offsets: Default::default(),
        rig: Default::default(),
        lines: Default::default(),
    }
}

/// Chooses among the counts `counts` of `clustering`'s regions of a stabilized `take` with
/// `budget` components in all (see the module's comment).
pub fn choose(
    take: &Take,
    head: &[usize],
    clustering: &Clustering,
    counts: std::ops::RangeInclusive<usize>,
    budget: usize,
) -> Result<Chosen> {
    let split = crate::model::holdout_split(take.frames, 0.8)?;
    let mut tried = Vec::new();
    let mut options = Vec::new();
    for count in counts {
        let regions = clustering.cut(count);
        if regions.len() != count || count > budget {
            continue;
        }
        let components = clustering.components(&regions, budget);
        let rmse = score::held_out_rmse(take, &layout(take, head, &regions, &components), split)?;
        tried.push(Tried { count, rmse });
        options.push((regions, components, rmse));
    }
    let best = options.iter().map(|o| o.2).fold(f64::INFINITY, f64::min);
    let pick = options
        .into_iter()
        .filter(|o| o.2 <= best * (1.0 + TOLERANCE))
        .max_by_key(|o| o.0.len())
        .ok_or_else(|| crate::error::Error::Invalid("no count of regions could be tried".into()))?;
    Ok(Chosen { regions: pick.0, components: pick.1, rmse: pick.2, tried })
}
