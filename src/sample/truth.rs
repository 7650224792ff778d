//! The sample's dense ground truth: the true mesh vertex positions of every frame, stored as the
//! generator's own model (neutral mesh, sparse action fields, jaw weights, per-frame parameters
//! and head motion) so that 10 s of a 16,000-vertex face fit in half a megabyte and every frame
//! is reproduced exactly.
//!
//! Vertex `v` at frame `f`, in the mesh frame (cm): `p = neutral[v] + sum_k a_k(f) D_k[v]`, then
//! the jaw: `p' = p + w[v] (R(theta(f)) (p - pivot) + pivot - p)`, with `R` the rotation by the
//! jaw angle about `jaw_axis`. In the capture frame (mm): `q = H_f (s M p' + c)`, with the fixed
//! mesh-to-capture similarity `(s, M, c)` and the head motion `H_f` (rotation and translation).
//!
//! File layout (little-endian): the magic `OBTRUTH1`, then `u32` vertices, frames, actions,
//! markers; `f64` rate; the similarity as `f64` scale, 9 rotation (row-major), 3 translation;
//! `f32` jaw pivot and axis; the neutral positions `vertices x 3 f32`; per action its name
//! (`u32` length and UTF-8), `u32` count, then `count x (u32 vertex, 3 f32)`; the jaw weights as
//! `u32` count and `count x (u32 vertex, f32 weight)`; the parameters `frames x (actions + 1)
//! f32` (activations, then the jaw angle in radians); the head motion `frames x 7 f32`
//! (quaternion x y z w, translation mm); the bound vertex of each marker `markers x u32`.

use nalgebra::{Rotation3, Unit, UnitQuaternion, Vector3};
use std::path::Path;

use super::Action;
use crate::error::{Error, Location, Result};

/// File name of the ground truth in the sample folder.
pub const TRUTH_FILE: &str = "truth.bin";
const MAGIC: &[u8; 8] = b"OBTRUTH1";

pub use crate::mesh::Similarity;

/// The sample's mesh-to-capture map: centimetres to millimetres, mesh +Y up and facing +Z to
/// capture +Z up and facing -Y, the head 1.65 m above the floor.
pub const MESH_TO_MOCAP: Similarity = Similarity {
    scale: 10.0,
    rotation: [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
    translation: [0.0, 0.0, 1650.0],
};

/// The ground truth of the sample (see the module documentation for the model).
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// Neutral vertex positions, `vertices x 3` (cm).
    pub neutral: Vec<f32>,
    /// Linear actions.
    pub actions: Vec<Action>,
    /// Vertices the jaw moves.
    pub jaw_vertices: Vec<u32>,
    /// Their jaw weights in [0, 1].
    pub jaw_weights: Vec<f32>,
    /// A point on the jaw hinge axis (cm).
    pub jaw_pivot: [f32; 3],
    /// Direction of the hinge axis.
    pub jaw_axis: [f32; 3],
    /// `frames x (actions + 1)`: activations, then the jaw angle (rad).
    pub params: Vec<f32>,
    /// Number of frames.
    pub frames: usize,
    /// Frame rate (Hz).
    pub rate: f64,
    /// The vertex each marker of the take is bound to, in take order.
    pub markers: Vec<u32>,
    /// Mesh frame to capture frame (before head motion).
    pub mesh_to_mocap: Similarity,
    /// Per frame head rotation (quaternion x y z w) in the capture frame.
    pub head_rotations: Vec<[f32; 4]>,
    /// Per frame head translation (mm).
    pub head_translations: Vec<[f32; 3]>,
}

impl Truth {
    /// Number of mesh vertices.
    pub fn vertices(&self) -> usize {
        self.neutral.len() / 3
    }

    /// True vertex positions of frame `f` in the mesh frame (cm), without head motion.
    pub fn frame(&self, f: usize) -> Vec<f32> {
        let k = self.actions.len();
        let a = &self.params[f * (k + 1)..(f + 1) * (k + 1)];
        let mut p: Vec<f64> = self.neutral.iter().map(|&x| x as f64).collect();
        for (action, &w) in self.actions.iter().zip(a) {
            for (&v, d) in action.vertices.iter().zip(action.displacements.chunks_exact(3)) {
                for i in 0..3 {
                    p[v as usize * 3 + i] += w as f64 * d[i] as f64;
                }
            }
        }
        let axis = Unit::new_normalize(Vector3::from(self.jaw_axis.map(f64::from)));
        let r = Rotation3::from_axis_angle(&axis, a[k] as f64);
        let pivot = Vector3::from(self.jaw_pivot.map(f64::from));
        for (&v, &w) in self.jaw_vertices.iter().zip(&self.jaw_weights) {
            let q = Vector3::new(p[v as usize * 3], p[v as usize * 3 + 1], p[v as usize * 3 + 2]);
            let moved = r * (q - pivot) + pivot;
            let out = q + (moved - q) * w as f64;
            p[v as usize * 3..v as usize * 3 + 3].copy_from_slice(out.as_slice());
        }
        p.iter().map(|&x| x as f32).collect()
    }

    /// True marker positions of frame `f` in the capture frame (mm), head motion included.
    pub fn markers_in_capture(&self, f: usize) -> Vec<f32> {
        let verts = self.frame(f);
        let [x, y, z, w] = self.head_rotations[f].map(f64::from);
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let t = Vector3::from(self.head_translations[f].map(f64::from));
        let mut out = Vec::with_capacity(self.markers.len() * 3);
        for &v in &self.markers {
            let p = [0, 1, 2].map(|i| verts[v as usize * 3 + i] as f64);
            let c = Vector3::from(self.mesh_to_mocap.point(p));
            let h = q * c + t;
            out.extend([h.x as f32, h.y as f32, h.z as f32]);
        }
        out
    }

    /// The ground truth file's bytes (read back by [`Truth::read`]).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b: Vec<u8> = Vec::new();
        let u32s = |b: &mut Vec<u8>, v: usize| b.extend_from_slice(&(v as u32).to_le_bytes());
        let f32s = |b: &mut Vec<u8>, v: &[f32]| v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
        let f64s = |b: &mut Vec<u8>, v: &[f64]| v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
        b.extend_from_slice(MAGIC);
        for n in [self.vertices(), self.frames, self.actions.len(), self.markers.len()] {
            u32s(&mut b, n);
        }
        f64s(&mut b, &[self.rate, self.mesh_to_mocap.scale]);
        f64s(&mut b, &self.mesh_to_mocap.rotation.concat());
        f64s(&mut b, &self.mesh_to_mocap.translation);
        f32s(&mut b, &self.jaw_pivot);
        f32s(&mut b, &self.jaw_axis);
        f32s(&mut b, &self.neutral);
        for a in &self.actions {
            u32s(&mut b, a.name.len());
            b.extend_from_slice(a.name.as_bytes());
            u32s(&mut b, a.vertices.len());
            for (&v, d) in a.vertices.iter().zip(a.displacements.chunks_exact(3)) {
                u32s(&mut b, v as usize);
                f32s(&mut b, d);
            }
        }
        u32s(&mut b, self.jaw_vertices.len());
        for (&v, &w) in self.jaw_vertices.iter().zip(&self.jaw_weights) {
            u32s(&mut b, v as usize);
            f32s(&mut b, &[w]);
        }
        f32s(&mut b, &self.params);
        for (q, t) in self.head_rotations.iter().zip(&self.head_translations) {
            f32s(&mut b, q);
            f32s(&mut b, t);
        }
        self.markers.iter().for_each(|&v| u32s(&mut b, v as usize));
        b
    }

    /// Reads a ground truth file.
    pub fn read(path: &Path) -> Result<Truth> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let mut r = Reader { b: &bytes, at: 0, path };
        if r.take(8)? != MAGIC {
            return Err(Error::format(path, Location::Byte(0), "not an orthoblend ground truth file"));
        }
        let (vertices, frames, actions, markers) = (r.u32()?, r.u32()?, r.u32()?, r.u32()?);
        let rate = r.f64()?;
        let scale = r.f64()?;
        let mut rotation = [[0.0; 3]; 3];
        for row in rotation.iter_mut() {
            for x in row.iter_mut() {
                *x = r.f64()?;
            }
        }
        let translation = [r.f64()?, r.f64()?, r.f64()?];
        let jaw_pivot = [r.f32()?, r.f32()?, r.f32()?];
        let jaw_axis = [r.f32()?, r.f32()?, r.f32()?];
        let neutral = r.f32s(vertices * 3)?;
        let mut list = Vec::new();
        for _ in 0..actions {
            let n = r.u32()?;
            let name = String::from_utf8_lossy(r.take(n)?).into_owned();
            let count = r.u32()?;
            let mut vs = Vec::with_capacity(count.min(vertices));
            let mut ds = Vec::with_capacity(count.min(vertices) * 3);
            for _ in 0..count {
                vs.push(r.vertex(vertices)?);
                ds.extend(r.f32s(3)?);
            }
            list.push(Action { name, vertices: vs, displacements: ds });
        }
        let count = r.u32()?;
        let (mut jv, mut jw) = (Vec::new(), Vec::new());
        for _ in 0..count {
            jv.push(r.vertex(vertices)?);
            jw.push(r.f32()?);
        }
        let params = r.f32s(frames * (actions + 1))?;
        let (mut hr, mut ht) = (Vec::new(), Vec::new());
        for _ in 0..frames {
            hr.push([r.f32()?, r.f32()?, r.f32()?, r.f32()?]);
            ht.push([r.f32()?, r.f32()?, r.f32()?]);
        }
        let mut bound = Vec::new();
        for _ in 0..markers {
            bound.push(r.vertex(vertices)?);
        }
        Ok(Truth {
            neutral,
            actions: list,
            jaw_vertices: jv,
            jaw_weights: jw,
            jaw_pivot,
            jaw_axis,
            params,
            frames,
            rate,
            markers: bound,
            mesh_to_mocap: Similarity { scale, rotation, translation },
            head_rotations: hr,
            head_translations: ht,
        })
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
    path: &'a Path,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.b.len()).ok_or_else(|| {
            Error::format(self.path, Location::Byte(self.at as u64), format!("file ends before {n} more bytes"))
        })?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<usize> {
        let s = self.take(4)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize)
    }
    fn vertex(&mut self, vertices: usize) -> Result<u32> {
        let at = self.at;
        let v = self.u32()?;
        if v >= vertices {
            return Err(Error::format(self.path, Location::Byte(at as u64), format!("vertex {v} out of range")));
        }
        Ok(v as u32)
    }
    fn f32(&mut self) -> Result<f32> {
        let s = self.take(4)?;
        Ok(f32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn f64(&mut self) -> Result<f64> {
        let s = self.take(8)?;
        Ok(f64::from_le_bytes(
            s.try_into().map_err(|_| Error::format(self.path, Location::Byte(self.at as u64), "short read"))?,
        ))
    }
    fn f32s(&mut self, n: usize) -> Result<Vec<f32>> {
        let s = self.take(n.checked_mul(4).ok_or_else(|| Error::Invalid("count overflow".into()))?)?;
        Ok(s.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    }
}
