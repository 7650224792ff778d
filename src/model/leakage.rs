//! How far an edit of one region moves the others when it propagates. Each blendshape is
//! edited by +1 sigma at the mean face and propagated by each estimator; the report is what
//! that gives the other regions. An estimator should move the regions the capture moves with
//! the edited one, and leave the rest: a jaw edit that moves an eyebrow is leakage.

use serde::Serialize;

use super::{Estimator, Model};
use crate::error::Result;

/// What one estimator did to the regions an edit did not touch.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Moved {
    /// The largest weight it gave another region's blendshape (sigmas, absolute).
    pub largest: f64,
    /// That blendshape.
    pub at: String,
    /// The largest marker motion outside the edited region (capture units).
    pub largest_motion: f64,
    /// The marker that moved so.
    pub marker: String,
}

/// A +1 sigma edit of one blendshape, propagated.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Leak {
    /// The blendshape edited.
    pub blendshape: String,
    /// The motion the edit itself gives its own region's largest-moving marker (capture units),
    /// to set the others' against.
    pub own_motion: f64,
    /// What projection did.
    pub projection: Moved,
    /// What the conditional estimator did.
    pub conditional: Moved,
}

/// The leakage of every blendshape of `model`, in the order of the weights.
pub fn leakage(model: &Model) -> Result<Vec<Leak>> {
    let names = model.blendshape_names();
    let wo = model.weight_offsets();
    let zeros = vec![0.0; names.len()];
    let free = vec![false; model.regions.len()];
    let x0 = model.shape(&zeros);
    let mut out = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let r = wo.partition_point(|&o| o <= i) - 1;
        let own = (model.offsets[r] / 3, model.offsets[r + 1] / 3);
        let mut after = zeros.clone();
        after[i] = 1.0;
        let moved = |estimator: Estimator| -> Result<Moved> {
            let w = model.propagate(&zeros, &after, &free, estimator.into(), 0.0)?;
            let (mut largest, mut at) = (0.0, 0);
            for (j, v) in w.iter().enumerate().filter(|(j, _)| !(wo[r]..wo[r + 1]).contains(j)) {
                if v.abs() > largest {
                    (largest, at) = (v.abs(), j);
                }
            }
            let (largest_motion, m) = farthest(&x0, &model.shape(&w), |m| !(own.0..own.1).contains(&m));
            let marker = model.markers.get(m).cloned().unwrap_or_default();
            Ok(Moved { largest, at: names[at].clone(), largest_motion, marker })
        };
        let own_motion = farthest(&x0, &model.shape(&after), |m| (own.0..own.1).contains(&m)).0;
        out.push(Leak {
            blendshape: name.clone(),
            own_motion,
            projection: moved(Estimator::Projection)?,
            conditional: moved(Estimator::Conditional)?,
        });
    }
    Ok(out)
}

/// The largest marker motion from `x0` to `x1` among the markers `keep` takes, and its marker.
fn farthest(x0: &[f64], x1: &[f64], keep: impl Fn(usize) -> bool) -> (f64, usize) {
    let points = x0.chunks_exact(3).zip(x1.chunks_exact(3)).enumerate().filter(|(m, _)| keep(*m));
    points
        .map(|(m, (a, b))| ((0..3).map(|k| (b[k] - a[k]).powi(2)).sum::<f64>().sqrt(), m))
        .fold((0.0, 0), |best, x| if x.0 > best.0 { x } else { best })
}
