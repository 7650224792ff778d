//! Pictures of the face: one moment of the animation, panels side by side for comparing assets
//! (an edit, its propagation), and the blendshape contact sheet (every region's components at
//! -2, 0 and +2 sigma, like the paper's figures 3 and 4).

use nalgebra::Matrix4;

use super::{regions, text_width, Canvas, Rect, Rgb, View, SKIN};
use crate::gltf::Posed;

const BACKGROUND: Rgb = [245, 245, 242];
const INK: Rgb = [30, 30, 34];
const MARKER: Rgb = [214, 40, 40];
/// Colour of displaced skin in the contact sheet.
const MOVED: [f64; 3] = [0.80, 0.18, 0.12];

/// What a picture shows.
#[derive(Debug, Clone)]
pub struct PreviewOptions {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Draw the markers as dots.
    pub markers: bool,
    /// Label the markers.
    pub labels: bool,
    /// Colour the markers by region: each region's name and markers, in a legend with the
    /// hierarchy's nodes (`groups`) below it. Empty: every marker one colour.
    pub regions: Vec<(String, Vec<String>)>,
    /// The hierarchy's nodes and their children, for the legend of `regions`.
    pub groups: Vec<(String, Vec<String>)>,
}

impl Default for PreviewOptions {
    fn default() -> Self {
        PreviewOptions {
            width: 1024,
            height: 1024,
            markers: true,
            labels: false,
            regions: Vec::new(),
            groups: Vec::new(),
        }
    }
}

/// Region colours, told apart side by side; past ten they repeat.
const PALETTE: [Rgb; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// The colour of marker `label`: its region's, or the one marker colour.
fn marker_colour(opts: &PreviewOptions, label: &str) -> Rgb {
    let region = opts.regions.iter().position(|(_, markers)| markers.iter().any(|m| m == label));
    region.map_or(MARKER, |r| PALETTE[r % PALETTE.len()])
}

/// The legend of the regions' colours, then the hierarchy's nodes, from the bottom left of `rect`.
fn legend(c: &mut Canvas, rect: Rect, opts: &PreviewOptions) {
    let scale = if rect.w >= 700.0 { 2 } else { 1 };
    let line = (8 * scale) as f64 + 6.0;
    let rows = opts.regions.len() + opts.groups.len();
    let mut y = rect.y + rect.h - line * rows as f64 - 6.0;
    for (r, (name, _)) in opts.regions.iter().enumerate() {
        c.dot(rect.x + 14.0, y + line / 2.0 - 3.0, 4.0 * scale as f64, PALETTE[r % PALETTE.len()]);
        c.text(rect.x + 26.0, y, name, scale, INK);
        y += line;
    }
    for (name, children) in &opts.groups {
        c.text(rect.x + 8.0, y, &format!("{name}: {}", children.join(", ")), scale, INK);
        y += line;
    }
}

/// A caption for a panel.
pub type Caption = String;

fn caption_scale(panel_width: f64) -> usize {
    ((panel_width / 260.0).round() as usize).clamp(1, 4)
}

/// One text scale for every caption of a row of panels: the largest, up to `scale`, at which the
/// longest caption fits its panel, so the captions read alike.
fn caption_fit<'a>(captions: impl Iterator<Item = &'a str>, panel_width: f64, scale: usize) -> usize {
    captions
        .map(|c| (1..=scale).rev().find(|&s| text_width(c, s) <= panel_width - 8.0).unwrap_or(1))
        .min()
        .unwrap_or(scale)
}

fn to_vec(m: &Matrix4<f64>, p: &[f32]) -> Vec<f32> {
    Posed::apply(m, p)
}

/// Draws the face posed with `weights` and head matrix `head` in `rect` through `view`.
#[allow(clippy::too_many_arguments)]
fn draw_face(
    c: &mut Canvas,
    view: &View,
    posed: &Posed,
    weights: &[f32],
    head: &Matrix4<f64>,
    tint: Option<(&[f32], f64)>,
    opts: &PreviewOptions,
    dot: f64,
) {
    let p = to_vec(head, &posed.positions(weights));
    let normals = posed.normals(&p);
    let colors: Option<Vec<[f64; 3]>> = tint.map(|(rest, scale)| {
        let rest = to_vec(head, rest);
        p.chunks_exact(3)
            .zip(rest.chunks_exact(3))
            .map(|(a, b)| {
                let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt() as f64;
                let s = (d / scale.max(1e-12)).min(1.0).powf(0.7) * 0.85;
                std::array::from_fn(|k| SKIN[k] * (1.0 - s) + MOVED[k] * s)
            })
            .collect()
    });
    c.mesh(view, &p, &normals, &posed.triangles, colors.as_deref());
    if opts.markers {
        if let (Some(m), Some(markers)) = (posed.markers.as_ref(), posed.marker_positions(weights)) {
            let pts = to_vec(head, &markers);
            // A marker behind the surface (by more than 2% of the face's depth) is hidden.
            let (lo, hi) =
                p.chunks_exact(3).fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), q| (a.min(q[2]), b.max(q[2])));
            let tolerance = 0.02 * (hi - lo).max(0.0);
            for (i, q) in pts.chunks_exact(3).enumerate() {
                let [x, y] = view.project([q[0] as f64, q[1] as f64, q[2] as f64]);
                if q[2] < c.depth_at(x, y) - tolerance {
                    continue;
                }
                c.dot(x, y, dot, marker_colour(opts, &m.labels[i]));
                if opts.labels {
                    c.text(x + dot + 2.0, y - 4.0, &m.labels[i], 1, INK);
                }
            }
        }
    }
}

/// The rest face of every asset under its rest head matrix, for one framing of them all.
fn framing_points(posed: &[&Posed]) -> Vec<f32> {
    posed.iter().flat_map(|p| to_vec(&p.head_matrix(None), &p.positions(&p.mean_weights()))).collect()
}

/// The face at time `t` (`None`: the mean face at rest), with a caption.
pub fn frame_picture(posed: &Posed, t: Option<f64>, caption: &str, opts: &PreviewOptions) -> Canvas {
    compare(&[(posed, caption.to_string())], t, opts)
}

/// Panels side by side, one per asset, each at time `t` and captioned, framed alike.
pub fn compare(panels: &[(&Posed, Caption)], t: Option<f64>, opts: &PreviewOptions) -> Canvas {
    let mut c = Canvas::new(opts.width, opts.height, BACKGROUND);
    let n = panels.len().max(1);
    let pw = opts.width as f64 / n as f64;
    let scale = caption_scale(pw);
    let top = (8 * scale) as f64 + 16.0;
    let fit = caption_fit(panels.iter().map(|p| p.1.as_str()), pw, scale);
    // One framing for every panel: the rest faces and the faces at `t`, head motion included.
    let all: Vec<&Posed> = panels.iter().map(|p| p.0).collect();
    let mut pts = framing_points(&all);
    if let Some(t) = t {
        for p in &all {
            pts.extend(to_vec(&p.head_matrix(Some(t)), &p.positions(&p.weights_at(t))));
        }
    }
    for (i, (posed, caption)) in panels.iter().enumerate() {
        let rect = Rect { x: i as f64 * pw, y: top, w: pw, h: opts.height as f64 - top };
        let view = View::framing(&pts, rect, 0.06);
        let weights = match t {
            Some(t) => posed.weights_at(t),
            None => posed.mean_weights(),
        };
        let head = posed.head_matrix(t);
        draw_face(&mut c, &view, posed, &weights, &head, None, opts, (pw / 220.0).clamp(1.5, 5.0));
        let tw = text_width(caption, fit);
        c.text(rect.x + (pw - tw).max(0.0) / 2.0, 8.0 + ((scale - fit) * 4) as f64, caption, fit, INK);
        if i > 0 {
            c.fill(Rect { x: rect.x, y: 0.0, w: 1.0, h: opts.height as f64 }, [200, 200, 200]);
        }
        if opts.markers && !opts.regions.is_empty() {
            legend(&mut c, rect, opts);
        }
    }
    c
}

/// The blendshape contact sheet: a row per region, for each of its components the face at -2,
/// 0 and +2 sigma, the skin tinted where it moved, each captioned.
pub fn blendshape_sheet(posed: &Posed, title: &str, opts: &PreviewOptions) -> Canvas {
    let groups = regions(&posed.names);
    let cols = groups.iter().map(|g| g.1.len()).max().unwrap_or(1);
    let rows = groups.len().max(1);
    let steps = [-2.0, 0.0, 2.0];
    let mut c = Canvas::new(opts.width, opts.height, BACKGROUND);
    let title_scale = caption_scale(opts.width as f64 / 1.5);
    let header = (8 * title_scale) as f64 + 20.0;
    let cell_w = opts.width as f64 / cols as f64;
    let cell_h = (opts.height as f64 - header) / rows as f64;
    let pw = cell_w / 3.0;
    let cap = if pw >= 110.0 { 2 } else { 1 };
    let line = (8 * cap) as f64 + 6.0;
    c.text(10.0, 10.0, title, title_scale, INK);
    let mean = posed.mean_weights();
    let rest = posed.positions(&mean);
    let head = posed.head_matrix(None);
    let pts = framing_points(&[posed]);
    for (r, (_, members)) in groups.iter().enumerate() {
        for (k, &target) in members.iter().enumerate() {
            let cell = Rect { x: k as f64 * cell_w, y: header + r as f64 * cell_h, w: cell_w, h: cell_h };
            // The most any of this component's panels moves a vertex, for the tint.
            let reach = steps
                .iter()
                .map(|&s| {
                    let d = (posed.stored(target, s) - mean[target]).abs();
                    posed.targets[target]
                        .chunks_exact(3)
                        .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt() * d)
                        .fold(0.0, f32::max)
                })
                .fold(0.0, f32::max) as f64;
            let name = &posed.names[target];
            let tw = text_width(name, cap);
            c.text(cell.x + (cell_w - tw).max(0.0) / 2.0, cell.y + 4.0, name, cap, INK);
            for (j, &s) in steps.iter().enumerate() {
                let rect = Rect { x: cell.x + j as f64 * pw, y: cell.y + line, w: pw, h: cell_h - 2.0 * line };
                let view = View::framing(&pts, rect, 0.04);
                let mut w = mean.clone();
                w[target] = posed.stored(target, s);
                let tint = (s != 0.0).then_some((rest.as_slice(), reach));
                let plain = PreviewOptions { markers: false, labels: false, ..opts.clone() };
                draw_face(&mut c, &view, posed, &w, &head, tint, &plain, 1.0);
                let label = match s {
                    x if x < 0.0 => format!("{x:.0}\u{3c3}"),
                    x if x > 0.0 => format!("+{x:.0}\u{3c3}"),
                    _ => "0".to_string(),
                };
                let lw = text_width(&label, cap);
                c.text(rect.x + (pw - lw) / 2.0, rect.y + rect.h + 2.0, &label, cap, INK);
            }
            if k > 0 {
                c.fill(Rect { x: cell.x, y: cell.y + 2.0, w: 1.0, h: cell_h - 4.0 }, [205, 205, 205]);
            }
        }
        if r > 0 {
            c.fill(Rect { x: 0.0, y: header + r as f64 * cell_h, w: opts.width as f64, h: 1.0 }, [205, 205, 205]);
        }
    }
    c
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_captions_of_a_row_share_one_size_that_fits_the_longest() {
        let (short, long) = ("biharmonic", "feature-point falloff with a long caption");
        let fit = super::caption_fit([short, long].into_iter(), 700.0, 4);
        assert!(super::text_width(long, fit) <= 692.0);
        assert!(fit == 1 || super::text_width(long, fit + 1) > 692.0, "the largest that fits");
        assert!(fit < super::caption_fit([short].into_iter(), 700.0, 4), "the short one alone would be larger");
    }
}
