//! The sample's character: a face of other proportions (a wider, longer lower face and a flatter
//! profile) with the same vertices, and the dense truth of the take's expressions on it, so that
//! transfer onto a face that is not the actor's can be measured without outside data.
//!
//! The character is the sample face under a smooth warp `phi`. Its expressions are the actor's
//! seen through the warp: each action's displacement at a vertex goes through `phi`'s Jacobian
//! there, and the jaw turns by the same angle about the warped hinge. The truth keeps the
//! sample's format ([`Truth`]), so every frame is reproduced exactly.

use nalgebra::{Matrix3, Vector3};

use super::face::FaceMesh;
use super::{Action, Truth};

/// File name of the character's mesh in the sample folder.
pub const CHARACTER_OBJ: &str = "character.obj";
/// File name of the character's ground truth in the sample folder.
pub const CHARACTER_TRUTH_FILE: &str = "character_truth.bin";

/// How much of the lower face the proportions change, from 0 at the brow to 1 at the chin.
fn lower(y: f64) -> f64 {
    0.5 * (1.0 - (y / 4.0).tanh())
}

/// The warp from the actor's face to the character's (cm): the lower face up to 12% wider and 8%
/// longer, the profile 6% flatter.
fn warp(p: Vector3<f64>) -> Vector3<f64> {
    let t = lower(p.y);
    Vector3::new(p.x * (1.0 + 0.12 * t), p.y * (1.0 + 0.08 * t), p.z * 0.94)
}

/// The warp's Jacobian at `p`, by central differences.
fn jacobian(p: Vector3<f64>) -> Matrix3<f64> {
    let h = 1e-5;
    Matrix3::from_fn(|i, j| {
        let e = Vector3::ith(j, h);
        (warp(p + e)[i] - warp(p - e)[i]) / (2.0 * h)
    })
}

fn at(positions: &[f32], v: usize) -> Vector3<f64> {
    Vector3::new(positions[v * 3] as f64, positions[v * 3 + 1] as f64, positions[v * 3 + 2] as f64)
}

/// The character's mesh and its truth under the sample take's expressions.
pub fn character(mesh: &FaceMesh, truth: &Truth) -> (FaceMesh, Truth) {
    let positions: Vec<f32> = (0..mesh.vertices())
        .flat_map(|v| {
            let q = warp(at(&mesh.positions, v));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    let actions = truth
        .actions
        .iter()
        .map(|a| Action {
            name: a.name.clone(),
            vertices: a.vertices.clone(),
            displacements: a
                .vertices
                .iter()
                .zip(a.displacements.chunks_exact(3))
                .flat_map(|(&v, d)| {
                    let j = jacobian(at(&truth.neutral, v as usize));
                    let q = j * Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64);
                    [q.x as f32, q.y as f32, q.z as f32]
                })
                .collect(),
        })
        .collect();
    let pivot = Vector3::from(truth.jaw_pivot.map(f64::from));
    let axis = jacobian(pivot) * Vector3::from(truth.jaw_axis.map(f64::from));
    let axis = axis.normalize();
    let pivot = warp(pivot);
    let character = FaceMesh { positions: positions.clone(), ..mesh.clone() };
    let truth = Truth {
        neutral: positions,
        actions,
        jaw_pivot: [pivot.x as f32, pivot.y as f32, pivot.z as f32],
        jaw_axis: [axis.x as f32, axis.y as f32, axis.z as f32],
        ..truth.clone()
    };
    (character, truth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_warp_is_smooth_and_changes_the_lower_face_most() {
        let (brow, chin) = (Vector3::new(4.0, 6.0, 8.0), Vector3::new(4.0, -9.0, 6.0));
        let (b, c) = (warp(brow), warp(chin));
        assert!((b.x / brow.x - 1.0) < 0.02 && c.x / chin.x > 1.10, "{b} {c}");
        let j = jacobian(chin);
        assert!(j.determinant() > 0.9, "orientation kept");
        // Central differences against a step twice as large: the Jacobian is well resolved.
        let e = Vector3::new(0.0, 1e-3, 0.0);
        let fd = (warp(chin + e) - warp(chin - e)) / 2e-3;
        assert!((j.column(1) - fd).norm() < 1e-6);
    }
}
