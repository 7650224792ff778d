//! The take: one capture of labelled markers over time.
//!
//! Memory layout: `positions` is frame-major, `frames x markers x 3` f32 (x, y, z), and `valid` is
//! `frames x markers`; sample `(f, m)` is at `positions[(f * markers + m) * 3..][..3]` and
//! `valid[f * markers + m]`. Gap samples are stored as `0.0, 0.0, 0.0` so two takes with the same
//! data compare equal. Coordinates are in the take's [`Units`] and the capture system's own frame.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

use crate::error::{Error, Result};

/// Length units of marker coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Units {
    /// Millimetres, the usual unit of optical capture systems.
    #[default]
    #[serde(rename = "mm")]
    Millimeters,
    /// Centimetres.
    #[serde(rename = "cm")]
    Centimeters,
    /// Metres, the unit of glTF.
    #[serde(rename = "m")]
    Meters,
}

impl Units {
    /// Metres per unit.
    pub fn meters(self) -> f64 {
        match self {
            Units::Millimeters => 0.001,
            Units::Centimeters => 0.01,
            Units::Meters => 1.0,
        }
    }

    /// Factor that converts a length in `self` to a length in `to`.
    pub fn factor_to(self, to: Units) -> f64 {
        self.meters() / to.meters()
    }

    /// The short name written to files ("mm", "cm", "m").
    pub fn as_str(self) -> &'static str {
        match self {
            Units::Millimeters => "mm",
            Units::Centimeters => "cm",
            Units::Meters => "m",
        }
    }
}

impl fmt::Display for Units {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Units {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => Ok(Units::Millimeters),
            "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => Ok(Units::Centimeters),
            "m" | "meter" | "meters" | "metre" | "metres" => Ok(Units::Meters),
            // Fixed-width fields cut names short ("mete" for metres).
            other if other.len() >= 3 && "millimeters".starts_with(other) => Ok(Units::Millimeters),
            other if other.len() >= 3 && "centimeters".starts_with(other) => Ok(Units::Centimeters),
            other if other.len() >= 3 && ("meters".starts_with(other) || "metres".starts_with(other)) => {
                Ok(Units::Meters)
            }
            other => Err(format!("unknown length unit '{}' (expected mm, cm or m)", crate::error::quote(other))),
        }
    }
}

/// A capture of labelled 3D markers at a fixed frame rate, with gaps.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Take {
    /// Marker labels, one per marker, in file order. Real files can repeat a label; lookups by
    /// label ([`Take::marker`]) refuse ambiguous ones.
    pub labels: Vec<String>,
    /// Frames per second.
    pub rate: f64,
    /// Units of `positions`.
    pub units: Units,
    /// The file's number of the first frame (C3D and TRC count from 1).
    pub first_frame: u32,
    /// Number of frames (kept apart from `positions` so a take without markers keeps its length).
    pub frames: usize,
    /// `frames x markers x 3` coordinates, frame-major.
    pub positions: Vec<f32>,
    /// `frames x markers`: false where the marker was not seen (a gap).
    pub valid: Vec<bool>,
}

/// Per-marker summary of a take, as `inspect` reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkerSummary {
    /// The marker's label.
    pub label: String,
    /// Frames in which the marker is missing.
    pub gaps: usize,
    /// Longest run of consecutive missing frames.
    pub longest_gap: usize,
}

/// Axis-aligned bounds of the valid samples of a take.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bounds {
    /// Smallest x, y, z.
    pub min: [f32; 3],
    /// Largest x, y, z.
    pub max: [f32; 3],
}

impl Take {
    /// A take of `frames` frames with every sample a gap.
    pub fn empty(labels: Vec<String>, rate: f64, units: Units, frames: usize) -> Take {
        let n = labels.len() * frames;
        Take { labels, rate, units, first_frame: 1, frames, positions: vec![0.0; n * 3], valid: vec![false; n] }
    }

    /// Number of markers.
    pub fn markers(&self) -> usize {
        self.labels.len()
    }

    /// Duration in seconds from the first to one frame past the last.
    pub fn duration(&self) -> f64 {
        if self.rate > 0.0 {
            self.frames as f64 / self.rate
        } else {
            0.0
        }
    }

    /// Checks that the arrays have the lengths the labels and frame count require and that the
    /// rate is positive and finite.
    pub fn check(&self) -> Result<()> {
        let n = self.frames.checked_mul(self.markers()).ok_or_else(|| Error::Invalid("take too large".into()))?;
        if self.valid.len() != n || self.positions.len() != n * 3 {
            return Err(Error::Invalid(format!(
                "take arrays do not match {} frames x {} markers ({} positions, {} validity flags)",
                self.frames,
                self.markers(),
                self.positions.len(),
                self.valid.len()
            )));
        }
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(Error::Invalid(format!("frame rate {} is not a positive number", self.rate)));
        }
        Ok(())
    }

    /// Coordinates of marker `m` in frame `f`.
    #[inline]
    pub fn position(&self, f: usize, m: usize) -> [f32; 3] {
        let i = (f * self.markers() + m) * 3;
        [self.positions[i], self.positions[i + 1], self.positions[i + 2]]
    }

    /// Whether marker `m` was seen in frame `f`.
    #[inline]
    pub fn is_valid(&self, f: usize, m: usize) -> bool {
        self.valid[f * self.markers() + m]
    }

    /// The coordinates of frame `f`, `markers x 3`.
    pub fn frame(&self, f: usize) -> &[f32] {
        let n = self.markers() * 3;
        &self.positions[f * n..(f + 1) * n]
    }

    /// Index of the marker labelled `label`; an error when it is missing or appears twice.
    pub fn marker(&self, label: &str) -> Result<usize> {
        let mut found = self.labels.iter().enumerate().filter(|(_, l)| l.as_str() == label).map(|(i, _)| i);
        match (found.next(), found.next()) {
            (Some(i), None) => Ok(i),
            (None, _) => {
                Err(Error::Invalid(format!("the take has no marker labelled '{}'", crate::error::quote(label))))
            }
            (Some(a), Some(b)) => Err(Error::Invalid(format!(
                "the take has more than one marker labelled '{label}' (markers {} and {})",
                a + 1,
                b + 1
            ))),
        }
    }

    /// Labels that appear more than once, each once, in the order they first repeat.
    pub fn duplicate_labels(&self) -> Vec<&str> {
        let (mut seen, mut reported) = (std::collections::HashSet::new(), std::collections::HashSet::new());
        let mut dups = Vec::new();
        for l in &self.labels {
            if !seen.insert(l.as_str()) && reported.insert(l.as_str()) {
                dups.push(l.as_str());
            }
        }
        dups
    }

    /// The reader's note about repeated labels, naming at most ten (each quoted and cut), or
    /// `None` when every label is unique.
    pub fn duplicate_labels_note(&self) -> Option<String> {
        let dups = self.duplicate_labels();
        if dups.is_empty() {
            return None;
        }
        let shown: Vec<String> = dups.iter().take(10).map(|l| crate::error::quote(l)).collect();
        let more = if dups.len() > 10 { format!(" and {} more", dups.len() - 10) } else { String::new() };
        Some(format!("labels appear more than once: {}{more}", shown.join(", ")))
    }

    /// Total number of gap samples.
    pub fn gap_count(&self) -> usize {
        self.valid.iter().filter(|v| !**v).count()
    }

    /// Gaps per marker.
    pub fn marker_summaries(&self) -> Vec<MarkerSummary> {
        let m = self.markers();
        let mut out: Vec<MarkerSummary> =
            self.labels.iter().map(|l| MarkerSummary { label: l.clone(), gaps: 0, longest_gap: 0 }).collect();
        let mut run = vec![0usize; m];
        for f in 0..self.frames {
            for (k, s) in out.iter_mut().enumerate() {
                if self.valid[f * m + k] {
                    run[k] = 0;
                } else {
                    s.gaps += 1;
                    run[k] += 1;
                    s.longest_gap = s.longest_gap.max(run[k]);
                }
            }
        }
        out
    }

    /// Bounds of all valid samples; `None` when there are none.
    pub fn bounds(&self) -> Option<Bounds> {
        let mut b = Bounds { min: [f32::INFINITY; 3], max: [f32::NEG_INFINITY; 3] };
        let mut any = false;
        for (p, &v) in self.positions.chunks_exact(3).zip(&self.valid) {
            if v {
                any = true;
                for ((lo, hi), &c) in b.min.iter_mut().zip(b.max.iter_mut()).zip(p) {
                    *lo = lo.min(c);
                    *hi = hi.max(c);
                }
            }
        }
        any.then_some(b)
    }

    /// Rescales the coordinates to `units`.
    pub fn convert_units(&mut self, units: Units) {
        if units == self.units {
            return;
        }
        let k = self.units.factor_to(units) as f32;
        self.positions.iter_mut().for_each(|p| *p *= k);
        self.units = units;
    }

    /// Declares the coordinates to be in `units` without rescaling them (for files whose unit
    /// field is wrong; the layout's `mocap_units` does this).
    pub fn relabel_units(&mut self, units: Units) {
        self.units = units;
    }

    /// Marks non-finite samples as gaps and zeroes every gap, so the invariants of the type hold
    /// for data that came from elsewhere.
    pub fn normalize_gaps(&mut self) {
        for (p, v) in self.positions.chunks_exact_mut(3).zip(self.valid.iter_mut()) {
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                *v = false;
            }
            if !*v {
                p.fill(0.0);
            }
        }
    }

    /// A take with only the markers at `indices`, in that order.
    pub fn select(&self, indices: &[usize]) -> Take {
        let m = self.markers();
        let k = indices.len();
        let mut positions = Vec::with_capacity(self.frames * k * 3);
        let mut valid = Vec::with_capacity(self.frames * k);
        for f in 0..self.frames {
            for &i in indices {
                positions.extend_from_slice(&self.positions[(f * m + i) * 3..][..3]);
                valid.push(self.valid[f * m + i]);
            }
        }
        Take {
            labels: indices.iter().map(|&i| self.labels[i].clone()).collect(),
            rate: self.rate,
            units: self.units,
            first_frame: self.first_frame,
            frames: self.frames,
            positions,
            valid,
        }
    }

    /// A take of the frames at `frames` (in range, in that order), all markers.
    pub fn select_frames(&self, frames: &[usize]) -> Take {
        let m = self.markers();
        let mut take = Take { frames: frames.len(), positions: Vec::new(), valid: Vec::new(), ..self.clone_header() };
        for &f in frames {
            take.positions.extend_from_slice(self.frame(f));
            take.valid.extend_from_slice(&self.valid[f * m..(f + 1) * m]);
        }
        take
    }

    fn clone_header(&self) -> Take {
        Take {
            labels: self.labels.clone(),
            rate: self.rate,
            units: self.units,
            first_frame: self.first_frame,
            frames: 0,
            positions: Vec::new(),
            valid: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Take {
        let mut t = Take::empty(vec!["A".into(), "B".into()], 100.0, Units::Millimeters, 3);
        for f in 0..3 {
            for m in 0..2 {
                let i = f * 2 + m;
                t.positions[i * 3..i * 3 + 3].copy_from_slice(&[f as f32, m as f32, 1.0]);
                t.valid[i] = !(m == 1 && f > 0);
            }
        }
        t.normalize_gaps();
        t
    }

    #[test]
    fn gaps_and_bounds() {
        let t = tiny();
        t.check().unwrap();
        assert_eq!(t.gap_count(), 2);
        let s = t.marker_summaries();
        assert_eq!((s[0].gaps, s[1].gaps, s[1].longest_gap), (0, 2, 2));
        let b = t.bounds().unwrap();
        assert_eq!(b.min, [0.0, 0.0, 1.0]);
        assert_eq!(b.max, [2.0, 1.0, 1.0]);
        assert_eq!(t.position(1, 1), [0.0; 3], "gaps are zeroed");
    }

    #[test]
    fn lookup_refuses_ambiguous_labels() {
        let mut t = tiny();
        assert_eq!(t.marker("B").unwrap(), 1);
        assert!(t.marker("C").is_err());
        t.labels[1] = "A".into();
        let e = t.marker("A").unwrap_err().to_string();
        assert!(e.contains("more than one"), "{e}");
        assert_eq!(t.duplicate_labels(), vec!["A"]);
    }

    #[test]
    fn many_repeated_labels_are_found_in_linear_time_and_noted_briefly() {
        // 40,000 labels, each twice: a quadratic search took seconds here.
        let labels: Vec<String> = (0..80_000).map(|i| format!("M{}\u{1b}", i % 40_000)).collect();
        let t = Take::empty(labels, 100.0, Units::Millimeters, 1);
        let dups = t.duplicate_labels();
        assert_eq!((dups.len(), dups[0], dups[39_999]), (40_000, "M0\u{1b}", "M39999\u{1b}"));
        let note = t.duplicate_labels_note().unwrap();
        assert!(note.ends_with("and 39990 more") && note.len() < 200 && !note.contains('\u{1b}'), "{note}");
        assert!(tiny().duplicate_labels_note().is_none());
    }

    #[test]
    fn unit_conversion() {
        let mut t = tiny();
        t.convert_units(Units::Meters);
        assert_eq!(t.position(2, 0), [0.002, 0.0, 0.001]);
        assert_eq!("Millimeters".parse::<Units>().unwrap(), Units::Millimeters);
        assert!("deg".parse::<Units>().is_err());
    }
}
