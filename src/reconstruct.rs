//! Back from an asset to mocap: the weight curves evaluated at the capture's frame times, the
//! markers rebuilt with the model carried in the file, head motion re-applied from the `head`
//! node's animation, in the capture's own frame, units, labels and rate.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::gltf::Imported;
use crate::mocap::Take;

/// What reconstruction matched and filled in.
#[derive(Debug, Clone, Serialize)]
pub struct ReconstructReport {
    /// Frames written.
    pub frames: usize,
    /// Frame rate (Hz).
    pub rate: f64,
    /// The model's blendshapes that the asset has no target for (their weights are 0).
    pub missing: Vec<String>,
    /// Targets in the asset that the model does not know (ignored).
    pub extra: Vec<String>,
    /// Whether head motion was re-applied.
    pub head_motion: bool,
}

/// Rebuilds the take of an imported asset at `rate` (the capture's rate by default).
pub fn reconstruct(imported: &Imported, rate: Option<f64>) -> Result<(Take, ReconstructReport)> {
    let m = &imported.model.model;
    let rate = rate.unwrap_or(m.rate);
    if !(rate.is_finite() && rate > 0.0) {
        return Err(Error::Invalid(format!("frame rate {rate} is not positive")));
    }
    let names = m.blendshape_names();
    let index: Vec<Option<usize>> = names.iter().map(|n| imported.names.iter().position(|x| x == n)).collect();
    let missing: Vec<String> = names.iter().zip(&index).filter(|(_, i)| i.is_none()).map(|(n, _)| n.clone()).collect();
    let extra: Vec<String> = imported.names.iter().filter(|n| !names.contains(n)).cloned().collect();
    let end = imported.weights.times.last().copied().unwrap_or(0.0) as f64;
    let frames = (end * rate + 1e-6).floor() as usize + 1;
    // Stabilization markers that are not modelled are carried rigidly with the head.
    let stab = m.stabilization.as_ref();
    let rigid: Vec<(String, [f64; 3])> = stab
        .map(|s| {
            s.labels
                .iter()
                .enumerate()
                .filter(|(_, l)| !m.markers.contains(l))
                .map(|(i, l)| (l.clone(), [0, 1, 2].map(|a| s.reference[i * 3 + a] as f64)))
                .collect()
        })
        .unwrap_or_default();
    let mut labels = m.markers.clone();
    labels.extend(rigid.iter().map(|r| r.0.clone()));
    let mut take = Take::empty(labels, rate, m.units, frames);
    let markers = take.markers();
    // Head motion in the mesh frame (metres) back to the capture frame: R = A^T R' A,
    // t = A^T (t' / k - c + R' c) / s.
    let sim = imported.model.similarity;
    let a = Matrix3::from_fn(|i, j| sim.rotation[i][j]);
    let c = Vector3::from(sim.translation);
    let k = imported.model.meters_per_mesh_unit;
    let head = imported.head_rotation.is_some() || imported.head_translation.is_some();
    take.positions.par_chunks_mut(markers * 3).enumerate().for_each_init(
        || (vec![0.0; imported.names.len()], vec![0.0; names.len()]),
        |(w_asset, w), (f, out)| {
            let t = f as f64 / rate;
            imported.weights.eval(t, w_asset);
            for (o, i) in w.iter_mut().zip(&index) {
                *o = i.map_or(0.0, |i| w_asset[i]);
            }
            let shape = m.shape(w);
            let (r, tv) = if head {
                let r2 = imported
                    .head_rotation
                    .as_ref()
                    .map(|q| {
                        let [x, y, z, ww] = q.eval_rotation(t);
                        UnitQuaternion::from_quaternion(Quaternion::new(ww, x, y, z)).to_rotation_matrix().into_inner()
                    })
                    .unwrap_or_else(Matrix3::identity);
                let mut tr = [0.0; 3];
                if let Some(tt) = &imported.head_translation {
                    tt.eval(t, &mut tr);
                }
                (a.transpose() * r2 * a, a.transpose() * (Vector3::from(tr) / k - c + r2 * c) / sim.scale)
            } else {
                (Matrix3::identity(), Vector3::zeros())
            };
            let points = shape
                .chunks_exact(3)
                .map(|p| Vector3::new(p[0], p[1], p[2]))
                .chain(rigid.iter().map(|r| Vector3::from(r.1)));
            for (o, p) in out.chunks_exact_mut(3).zip(points) {
                let q = r * p + tv;
                o.copy_from_slice(&[q.x as f32, q.y as f32, q.z as f32]);
            }
        },
    );
    take.valid.fill(true);
    Ok((take, ReconstructReport { frames, rate, missing, extra, head_motion: head }))
}
