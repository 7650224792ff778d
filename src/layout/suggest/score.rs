//! How well a layout's regions reconstruct frames they were not fitted on: the held-out
//! truncation error that chooses between suggestions and compares one with a hand-written
//! layout.

use crate::error::Result;
use crate::layout::Layout;
use crate::mocap::Take;
use crate::model::Model;

/// The RMSE (3D distance per marker sample, take units) of each region's kept components on the
/// frames from `split` on, fitted on the frames before it, over the held-out frames where the
/// region has every marker. `take` is stabilized.
pub fn held_out_rmse(take: &Take, layout: &Layout, split: usize) -> Result<f64> {
    let model = Model::fit(take, layout, Some(0..split))?;
    let resolved = layout.resolve(take)?;
    let (mut sse, mut samples) = (0.0f64, 0usize);
    let mut x = Vec::new();
    for (space, markers) in model.regions.iter().zip(&resolved.regions) {
        let d = space.dims();
        for f in split..take.frames {
            if !markers.iter().all(|&m| take.is_valid(f, m)) {
                continue;
            }
            x.clear();
            for (k, &m) in markers.iter().enumerate() {
                let p = take.position(f, m);
                x.extend((0..3).map(|a| p[a] as f64 - space.mean[k * 3 + a]));
            }
            let mut residual = x.iter().map(|v| v * v).sum::<f64>();
            for j in 0..space.components() {
                let w: f64 = space.vector(j).iter().zip(&x).map(|(b, v)| b * v).sum();
                residual -= w * w;
            }
            sse += residual.max(0.0);
            samples += d / 3;
        }
    }
    Ok((sse / samples.max(1) as f64).sqrt())
}
