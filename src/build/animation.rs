//! The head motion as the asset's node animation: the stabilization's per-frame rigid motion
//! carried from the capture frame into the mesh frame.

use nalgebra::{Matrix3, UnitQuaternion};

use crate::asset::HeadTrack;
use crate::mesh::Similarity;
use crate::mocap::stabilize::HeadMotion;

/// The head motion in the mesh frame, in metres (`k` metres per mesh unit): `R' = A R A^T` (the
/// quaternion conjugated by the similarity's rotation `A`), `t' = c - R' c + s A t`.
pub(super) fn head_track(motion: &HeadMotion, s: &Similarity, k: f32, frames: usize) -> HeadTrack {
    let a = Matrix3::from_fn(|i, j| s.rotation[i][j]);
    let qa = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(a));
    let c = nalgebra::Vector3::from(s.translation);
    let mut rot = Vec::with_capacity(frames);
    let mut tr = Vec::with_capacity(frames);
    for f in 0..frames {
        let [x, y, z, w] = motion.rotations[f].map(f64::from);
        let q = qa * UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)) * qa.inverse();
        let t = nalgebra::Vector3::from(motion.translations[f].map(f64::from));
        let t2 = (c - q * c + a * t * s.scale) * k as f64;
        // One hemisphere, so keys interpolate the short way.
        let q = if q.w < 0.0 { -q.into_inner() } else { q.into_inner() };
        rot.push([q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
        tr.push([t2.x as f32, t2.y as f32, t2.z as f32]);
    }
    HeadTrack { rotations: rot, translations: tr }
}

/// Where the capture's x, y and z axes point in the mesh frame (nearest axis, e.g. "+Y").
pub(super) fn axes(s: &Similarity) -> [String; 3] {
    std::array::from_fn(|j| {
        let col = [s.rotation[0][j], s.rotation[1][j], s.rotation[2][j]];
        let k = (0..3).max_by(|&a, &b| col[a].abs().total_cmp(&col[b].abs())).unwrap_or(0);
        format!("{}{}", if col[k] < 0.0 { "-" } else { "+" }, ["X", "Y", "Z"][k])
    })
}
