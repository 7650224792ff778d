//! The sample's own blendshape rig: its face with named shapes, as a user brings one to
//! `build --rig`. The linear actions of the take are shapes as they are; the jaw's sideways
//! slide is two shapes, one per side (an exclusive pair); the jaw's rotation is `jaw_open`, the
//! rotation by [`JAW_OPEN_RAD`] as a linear shape, which a rig can only approximate.

use nalgebra::{Rotation3, Unit, Vector3};

use super::{FaceMesh, Truth};
use crate::gltf::RigMesh;

/// The jaw angle (rad) that `jaw_open` at weight 1 stands for.
pub const JAW_OPEN_RAD: f64 = 0.3;

/// The rig's file in the sample folder.
pub const RIG_FILE: &str = "rig.glb";

/// The sample face as a rig (metres), with the take's actions as shapes.
pub fn rig(mesh: &FaceMesh, truth: &Truth) -> RigMesh {
    let v = mesh.vertices();
    let cm = |x: f64| (x * 0.01) as f32;
    let mut names = Vec::new();
    let mut deltas = Vec::new();
    let mut push = |name: &str, d: Vec<f32>| {
        names.push(name.to_string());
        deltas.push(d);
    };
    for a in &truth.actions {
        let field = |sign: f64| {
            let mut d = vec![0f32; v * 3];
            for (&i, x) in a.vertices.iter().zip(a.displacements.chunks_exact(3)) {
                for k in 0..3 {
                    d[i as usize * 3 + k] = cm(sign * x[k] as f64);
                }
            }
            d
        };
        if a.name == "jaw_lateral" {
            push("jaw_left", field(1.0));
            push("jaw_right", field(-1.0));
        } else {
            push(&a.name, field(1.0));
        }
    }
    let axis = Unit::new_normalize(Vector3::from(truth.jaw_axis.map(f64::from)));
    let r = Rotation3::from_axis_angle(&axis, JAW_OPEN_RAD);
    let pivot = Vector3::from(truth.jaw_pivot.map(f64::from));
    let mut open = vec![0f32; v * 3];
    for (&i, &w) in truth.jaw_vertices.iter().zip(&truth.jaw_weights) {
        let q = Vector3::from(mesh.position(i as usize));
        let d = (r * (q - pivot) + pivot - q) * w as f64;
        for k in 0..3 {
            open[i as usize * 3 + k] = cm(d[k]);
        }
    }
    push("jaw_open", open);
    let mut indices = Vec::new();
    let mut at = 0usize;
    for &n in &mesh.face_sizes {
        let c = &mesh.corners[at..at + n as usize];
        for k in 2..c.len() {
            indices.extend([c[0], c[k - 1], c[k]]);
        }
        at += n as usize;
    }
    RigMesh {
        name: "face".into(),
        positions: mesh.positions.iter().map(|&x| x * 0.01).collect(),
        indices,
        names,
        deltas,
    }
}

/// The weights of frame `f` of the take on the sample rig: each action's activation, the
/// sideways slide split by side, and the jaw angle over [`JAW_OPEN_RAD`].
pub fn rig_weights(truth: &Truth, f: usize) -> Vec<f64> {
    let k = truth.actions.len();
    let a = &truth.params[f * (k + 1)..(f + 1) * (k + 1)];
    let mut w = Vec::with_capacity(k + 2);
    for (action, &x) in truth.actions.iter().zip(a) {
        if action.name == "jaw_lateral" {
            w.extend([(x as f64).max(0.0), (-x as f64).max(0.0)]);
        } else {
            w.push(x as f64);
        }
    }
    w.push(a[k] as f64 / JAW_OPEN_RAD);
    w
}
