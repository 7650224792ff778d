//! Key reduction of a rig's weight curves: Catmull-Rom keys on solved frames, inside every
//! shape's range at every time ([`CatmullRom::fit_within`]), placed so that no marker strays
//! farther than the tolerance from where the solved weights put it, or no weight farther than
//! its tolerance from its solved value.

use super::super::KeyReport;
use crate::error::{Error, Result};
use crate::model::{worst_ratio, CatmullRom};

/// How far a rig's reduced weight curves may stray from the solved weights, at every frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RigTolerance {
    /// At most this much on every weight (the rig's own units: 1 is a shape's full weight).
    Weight(f64),
    /// Every marker within this many of the capture's millimetres (as the residual is) of where
    /// the solved weights put it.
    Millimetres(f64),
}

/// The shapes at the markers, for measuring what a weight deviation does there.
pub(super) struct AtMarkers<'a> {
    /// `B`, `(markers x 3) x shapes` row-major, the capture's mm per unit weight.
    pub b: &'a [f64],
    /// The shapes' names, one per column of `b`.
    pub names: &'a [String],
    /// Per shape, its range.
    pub bounds: &'a [[f64; 2]],
}

impl AtMarkers<'_> {
    /// The farthest a weight deviation `dev` moves a marker (mm), and the shape that moves that
    /// marker most.
    fn worst(&self, dev: &[f64]) -> (f64, usize) {
        let n = self.names.len();
        let (mut worst, mut marker) = (0.0, 0);
        for (m, rows) in self.b.chunks_exact(3 * n).enumerate() {
            let mut d2 = 0.0;
            for row in rows.chunks_exact(n) {
                let x: f64 = row.iter().zip(dev).map(|(b, e)| b * e).sum();
                d2 += x * x;
            }
            if d2 > worst {
                (worst, marker) = (d2, m);
            }
        }
        let rows = &self.b[marker * 3 * n..(marker + 1) * 3 * n];
        let size = |j: usize| (0..3).map(|a| rows[a * n + j] * rows[a * n + j]).sum::<f64>().sqrt();
        let blame = (0..n).map(|j| (dev[j].abs() * size(j), j)).fold((-1.0, 0), |a, b| if b.0 > a.0 { b } else { a });
        (worst.sqrt(), blame.1)
    }
}

/// A fit's measure of the deviation at a frame, relative to what is allowed, with the shape to
/// blame ([`CatmullRom::fit_with`]).
type Measure<'a> = Box<dyn Fn(usize, &[f64]) -> (f64, usize) + 'a>;

/// Reduces `weights` (`frames x shapes`, at `rate`) to keys within `tolerance` and the shapes'
/// ranges, and measures the worst marker error of the reduction over every frame.
pub(super) fn reduce(
    shapes: &AtMarkers,
    weights: &[f64],
    rate: f64,
    tolerance: RigTolerance,
) -> Result<(CatmullRom, KeyReport)> {
    let n = shapes.names.len();
    let frames = weights.len() / n.max(1);
    if frames < 2 {
        return Err(Error::Invalid("key reduction needs a take of two frames or more".into()));
    }
    let times: Vec<f64> = (0..frames).map(|f| f as f64 / rate).collect();
    // The deviation at a frame relative to what is allowed, with the shape to blame.
    let error: Measure<'_> = match tolerance {
        RigTolerance::Weight(t) => Box::new(move |_, dev| worst_ratio(dev, |_| t)),
        RigTolerance::Millimetres(mm) => Box::new(move |_, dev| {
            let (d, c) = shapes.worst(dev);
            (d / mm, c)
        }),
    };
    let (curve, blame) = CatmullRom::fit_within(&times, weights, n, Some(shapes.bounds), error)?;
    let mut out = vec![0.0; n];
    let mut worst_marker_mm = 0.0f64;
    for (f, &t) in times.iter().enumerate() {
        curve.eval(t, &mut out);
        out.iter_mut().zip(&weights[f * n..(f + 1) * n]).for_each(|(o, w)| *o -= w);
        worst_marker_mm = worst_marker_mm.max(shapes.worst(&out).0);
    }
    let mut limited = vec![0usize; n];
    blame.iter().flatten().for_each(|&c| limited[c] += 1);
    let report = KeyReport {
        keys: curve.keys(),
        frames,
        limited_by: shapes.names.iter().cloned().zip(limited).collect(),
        worst_marker_mm,
    };
    Ok((curve, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two shapes at two markers: the first moves marker 0 by 10 mm in x, the second marker 1 by
    /// 2 mm in y.
    fn at_markers<'a>(names: &'a [String], bounds: &'a [[f64; 2]]) -> AtMarkers<'a> {
        const B: [f64; 12] = [10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0];
        AtMarkers { b: &B, names, bounds }
    }

    #[test]
    fn keys_bound_the_markers_and_spend_themselves_on_the_shape_that_moves_them_most() {
        let names = vec!["big".to_string(), "small".to_string()];
        let bounds = [[0.0, 1.0]; 2];
        let shapes = at_markers(&names, &bounds);
        // The same motion on both shapes: the big shape needs the keys.
        let weights: Vec<f64> = (0..600)
            .flat_map(|f| {
                let w = (0.5 + 0.6 * (f as f64 * 0.05).sin()).clamp(0.0, 1.0);
                [w, w]
            })
            .collect();
        let (curve, report) = reduce(&shapes, &weights, 120.0, RigTolerance::Millimetres(0.05)).unwrap();
        assert!(report.worst_marker_mm <= 0.05 + 1e-9, "{report:?}");
        assert!(report.keys < 300, "{report:?}");
        let limited: Vec<(&str, bool)> = report.limited_by.iter().map(|(s, k)| (s.as_str(), *k > 0)).collect();
        assert_eq!(limited, [("big", true), ("small", false)], "{report:?}");
        let mut w = [0.0; 2];
        for i in 0..6000 {
            curve.eval(i as f64 / 1200.0, &mut w);
            assert!(w.iter().all(|x| (0.0..=1.0).contains(x)), "{w:?} at {}", i as f64 / 1200.0);
        }
        let by_weight = reduce(&shapes, &weights, 120.0, RigTolerance::Weight(0.005)).unwrap().1;
        assert!(by_weight.worst_marker_mm <= 0.05 + 1e-9, "0.005 of 10 mm is 0.05 mm: {by_weight:?}");
    }
}
