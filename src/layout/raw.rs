//! The layout file as TOML gives it, before validation: every value with its span, so errors
//! can name the line.

use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

use super::{Components, Lines};
use crate::error::Result;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawLayout {
    pub mocap_units: Option<Spanned<String>>,
    pub mesh_units: Option<Spanned<String>>,
    pub stabilize: Option<RawStabilize>,
    #[serde(default)]
    pub region: Vec<Spanned<RawGroup>>,
    #[serde(default)]
    pub node: Vec<Spanned<RawNode>>,
    #[serde(default)]
    pub bind: BTreeMap<String, Spanned<i64>>,
    pub deform: Option<Spanned<RawDeform>>,
    pub neutral: Option<Spanned<RawNeutral>>,
    pub transfer: Option<Spanned<RawTransfer>>,
    #[serde(default)]
    pub offset: BTreeMap<String, Spanned<f64>>,
    #[serde(default)]
    pub attach: Vec<Spanned<RawAttach>>,
    pub rig: Option<super::rig::RawRig>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDeform {
    pub radius: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawNeutral {
    pub time: Option<Spanned<f64>>,
    pub from: Option<Spanned<f64>>,
    pub to: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTransfer {
    pub scale: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAttach {
    pub part: Option<Spanned<String>>,
    pub vertices: Option<Vec<Spanned<[i64; 2]>>>,
    pub follow: Spanned<String>,
    pub markers: Option<Vec<Spanned<String>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawStabilize {
    pub markers: Vec<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawGroup {
    pub name: Spanned<String>,
    pub markers: Vec<Spanned<String>>,
    pub components: Option<Spanned<i64>>,
    pub variance: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawNode {
    pub name: Spanned<String>,
    pub children: Vec<Spanned<String>>,
    pub components: Option<Spanned<i64>>,
    pub variance: Option<Spanned<f64>>,
}

/// Line numbers of byte offsets, from where each line starts (one pass over the text, so that
/// naming lines stays linear in the layout's size).
pub(super) struct LineStarts(Vec<usize>);

impl LineStarts {
    pub fn new(src: &str) -> Self {
        // match_indices finds the line ends with the standard library's memchr.
        Self(std::iter::once(0).chain(src.match_indices('\n').map(|(i, _)| i + 1)).collect())
    }

    /// The 1-based line of `offset`.
    pub fn line(&self, offset: usize) -> usize {
        self.0.partition_point(|&s| s <= offset)
    }
}

/// What a region or node keeps: `components = N` or `variance = F`, exactly one, validated.
pub(super) fn components(
    lines: &Lines,
    starts: &LineStarts,
    what: &str,
    at: usize,
    count: Option<Spanned<i64>>,
    variance: Option<Spanned<f64>>,
) -> Result<Components> {
    match (count, variance) {
        (Some(c), None) => {
            let line = starts.line(c.span().start);
            let n = *c.get_ref();
            if n < 1 {
                return Err(lines.error(Some(line), format!("{what}: components = {n}, expected 1 or more")));
            }
            Ok(Components::Count(n as usize))
        }
        (None, Some(v)) => {
            let x = *v.get_ref();
            if !(x > 0.0 && x <= 1.0) {
                let line = starts.line(v.span().start);
                return Err(lines.error(Some(line), format!("{what}: variance = {x}, expected a fraction in (0, 1]")));
            }
            Ok(Components::Variance(x))
        }
        (Some(c), Some(_)) => {
            Err(lines
                .error(Some(starts.line(c.span().start)), format!("{what}: give components or variance, not both")))
        }
        (None, None) => Err(lines.error(Some(at), format!("{what}: needs components = N or variance = F"))),
    }
}
