//! What the studio lists and edits together: orthoblend's regions with their blendshapes, or a
//! user's rig's shapes grouped by the part of the face their names start with (`brow`, `eye`,
//! `jaw`, `mouth`, ...), as `plot` groups them.

use serde::Serialize;

use crate::asset::RigModel;
use crate::gltf::Imported;
use crate::roundtrip::edit::glob;

/// A region of the model, or a group of a rig's shapes, for the page's list.
#[derive(Debug, Clone, Serialize)]
pub struct RegionInfo {
    /// Region name, or the shapes' common name prefix.
    pub name: String,
    /// The glob that names exactly its blendshapes, for edits of the whole region (`None`: no
    /// glob names exactly these).
    pub pattern: Option<String>,
    /// Its blendshapes (`<region>_<k>`, or the rig's names), as indices into the asset's targets
    /// (`None`: the asset has no such target).
    pub blendshapes: Vec<(String, Option<usize>)>,
    /// Its markers: the region's own, or for a rig those its shapes move more than any other
    /// group's do.
    pub markers: Vec<String>,
}

/// The regions (or a rig's shape groups) of `imported`, in the model's order.
pub(super) fn regions(imported: &Imported) -> Vec<RegionInfo> {
    match &imported.model.rig {
        Some(rig) => rig_groups(imported, rig),
        None => model_regions(imported),
    }
}

fn model_regions(imported: &Imported) -> Vec<RegionInfo> {
    let m = &imported.model.model;
    let (names, at) = (m.blendshape_names(), &imported.targets.of_blendshape);
    let (offsets, weights) = (&m.offsets, m.weight_offsets());
    m.regions
        .iter()
        .enumerate()
        .map(|(i, r)| RegionInfo {
            name: r.name.clone(),
            pattern: Some(format!("{}_*", r.name)),
            blendshapes: (weights[i]..weights[i + 1]).map(|j| (names[j].clone(), at[j])).collect(),
            markers: m.markers[offsets[i] / 3..offsets[i + 1] / 3].to_vec(),
        })
        .collect()
}

fn rig_groups(imported: &Imported, rig: &RigModel) -> Vec<RegionInfo> {
    let (names, at) = (&rig.names, &imported.targets.of_blendshape);
    let markers = &imported.model.model.markers;
    let groups = crate::render::name_groups(names, usize::MAX);
    let n = names.len();
    // Each marker goes to the group whose shapes move it most (none when no shape moves it).
    let owner: Vec<Option<usize>> = (0..markers.len())
        .map(|m| {
            let moved = |members: &[usize]| -> f64 {
                members.iter().map(|&j| (0..3).map(|a| rig.basis[(m * 3 + a) * n + j].powi(2)).sum::<f64>()).sum()
            };
            let scores = groups.iter().enumerate().map(|(g, (_, members))| (moved(members), g));
            scores.filter(|s| s.0 > 0.0).fold(None, |best: Option<(f64, usize)>, s| match best {
                Some(b) if b.0 >= s.0 => Some(b),
                _ => Some(s),
            })
        })
        .map(|best| best.map(|b| b.1))
        .collect();
    groups
        .into_iter()
        .enumerate()
        .map(|(g, (prefix, members))| {
            let pattern = format!("{prefix}*");
            let exact = names.iter().enumerate().all(|(j, name)| glob(&pattern, name) == members.contains(&j));
            RegionInfo {
                name: prefix,
                pattern: exact.then_some(pattern),
                blendshapes: members.iter().map(|&j| (names[j].clone(), at.get(j).copied().flatten())).collect(),
                markers: (0..markers.len()).filter(|&m| owner[m] == Some(g)).map(|m| markers[m].clone()).collect(),
            }
        })
        .collect()
}
