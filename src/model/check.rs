//! Structural checks of a model read from a file: every size and index agrees with the others and
//! with the layout the model records, so that no later step (projection, propagation,
//! reconstruction) indexes past an array, whatever a tool or a hand did to the asset's JSON. Every
//! problem is collected with its JSON path, not only the first.

use super::{Child, Model, Subspace};
use crate::error::Problems;

impl Model {
    /// Checks that the model's sizes and indices agree with each other; the error names the
    /// first problem and how many more there are.
    pub fn check(&self) -> Result<(), String> {
        let mut out = Problems::default();
        self.problems("model", &mut out);
        out.into_message()
    }

    /// Every disagreement of the model's sizes, indices and values, at JSON paths under `at`.
    pub(crate) fn problems(&self, at: &str, out: &mut Problems) {
        let r = self.regions.len();
        let m = self.markers.len();
        self.layout_problems(at, out);
        let offsets = &self.offsets;
        let ordered = offsets.len() == r + 1 && offsets.first() == Some(&0) && offsets.windows(2).all(|w| w[0] <= w[1]);
        if !ordered {
            out.push(
                format!("{at}.offsets"),
                format!("{} offsets {}", offsets.len(), short(offsets)),
                Some(format!("{} (one per region and the end), from 0 in order", r + 1)),
            );
        } else if offsets[r] != 3 * m {
            out.push(
                format!("{at}.offsets[{r}]"),
                offsets[r].to_string(),
                Some(format!("{} ({m} markers x 3)", 3 * m)),
            );
        }
        let spans_known = ordered && offsets[r] == 3 * m;
        let span = |i: usize| offsets[i + 1] - offsets[i];
        for (i, s) in self.regions.iter().enumerate() {
            let p = format!("{at}.regions[{i}]");
            let dims = spans_known.then(|| (span(i), format!("{} markers x 3", span(i) / 3)));
            space_problems(s, r, dims, &p, out);
            if s.regions != [i] {
                out.push(
                    format!("{p}.regions"),
                    format!("{:?}", s.regions),
                    Some(format!("[{i}] (the region itself)")),
                );
            }
        }
        for (j, n) in self.nodes.iter().enumerate() {
            let p = format!("{at}.nodes[{j}]");
            let in_range = n.space.regions.iter().all(|&i| i < r);
            let dims = (spans_known && in_range).then(|| {
                let d: usize = n.space.regions.iter().map(|&i| span(i)).sum();
                (d, "its regions' coordinates".to_string())
            });
            space_problems(&n.space, r, dims, &format!("{p}.space"), out);
            self.node_problems(j, &p, out);
        }
        if !(self.rate.is_finite() && self.rate > 0.0) {
            out.push(format!("{at}.rate"), self.rate.to_string(), Some("a frame rate above 0 Hz".into()));
        }
        if let Some(s) = &self.stabilization {
            let (l, n) = (s.labels.len(), s.reference.len());
            if n != 3 * l {
                out.push(
                    format!("{at}.stabilization.reference"),
                    format!("{n} values"),
                    Some(format!("{} ({l} markers x 3)", 3 * l)),
                );
            }
            finite(s.reference.iter().map(|&x| x as f64), &format!("{at}.stabilization.reference"), out);
        }
    }

    /// Node `j`'s children: regions, or nodes before it (so the hierarchy has no cycle), whose
    /// regions together are the node's.
    fn node_problems(&self, j: usize, p: &str, out: &mut Problems) {
        let (r, n) = (self.regions.len(), &self.nodes[j]);
        let mut leaves = Vec::new();
        for (c, child) in n.children.iter().enumerate() {
            match *child {
                Child::Region(i) if i < r => leaves.push(i),
                Child::Node(k) if k < j => leaves.extend(&self.nodes[k].space.regions),
                Child::Region(i) => {
                    out.push(format!("{p}.children[{c}]"), format!("region {i}"), Some(format!("a region below {r}")))
                }
                Child::Node(k) => out.push(
                    format!("{p}.children[{c}]"),
                    format!("node {k}"),
                    Some(format!("a region, or a node before {j} (children come before their parents)")),
                ),
            }
        }
        leaves.sort_unstable();
        leaves.dedup();
        if leaves != n.space.regions {
            out.push(
                format!("{p}.space.regions"),
                short(&n.space.regions),
                Some(format!("{} (the regions of its children)", short(&leaves))),
            );
        }
    }

    /// The model against the layout it records: the same regions and nodes by name, and the
    /// layout's markers in model order.
    fn layout_problems(&self, at: &str, out: &mut Problems) {
        let layout = &self.layout;
        if layout.regions.len() != self.regions.len() {
            let expected = format!("{} (the model's regions)", self.regions.len());
            out.push(format!("{at}.layout.regions"), format!("{} regions", layout.regions.len()), Some(expected));
        }
        for (i, (s, l)) in self.regions.iter().zip(&layout.regions).enumerate() {
            if s.name != l.name {
                let expected = format!("'{}' (the layout's region {i})", crate::error::quote(&l.name));
                out.push(
                    format!("{at}.regions[{i}].name"),
                    format!("'{}'", crate::error::quote(&s.name)),
                    Some(expected),
                );
            }
        }
        if layout.nodes.len() != self.nodes.len() {
            let expected = format!("{} (the model's nodes)", self.nodes.len());
            out.push(format!("{at}.layout.nodes"), format!("{} nodes", layout.nodes.len()), Some(expected));
        }
        for (j, (n, l)) in self.nodes.iter().zip(&layout.nodes).enumerate() {
            if n.space.name != l.name {
                let expected = format!("'{}' (the layout's node {j})", crate::error::quote(&l.name));
                let found = format!("'{}'", crate::error::quote(&n.space.name));
                out.push(format!("{at}.nodes[{j}].space.name"), found, Some(expected));
            }
        }
        let wanted = layout.modelled_markers();
        if wanted.len() != self.markers.len() {
            let expected = format!("{} (the layout's regions' markers)", wanted.len());
            out.push(format!("{at}.markers"), format!("{} labels", self.markers.len()), Some(expected));
        }
        for (i, (a, b)) in self.markers.iter().zip(&wanted).enumerate() {
            if a != b {
                let expected = format!("'{}' (the layout's marker there)", crate::error::quote(b));
                out.push(format!("{at}.markers[{i}]"), format!("'{}'", crate::error::quote(a)), Some(expected));
            }
        }
    }
}

/// One PCA space's sizes: a mean of `dims` coordinates (when the offsets say how many, with
/// why), a basis of `components x dims`, a sigma and an eigenvalue per component, finite
/// values, and regions (of `regions`) in model order.
fn space_problems(s: &Subspace, regions: usize, dims: Option<(usize, String)>, p: &str, out: &mut Problems) {
    let k = s.components();
    let d = match dims {
        Some((d, why)) => {
            if s.dims() != d {
                out.push(format!("{p}.mean"), format!("{} values", s.dims()), Some(format!("{d} ({why})")));
            }
            d
        }
        None => s.dims(),
    };
    if s.basis.len() != k * d {
        let expected = format!("{} ({k} components x {d} coordinates)", k * d);
        out.push(format!("{p}.basis"), format!("{} values", s.basis.len()), Some(expected));
    }
    if s.eigenvalues.len() < k {
        let expected = format!("at least {k} (one per kept component)");
        out.push(format!("{p}.eigenvalues"), format!("{} values", s.eigenvalues.len()), Some(expected));
    }
    finite(s.mean.iter().copied(), &format!("{p}.mean"), out);
    finite(s.basis.iter().copied(), &format!("{p}.basis"), out);
    finite(s.eigenvalues.iter().copied(), &format!("{p}.eigenvalues"), out);
    if let Some((i, x)) = s.sigmas.iter().enumerate().find(|(_, x)| !(x.is_finite() && **x >= 0.0)) {
        out.push(format!("{p}.sigmas[{i}]"), x.to_string(), Some("a finite sigma of 0 or more".into()));
    }
    let ordered = !s.regions.is_empty() && s.regions.windows(2).all(|w| w[0] < w[1]);
    if !ordered || s.regions.iter().any(|&i| i >= regions) {
        let expected = format!("regions of the model (below {regions}), in increasing order");
        out.push(format!("{p}.regions"), short(&s.regions), Some(expected));
    }
}

/// The first value of `values` that is not a finite number, as a problem at `p[index]`.
fn finite(values: impl Iterator<Item = f64>, p: &str, out: &mut Problems) {
    if let Some((i, x)) = values.enumerate().find(|(_, x)| !x.is_finite()) {
        out.push(format!("{p}[{i}]"), x.to_string(), Some("a finite number".into()));
    }
}

/// A short list of indices for a message: at most eight, then how many more.
fn short(v: &[usize]) -> String {
    let shown: Vec<String> = v.iter().take(8).map(|x| x.to_string()).collect();
    let more = if v.len() > 8 { format!(", ... {} more", v.len() - 8) } else { String::new() };
    format!("[{}{more}]", shown.join(", "))
}
