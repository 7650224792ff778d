//! The mesh side of the build: the deformation map from the bound markers, the base face, one
//! morph target per blendshape (the deformation of its marker displacement) with its normal
//! deltas, and the glTF primitives.

use serde::Serialize;

use super::Deform;
use crate::asset::Primitive;
use crate::error::{Error, Result};
use crate::layout::Layout;
use crate::mesh::{self, Binding, Deformation, Mesh, Similarity};

/// Target offsets (m per sigma) at most this long are stored as exact zeros, so the biharmonic
/// field's far tail, which decays but never vanishes, does not make sparse targets dense: 3 µm
/// per sigma is under 0.01 mm at three sigma, a tenth of an optical capture's marker noise.
pub const ZERO_OFFSET: f32 = 3e-6;

/// Normal deltas at most this long (a turn of 0.06 degrees, invisible in shading) are stored as
/// exact zeros, for the same reason.
pub const ZERO_NORMAL: f32 = 1e-3;

/// What the deformation did.
#[derive(Debug, Clone, Serialize)]
pub struct DeformReport {
    /// The method.
    pub method: Deform,
    /// Biharmonic: skin farther than this from every marker holds still (mesh units).
    pub radius: Option<f64>,
    /// Biharmonic: the median geodesic distance between neighbouring markers (mesh units).
    pub spacing: Option<f64>,
    /// Biharmonic: welded vertices solved for.
    pub solved: Option<usize>,
    /// Biharmonic: welded vertices held still on the parts that carry markers.
    pub held: Option<usize>,
    /// Connected parts of the mesh that carry no marker (they stay still unless attached).
    pub still_parts: Option<usize>,
    /// Parts attached by the layout's `[[attach]]`, with their vertex counts.
    pub attached: Vec<(String, usize)>,
    /// Target offsets below [`ZERO_OFFSET`] are stored as zero; the largest so dropped (m).
    pub largest_dropped: f64,
    /// Seconds spent on the binding and the deformation map.
    pub seconds: f64,
}

/// The deformation map over the whole mesh from the bound markers' vertices, with the layout's
/// `[[attach]]` parts, and what it did.
pub(super) fn deformation(
    mesh: &Mesh,
    layout: &Layout,
    binding: &Binding,
    method: Deform,
) -> Result<(Deformation, DeformReport)> {
    let feature: Vec<u32> = binding.markers.iter().map(|m| m.vertex).collect();
    let triangles = mesh.triangles();
    let mut report = DeformReport {
        method,
        radius: None,
        spacing: None,
        solved: None,
        held: None,
        still_parts: None,
        attached: Vec::new(),
        largest_dropped: 0.0,
        seconds: 0.0,
    };
    let mut deformation = match method {
        Deform::Fpd => Deformation::new(&mesh.positions, &triangles, &feature)?,
        Deform::Biharmonic => {
            let b = mesh::Biharmonic::new(
                &mesh.positions,
                &triangles,
                &feature,
                &mesh::BiharmonicOptions { radius: layout.deform.radius.map(|r| r as f32) },
            )?;
            report.radius = Some(b.radius as f64);
            report.spacing = Some(b.spacing as f64);
            report.solved = Some(b.solved);
            report.held = Some(b.held);
            report.still_parts = Some(b.still_parts);
            b.deformation
        }
    };
    report.attached = attach_parts(&mut deformation, mesh, layout, binding)?;
    Ok((deformation, report))
}

/// The mesh side of the asset, in metres: the base face's primitives and, per blendshape, the
/// vertex offsets, the normal deltas and the marker offsets.
pub(super) struct Targets {
    pub primitives: Vec<Primitive>,
    pub positions: Vec<Vec<f32>>,
    pub normals: Vec<Vec<f32>>,
    pub markers: Vec<Vec<f32>>,
}

/// The face the targets move from, in mesh units: the static mesh deformed by `base_offsets`
/// (per bound marker, mesh units), with its normals.
pub(super) fn base_face(mesh: &Mesh, deformation: &Deformation, base_offsets: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let delta = deformation.apply(base_offsets);
    let base: Vec<f32> = mesh.positions.iter().zip(&delta).map(|(p, d)| p + d).collect();
    let normals = mesh::vertex_normals(&base, &mesh.triangles());
    (base, normals)
}

/// Every target: the deformation of each blendshape's marker displacement (`shapes`, rows of `d =
/// markers x 3` in the capture frame) carried into the mesh by `s` with each marker's `scales`
/// factor, from the base face `base`
/// (mesh units, with `base_normals`); `k` metres per mesh unit. Returns the largest offset
/// dropped as zero with the targets.
pub(super) fn targets(
    mesh: &Mesh,
    deformation: &Deformation,
    (base, base_normals): (&[f32], &[f32]),
    (shapes, d): (&[f64], usize),
    (s, scales): (&Similarity, &[f64]),
    k: f32,
) -> Result<(Targets, f32)> {
    let triangles = mesh.triangles();
    let count = shapes.len().checked_div(d).unwrap_or(0);
    let mut out = Targets {
        primitives: Vec::new(),
        positions: Vec::with_capacity(count),
        normals: Vec::with_capacity(count),
        markers: Vec::with_capacity(count),
    };
    let mut largest_dropped = 0.0f32;
    for row in shapes.chunks_exact(d.max(1)).take(count) {
        let mdp: Vec<f32> = row
            .chunks_exact(3)
            .enumerate()
            .flat_map(|(m, c)| super::transfer::carry(s, scales, m, [c[0], c[1], c[2]]).map(|x| x as f32))
            .collect();
        let delta = deformation.apply(&mdp);
        let mut offsets: Vec<f32> = delta.iter().map(|x| x * k).collect();
        largest_dropped = largest_dropped.max(drop_tiny(&mut offsets));
        let moved: Vec<f32> = base.iter().zip(&offsets).map(|(b, o)| b + o / k).collect();
        let normals = mesh::vertex_normals(&moved, &triangles);
        let mut normal_deltas: Vec<f32> = normals.iter().zip(base_normals).map(|(a, b)| a - b).collect();
        for n in normal_deltas.chunks_exact_mut(3) {
            if n[0] * n[0] + n[1] * n[1] + n[2] * n[2] <= ZERO_NORMAL * ZERO_NORMAL {
                n.fill(0.0);
            }
        }
        out.normals.push(normal_deltas);
        out.positions.push(offsets);
        out.markers.push(mdp.iter().map(|x| x * k).collect());
    }
    out.primitives = primitives(mesh, base, base_normals, k)?;
    Ok((out, largest_dropped))
}

/// The glTF primitives of the base face (metres): one per OBJ group, vertices split where the
/// corner's UV or normal index differs.
fn primitives(mesh: &Mesh, base: &[f32], base_normals: &[f32], k: f32) -> Result<Vec<Primitive>> {
    let mut primitives = Vec::new();
    for g in &mesh.groups {
        let mut map = std::collections::HashMap::new();
        let mut p = Primitive {
            material: g.material.as_ref().and_then(|m| mesh.materials.iter().position(|x| &x.name == m)),
            positions: Vec::new(),
            normals: Vec::new(),
            uvs: if g.corners.iter().all(|c| c.vt != u32::MAX) { Some(Vec::new()) } else { None },
            obj_vertex: Vec::new(),
            indices: Vec::with_capacity(g.corners.len()),
        };
        for c in &g.corners {
            let key = (c.v, if p.uvs.is_some() { c.vt } else { u32::MAX });
            let next = p.obj_vertex.len() as u32;
            let i = *map.entry(key).or_insert_with(|| {
                let v = c.v as usize;
                p.positions.extend(base[v * 3..v * 3 + 3].iter().map(|x| x * k));
                p.normals.extend_from_slice(&base_normals[v * 3..v * 3 + 3]);
                if let Some(uv) = p.uvs.as_mut() {
                    let t = c.vt as usize;
                    uv.extend_from_slice(&[mesh.uvs[t * 2], 1.0 - mesh.uvs[t * 2 + 1]]);
                }
                p.obj_vertex.push(c.v);
                next
            });
            p.indices.push(i);
        }
        primitives.push(p);
    }
    if primitives.is_empty() {
        return Err(Error::Invalid("the mesh has no faces".into()));
    }
    Ok(primitives)
}

/// Applies the layout's `[[attach]]` parts to the deformation; returns each part's vertex count.
fn attach_parts(
    deformation: &mut Deformation,
    mesh: &Mesh,
    layout: &Layout,
    binding: &Binding,
) -> Result<Vec<(String, usize)>> {
    let mut parts = Vec::new();
    let mut counts = Vec::new();
    let err = |line: usize, message: String| Error::Layout {
        path: layout.lines.path.clone(),
        at: crate::error::Location::Line(line),
        message,
    };
    for a in &layout.attach {
        let mut vertices = match &a.part {
            Some(p) => mesh
                .part(p)
                .ok_or_else(|| err(a.line, format!("attach: the mesh has no object, group or material '{p}'")))?,
            None => Vec::new(),
        };
        for &[first, last] in &a.vertices {
            if last as usize >= mesh.vertices() {
                return Err(err(
                    a.line,
                    format!("attach: vertices [{first}, {last}] run past the mesh's {} vertices", mesh.vertices()),
                ));
            }
            vertices.extend(first..=last);
        }
        vertices.sort_unstable();
        vertices.dedup();
        let carried: Vec<&str> = binding
            .markers
            .iter()
            .filter(|m| vertices.binary_search(&m.vertex).is_ok())
            .map(|m| m.label.as_str())
            .collect();
        if !carried.is_empty() {
            return Err(err(
                a.line,
                format!(
                    "attach: part '{}' carries the markers {}; it follows them already",
                    a.name(),
                    carried.join(", ")
                ),
            ));
        }
        counts.push((a.name(), vertices.len()));
        parts.push(match &a.follow {
            crate::layout::Follow::Skin => mesh::attach::Attachment::Skin(vertices),
            crate::layout::Follow::Markers(labels) => {
                let mut markers = Vec::with_capacity(labels.len());
                for l in labels {
                    let i = binding.markers.iter().position(|m| &m.label == l).ok_or_else(|| {
                        err(a.line, format!("attach '{}': marker '{l}' is not a region marker", a.name()))
                    })?;
                    let v = binding.markers[i].vertex as usize;
                    markers.push((i as u32, mesh.position(v).map(f64::from)));
                }
                mesh::attach::Attachment::Markers(vertices, markers)
            }
        });
    }
    mesh::attach::attach(deformation, &mesh.positions, &parts)?;
    Ok(counts)
}

/// Sets every vertex offset of at most [`ZERO_OFFSET`] to zero; returns the longest so dropped.
fn drop_tiny(offsets: &mut [f32]) -> f32 {
    let mut largest = 0.0f32;
    for o in offsets.chunks_exact_mut(3) {
        let len = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
        if len <= ZERO_OFFSET && len > 0.0 {
            largest = largest.max(len);
            o.fill(0.0);
        }
    }
    largest
}
