//! The layout's `[rig]` section: what `build --rig` may do with the user's own shapes (their
//! range, the shapes held still, the pairs that never act together, the solve's ridge).

use std::collections::BTreeMap;
use std::fmt::Write;

use serde::{Deserialize, Serialize};
use toml::Spanned;

use super::raw::LineStarts;
use super::Lines;
use crate::error::Result;

/// How the capture drives a blendshape rig (`[rig]`); every shape is named as the rig names it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RigSettings {
    /// Per shape, its range `[lo, hi]` where it is not the rig's default `[0, 1]`.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub bounds: BTreeMap<String, [f64; 2]>,
    /// Shapes held at a value in every frame; also the value an unobservable shape is held at.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub hold: BTreeMap<String, f64>,
    /// Pairs that never act together (`eyeBlink_L` and `eyeWide_L`): when a frame solves both
    /// active, the weaker is zeroed and the frame solved again.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub exclusive: Vec<[String; 2]>,
    /// The ridge `lambda` on `|w|^2` (mm^2 of the capture at the markers); `None`:
    /// [`RigSettings::RIDGE`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ridge: Option<f64>,
    /// A shape that moves no marker farther than this (mm of the capture), alone or beyond what
    /// the other shapes can do, is unobservable and held; `None`: [`RigSettings::OBSERVABLE_MM`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observable_mm: Option<f64>,
    /// The sparsity threshold (mm of the capture): a shape enters a frame only where it
    /// explains more than this of the residual along its own motion; `None`:
    /// [`RigSettings::SPARSITY_MM`], 0: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sparsity_mm: Option<f64>,
    /// The line of each shape name in the file, for errors against the rig.
    #[serde(skip)]
    pub lines: BTreeMap<String, usize>,
}

impl RigSettings {
    /// The default ridge (mm^2): a weight of 1 costs as much as 0.1 mm of marker residual, which
    /// settles shapes the markers barely tell apart without pulling visible ones off the data.
    pub const RIDGE: f64 = 0.01;
    /// The default observability threshold (mm): about three times an optical system's noise.
    pub const OBSERVABLE_MM: f64 = 0.5;
    /// The default sparsity threshold (mm): a third of an optical system's noise, where the
    /// smoothed error was lowest on the real performances (whose faces use many small weights at
    /// once) and on the synthetic ICT one (docs/rig.md).
    pub const SPARSITY_MM: f64 = 0.05;

    /// The solve's terms this section gives, with the defaults for those it does not.
    pub fn terms(&self) -> RigTerms {
        RigTerms {
            ridge: self.ridge.unwrap_or(RigSettings::RIDGE),
            observable_mm: self.observable_mm.unwrap_or(RigSettings::OBSERVABLE_MM),
            sparsity_mm: self.sparsity_mm.unwrap_or(RigSettings::SPARSITY_MM),
        }
    }

    pub(super) fn is_default(&self) -> bool {
        self == &RigSettings::default()
    }

    /// The section as TOML, empty when every setting is the default.
    pub(super) fn to_toml(&self, s: &mut String) {
        if self.is_default() {
            return;
        }
        s.push_str("\n[rig]\n");
        if !self.exclusive.is_empty() {
            let pairs: Vec<String> = self.exclusive.iter().map(|[a, b]| format!("[\"{a}\", \"{b}\"]")).collect();
            let _ = writeln!(s, "exclusive = [{}]", pairs.join(", "));
        }
        let table =
            |m: &mut dyn Iterator<Item = (String, String)>| m.map(|(k, v)| format!("{k} = {v}")).collect::<Vec<_>>();
        if !self.bounds.is_empty() {
            let entries = table(&mut self.bounds.iter().map(|(k, [l, h])| (k.clone(), format!("[{l:?}, {h:?}]"))));
            let _ = writeln!(s, "bounds = {{ {} }}", entries.join(", "));
        }
        if !self.hold.is_empty() {
            let entries = table(&mut self.hold.iter().map(|(k, v)| (k.clone(), format!("{v:?}"))));
            let _ = writeln!(s, "hold = {{ {} }}", entries.join(", "));
        }
        if let Some(r) = self.ridge {
            let _ = writeln!(s, "ridge = {r:?}");
        }
        if let Some(o) = self.observable_mm {
            let _ = writeln!(s, "observable_mm = {o:?}");
        }
        if let Some(t) = self.sparsity_mm {
            let _ = writeln!(s, "sparsity_mm = {t:?}");
        }
    }

    /// The names this section gives that are not among the rig's `shapes`, with their lines.
    pub fn unknown<'a>(&'a self, shapes: &'a [String]) -> impl Iterator<Item = (&'a str, usize)> + 'a {
        self.lines.iter().filter(|(n, _)| !shapes.contains(n)).map(|(n, &l)| (n.as_str(), l))
    }
}

/// The terms of the rig solve, in the capture's millimetres: what `build --rig` used, for its
/// report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RigTerms {
    /// The ridge `lambda` on `|w|^2` (mm^2 at the markers).
    pub ridge: f64,
    /// The visibility threshold (mm).
    pub observable_mm: f64,
    /// The sparsity threshold `tau` (mm); 0: none.
    pub sparsity_mm: f64,
}

/// `[rig]` as TOML gives it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRig {
    #[serde(default)]
    bounds: BTreeMap<String, Spanned<[f64; 2]>>,
    #[serde(default)]
    hold: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    exclusive: Vec<Spanned<[String; 2]>>,
    ridge: Option<Spanned<f64>>,
    observable_mm: Option<Spanned<f64>>,
    sparsity_mm: Option<Spanned<f64>>,
}

/// Validates `[rig]`: finite bounds with `lo <= hi`, finite held values, pairs of two different
/// shapes, a positive ridge and threshold, a sparsity of at least 0.
pub(super) fn parse(raw: Option<RawRig>, starts: &LineStarts, lines: &Lines) -> Result<RigSettings> {
    let Some(raw) = raw else { return Ok(RigSettings::default()) };
    let line = |span: std::ops::Range<usize>| starts.line(span.start);
    let mut out = RigSettings::default();
    for (name, b) in raw.bounds {
        let (at, [lo, hi]) = (line(b.span()), *b.get_ref());
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(
                lines.error(Some(at), format!("rig: bounds {name} = [{lo}, {hi}], expected [lo, hi] with lo <= hi"))
            );
        }
        out.lines.entry(name.clone()).or_insert(at);
        out.bounds.insert(name, [lo, hi]);
    }
    for (name, v) in raw.hold {
        let (at, x) = (line(v.span()), *v.get_ref());
        if !x.is_finite() {
            return Err(lines.error(Some(at), format!("rig: hold {name} = {x}, expected a weight")));
        }
        out.lines.entry(name.clone()).or_insert(at);
        out.hold.insert(name, x);
    }
    for p in raw.exclusive {
        let at = line(p.span());
        let [a, b] = p.into_inner();
        if a == b {
            return Err(lines.error(Some(at), format!("rig: exclusive pair [\"{a}\", \"{b}\"] names one shape twice")));
        }
        out.lines.entry(a.clone()).or_insert(at);
        out.lines.entry(b.clone()).or_insert(at);
        out.exclusive.push([a, b]);
    }
    let above = |v: Option<Spanned<f64>>, what: &str, zero: bool| -> Result<Option<f64>> {
        let Some(v) = v else { return Ok(None) };
        let x = *v.get_ref();
        if !(x.is_finite() && (x > 0.0 || zero && x == 0.0)) {
            let expected = if zero { "a number of at least 0" } else { "a positive number" };
            return Err(lines.error(Some(line(v.span())), format!("rig: {what} = {x}, expected {expected}")));
        }
        Ok(Some(x))
    };
    out.ridge = above(raw.ridge, "ridge", false)?;
    out.observable_mm = above(raw.observable_mm, "observable_mm", false)?;
    out.sparsity_mm = above(raw.sparsity_mm, "sparsity_mm", true)?;
    Ok(out)
}
