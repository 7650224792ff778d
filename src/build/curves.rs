//! The weight curves: smoothing and key reduction, both measured by how far they move the
//! reconstructed markers, in millimetres, over every frame.

use rayon::prelude::*;
use serde::Serialize;

use super::Tolerance;
use crate::error::Result;
use crate::mocap::Units;
use crate::model::{CatmullRom, Model, Weights};

/// What the key reduction did.
#[derive(Debug, Clone, Serialize)]
pub struct KeyReport {
    /// Keys kept (shared by every blendshape: glTF has one sampler for a mesh's weights).
    pub keys: usize,
    /// Frames of the capture.
    pub frames: usize,
    /// Per blendshape, the keys whose span its curve ended (the one that would have moved a marker
    /// too far had the span reached farther): which curves the key count is spent on.
    pub limited_by: Vec<(String, usize)>,
    /// The largest distance of a reconstructed marker from its unreduced position, over every
    /// frame (mm).
    pub worst_marker_mm: f64,
}

/// What smoothing removed from the weight curves.
#[derive(Debug, Clone, Serialize)]
pub struct SmoothReport {
    /// RMS over every marker and frame of the distance smoothing moved the marker (mm).
    pub removed_rms_mm: f64,
    /// The largest such distance (mm).
    pub removed_max_mm: f64,
    /// Per blendshape, the noise level of its curve (sigmas).
    pub noise: Vec<(String, f64)>,
}

/// Smooths every weight curve (sigmas) within its noise level ([`crate::model::smooth`]).
pub(super) fn smooth_weights(model: &Model, w: &mut Weights) -> SmoothReport {
    let n = w.names.len();
    let curves: Vec<(Vec<f64>, f64)> = (0..n)
        .into_par_iter()
        .map(|c| {
            let mut y: Vec<f64> = (0..w.frames).map(|f| w.values[f * n + c] as f64).collect();
            let noise = crate::model::smooth::smooth(&mut y);
            (y, noise)
        })
        .collect();
    let (rms, max) = marker_deviation(model, w.frames, |f, out| {
        for (c, o) in out.iter_mut().enumerate() {
            *o = curves[c].0[f] - w.values[f * n + c] as f64;
        }
    });
    for (c, (y, _)) in curves.iter().enumerate() {
        for (f, v) in y.iter().enumerate() {
            w.values[f * n + c] = *v as f32;
        }
    }
    SmoothReport {
        removed_rms_mm: rms,
        removed_max_mm: max,
        noise: w.names.iter().cloned().zip(curves.iter().map(|c| c.1)).collect(),
    }
}

/// How far weight deviations (sigmas) move the markers: per region, the sum of its blendshapes'
/// marker displacements, in millimetres.
struct MarkerShift<'a> {
    model: &'a Model,
    offsets: Vec<usize>,
    to_mm: f64,
}

impl<'a> MarkerShift<'a> {
    fn new(model: &'a Model) -> MarkerShift<'a> {
        MarkerShift { model, offsets: model.weight_offsets(), to_mm: model.units.factor_to(Units::Millimeters) }
    }

    fn buffer(&self) -> Vec<f64> {
        vec![0.0; self.model.regions.iter().map(|r| r.dims()).max().unwrap_or(0)]
    }

    /// Calls `each(region, distance)` for every marker, region by region.
    fn each(&self, dev: &[f64], buf: &mut [f64], mut each: impl FnMut(usize, f64)) {
        for (i, r) in self.model.regions.iter().enumerate() {
            let dx = &mut buf[..r.dims()];
            dx.fill(0.0);
            for j in 0..self.offsets[i + 1] - self.offsets[i] {
                let e = dev[self.offsets[i] + j] * r.sigmas[j];
                for (x, v) in dx.iter_mut().zip(r.vector(j)) {
                    *x += e * v;
                }
            }
            for c in dx.chunks_exact(3) {
                each(i, (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() * self.to_mm);
            }
        }
    }

    /// The farthest moved marker (mm), and the blendshape that moves it most.
    fn worst(&self, dev: &[f64], buf: &mut [f64]) -> (f64, usize) {
        let mut worst = (0.0, 0usize, 0usize);
        let mut marker = 0;
        let mut region = usize::MAX;
        self.each(dev, buf, |r, d| {
            marker = if r == region { marker + 1 } else { 0 };
            region = r;
            if d > worst.0 {
                worst = (d, r, marker);
            }
        });
        let (d, r, m) = worst;
        let region = &self.model.regions[r];
        let blame = (0..region.components())
            .map(|j| {
                let v = &region.vector(j)[m * 3..m * 3 + 3];
                let size = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() * region.sigmas[j];
                (dev[self.offsets[r] + j].abs() * size, self.offsets[r] + j)
            })
            .fold((-1.0, 0), |a, b| if b.0 > a.0 { b } else { a });
        (d, blame.1)
    }
}

/// RMS and largest distance (mm), over every marker and frame, of the marker displacement that
/// per-frame weight deviations (sigmas, filled by `delta(frame, out)`) make.
fn marker_deviation(model: &Model, frames: usize, delta: impl Fn(usize, &mut [f64]) + Sync) -> (f64, f64) {
    let shift = MarkerShift::new(model);
    let n = *shift.offsets.last().unwrap_or(&0);
    // Fixed chunks combined in order, so the sums are the same on any thread count.
    let starts: Vec<usize> = (0..frames).step_by(256).collect();
    let parts: Vec<(f64, f64, usize)> = starts
        .par_iter()
        .map(|&start| {
            let (mut sum, mut max, mut count) = (0.0f64, 0.0f64, 0usize);
            let (mut e, mut buf) = (vec![0.0; n], shift.buffer());
            for f in start..(start + 256).min(frames) {
                delta(f, &mut e);
                shift.each(&e, &mut buf, |_, d| {
                    sum += d * d;
                    max = max.max(d);
                    count += 1;
                });
            }
            (sum, max, count)
        })
        .collect();
    let (sum, max, count) = parts.iter().fold((0.0, 0.0f64, 0), |a, p| (a.0 + p.0, a.1.max(p.1), a.2 + p.2));
    ((sum / count.max(1) as f64).sqrt(), max)
}

/// Reduces the weight curves to Catmull-Rom keys within `tolerance`, and measures the worst
/// marker error of the reduction over every frame.
pub(super) fn reduce_keys(
    model: &Model,
    w: &Weights,
    rate: f64,
    tolerance: Tolerance,
) -> Result<(CatmullRom, KeyReport)> {
    let n = w.names.len();
    let times: Vec<f64> = (0..w.frames).map(|f| f as f64 / rate).collect();
    let samples: Vec<f64> = w.values.iter().map(|&v| v as f64).collect();
    let shift = MarkerShift::new(model);
    let (curve, blame) = match tolerance {
        Tolerance::Sigma(t) => {
            CatmullRom::fit_with(&times, &samples, n, |_, dev| crate::model::worst_ratio(dev, |_| t))?
        }
        Tolerance::Millimetres(mm) => {
            let buf = std::cell::RefCell::new(shift.buffer());
            let f = |_: usize, dev: &[f64]| {
                let (d, c) = shift.worst(dev, &mut buf.borrow_mut());
                (d / mm, c)
            };
            CatmullRom::fit_with(&times, &samples, n, f)?
        }
    };
    let (_, worst) = marker_deviation(model, w.frames, |f, out| {
        curve.eval(times[f], out);
        out.iter_mut().zip(&samples[f * n..(f + 1) * n]).for_each(|(o, s)| *o -= s);
    });
    let mut limited = vec![0usize; n];
    blame.iter().flatten().for_each(|&c| limited[c] += 1);
    let report = KeyReport {
        keys: curve.keys(),
        frames: w.frames,
        limited_by: w.names.iter().cloned().zip(limited).collect(),
        worst_marker_mm: worst,
    };
    Ok((curve, report))
}
