//! Weight curves as plots: one panel per region (for a user's rig, per part of the face its
//! shape names start with), time in seconds across, weight in sigmas (a rig's own weights) up,
//! ticks and labels on both axes, a colour per component with a legend, the Catmull-Rom keys
//! marked when the asset uses them, and another asset's curves underneath for comparison.

use super::{text_width, Canvas, Rect, Rgb};
use crate::error::{Error, Result};
use crate::gltf::Posed;
use crate::model::Interpolation;

const BACKGROUND: Rgb = [255, 255, 255];
const INK: Rgb = [30, 30, 34];
const GRID: Rgb = [228, 228, 228];
const COLORS: [Rgb; 6] = [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189], [140, 86, 75]];

/// What to plot.
#[derive(Debug, Clone)]
pub struct PlotOptions {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Only this region (default: every region).
    pub region: Option<String>,
}

impl Default for PlotOptions {
    fn default() -> Self {
        PlotOptions { width: 1400, height: 0, region: None }
    }
}

/// A "nice" tick step (1, 2 or 5 times a power of ten) for about `n` ticks over `range`.
pub fn tick_step(range: f64, n: f64) -> f64 {
    let raw = (range / n).max(1e-12);
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    p * if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    }
}

fn fmt_tick(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 { 0 } else { (-step.log10().floor()) as usize };
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// One curve of a panel: a component's weight over time, in sigmas.
struct Curve {
    points: Vec<[f64; 2]>,
    keys: Vec<[f64; 2]>,
}

fn curves(posed: &Posed, members: &[usize]) -> Vec<Curve> {
    let Some(track) = &posed.weights else {
        return members.iter().map(|_| Curve { points: vec![], keys: vec![] }).collect();
    };
    let cubic = track.interpolation == Interpolation::CubicSpline;
    let w = track.width;
    let value = |k: usize, c: usize| -> f64 {
        let i = if cubic { (k * 3 + 1) * w + c } else { k * w + c };
        track.values[i] as f64
    };
    members
        .iter()
        .map(|&c| {
            let keys: Vec<[f64; 2]> =
                (0..track.times.len()).map(|k| [track.times[k] as f64, posed.sigma(c, value(k, c))]).collect();
            let points = if cubic {
                // Sampled finely between keys so the curve is drawn, not its control polygon.
                let end = track.times.last().copied().unwrap_or(0.0) as f64;
                let n = (track.times.len() * 16).clamp(256, 20_000);
                let mut out = vec![0.0; w];
                (0..=n)
                    .map(|i| {
                        let t = end * i as f64 / n as f64;
                        track.eval(t, &mut out);
                        [t, posed.sigma(c, out[c])]
                    })
                    .collect()
            } else {
                keys.clone()
            };
            Curve { points, keys: if cubic { keys } else { Vec::new() } }
        })
        .collect()
}

/// The narrowest panel a plot draws (pixels).
const MIN_PANEL_WIDTH: f64 = 200.0;

/// Plots the weight curves of `posed` (and of `other`, drawn grey underneath, when comparing).
pub fn plot(posed: &Posed, other: Option<&Posed>, title: &str, opts: &PlotOptions) -> Result<Canvas> {
    if posed.weights.is_none() {
        return Err(Error::Invalid("the asset has no weight animation to plot".into()));
    }
    let mut groups =
        if posed.rig { super::name_groups(&posed.names, COLORS.len()) } else { super::regions(&posed.names) };
    if let Some(r) = &opts.region {
        // A rig's group is asked for by its prefix, all of its panels.
        groups.retain(|g| &g.0 == r || (posed.rig && g.0.split(" (").next() == Some(r.as_str())));
        if groups.is_empty() {
            return Err(Error::Invalid(format!("the asset has no region '{r}'")));
        }
    }
    let panel_h = 190.0;
    let header = 44.0;
    let height = if opts.height > 0 { opts.height } else { (header + panel_h * groups.len() as f64 + 40.0) as usize };
    let ph = (height as f64 - header - 40.0) / groups.len() as f64;
    let mut c = Canvas::new(opts.width, height, BACKGROUND);
    c.text(12.0, 12.0, title, 2, INK);
    // The legend beside the panels is as wide as its longest name: never cut at the edge.
    let widest = groups.iter().flat_map(|g| &g.1).map(|&m| text_width(&posed.names[m], 1)).fold(0.0, f64::max);
    let (left, right) = (86.0, (54.0 + widest.max(text_width("compared", 1))).max(150.0));
    if (opts.width as f64) < left + right + MIN_PANEL_WIDTH {
        return Err(Error::Invalid(format!(
            "a plot of these weights needs at least {} pixels of width for its panels and legend, got {}",
            (left + right + MIN_PANEL_WIDTH).ceil(),
            opts.width
        )));
    }
    let end = posed.last_key().max(other.map_or(0.0, |o| o.last_key())).max(1e-3);
    for (g, (region, members)) in groups.iter().enumerate() {
        let ours = curves(posed, members);
        let theirs: Option<Vec<Curve>> = other.map(|o| {
            let idx: Vec<usize> =
                members.iter().filter_map(|&m| o.names.iter().position(|n| *n == posed.names[m])).collect();
            curves(o, &idx)
        });
        let all = ours.iter().chain(theirs.iter().flatten());
        let peak = all.flat_map(|cv| cv.points.iter().map(|p| p[1].abs())).fold(0.5, f64::max);
        let ystep = tick_step(if posed.rig { peak } else { 2.0 * peak }, 5.0);
        let ymax = (peak / ystep).ceil() * ystep;
        // Sigmas go both ways from the mean face; a rig's weights mostly from 0 up.
        let lowest = ours.iter().flat_map(|cv| cv.points.iter().map(|p| p[1])).fold(0.0, f64::min);
        let ymin = if posed.rig { (lowest / ystep).floor() * ystep } else { -ymax };
        let area =
            Rect { x: left, y: header + g as f64 * ph + 22.0, w: opts.width as f64 - left - right, h: ph - 52.0 };
        let px = |t: f64| area.x + t / end * area.w;
        let py = |v: f64| area.y + area.h - (v - ymin) / (ymax - ymin) * area.h;
        // Grid, axes and ticks.
        let xstep = tick_step(end, 8.0);
        let mut t = 0.0;
        while t <= end + 1e-9 {
            c.line([px(t), area.y], [px(t), area.y + area.h], 1.0, GRID);
            let s = fmt_tick(t, xstep);
            c.text(px(t) - text_width(&s, 1) / 2.0, area.y + area.h + 6.0, &s, 1, INK);
            t += xstep;
        }
        let mut v = ymin;
        while v <= ymax + 1e-9 {
            c.line([area.x, py(v)], [area.x + area.w, py(v)], 1.0, if v.abs() < 1e-9 { [190, 190, 190] } else { GRID });
            let s = fmt_tick(v, ystep);
            c.text(area.x - 8.0 - text_width(&s, 1), py(v) - 4.0, &s, 1, INK);
            v += ystep;
        }
        c.line([area.x, area.y], [area.x, area.y + area.h], 1.5, INK);
        c.line([area.x, area.y + area.h], [area.x + area.w, area.y + area.h], 1.5, INK);
        c.text(area.x, area.y - 18.0, region, 2, INK);
        c.text(area.x + area.w - text_width("time (s)", 1), area.y + area.h + 18.0, "time (s)", 1, INK);
        c.text(8.0, area.y + area.h / 2.0 - 4.0, if posed.rig { "w" } else { "\u{3c3}" }, 2, INK);
        if let Some(theirs) = &theirs {
            for cv in theirs {
                for s in cv.points.windows(2) {
                    c.line([px(s[0][0]), py(s[0][1])], [px(s[1][0]), py(s[1][1])], 2.5, [185, 185, 185]);
                }
            }
        }
        for (k, cv) in ours.iter().enumerate() {
            let col = COLORS[k % COLORS.len()];
            for s in cv.points.windows(2) {
                c.line([px(s[0][0]), py(s[0][1])], [px(s[1][0]), py(s[1][1])], 1.4, col);
            }
            // Keys as dots, smaller where they crowd.
            let r = (area.w / cv.keys.len().max(1) as f64 / 4.0).clamp(1.0, 3.0);
            for key in &cv.keys {
                c.dot(px(key[0]), py(key[1]), r, col);
            }
            let ly = area.y + 8.0 + k as f64 * 18.0;
            c.line([area.x + area.w + 14.0, ly + 4.0], [area.x + area.w + 34.0, ly + 4.0], 3.0, col);
            c.text(area.x + area.w + 40.0, ly, &posed.names[members[k]], 1, INK);
        }
        if theirs.is_some() {
            let ly = area.y + 8.0 + ours.len() as f64 * 18.0;
            c.line([area.x + area.w + 14.0, ly + 4.0], [area.x + area.w + 34.0, ly + 4.0], 3.0, [185, 185, 185]);
            c.text(area.x + area.w + 40.0, ly, "compared", 1, INK);
        }
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    #[test]
    fn ticks_are_round_numbers() {
        assert_eq!(super::tick_step(10.0, 8.0), 1.0);
        assert_eq!(super::tick_step(6.0, 5.0), 1.0);
        assert_eq!(super::tick_step(3.0, 5.0), 0.5);
        assert_eq!(super::tick_step(250.0, 5.0), 50.0);
        assert_eq!(super::fmt_tick(-0.0, 0.5), "0.0");
        assert_eq!(super::fmt_tick(2.5, 0.5), "2.5");
    }
}
