//! The paper's editing operations on weight curves, without a DCC tool: frame-level (`set`,
//! `offset`, `scale` over a time range) and sequence-level (`key`: move or insert a control
//! point; `delete`: take one out of a curve), applied in order to an asset's weight track, optionally followed by propagation
//! through the hierarchy with locked regions.
//!
//! Operations act on the track's keys. On a LINEAR track written by `build` there is a key per
//! captured frame, so a range edit is exact at every frame; on a CUBICSPLINE track (Catmull-Rom
//! keys) a key edit re-derives the Catmull-Rom tangents around the key, so the curve stays
//! smooth, and an inserted key keeps every other channel's curve exactly.

use std::fmt;
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::gltf::Imported;
use crate::model::Track;
use crate::roundtrip::reconstruct::PropagateOptions;

/// A time range in seconds; an open end reaches the end of the curve.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TimeRange {
    /// First time (inclusive).
    pub start: Option<f64>,
    /// Last time (inclusive).
    pub end: Option<f64>,
}

impl TimeRange {
    /// Whether `t` lies in the range (to a microsecond, as key times are f32).
    pub fn contains(&self, t: f64) -> bool {
        self.start.is_none_or(|s| t >= s - 1e-6) && self.end.is_none_or(|e| t <= e + 1e-6)
    }
}

/// What an operation does to the values it selects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Replace with the value (tangents flattened).
    Set(f64),
    /// Add the value.
    Offset(f64),
    /// Multiply by the value (tangents too).
    Scale(f64),
}

/// One editing operation.
#[derive(Debug, Clone, PartialEq)]
pub enum Op {
    /// `PATTERN=VALUE[@T0..T1]` on the blendshapes matching the glob pattern.
    Range {
        /// Glob over target names (`*` any run, `?` one character).
        pattern: String,
        /// The change.
        action: Action,
        /// Where.
        range: TimeRange,
        /// Seconds over which the change blends in after the range's start and out before its
        /// end (`~E` after the range; `None`: not given, a hard step).
        ease: Option<f64>,
    },
    /// `NAME@T=VALUE`: the curve of one blendshape passes through `VALUE` at `T`.
    Key {
        /// The blendshape.
        name: String,
        /// Time (s).
        time: f64,
        /// Weight (sigmas).
        value: f64,
    },
    /// `NAME@T`: the curve of one blendshape no longer passes through its key at `T`; the key's
    /// value becomes what the neighbouring keys give there. The key time stays, as the track's
    /// other curves share it.
    Delete {
        /// The blendshape.
        name: String,
        /// Time of the key (s).
        time: f64,
    },
}

fn number(s: &str, what: &str, spec: &str) -> Result<f64> {
    s.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| Error::Invalid(format!("'{spec}': {what} '{s}' is not a number")))
}

impl Op {
    /// The command-line flags that give this operation to `orthoblend edit`.
    pub const KINDS: [&'static str; 5] = ["set", "offset", "scale", "key", "delete"];

    /// Parses the argument of `--set`, `--offset` or `--scale` (`kind`), of `--key` or of
    /// `--delete`.
    pub fn parse(kind: &str, spec: &str) -> Result<Op> {
        if kind == "delete" {
            let (name, time) =
                spec.split_once('@').ok_or_else(|| Error::Invalid(format!("'{spec}': expected NAME@TIME")))?;
            return Ok(Op::Delete { name: name.trim().to_string(), time: number(time, "time", spec)? });
        }
        if kind == "key" {
            let (lhs, value) =
                spec.split_once('=').ok_or_else(|| Error::Invalid(format!("'{spec}': expected NAME@TIME=VALUE")))?;
            let (name, time) =
                lhs.split_once('@').ok_or_else(|| Error::Invalid(format!("'{spec}': expected NAME@TIME=VALUE")))?;
            return Ok(Op::Key {
                name: name.trim().to_string(),
                time: number(time, "time", spec)?,
                value: number(value, "value", spec)?,
            });
        }
        let (pattern, rest) =
            spec.split_once('=').ok_or_else(|| Error::Invalid(format!("'{spec}': expected PATTERN=VALUE[@T0..T1]")))?;
        let (rest, ease) = match rest.split_once('~') {
            None => (rest, None),
            Some((r, e)) => {
                let e = number(e, "ease", spec)?;
                if e < 0.0 || !rest.contains('@') {
                    return Err(Error::Invalid(format!(
                        "'{spec}': an ease is seconds (0 or more) after a time range, as in PATTERN=V@T0..T1~0.2"
                    )));
                }
                (r, Some(e))
            }
        };
        let (value, range) = match rest.split_once('@') {
            None => (rest, TimeRange::default()),
            Some((v, r)) => {
                let (a, b) = r.split_once("..").ok_or_else(|| {
                    Error::Invalid(format!("'{spec}': a range is T0..T1 (either end may be left out)"))
                })?;
                let end = |s: &str| -> Result<Option<f64>> {
                    if s.trim().is_empty() {
                        Ok(None)
                    } else {
                        number(s, "time", spec).map(Some)
                    }
                };
                (v, TimeRange { start: end(a)?, end: end(b)? })
            }
        };
        let v = number(value, "value", spec)?;
        let action = match kind {
            "set" => Action::Set(v),
            "offset" => Action::Offset(v),
            "scale" => Action::Scale(v),
            _ => return Err(Error::Invalid(format!("unknown edit '{kind}'"))),
        };
        Ok(Op::Range { pattern: pattern.trim().to_string(), action, range, ease })
    }
}

impl Op {
    /// The flag (without `--`) and its argument, as [`Op::parse`] reads them back exactly.
    pub fn spec(&self) -> (&'static str, String) {
        match self {
            Op::Key { name, time, value } => ("key", format!("{name}@{time}={value}")),
            Op::Delete { name, time } => ("delete", format!("{name}@{time}")),
            Op::Range { pattern, action, range, ease } => {
                let (k, v) = match action {
                    Action::Set(v) => ("set", v),
                    Action::Offset(v) => ("offset", v),
                    Action::Scale(v) => ("scale", v),
                };
                let end = |x: Option<f64>| x.map(|x| x.to_string()).unwrap_or_default();
                let ease = ease.map(|e| format!("~{e}")).unwrap_or_default();
                (k, format!("{pattern}={v}@{}..{}{ease}", end(range.start), end(range.end)))
            }
        }
    }
}

impl fmt::Display for Op {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (kind, spec) = self.spec();
        write!(f, "{kind} {spec}")
    }
}

impl FromStr for TimeRange {
    type Err = Error;
    fn from_str(s: &str) -> Result<TimeRange> {
        match Op::parse("set", &format!("x=0@{s}"))? {
            Op::Range { range, .. } => Ok(range),
            _ => Err(Error::Invalid(format!("'{s}' is not a time range"))),
        }
    }
}

/// Whether `name` matches the glob `pattern` (`*` any run, `?` one character).
pub fn glob(pattern: &str, name: &str) -> bool {
    let (p, n): (Vec<char>, Vec<char>) = (pattern.chars().collect(), name.chars().collect());
    let (mut i, mut j, mut star, mut mark) = (0, 0, None, 0);
    while j < n.len() {
        if i < p.len() && (p[i] == '?' || p[i] == n[j]) {
            i += 1;
            j += 1;
        } else if i < p.len() && p[i] == '*' {
            star = Some(i);
            mark = j;
            i += 1;
        } else if let Some(s) = star {
            i = s + 1;
            mark += 1;
            j = mark;
        } else {
            return false;
        }
    }
    p[i..].iter().all(|&c| c == '*')
}

fn channel(names: &[String], name: &str) -> Result<usize> {
    names.iter().position(|n| n == name).ok_or_else(|| Error::Invalid(format!("no blendshape '{name}' in the asset")))
}

/// Applies one operation to a track over targets `names`. Returns how many key values changed.
pub fn apply(t: &mut Track, names: &[String], op: &Op) -> Result<usize> {
    match op {
        Op::Key { name, time, value } => {
            let c = channel(names, name)?;
            let k = t.key_at(*time);
            let i = t.slot(k, 1, c);
            t.values[i] = *value as f32;
            t.retangent(c, k.saturating_sub(1)..k + 2);
            Ok(1)
        }
        Op::Delete { name, time } => {
            let c = channel(names, name)?;
            let k = t.times.partition_point(|&x| (x as f64) < time - 1e-6);
            if k >= t.times.len() || (t.times[k] as f64 - time).abs() > 1e-6 {
                return Err(Error::Invalid(format!("'{name}' has no key at {time} s")));
            }
            let value = t.without_key(k, c);
            let i = t.slot(k, 1, c);
            t.values[i] = value as f32;
            t.retangent(c, k.saturating_sub(1)..k + 2);
            Ok(1)
        }
        Op::Range { pattern, action, range, ease } => {
            let chans: Vec<usize> = (0..names.len()).filter(|&c| glob(pattern, &names[c])).collect();
            if chans.is_empty() {
                return Err(Error::Invalid(format!("no blendshape matches '{pattern}'")));
            }
            let ease = Ease::new(*range, ease.unwrap_or(0.0));
            if t.is_cubic() {
                // Keys where the blend starts and ends: Hermite segments between them with the
                // blend's own slopes are the smoothstep exactly.
                let (first, last) = (t.times.first().copied(), t.times.last().copied());
                if let (Some(first), Some(last)) = (first, last) {
                    for time in ease.knots().into_iter().filter(|&x| x > first as f64 && x < last as f64) {
                        t.key_at(time);
                    }
                }
            }
            let keys: Vec<usize> = (0..t.times.len()).filter(|&k| range.contains(t.times[k] as f64)).collect();
            if keys.is_empty() {
                return Err(Error::Invalid(format!("no key lies in the time range of '{op}'")));
            }
            for &k in &keys {
                let (f, df) = ease.at(t.times[k] as f64);
                for &c in &chans {
                    change_key(t, (k, c), *action, (f, df));
                }
            }
            Ok(keys.len() * chans.len())
        }
    }
}

/// Changes key `k` of channel `c` by `action`, blended in by the factor `f` (1: all of it)
/// whose time derivative is `df`: the value `v` becomes `v + f g(v)` (`g` the full change) and
/// a CUBICSPLINE key's tangents the derivative of that, `m + df g(v) + f g'(v) m`. With `f = 1`
/// an offset keeps the tangents, a scale scales them and a set flattens them.
fn change_key(t: &mut Track, (k, c): (usize, usize), action: Action, (f, df): (f64, f64)) {
    let i = t.slot(k, 1, c);
    let v = t.values[i] as f64;
    let (g, dg) = match action {
        Action::Set(x) => (x - v, -1.0),
        Action::Offset(x) => (x, 0.0),
        Action::Scale(x) => (v * (x - 1.0), x - 1.0),
    };
    t.values[i] = (v + f * g) as f32;
    if t.is_cubic() {
        for part in [0, 2] {
            let j = t.slot(k, part, c);
            let m = t.values[j] as f64;
            t.values[j] = (m + df * g + f * dg * m) as f32;
        }
    }
}

/// How much of a range edit applies at each time: all of it, except within `seconds` after the
/// range's start and before its end, where it blends in and out along a smoothstep, so the
/// curve stays continuous with continuous slope. An open end does not blend. The ease is at
/// most half the range.
#[derive(Debug, Clone, Copy)]
struct Ease {
    range: TimeRange,
    seconds: f64,
}

impl Ease {
    fn new(range: TimeRange, seconds: f64) -> Ease {
        let half = match (range.start, range.end) {
            (Some(a), Some(b)) => ((b - a) / 2.0).max(0.0),
            _ => f64::INFINITY,
        };
        Ease { range, seconds: seconds.min(half) }
    }

    /// The factor at `t` and its derivative (per second).
    fn at(&self, t: f64) -> (f64, f64) {
        let e = self.seconds;
        if e <= 0.0 {
            return (1.0, 0.0);
        }
        // Smoothstep 3u^2 - 2u^3 and its slope, over u in [0, 1].
        let ramp = |u: f64| {
            let u = u.clamp(0.0, 1.0);
            (u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u) / e)
        };
        let rise = self.range.start.map_or((1.0, 0.0), |s| ramp((t - s) / e));
        let fall = self.range.end.map_or((1.0, 0.0), |end| {
            let (f, df) = ramp((end - t) / e);
            (f, -df)
        });
        if rise.0 <= fall.0 {
            rise
        } else {
            fall
        }
    }

    /// The times the blend starts and ends at.
    fn knots(&self) -> Vec<f64> {
        if self.seconds <= 0.0 {
            return Vec::new();
        }
        let e = self.seconds;
        let mut knots: Vec<f64> = Vec::new();
        knots.extend(self.range.start.into_iter().flat_map(|s| [s, s + e]));
        knots.extend(self.range.end.into_iter().flat_map(|end| [end - e, end]));
        knots
    }
}

/// What [`edit`] did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EditReport {
    /// Per operation, its text and the key values it changed.
    pub operations: Vec<(String, usize)>,
    /// Keys of the result.
    pub keys: usize,
    /// Propagation, when asked for: keys at which an edit was propagated.
    pub propagated_keys: Option<usize>,
    /// Key values of a rig's shapes that the operations took out of the shape's range, and that
    /// were put back at the nearest end of it.
    pub clamped: usize,
}

/// Puts every key value of a rig's shapes back inside the shape's range (the rig's bounds, by
/// name); returns how many moved.
fn clamp_to_ranges(t: &mut Track, imported: &Imported) -> usize {
    let Some(rig) = &imported.model.rig else { return 0 };
    let mut moved = 0;
    for (j, &[lo, hi]) in rig.bounds.iter().enumerate() {
        let Some(c) = imported.targets.of_blendshape.get(j).copied().flatten() else { continue };
        for k in 0..t.times.len() {
            let i = t.slot(k, 1, c);
            let v = t.values[i] as f64;
            if v < lo || v > hi {
                t.values[i] = v.clamp(lo, hi) as f32;
                t.retangent(c, k.saturating_sub(1)..k + 2);
                moved += 1;
            }
        }
    }
    moved
}

/// Applies `ops` in order to the imported face weights (sigmas), then propagates the change when
/// `propagate` is given: at every key, the blendshapes the operations changed are the edits.
pub fn edit(imported: &Imported, ops: &[Op], propagate: Option<&PropagateOptions>) -> Result<(Track, EditReport)> {
    let mut t = imported.weights.clone();
    let mut operations = Vec::new();
    for op in ops {
        operations.push((op.to_string(), apply(&mut t, &imported.names, op)?));
    }
    let clamped = clamp_to_ranges(&mut t, imported);
    let mut propagated_keys = None;
    if let Some(opts) = propagate {
        if imported.model.rig.is_some() {
            return Err(super::no_propagation_on_rig(&imported.source.path, "edit without --propagate"));
        }
        let m = &imported.model.model;
        let constrained = m.constrained_regions(&opts.constrain)?;
        // Per key, the asset's original weights and the edited ones, in model order.
        let (index, n, keys) = (&imported.targets.of_blendshape, m.blendshape_names().len(), t.times.len());
        let (mut before, mut after) = (vec![0.0; keys * n], vec![0.0; keys * n]);
        let mut orig = vec![0.0; t.width];
        for k in 0..keys {
            imported.weights.eval(t.times[k] as f64, &mut orig);
            let now: Vec<f64> = (0..t.width).map(|c| t.values[t.slot(k, 1, c)] as f64).collect();
            imported.targets.to_model(&orig, &mut before[k * n..(k + 1) * n]);
            imported.targets.to_model(&now, &mut after[k * n..(k + 1) * n]);
        }
        let flags = m.propagate_frames(&before, &mut after, &constrained, opts.estimate, opts.tolerance)?;
        let mut changed = vec![false; t.width];
        for (k, _) in flags.iter().enumerate().filter(|(_, f)| f.iter().any(|e| *e)) {
            for (j, i) in index.iter().enumerate() {
                if let Some(c) = *i {
                    let (slot, w) = (t.slot(k, 1, c), after[k * n + j]);
                    if (t.values[slot] as f64 - w).abs() > 1e-7 {
                        changed[c] = true;
                    }
                    t.values[slot] = w as f32;
                }
            }
        }
        let count = flags.iter().filter(|f| f.iter().any(|e| *e)).count();
        let keys = t.times.len();
        for (c, _) in changed.iter().enumerate().filter(|(_, ch)| **ch) {
            t.retangent(c, 0..keys);
        }
        propagated_keys = Some(count);
    }
    let keys = t.times.len();
    Ok((t, EditReport { operations, keys, propagated_keys, clamped }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Interpolation;

    fn linear() -> Track {
        Track {
            times: vec![0.0, 1.0, 2.0, 3.0],
            interpolation: Interpolation::Linear,
            width: 2,
            values: vec![0.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0, 1.0],
        }
    }

    #[test]
    fn globs_match_like_a_shell() {
        assert!(glob("left_cheek_*", "left_cheek_2"));
        assert!(glob("*_1", "jaw_1"));
        assert!(glob("jaw_?", "jaw_3"));
        assert!(!glob("jaw_?", "jaw_10"));
        assert!(!glob("left_*", "right_cheek_1"));
        assert!(glob("*", "anything"));
    }

    #[test]
    fn specs_parse_with_open_ranges() {
        let op = Op::parse("scale", "left_cheek_*=1.5@..2.5").unwrap();
        assert_eq!(
            op,
            Op::Range {
                pattern: "left_cheek_*".into(),
                action: Action::Scale(1.5),
                range: TimeRange { start: None, end: Some(2.5) },
                ease: None,
            }
        );
        assert!(Op::parse("set", "jaw_1=x").is_err());
        assert!(Op::parse("set", "jaw_1=1@2").is_err());
        assert_eq!(Op::parse("key", "jaw_1@0.5=2").unwrap(), Op::Key { name: "jaw_1".into(), time: 0.5, value: 2.0 });
    }

    #[test]
    fn range_edits_touch_only_their_keys_and_channels() {
        let names = vec!["a_1".to_string(), "b_1".to_string()];
        let mut t = linear();
        assert_eq!(apply(&mut t, &names, &Op::parse("offset", "a_*=10@1..2").unwrap()).unwrap(), 2);
        assert_eq!(t.values, vec![0.0, 1.0, 11.0, 1.0, 12.0, 1.0, 3.0, 1.0]);
        apply(&mut t, &names, &Op::parse("scale", "b_1=2").unwrap()).unwrap();
        assert_eq!(t.values, vec![0.0, 2.0, 11.0, 2.0, 12.0, 2.0, 3.0, 2.0]);
        assert!(apply(&mut t, &names, &Op::parse("set", "c_*=0").unwrap()).is_err());
    }

    #[test]
    fn a_deleted_key_follows_its_neighbours_and_specs_read_back() {
        let names = vec!["a_1".to_string(), "b_1".to_string()];
        let mut t = linear();
        apply(&mut t, &names, &Op::parse("set", "a_1=5@1..1").unwrap()).unwrap();
        apply(&mut t, &names, &Op::parse("delete", "a_1@1").unwrap()).unwrap();
        assert_eq!(t, linear());
        assert!(apply(&mut t, &names, &Op::parse("delete", "a_1@1.5").unwrap()).is_err());
        for (kind, spec) in [("set", "jaw_*=0.25@1.5.."), ("key", "jaw_1@0.125=-2"), ("delete", "jaw_2@0.3")] {
            let op = Op::parse(kind, spec).unwrap();
            let (k, s) = op.spec();
            assert_eq!((k, Op::parse(k, &s).unwrap()), (kind, op));
        }
    }

    #[test]
    fn a_deleted_cubic_key_leaves_a_smooth_curve_through_its_neighbours() {
        // A cubic track on y = t (tangent 1): raise the middle key, then delete it.
        let mut t = Track {
            times: vec![0.0, 1.0, 2.0],
            interpolation: Interpolation::CubicSpline,
            width: 1,
            values: vec![1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 1.0],
        };
        let names = vec!["a_1".to_string()];
        apply(&mut t, &names, &Op::Key { name: "a_1".into(), time: 1.0, value: 4.0 }).unwrap();
        apply(&mut t, &names, &Op::Delete { name: "a_1".into(), time: 1.0 }).unwrap();
        let mut x = [0.0];
        t.eval(1.0, &mut x);
        assert!((x[0] - 1.0).abs() < 1e-6, "the curve through its neighbours' line: {}", x[0]);
    }

    #[test]
    fn an_inserted_cubic_key_keeps_the_other_curves() {
        let mut t = Track {
            times: vec![0.0, 1.0, 2.0],
            interpolation: Interpolation::CubicSpline,
            width: 2,
            values: vec![
                0.5, 0.5, 0.0, 0.0, 0.5, 0.5, // key 0: in, value, out
                1.0, -1.0, 1.0, 2.0, 1.0, -1.0, // key 1
                0.5, 0.0, 2.0, 1.0, 0.5, 0.0, // key 2
            ],
        };
        let before = t.clone();
        let names = vec!["a_1".to_string(), "b_1".to_string()];
        apply(&mut t, &names, &Op::Key { name: "a_1".into(), time: 0.5, value: 3.0 }).unwrap();
        assert_eq!(t.times.len(), 4);
        let (mut x, mut y) = ([0.0; 2], [0.0; 2]);
        t.eval(0.5, &mut x);
        assert!((x[0] - 3.0).abs() < 1e-6);
        for s in 0..=40 {
            let time = s as f64 * 0.05;
            t.eval(time, &mut x);
            before.eval(time, &mut y);
            assert!((x[1] - y[1]).abs() < 1e-3, "b_1 changed at {time}: {} vs {}", x[1], y[1]);
        }
    }

    /// The eased factor of an edit over [1, 3] with a 0.5 s ease, at `t`.
    fn smoothstep_over(t: f64) -> f64 {
        let u = ((t - 1.0) / 0.5).min((3.0 - t) / 0.5).clamp(0.0, 1.0);
        u * u * (3.0 - 2.0 * u)
    }

    #[test]
    fn an_eased_range_edit_blends_in_and_out_without_a_step() {
        // A key every 10 ms, as a LINEAR track of captured frames.
        let times: Vec<f32> = (0..=400).map(|i| i as f32 * 0.01).collect();
        let mut t = Track { values: vec![0.0; times.len()], times, interpolation: Interpolation::Linear, width: 1 };
        let names = vec!["jaw_1".to_string()];
        let op = Op::parse("offset", "jaw_1=2@1..3~0.5").unwrap();
        assert_eq!(op.spec(), ("offset", "jaw_1=2@1..3~0.5".to_string()));
        apply(&mut t, &names, &op).unwrap();
        for (k, &time) in t.times.iter().enumerate() {
            let want = if (1.0..=3.0).contains(&(time as f64)) { 2.0 * smoothstep_over(time as f64) } else { 0.0 };
            assert!((t.values[k] as f64 - want).abs() < 1e-5, "at {time}: {} for {want}", t.values[k]);
        }
        let step = t.values.windows(2).map(|w| (w[1] - w[0]).abs()).fold(0.0, f32::max);
        assert!(step < 0.07, "the largest step between frames is {step}, the hard edit's is 2");
        // An ease longer than half the range is half the range: the change still peaks, mid-range.
        let mut short = t.clone();
        apply(&mut short, &names, &Op::parse("offset", "jaw_1=1@1..2~5").unwrap()).unwrap();
        let moved: Vec<f32> = short.values.iter().zip(&t.values).map(|(a, b)| a - b).collect();
        assert!(
            moved[100].abs() < 1e-6 && moved[200].abs() < 1e-6 && (moved[150] - 1.0).abs() < 1e-6,
            "{:?}",
            &moved[95..205]
        );
        assert!(Op::parse("offset", "a_1=1~0.2").is_err() && Op::parse("offset", "a_1=1@1..2~-1").is_err());
    }

    #[test]
    fn an_eased_edit_of_cubic_keys_is_the_smoothstep_exactly() {
        // A flat cubic curve with keys at 0 and 4 only: the ease adds its own keys.
        let mut t = Track {
            times: vec![0.0, 4.0],
            interpolation: Interpolation::CubicSpline,
            width: 1,
            values: vec![0.0, 1.0, 0.0, 0.0, 1.0, 0.0],
        };
        let names = vec!["jaw_1".to_string()];
        apply(&mut t, &names, &Op::parse("offset", "jaw_1=2@1..3~0.5").unwrap()).unwrap();
        assert_eq!(t.times, vec![0.0, 1.0, 1.5, 2.5, 3.0, 4.0]);
        let mut x = [0.0];
        for s in 0..=80 {
            let time = s as f64 * 0.05;
            t.eval(time, &mut x);
            let want = 1.0 + 2.0 * smoothstep_over(time);
            assert!((x[0] - want).abs() < 1e-5, "at {time}: {} for {want}", x[0]);
        }
        // Scaling and setting blend the same way: at the ends of the range, nothing changes.
        for (kind, spec) in [("scale", "jaw_1=3@1..3~0.5"), ("set", "jaw_1=-1@1..3~0.5")] {
            let mut u = t.clone();
            apply(&mut u, &names, &Op::parse(kind, spec).unwrap()).unwrap();
            for time in [1.0, 3.0] {
                let (mut a, mut b) = ([0.0], [0.0]);
                u.eval(time, &mut a);
                t.eval(time, &mut b);
                assert!((a[0] - b[0]).abs() < 1e-6, "{kind} at {time}: {} for {}", a[0], b[0]);
            }
        }
    }
}
