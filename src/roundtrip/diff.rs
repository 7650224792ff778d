//! Compares two glTF files by meaning, not bytes: nodes, meshes and materials by name, vertex
//! counts, each morph target by name (position deltas in scene space, so a quantizer's node
//! transform does not count as a change), animations by name with every curve compared on the
//! union of both files' key times, and the orthoblend model data.
//!
//! One tolerance applies to every number in the file's own units (metres, seconds), and to weights
//! in sigmas wherever an orthoblend asset says it stores them in the unit range.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use nalgebra::{Matrix4, Vector4};
use serde::Serialize;

use crate::asset::TargetMap;
use crate::error::Result;
use crate::gltf::read::{decode_unit, track};
use crate::gltf::Source;

/// One difference found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Difference {
    /// What differs (`mesh 'face' target 'jaw_1' POSITION`).
    pub what: String,
    /// How (`max 0.0021, rms 0.0003`; `only in A`).
    pub detail: String,
    /// The largest numeric difference, when the difference is numeric.
    pub amount: Option<f64>,
    /// The unit of `amount` (`m`, `sigma`, `s`, ...), when the difference is numeric.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
}

/// The outcome of a comparison.
#[derive(Debug, Clone, Serialize)]
pub struct DiffReport {
    /// True when nothing differs beyond the tolerance.
    pub equal: bool,
    /// The tolerance used.
    pub tolerance: f64,
    /// What was compared (counts), for the human report.
    pub compared: BTreeMap<String, usize>,
    /// Every difference, in file order.
    pub differences: Vec<Difference>,
}

struct Side {
    src: Source,
    world: Vec<Matrix4<f64>>,
    /// Mesh key (name, or the nearest named node that shows it) per mesh index.
    mesh_keys: Vec<String>,
}

impl Side {
    fn open(path: &Path) -> Result<Side> {
        let src = Source::open(path)?;
        let world = src.world_matrices();
        let mut parent = vec![None; src.doc.nodes().len()];
        for n in src.doc.nodes() {
            for c in n.children() {
                parent[c.index()] = Some(n.index());
            }
        }
        let node_name = |mut i: usize| -> Option<String> {
            let nodes: Vec<gltf::Node> = src.doc.nodes().collect();
            for _ in 0..nodes.len() {
                if let Some(n) = nodes[i].name() {
                    return Some(n.to_string());
                }
                i = parent[i]?;
            }
            None
        };
        let mesh_keys = src
            .doc
            .meshes()
            .map(|m| {
                m.name().map(String::from).unwrap_or_else(|| {
                    src.doc
                        .nodes()
                        .find(|n| n.mesh().is_some_and(|x| x.index() == m.index()))
                        .and_then(|n| node_name(n.index()))
                        .unwrap_or_else(|| format!("#{}", m.index()))
                })
            })
            .collect();
        Ok(Side { src, world, mesh_keys })
    }

    /// The scene-space matrix of the first node showing mesh `m`.
    fn mesh_matrix(&self, m: usize) -> Matrix4<f64> {
        self.src
            .doc
            .nodes()
            .find(|n| n.mesh().is_some_and(|x| x.index() == m))
            .map(|n| self.world[n.index()])
            .unwrap_or_else(Matrix4::identity)
    }

    /// The model data with its packed arrays restored (`None` where it is absent or unreadable).
    fn extras_model(&self) -> Option<serde_json::Value> {
        crate::gltf::model::model_json(&self.src)
    }

    /// The orthoblend model, when the file carries one (checked when the file was read).
    fn model(&self) -> Option<crate::asset::AssetModel> {
        self.src.model().ok().cloned()
    }
}

struct Diff {
    tol: f64,
    out: Vec<Difference>,
    compared: BTreeMap<String, usize>,
}

impl Diff {
    fn push(&mut self, what: impl Into<String>, detail: impl Into<String>) {
        self.out.push(Difference { what: what.into(), detail: detail.into(), amount: None, unit: None });
    }

    /// A numeric difference: `amount` in `unit`, which the detail names too.
    fn push_amount(&mut self, what: impl Into<String>, detail: impl Into<String>, amount: f64, unit: &str) {
        let (what, detail, unit) = (what.into(), detail.into(), Some(unit.to_string()));
        self.out.push(Difference { what, detail, amount: Some(amount), unit });
    }

    fn count(&mut self, what: &str) {
        *self.compared.entry(what.into()).or_insert(0) += 1;
    }

    /// Reports names only on one side; returns the common ones in A's order.
    fn names(&mut self, kind: &str, a: &[String], b: &[String]) -> Vec<String> {
        let (sa, sb): (BTreeSet<&String>, BTreeSet<&String>) = (a.iter().collect(), b.iter().collect());
        for n in a.iter().filter(|n| !sb.contains(n)) {
            self.push(format!("{kind} '{n}'"), "only in A");
        }
        for n in b.iter().filter(|n| !sa.contains(n)) {
            self.push(format!("{kind} '{n}'"), "only in B");
        }
        a.iter().filter(|n| sb.contains(n)).cloned().collect()
    }

    /// Compares two equally long arrays of quantities in `unit`: max and RMS of the difference.
    fn values(&mut self, what: String, a: &[f64], b: &[f64], unit: &str) {
        if a.len() != b.len() {
            self.push(what, format!("{} values in A, {} in B", a.len(), b.len()));
            return;
        }
        let (mut max, mut sum) = (0f64, 0f64);
        for (x, y) in a.iter().zip(b) {
            let d = (x - y).abs();
            max = max.max(if d.is_nan() { f64::INFINITY } else { d });
            sum += d * d;
        }
        if max > self.tol {
            let rms = (sum / a.len().max(1) as f64).sqrt();
            self.push_amount(what, format!("max {max:.6} {unit}, rms {rms:.6} {unit}"), max, unit);
        }
    }
}

fn named<'a, T>(items: impl Iterator<Item = T>, name: impl Fn(&T) -> Option<&'a str>) -> Vec<(String, T)> {
    let mut seen = BTreeMap::new();
    items
        .filter_map(|it| {
            let n = name(&it)?.to_string();
            let c = seen.entry(n.clone()).or_insert(0);
            *c += 1;
            Some((if *c > 1 { format!("{n}#{c}") } else { n }, it))
        })
        .collect()
}

/// A mesh's base positions and per-target position deltas, scene space, all primitives.
fn mesh_data(side: &Side, m: &gltf::Mesh) -> Result<(usize, Vec<f64>, Vec<Vec<f64>>)> {
    let mat = side.mesh_matrix(m.index());
    let names = side.src.target_names(m);
    let mut base = Vec::new();
    let mut targets = vec![Vec::new(); names.len()];
    let mut vertices = 0;
    for p in m.primitives() {
        let Some(pos) = p.get(&gltf::Semantic::Positions) else { continue };
        let v = side.src.read(&pos)?;
        vertices += pos.count();
        for c in v.chunks_exact(3) {
            let q = mat * Vector4::new(c[0] as f64, c[1] as f64, c[2] as f64, 1.0);
            base.extend_from_slice(&[q.x, q.y, q.z]);
        }
        for (t, target) in p.morph_targets().enumerate().take(names.len()) {
            match target.positions() {
                Some(a) => {
                    let d = side.src.read(&a)?;
                    for c in d.chunks_exact(3) {
                        let q = mat * Vector4::new(c[0] as f64, c[1] as f64, c[2] as f64, 0.0);
                        targets[t].extend_from_slice(&[q.x, q.y, q.z]);
                    }
                }
                None => targets[t].extend(std::iter::repeat_n(0.0, pos.count() * 3)),
            }
        }
    }
    Ok((vertices, base, targets))
}

fn property(p: gltf::animation::Property) -> &'static str {
    match p {
        gltf::animation::Property::Translation => "translation",
        gltf::animation::Property::Rotation => "rotation",
        gltf::animation::Property::Scale => "scale",
        gltf::animation::Property::MorphTargetWeights => "weights",
    }
}

/// Numeric and structural differences of two JSON values (the model data).
fn json_diff(path: &str, a: &serde_json::Value, b: &serde_json::Value, max: &mut f64, shape: &mut Vec<String>) {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => {
            let d = (x.as_f64().unwrap_or(f64::NAN) - y.as_f64().unwrap_or(f64::NAN)).abs();
            *max = max.max(if d.is_nan() { f64::INFINITY } else { d });
        }
        (V::Array(x), V::Array(y)) if x.len() == y.len() => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                json_diff(&format!("{path}/{i}"), p, q, max, shape);
            }
        }
        (V::Object(x), V::Object(y)) => {
            for (k, p) in x {
                match y.get(k) {
                    Some(q) => json_diff(&format!("{path}/{k}"), p, q, max, shape),
                    None => shape.push(format!("{path}/{k} only in A")),
                }
            }
            shape.extend(y.keys().filter(|k| !x.contains_key(*k)).map(|k| format!("{path}/{k} only in B")));
        }
        _ if a == b => {}
        _ => shape.push(format!("{path} differs")),
    }
}

/// Compares the glTF files `a` and `b`; every numeric difference above `tolerance` counts.
pub fn diff(a: &Path, b: &Path, tolerance: f64) -> Result<DiffReport> {
    let (sa, sb) = (Side::open(a)?, Side::open(b)?);
    let mut d = Diff { tol: tolerance, out: Vec::new(), compared: BTreeMap::new() };
    nodes(&mut d, &sa, &sb);
    meshes(&mut d, &sa, &sb)?;
    materials(&mut d, &sa, &sb);
    animations(&mut d, &sa, &sb);
    models(&mut d, &sa, &sb);
    other_channels(&mut d, &sa, &sb);
    Ok(DiffReport { equal: d.out.is_empty(), tolerance, compared: d.compared, differences: d.out })
}

/// Nodes by name: scene-space rest transforms and what they show.
fn nodes(d: &mut Diff, sa: &Side, sb: &Side) {
    let na = named(sa.src.doc.nodes(), |n| n.name());
    let nb = named(sb.src.doc.nodes(), |n| n.name());
    for name in d.names("node", &keys_of(&na), &keys_of(&nb)) {
        d.count("nodes");
        let (Some(x), Some(y)) = (find(&na, &name), find(&nb, &name)) else { continue };
        let (mx, my) = (sa.world[x.index()], sb.world[y.index()]);
        // A quantizer's transform moves to a child node; compare what the node shows.
        let shown = |s: &Side, n: &gltf::Node| {
            n.mesh().map(|m| s.mesh_keys[m.index()].clone()).or_else(|| {
                n.children()
                    .find(|c| c.name().is_none() && c.mesh().is_some())
                    .map(|c| c.mesh().map(|m| s.mesh_keys[m.index()].clone()).unwrap_or_default())
            })
        };
        if shown(sa, x) != shown(sb, y) {
            d.push(format!("node '{name}'"), format!("shows {:?} in A, {:?} in B", shown(sa, x), shown(sb, y)));
        }
        // A node showing a mesh is compared through the mesh's scene-space geometry, since
        // quantizers put their dequantization transform on it.
        if x.mesh().is_none() && y.mesh().is_none() {
            let (p, q): (Vec<f64>, Vec<f64>) = (mx.iter().copied().collect(), my.iter().copied().collect());
            d.values(format!("node '{name}' transform"), &p, &q, "matrix entry (translation in m)");
        }
    }
}

/// Meshes by key: vertex counts, base positions, targets by name.
fn meshes(d: &mut Diff, sa: &Side, sb: &Side) -> Result<()> {
    let ma: Vec<(String, gltf::Mesh)> = sa.src.doc.meshes().map(|m| (sa.mesh_keys[m.index()].clone(), m)).collect();
    let mb: Vec<(String, gltf::Mesh)> = sb.src.doc.meshes().map(|m| (sb.mesh_keys[m.index()].clone(), m)).collect();
    for name in d.names("mesh", &keys_of(&ma), &keys_of(&mb)) {
        d.count("meshes");
        let (Some(x), Some(y)) = (find(&ma, &name), find(&mb, &name)) else { continue };
        let (va, pa, ta) = mesh_data(sa, x)?;
        let (vb, pb, tb) = mesh_data(sb, y)?;
        if x.primitives().len() != y.primitives().len() {
            d.push(
                format!("mesh '{name}'"),
                format!("{} primitives in A, {} in B", x.primitives().len(), y.primitives().len()),
            );
        }
        let (names_a, names_b) = (sa.src.target_names(x), sb.src.target_names(y));
        let common = d.names(&format!("mesh '{name}' target"), &names_a, &names_b);
        if va != vb {
            d.push(format!("mesh '{name}'"), format!("{va} vertices in A, {vb} in B"));
        }
        // Vertices correspond by index, or (reordered, split or merged by a tool) by position.
        let same_order = va == vb && pa.iter().zip(&pb).all(|(x, y)| (x - y).abs() <= d.tol);
        let map: Vec<usize> = if same_order { (0..vb).collect() } else { nearest(&pa, &pb) };
        let gather = |v: &[f64]| -> Vec<f64> { map.iter().flat_map(|&i| v[i * 3..i * 3 + 3].to_vec()).collect() };
        if map.len() * 3 == pb.len() && !pa.is_empty() {
            d.values(format!("mesh '{name}' POSITION"), &gather(&pa), &pb, "m");
            for t in common {
                d.count("morph targets");
                let (i, j) = (
                    names_a.iter().position(|n| *n == t).unwrap_or(0),
                    names_b.iter().position(|n| *n == t).unwrap_or(0),
                );
                if ta[i].len() == pa.len() && tb[j].len() == pb.len() {
                    d.values(format!("mesh '{name}' target '{t}' POSITION"), &gather(&ta[i]), &tb[j], "m");
                }
            }
        }
    }
    Ok(())
}

/// Materials by name: their factors and whether they have a base colour texture.
fn materials(d: &mut Diff, sa: &Side, sb: &Side) {
    let mat_a = named(sa.src.doc.materials(), |m| m.name());
    let mat_b = named(sb.src.doc.materials(), |m| m.name());
    for name in d.names("material", &keys_of(&mat_a), &keys_of(&mat_b)) {
        d.count("materials");
        let (Some(x), Some(y)) = (find(&mat_a, &name), find(&mat_b, &name)) else { continue };
        let (px, py) = (x.pbr_metallic_roughness(), y.pbr_metallic_roughness());
        let f = |p: &gltf::material::PbrMetallicRoughness| -> Vec<f64> {
            let mut v: Vec<f64> = p.base_color_factor().iter().map(|&c| c as f64).collect();
            v.extend([p.metallic_factor() as f64, p.roughness_factor() as f64]);
            v
        };
        d.values(format!("material '{name}' factors"), &f(&px), &f(&py), "factor");
        if px.base_color_texture().is_some() != py.base_color_texture().is_some() {
            d.push(format!("material '{name}'"), "base colour texture in only one file");
        }
    }
}

/// Animations by name; channels by target node and property.
fn animations(d: &mut Diff, sa: &Side, sb: &Side) {
    let aa = named(sa.src.doc.animations(), |a| a.name());
    let ab = named(sb.src.doc.animations(), |a| a.name());
    for name in d.names("animation", &keys_of(&aa), &keys_of(&ab)) {
        d.count("animations");
        let (Some(x), Some(y)) = (find(&aa, &name), find(&ab, &name)) else { continue };
        let (ca, cb) = (channels(sa, x), channels(sb, y));
        for ch in d.names(&format!("animation '{name}' channel"), &keys_of(&ca), &keys_of(&cb)) {
            d.count("channels");
            let (Some(p), Some(q)) = (find(&ca, &ch), find(&cb, &ch)) else { continue };
            channel(d, sa, sb, &format!("animation '{name}' {ch}"), p, q);
        }
    }
}

/// One channel's curves, compared on the union of both files' key times: weights in sigmas,
/// rotations up to sign, each curve by its worst difference.
fn channel(
    d: &mut Diff,
    sa: &Side,
    sb: &Side,
    label: &str,
    p: &gltf::animation::Channel,
    q: &gltf::animation::Channel,
) {
    let prop = p.target().property();
    let names = |s: &Side, c: &gltf::animation::Channel| -> Vec<String> {
        c.target().node().mesh().map(|m| s.src.target_names(&m)).unwrap_or_default()
    };
    let (wa, wb): (Vec<String>, Vec<String>) = match prop {
        gltf::animation::Property::MorphTargetWeights => (names(sa, p), names(sb, q)),
        gltf::animation::Property::Rotation => (["x", "y", "z", "w"].map(String::from).to_vec(), vec![]),
        _ => (["x", "y", "z"].map(String::from).to_vec(), vec![]),
    };
    let wb = if wb.is_empty() { wa.clone() } else { wb };
    let (mut ta, mut tb) = match (track(&sa.src, p, wa.len()), track(&sb.src, q, wb.len())) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            d.push(label.to_string(), e.to_string());
            return;
        }
    };
    // Per curve of A, its unit: weights of the model's blendshapes are compared in sigmas (a
    // rig's shapes in their own weights).
    let mut units: Vec<&str> = vec![
        match prop {
            gltf::animation::Property::MorphTargetWeights => "weight (as stored)",
            gltf::animation::Property::Rotation => "quaternion component",
            gltf::animation::Property::Translation => "m",
            gltf::animation::Property::Scale => "scale factor",
        };
        wa.len()
    ];
    if prop == gltf::animation::Property::MorphTargetWeights {
        // Weights in sigmas; a file that lost its model (a tool dropped it) is read with
        // the other file's, as `--model` would.
        let (ma, mb) = (sa.model(), sb.model());
        if let Some(m) = ma.as_ref().or(mb.as_ref()) {
            let map = m.target_map(&wa);
            let unit = if m.rig.is_some() { "rig weight" } else { "sigma" };
            for (u, j) in units.iter_mut().zip(&map.of_target) {
                if j.is_some() {
                    *u = unit;
                }
            }
            decode_unit(&mut ta, &m.unit_ranges_for(&map));
        }
        if let Some(m) = mb.as_ref().or(ma.as_ref()) {
            decode_unit(&mut tb, &m.unit_ranges_for(&m.target_map(&wb)));
        }
    }
    let mut times: Vec<f64> = ta.times.iter().chain(&tb.times).map(|&t| t as f64).collect();
    times.sort_by(f64::total_cmp);
    times.dedup();
    let (mut u, mut v) = (vec![0.0; ta.width], vec![0.0; tb.width]);
    let mut worst: BTreeMap<String, (f64, f64, &str)> = BTreeMap::new();
    let in_b = TargetMap::new(&wa, &wb).of_blendshape;
    for &t in &times {
        let rotation = prop == gltf::animation::Property::Rotation;
        if rotation {
            u.copy_from_slice(&ta.eval_rotation(t));
            v.copy_from_slice(&tb.eval_rotation(t));
            if u.iter().zip(&v).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
                v.iter_mut().for_each(|x| *x = -*x);
            }
        } else {
            ta.eval(t, &mut u);
            tb.eval(t, &mut v);
        }
        for (((n, &a), j), &unit) in wa.iter().zip(&u).zip(&in_b).zip(&units) {
            let Some(j) = *j else { continue };
            let e = (a - v[j]).abs();
            let w = worst.entry(n.clone()).or_insert((0.0, t, unit));
            if e > w.0 || e.is_nan() {
                *w = (if e.is_nan() { f64::INFINITY } else { e }, t, unit);
            }
        }
    }
    for n in wa.iter().filter(|n| !wb.contains(n)) {
        d.push(format!("{label} '{n}'"), "only in A");
    }
    for n in wb.iter().filter(|n| !wa.contains(n)) {
        d.push(format!("{label} '{n}'"), "only in B");
    }
    let tol = d.tol;
    for (n, (e, t, unit)) in worst.into_iter().filter(|w| w.1 .0 > tol) {
        d.push_amount(format!("{label} '{n}'"), format!("differs by {e:.6} {unit} at {t:.4} s"), e, unit);
    }
}

/// The orthoblend model data, as JSON.
fn models(d: &mut Diff, sa: &Side, sb: &Side) {
    match (sa.extras_model(), sb.extras_model()) {
        (Some(x), Some(y)) => {
            d.count("models");
            let (mut max, mut shape) = (0.0, Vec::new());
            json_diff("extras.orthoblend", &x, &y, &mut max, &mut shape);
            for s in shape.into_iter().take(20) {
                d.push("model", s);
            }
            if max > d.tol {
                let unit = "the model's own (mm, sigmas)";
                d.push_amount("model", format!("numbers differ by up to {max:.6} ({unit})"), max, unit);
            }
        }
        (Some(_), None) => d.push("model", "only in A"),
        (None, Some(_)) => d.push("model", "only in B"),
        (None, None) => {}
    }
}

/// Channels of properties glTF 2.0 does not name (KHR_animation_pointer's): the readers set
/// them aside, so they are compared from the JSON, by animation, path and target, and by their
/// keys' times and values.
fn other_channels(d: &mut Diff, sa: &Side, sb: &Side) {
    let (ua, ub) = (unknown_channels(&sa.src), unknown_channels(&sb.src));
    for key in d.names("other channel", &keys_of(&ua), &keys_of(&ub)) {
        d.count("other channels");
        let (Some(x), Some(y)) = (find(&ua, &key), find(&ub, &key)) else { continue };
        for (what, p, q, unit) in [("times", &x.0, &y.0, "s"), ("values", &x.1, &y.1, "as stored")] {
            d.values(format!("channel {key} {what}"), p, q, unit);
        }
    }
}

/// An animation's channels keyed `node.property` (a node by name, else by the mesh it shows).
fn channels<'a>(s: &Side, a: &gltf::Animation<'a>) -> Vec<(String, gltf::animation::Channel<'a>)> {
    a.channels()
        .map(|c| {
            let node = c.target().node();
            let key = node
                .name()
                .map(String::from)
                .or_else(|| node.mesh().map(|m| s.mesh_keys[m.index()].clone()))
                .unwrap_or_else(|| format!("#{}", node.index()));
            (format!("{key}.{}", property(c.target().property())), c)
        })
        .collect()
}

/// For each point of `b` (xyz triples), the index of the nearest point of `a`, through a
/// uniform grid.
fn nearest(a: &[f64], b: &[f64]) -> Vec<usize> {
    let n = a.len() / 3;
    if n == 0 {
        return Vec::new();
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in a.chunks_exact(3) {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max).max(1e-12);
    let h = extent / (n as f64).cbrt().max(1.0);
    let dist = |i: usize, q: &[f64]| (0..3).map(|k| (a[i * 3 + k] - q[k]).powi(2)).sum::<f64>();
    let cell = |p: &[f64]| -> [i64; 3] { std::array::from_fn(|k| ((p[k] - lo[k]) / h).floor() as i64) };
    // The grid spans cells 0..=span on each axis; a query farther out than that is scanned.
    let span = (0..3).map(|k| ((hi[k] - lo[k]) / h).floor() as i64).max().unwrap_or(0).max(0);
    let scan = |q: &[f64]| {
        (0..n).fold((f64::INFINITY, 0), |best, i| {
            let e = dist(i, q);
            if e < best.0 {
                (e, i)
            } else {
                best
            }
        })
    };
    let mut grid: std::collections::HashMap<[i64; 3], Vec<usize>> = std::collections::HashMap::new();
    for (i, p) in a.chunks_exact(3).enumerate() {
        grid.entry(cell(p)).or_default().push(i);
    }
    b.chunks_exact(3)
        .map(|q| {
            let c = cell(q);
            // Shells past this radius hold no point.
            let reach = (0..3)
                .map(|k| c[k].saturating_abs().max(c[k].saturating_sub(span).saturating_abs()))
                .max()
                .unwrap_or(0);
            if !q.iter().all(|v| v.is_finite()) || reach > 2 * span + 2 {
                return scan(q).1;
            }
            let mut best = (f64::INFINITY, 0);
            let mut r = 0i64;
            // Search shells until the best candidate is closer than the unsearched ones.
            loop {
                for dx in -r..=r {
                    for dy in -r..=r {
                        for dz in -r..=r {
                            if dx.abs().max(dy.abs()).max(dz.abs()) != r {
                                continue;
                            }
                            for &i in grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]).into_iter().flatten() {
                                let e = dist(i, q);
                                if e < best.0 || (e == best.0 && i < best.1) {
                                    best = (e, i);
                                }
                            }
                        }
                    }
                }
                if best.0.is_finite() && best.0.sqrt() <= r as f64 * h || r >= reach {
                    break;
                }
                r += 1;
            }
            best.1
        })
        .collect()
}

/// A channel's key times and values.
type Keys = (Vec<f64>, Vec<f64>);

/// The channels of properties other than the four glTF 2.0 names, keyed by animation, path and
/// target (node and extensions), with their sampler's input and output values (empty when
/// unreadable).
fn unknown_channels(src: &Source) -> Vec<(String, Keys)> {
    let mut out = Vec::new();
    let known = ["translation", "rotation", "scale", "weights"];
    let animations = src.member("animations").unwrap_or_default();
    for (i, a) in animations.as_array().into_iter().flatten().enumerate() {
        let anim = a["name"].as_str().map_or_else(|| format!("#{i}"), |n| format!("'{}'", crate::error::quote(n)));
        for c in a["channels"].as_array().into_iter().flatten() {
            let t = &c["target"];
            let path = t["path"].as_str().unwrap_or_default();
            if known.contains(&path) {
                continue;
            }
            let target =
                serde_json::to_string(&serde_json::json!({ "node": t["node"], "extensions": t["extensions"] }))
                    .unwrap_or_default();
            let key = format!("{anim} '{}' {target}", crate::error::quote(path));
            let sampler = &a["samplers"][c["sampler"].as_u64().unwrap_or(u64::MAX) as usize];
            let read = |k: &str| -> Vec<f64> {
                sampler[k]
                    .as_u64()
                    .and_then(|i| src.doc.accessors().nth(i as usize))
                    .and_then(|acc| src.read(&acc).ok())
                    .map(|v| v.into_iter().map(f64::from).collect())
                    .unwrap_or_default()
            };
            out.push((key, (read("input"), read("output"))));
        }
    }
    out
}

fn keys_of<T>(v: &[(String, T)]) -> Vec<String> {
    v.iter().map(|x| x.0.clone()).collect()
}

fn find<'a, T>(v: &'a [(String, T)], name: &str) -> Option<&'a T> {
    v.iter().find(|x| x.0 == name).map(|x| &x.1)
}

#[cfg(test)]
mod tests {

    #[test]
    fn the_nearest_point_search_ends_for_far_and_non_finite_queries() {
        let a: Vec<f64> = (0..1000).flat_map(|i| [(i % 10) as f64, (i / 10 % 10) as f64, (i / 100) as f64]).collect();
        let b = [3.2, 4.9, 7.1, 100.0, -50.0, 5.0, 1e300, -1e300, 0.0, f64::NAN, 0.0, 0.0, f64::INFINITY, 1.0, 1.0];
        let got = super::nearest(&a, &b);
        assert_eq!(got[0], 3 + 50 + 700);
        assert_eq!(got[1], 9 + 500, "far outside: x 9, y 0, z 5");
        assert_eq!(got.len(), 5, "every query answered, even the ones with no nearest point");
    }

    #[test]
    fn json_numbers_compare_numerically() {
        let a = serde_json::json!({"m": [1.0, 2.0], "u": "mm"});
        let b = serde_json::json!({"m": [1.0, 2.5], "u": "mm", "x": 1});
        let (mut max, mut shape) = (0.0, Vec::new());
        super::json_diff("r", &a, &b, &mut max, &mut shape);
        assert_eq!(max, 0.5);
        assert_eq!(shape, vec!["r/x only in B".to_string()]);
    }
}
