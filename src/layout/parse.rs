//! Validation of the layout text, section by section: every error names the line of the entry.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;
use toml::Spanned;

use super::raw::{
    components, LineStarts, RawAttach, RawDeform, RawGroup, RawLayout, RawNeutral, RawNode, RawStabilize, RawTransfer,
};
use super::{
    Attach, DeformSettings, Follow, Layout, Lines, Neutral, Node, Offsets, Region, TransferScale, TransferSettings,
};
use crate::error::Result;
use crate::mocap::Units;

/// Parses and validates layout text; `path` names it in errors.
pub(super) fn parse(src: &str, path: &Path) -> Result<Layout> {
    let mut p = Parser {
        starts: LineStarts::new(src),
        lines: Lines { path: path.to_path_buf(), ..Lines::default() },
        names: HashMap::new(),
    };
    let raw: RawLayout = toml::from_str(src).map_err(|e| {
        let line = e.span().map(|s| p.starts.line(s.start));
        p.lines.error(line, e.message().trim().to_string())
    })?;
    let mocap_units = p.units(raw.mocap_units)?;
    let mesh_units = p.units(raw.mesh_units)?;
    let regions = p.regions(raw.region)?;
    let nodes = p.nodes(&regions, raw.node)?;
    let stabilize = p.stabilize(raw.stabilize)?;
    let bind = p.bind(raw.bind)?;
    let deform = p.deform(raw.deform)?;
    let attach = p.attach(raw.attach)?;
    let transfer = TransferSettings { neutral: p.neutral(raw.neutral)?, scale: p.transfer_scale(raw.transfer)? };
    let offsets = p.offsets(raw.offset)?;
    let rig = super::rig::parse(raw.rig, &p.starts, &p.lines)?;
    Ok(Layout {
        mocap_units,
        mesh_units,
        stabilize,
        regions,
        nodes,
        bind,
        deform,
        attach,
        transfer,
        offsets,
        rig,
        lines: p.lines,
    })
}

/// The state of one parse: where lines start, the lines recorded for later errors, and the
/// region and node names claimed so far (with their lines).
struct Parser {
    starts: LineStarts,
    lines: Lines,
    names: HashMap<String, usize>,
}

impl Parser {
    fn line<T>(&self, v: &Spanned<T>) -> usize {
        self.starts.line(v.span().start)
    }

    fn units(&self, u: Option<Spanned<String>>) -> Result<Option<Units>> {
        u.map(|u| u.get_ref().parse::<Units>().map_err(|e| self.lines.error(Some(self.line(&u)), e))).transpose()
    }

    /// Claims a region or node name: names are unique across both.
    fn claim(&mut self, name: &Spanned<String>) -> Result<()> {
        let line = self.line(name);
        if name.get_ref().is_empty() {
            return Err(self.lines.error(Some(line), "empty name".into()));
        }
        if let Some(prev) = self.names.insert(name.get_ref().clone(), line) {
            return Err(self
                .lines
                .error(Some(line), format!("name '{}' is already used on line {prev}", name.get_ref())));
        }
        Ok(())
    }

    /// `[[region]]`: each marker in exactly one region, components within its coordinates.
    fn regions(&mut self, raw: Vec<Spanned<RawGroup>>) -> Result<Vec<Region>> {
        let mut regions = Vec::new();
        let mut owner: HashMap<String, (String, usize)> = HashMap::new();
        for r in raw {
            let at = self.line(&r);
            let r = r.into_inner();
            self.claim(&r.name)?;
            let name = r.name.get_ref().clone();
            if r.markers.is_empty() {
                return Err(self.lines.error(Some(at), format!("region '{name}' has no markers")));
            }
            let mut markers = Vec::new();
            for m in &r.markers {
                let line = self.line(m);
                let label = m.get_ref().clone();
                if let Some((other, prev)) = owner.get(&label) {
                    return Err(self.lines.error(
                        Some(line),
                        format!("marker '{label}' is in region '{other}' (line {prev}) and in region '{name}'"),
                    ));
                }
                owner.insert(label.clone(), (name.clone(), line));
                self.lines.markers.entry(label.clone()).or_insert(line);
                markers.push(label);
            }
            let what = format!("region '{name}'");
            let components = components(&self.lines, &self.starts, &what, at, r.components, r.variance)?;
            if let super::Components::Count(n) = components {
                if n > 3 * markers.len() {
                    return Err(self.lines.error(
                        Some(at),
                        format!(
                            "region '{name}' asks for {n} components but has only {} coordinates (3 x {} markers)",
                            3 * markers.len(),
                            markers.len()
                        ),
                    ));
                }
            }
            regions.push(Region { name, markers, components });
        }
        Ok(regions)
    }

    /// `[[node]]`: every child exists and has one parent, the graph has no cycle; stored so that
    /// children come before parents.
    fn nodes(&mut self, regions: &[Region], raw: Vec<Spanned<RawNode>>) -> Result<Vec<Node>> {
        let mut raw_nodes = Vec::new();
        for n in raw {
            let at = self.line(&n);
            let n = n.into_inner();
            self.claim(&n.name)?;
            raw_nodes.push((at, n));
        }
        let region_markers: HashMap<&str, usize> = regions.iter().map(|r| (r.name.as_str(), r.markers.len())).collect();
        self.check_children(&region_markers, &raw_nodes)?;
        let order = self.children_first(&raw_nodes)?;
        let mut coords: HashMap<String, usize> = region_markers.iter().map(|(k, v)| (k.to_string(), 3 * v)).collect();
        let mut nodes = Vec::new();
        for i in order {
            let (at, n) = &raw_nodes[i];
            let name = n.name.get_ref().clone();
            let total: usize = n.children.iter().map(|c| coords[c.get_ref()]).sum();
            coords.insert(name.clone(), total);
            let (count, variance) = (n.components.clone(), n.variance.clone());
            let components = components(&self.lines, &self.starts, &format!("node '{name}'"), *at, count, variance)?;
            if let super::Components::Count(k) = components {
                if k > total {
                    return Err(self.lines.error(
                        Some(*at),
                        format!("node '{name}' asks for {k} components but its regions have {total} coordinates"),
                    ));
                }
            }
            nodes.push(Node { name, children: n.children.iter().map(|c| c.get_ref().clone()).collect(), components });
        }
        Ok(nodes)
    }

    /// Every node's children are known regions or nodes, not itself, each with one parent.
    fn check_children(&self, regions: &HashMap<&str, usize>, raw_nodes: &[(usize, RawNode)]) -> Result<()> {
        let known: HashSet<&str> = raw_nodes.iter().map(|(_, n)| n.name.get_ref().as_str()).collect();
        let mut parent: HashMap<&str, &str> = HashMap::new();
        for (at, n) in raw_nodes {
            let name = n.name.get_ref();
            if n.children.is_empty() {
                return Err(self.lines.error(Some(*at), format!("node '{name}' has no children")));
            }
            for c in &n.children {
                let line = self.line(c);
                let child = c.get_ref();
                if !regions.contains_key(child.as_str()) && !known.contains(child.as_str()) {
                    return Err(self.lines.error(Some(line), format!("node '{name}' has unknown child '{child}'")));
                }
                if child == name {
                    return Err(self.lines.error(Some(line), format!("node '{name}' is its own child")));
                }
                if let Some(p) = parent.insert(child, name) {
                    return Err(self.lines.error(
                        Some(line),
                        format!("'{child}' is a child of both '{p}' and '{name}'; the hierarchy is a tree"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The nodes in depth-first order, children before parents, with an explicit stack so a deep
    /// chain cannot overflow the call stack; a cycle is an error.
    fn children_first(&self, raw_nodes: &[(usize, RawNode)]) -> Result<Vec<usize>> {
        let node_index: HashMap<&str, usize> =
            raw_nodes.iter().enumerate().map(|(i, (_, n))| (n.name.get_ref().as_str(), i)).collect();
        let child_nodes = |i: usize| -> Vec<usize> {
            raw_nodes[i].1.children.iter().filter_map(|c| node_index.get(c.get_ref().as_str()).copied()).collect()
        };
        // 0 unseen, 1 on the current path, 2 done.
        let mut order: Vec<usize> = Vec::with_capacity(raw_nodes.len());
        let mut state = vec![0u8; raw_nodes.len()];
        for root in 0..raw_nodes.len() {
            if state[root] != 0 {
                continue;
            }
            state[root] = 1;
            let mut stack: Vec<(usize, Vec<usize>, usize)> = vec![(root, child_nodes(root), 0)];
            while let Some((i, children, next)) = stack.last_mut() {
                let Some(&j) = children.get(*next) else {
                    state[*i] = 2;
                    order.push(*i);
                    stack.pop();
                    continue;
                };
                *next += 1;
                match state[j] {
                    0 => {
                        state[j] = 1;
                        stack.push((j, child_nodes(j), 0));
                    }
                    1 => {
                        let (at, n) = &raw_nodes[j];
                        let message = format!("node '{}' is part of a cycle", n.name.get_ref());
                        return Err(self.lines.error(Some(*at), message));
                    }
                    _ => {}
                }
            }
        }
        Ok(order)
    }

    /// `[stabilize]`: three or more distinct rigid markers.
    fn stabilize(&mut self, raw: Option<RawStabilize>) -> Result<Vec<String>> {
        let Some(s) = raw else { return Ok(Vec::new()) };
        let mut seen = HashSet::new();
        let mut out = Vec::new();
        for m in s.markers {
            let line = self.line(&m);
            if !seen.insert(m.get_ref().clone()) {
                return Err(self.lines.error(Some(line), format!("stabilize lists '{}' twice", m.get_ref())));
            }
            self.lines.markers.entry(m.get_ref().clone()).or_insert(line);
            out.push(m.into_inner());
        }
        if out.len() < 3 {
            return Err(self.lines.error(None, format!("stabilize needs at least 3 markers, has {}", out.len())));
        }
        Ok(out)
    }

    /// `[bind]`: marker label = vertex index.
    fn bind(&mut self, raw: BTreeMap<String, Spanned<i64>>) -> Result<BTreeMap<String, usize>> {
        let mut bind = BTreeMap::new();
        for (label, v) in raw {
            let line = self.line(&v);
            let i = *v.get_ref();
            if i < 0 || i > u32::MAX as i64 {
                return Err(self.lines.error(Some(line), format!("bind: {label} = {i} is not a vertex index")));
            }
            self.lines.bind.insert(label.clone(), line);
            bind.insert(label, i as usize);
        }
        Ok(bind)
    }

    /// `[deform]`: a positive hold radius.
    fn deform(&self, raw: Option<Spanned<RawDeform>>) -> Result<DeformSettings> {
        let mut deform = DeformSettings::default();
        if let Some(r) = raw.and_then(|d| d.into_inner().radius) {
            let x = *r.get_ref();
            if !(x > 0.0 && x.is_finite()) {
                let message = format!("deform: radius = {x}, expected a positive length");
                return Err(self.lines.error(Some(self.line(&r)), message));
            }
            deform.radius = Some(x);
        }
        Ok(deform)
    }

    /// `[neutral]`: `time = T`, or `from = T0` and `to = T1` for a still span (seconds).
    fn neutral(&self, raw: Option<Spanned<RawNeutral>>) -> Result<Option<Neutral>> {
        let Some(raw) = raw else { return Ok(None) };
        let line = self.line(&raw);
        let n = raw.into_inner();
        let time = |t: &Spanned<f64>| -> Result<f64> {
            let x = *t.get_ref();
            if x.is_finite() && x >= 0.0 {
                Ok(x)
            } else {
                Err(self.lines.error(Some(self.line(t)), format!("neutral: {x} is not a time in seconds")))
            }
        };
        match (&n.time, &n.from, &n.to) {
            (Some(t), None, None) => Ok(Some(Neutral::At(time(t)?))),
            (None, Some(a), Some(b)) => {
                let (x, y) = (time(a)?, time(b)?);
                if y < x {
                    let message = format!("neutral: to = {y} is before from = {x}");
                    return Err(self.lines.error(Some(self.line(b)), message));
                }
                Ok(Some(Neutral::Span(x, y)))
            }
            _ => {
                let message = "neutral: needs time = T, or from = T0 and to = T1 (seconds)".into();
                Err(self.lines.error(Some(line), message))
            }
        }
    }

    /// `[offset]`: `default = MM` and `LABEL = MM`, each finite and at most a metre.
    fn offsets(&mut self, raw: BTreeMap<String, Spanned<f64>>) -> Result<Offsets> {
        let mut out = Offsets::default();
        for (label, v) in raw {
            let (line, x) = (self.line(&v), *v.get_ref());
            if !(x.is_finite() && x.abs() <= 1000.0) {
                return Err(self.lines.error(Some(line), format!("offset: {label} = {x}, expected millimetres")));
            }
            if label == "default" {
                out.default = x;
            } else {
                self.lines.markers.entry(label.clone()).or_insert(line);
                out.markers.insert(label, x);
            }
        }
        Ok(out)
    }

    /// `[transfer]`: `scale = "similarity"` or `"region"`.
    fn transfer_scale(&self, raw: Option<Spanned<RawTransfer>>) -> Result<TransferScale> {
        let Some(scale) = raw.and_then(|t| t.into_inner().scale) else { return Ok(TransferScale::default()) };
        match scale.get_ref().as_str() {
            "similarity" => Ok(TransferScale::Similarity),
            "region" => Ok(TransferScale::Region),
            other => Err(self.lines.error(
                Some(self.line(&scale)),
                format!("transfer: scale = \"{other}\", expected \"similarity\" or \"region\""),
            )),
        }
    }

    /// `[[attach]]`: a part by name and/or vertex ranges, following the skin or some markers.
    fn attach(&mut self, raw: Vec<Spanned<RawAttach>>) -> Result<Vec<Attach>> {
        let mut attach: Vec<Attach> = Vec::new();
        for a in raw {
            let line = self.line(&a);
            let entry = self.attach_one(line, a.into_inner())?;
            let part = entry.name();
            if attach.iter().any(|x| x.name() == part) {
                return Err(self.lines.error(Some(line), format!("attach: part '{part}' is attached twice")));
            }
            attach.push(entry);
        }
        Ok(attach)
    }

    fn attach_one(&mut self, line: usize, a: RawAttach) -> Result<Attach> {
        let name = a.part.as_ref().map(|p| p.get_ref().clone());
        if name.as_deref() == Some("") {
            return Err(self.lines.error(Some(line), "attach: empty part name".into()));
        }
        let mut vertices = Vec::new();
        for r in a.vertices.into_iter().flatten() {
            let [first, last] = *r.get_ref();
            if first < 0 || last < first || last > u32::MAX as i64 {
                return Err(self.lines.error(
                    Some(self.line(&r)),
                    format!("attach: vertices [{first}, {last}] is not a range of vertex indices (first <= last)"),
                ));
            }
            vertices.push([first as u32, last as u32]);
        }
        if name.is_none() && vertices.is_empty() {
            let message = "attach: needs part = \"NAME\" or vertices = [[FIRST, LAST]]".into();
            return Err(self.lines.error(Some(line), message));
        }
        let mut entry = Attach { part: name, vertices, follow: Follow::Skin, line };
        let part = entry.name();
        entry.follow = match (a.follow.get_ref().as_str(), a.markers) {
            ("skin", None) => Follow::Skin,
            ("markers", Some(m)) if !m.is_empty() => {
                for l in &m {
                    let at = self.line(l);
                    self.lines.markers.entry(l.get_ref().clone()).or_insert(at);
                }
                Follow::Markers(m.into_iter().map(Spanned::into_inner).collect())
            }
            ("markers", _) => {
                let message = format!("attach '{part}': follow = \"markers\" needs markers = [...]");
                return Err(self.lines.error(Some(line), message));
            }
            ("skin", Some(_)) => {
                return Err(self
                    .lines
                    .error(Some(line), format!("attach '{part}': follow = \"skin\" takes no markers")))
            }
            (other, _) => {
                return Err(self.lines.error(
                    Some(self.line(&a.follow)),
                    format!("attach '{part}': follow = \"{other}\", expected \"skin\" or \"markers\""),
                ))
            }
        };
        Ok(entry)
    }
}
