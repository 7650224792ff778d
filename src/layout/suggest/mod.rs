//! A layout suggested from the capture itself: which markers move rigidly with the skull (the
//! head set), which move together (the regions and their components), and which regions drive
//! which (the hierarchy). Each choice keeps the figure that decided it, for the commented file
//! `orthoblend layout suggest` writes ([`Suggestion::to_toml`]).

mod bind;
pub mod choose;
pub mod head;
pub mod hierarchy;
pub mod names;
pub mod regions;
pub mod score;
mod write;

pub use bind::{units_from_size, PlacedMarker, SuggestedBinding};
pub use choose::{Chosen, Tried};
pub use head::HeadSet;

use crate::error::{Error, Result};
use crate::layout::Layout;
use crate::mocap::{stabilize, Take};
use crate::model::Model;

/// Counts of regions tried: from four to sixteen, as far as the markers allow.
const COUNTS: std::ops::RangeInclusive<usize> = 4..=16;

/// What a suggestion may be told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Components over all regions (default: the paper's 30).
    pub budget: usize,
    /// Regions, instead of the count chosen on held-out frames.
    pub regions: Option<usize>,
}

impl Default for Options {
    fn default() -> Options {
        Options { budget: choose::PAPER_BUDGET, regions: None }
    }
}

/// A suggested layout with the evidence behind each of its choices.
#[derive(Debug, Clone)]
pub struct Suggestion {
    /// The layout, as `build` and `analyze` read it.
    pub layout: Layout,
    /// Per take given, its frames and its rate.
    pub takes: Vec<(usize, f64)>,
    /// The markers' labels (the first take's order), which the head set's indices index.
    pub labels: Vec<String>,
    /// The head set of the takes together (its slow residuals are the first take's).
    pub head: HeadSet,
    /// The regions and components chosen, and every count tried.
    pub chosen: Chosen,
    /// Per region, the share of its variance its components explain.
    pub explained: Vec<f64>,
    /// The model of the suggested layout over every take, for the figures of the nodes.
    pub model: Model,
    /// Poses of the first take (stabilized, the model's markers), each with its frame: what
    /// binding to a mesh looks for the mesh's rest among.
    pub poses: Vec<(usize, Vec<[f64; 3]>)>,
    /// The face's axes the regions were named by and each region's mirror image, when the
    /// markers gave the axes.
    pub named: Option<names::Named>,
    /// The markers on a mesh, once [`Suggestion::bind`] put them there.
    pub binding: Option<SuggestedBinding>,
}

/// Suggests a layout from `takes` of one marker set (the first take's labels; each other take
/// has them all): see the module's comment. A marker joins the head set only if it is still in
/// every take, so a take whose forehead never moves is corrected by one whose forehead does.
pub fn suggest(takes: &[Take], opts: &Options) -> Result<Suggestion> {
    let first = takes.first().ok_or_else(|| Error::Invalid("a layout is suggested from one take or more".into()))?;
    let labels = first.labels.clone();
    let mut aligned = Vec::with_capacity(takes.len());
    for (k, t) in takes.iter().enumerate() {
        let order: Vec<usize> = labels
            .iter()
            .map(|l| {
                t.marker(l).map_err(|_| Error::Invalid(format!("take {} has no marker '{l}' of the first take", k + 1)))
            })
            .collect::<Result<_>>()?;
        let mut t = t.select(&order);
        t.relabel_units(first.units);
        aligned.push(t);
    }
    let mut head = head::find(&aligned[0])?;
    let mut still = head.markers.clone();
    for t in &aligned[1..] {
        let other = head::find(t)?;
        still.retain(|m| other.markers.contains(m));
    }
    if still.len() < 3 {
        return Err(Error::Invalid(
            "the takes share fewer than three markers that move rigidly together in each".into(),
        ));
    }
    if still != head.markers {
        head = head::describe(&aligned[0], still)?;
    }
    // The takes stabilized onto the first's head frame, one after another, for the regions.
    let mut stable = Take::empty(labels.clone(), first.rate, first.units, 0);
    let reference = stabilize::estimate(&aligned[0], &head.markers)?.reference;
    for t in &mut aligned {
        let motion = stabilize::estimate_onto(t, &head.markers, &reference)?;
        stabilize::remove(t, &motion)?;
        stable.positions.extend_from_slice(&t.positions);
        stable.valid.extend_from_slice(&t.valid);
        stable.frames += t.frames;
    }
    let face: Vec<usize> = (0..labels.len()).filter(|m| !head.markers.contains(m)).collect();
    let clustering = regions::cluster(&stable, &face)?;
    let counts = match opts.regions {
        Some(n) => n..=n,
        None => *COUNTS.start()..=(*COUNTS.end()).min(face.len() / 2),
    };
    let chosen = choose::choose(&stable, &head.markers, &clustering, counts, opts.budget)?;
    let mut layout = choose::layout(&stable, &head.markers, &chosen.regions, &chosen.components);
    layout.mocap_units = Some(first.units);
    layout.nodes = hierarchy::nodes(&clustering, &layout.regions, &chosen.regions);
    let named = names::name(&stable, &chosen.regions, &mut layout);
    let model = Model::fit(&stable, &layout, None)?;
    let explained = model.regions.iter().map(|r| r.explained(r.components())).collect();
    let poses = poses(&stable, aligned[0].frames, &model.markers);
    let takes = takes.iter().map(|t| (t.frames, t.rate)).collect();
    Ok(Suggestion { layout, takes, labels, head, chosen, explained, model, poses, named, binding: None })
}

/// Up to [`bind::POSES`] frames, evenly spaced over the first `frames` of `take`, that see every
/// marker of `markers`, with those markers' positions.
fn poses(take: &Take, frames: usize, markers: &[String]) -> Vec<(usize, Vec<[f64; 3]>)> {
    let Ok(order) = markers.iter().map(|l| take.marker(l)).collect::<Result<Vec<usize>>>() else {
        return Vec::new();
    };
    let seen: Vec<usize> = (0..frames).filter(|&f| order.iter().all(|&m| take.is_valid(f, m))).collect();
    let step = seen.len().div_ceil(bind::POSES).max(1);
    seen.iter()
        .step_by(step)
        .map(|&f| (f, order.iter().map(|&m| take.position(f, m).map(f64::from)).collect()))
        .collect()
}
