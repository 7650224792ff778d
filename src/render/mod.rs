//! A small software renderer for the pictures: an RGB canvas with a z-buffer, Gouraud-shaded
//! Lambert triangles seen from the front (orthographic, +Y up, looking down -Z: the glTF
//! convention the assets follow), dots, lines and an 8x8 bitmap font (font8x8, public domain)
//! scaled to legible sizes. No GPU; PNG through the image crate. [`vat`] bakes the posed
//! vertices into textures for engines that do not play morph targets.

mod plot;
mod preview;
pub mod vat;

pub use plot::{plot, PlotOptions};
pub use preview::{blendshape_sheet, compare, frame_picture, Caption, PreviewOptions};

use std::path::Path;

use crate::error::{Error, Result};

/// An RGB colour.
pub type Rgb = [u8; 3];

/// An RGB image with a depth buffer.
#[derive(Debug, Clone)]
pub struct Canvas {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height x width x 3`, row-major from the top.
    pub rgb: Vec<u8>,
    depth: Vec<f32>,
}

/// A rectangle of the canvas, in pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Left.
    pub x: f64,
    /// Top.
    pub y: f64,
    /// Width.
    pub w: f64,
    /// Height.
    pub h: f64,
}

/// An orthographic front view: scene (x, y) to pixels, framed on a bounding box.
#[derive(Debug, Clone, Copy)]
pub struct View {
    scale: f64,
    cx: f64,
    cy: f64,
    rect: Rect,
}

impl View {
    /// Frames the points (xyz triples; x and y used) in `rect` with a margin.
    pub fn framing(points: &[f32], rect: Rect, margin: f64) -> View {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in points.chunks_exact(3) {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k] as f64);
                hi[k] = hi[k].max(p[k] as f64);
            }
        }
        if !lo[0].is_finite() {
            (lo, hi) = ([-1.0; 2], [1.0; 2]);
        }
        let (w, h) = ((hi[0] - lo[0]).max(1e-9), (hi[1] - lo[1]).max(1e-9));
        let scale = ((rect.w * (1.0 - 2.0 * margin)) / w).min((rect.h * (1.0 - 2.0 * margin)) / h);
        View { scale, cx: (lo[0] + hi[0]) / 2.0, cy: (lo[1] + hi[1]) / 2.0, rect }
    }

    /// Pixel coordinates of a scene point.
    pub fn project(&self, p: [f64; 3]) -> [f64; 2] {
        [
            self.rect.x + self.rect.w / 2.0 + (p[0] - self.cx) * self.scale,
            self.rect.y + self.rect.h / 2.0 - (p[1] - self.cy) * self.scale,
        ]
    }
}

/// Light direction (towards the light), from the front, above and to the left.
const LIGHT: [f64; 3] = [-0.35, 0.45, 0.82];

/// The skin colour of the face.
pub const SKIN: [f64; 3] = [0.86, 0.70, 0.60];

impl Canvas {
    /// A canvas filled with `background`.
    pub fn new(width: usize, height: usize, background: Rgb) -> Canvas {
        let mut rgb = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            rgb.extend_from_slice(&background);
        }
        Canvas { width, height, rgb, depth: vec![f32::NEG_INFINITY; width * height] }
    }

    /// The pixel at (x, y).
    pub fn pixel(&self, x: usize, y: usize) -> Rgb {
        let i = (y * self.width + x) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Pixel columns and rows from `lo` to `hi` that are on the canvas (or one past it), so that
    /// a shape far off it (a marker at 1e30) costs nothing and overflows nothing.
    fn span(lo: f64, hi: f64, size: usize) -> std::ops::RangeInclusive<i64> {
        // NaN goes off the canvas too.
        let clip = |v: f64| if v.is_nan() { -1 } else { v.clamp(-1.0, size as f64) as i64 };
        clip(lo.floor())..=clip(hi.ceil())
    }

    fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    fn blend(&mut self, x: i64, y: i64, c: Rgb, a: f64) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            for (px, &ck) in self.rgb[i..i + 3].iter_mut().zip(&c) {
                *px = (*px as f64 * (1.0 - a) + ck as f64 * a).round() as u8;
            }
        }
    }

    /// Draws a shaded mesh: `positions` (scene, xyz), `normals` per vertex, `colors` per vertex
    /// (linear 0..1) or the skin colour; nearer (larger z) wins.
    pub fn mesh(
        &mut self,
        view: &View,
        positions: &[f32],
        normals: &[f32],
        triangles: &[[u32; 3]],
        colors: Option<&[[f64; 3]]>,
    ) {
        let n = positions.len() / 3;
        let mut screen = Vec::with_capacity(n);
        let mut shade = Vec::with_capacity(n);
        let l = {
            let s = (LIGHT[0] * LIGHT[0] + LIGHT[1] * LIGHT[1] + LIGHT[2] * LIGHT[2]).sqrt();
            LIGHT.map(|x| x / s)
        };
        for v in 0..n {
            let p = [positions[v * 3] as f64, positions[v * 3 + 1] as f64, positions[v * 3 + 2] as f64];
            let [x, y] = view.project(p);
            screen.push([x, y, p[2]]);
            let nn = [normals[v * 3] as f64, normals[v * 3 + 1] as f64, normals[v * 3 + 2] as f64];
            // Two-sided Lambert with ambient, a little specular-free rim from the view axis.
            let d = (nn[0] * l[0] + nn[1] * l[1] + nn[2] * l[2]).abs();
            let base = colors.map_or(SKIN, |c| c[v]);
            let k = 0.22 + 0.78 * d;
            shade.push(base.map(|c| (c * k).clamp(0.0, 1.0)));
        }
        for t in triangles {
            let [a, b, c] = t.map(|i| i as usize);
            self.triangle([screen[a], screen[b], screen[c]], [shade[a], shade[b], shade[c]]);
        }
    }

    fn triangle(&mut self, p: [[f64; 3]; 3], c: [[f64; 3]; 3]) {
        let area = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
        if area.abs() < 1e-12 {
            return;
        }
        let x0 = p.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min).floor().max(0.0) as i64;
        let x1 = p.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max).ceil().min(self.width as f64 - 1.0) as i64;
        let y0 = p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).floor().max(0.0) as i64;
        let y1 = p.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max).ceil().min(self.height as f64 - 1.0) as i64;
        for y in y0..=y1 {
            let py = y as f64 + 0.5;
            for x in x0..=x1 {
                let px = x as f64 + 0.5;
                let w0 = ((p[1][0] - px) * (p[2][1] - py) - (p[2][0] - px) * (p[1][1] - py)) / area;
                let w1 = ((p[2][0] - px) * (p[0][1] - py) - (p[0][0] - px) * (p[2][1] - py)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = (w0 * p[0][2] + w1 * p[1][2] + w2 * p[2][2]) as f32;
                let i = y as usize * self.width + x as usize;
                if z <= self.depth[i] {
                    continue;
                }
                self.depth[i] = z;
                let col: Rgb = std::array::from_fn(|k| {
                    let v = w0 * c[0][k] + w1 * c[1][k] + w2 * c[2][k];
                    (srgb(v) * 255.0).round() as u8
                });
                self.put(x, y, col);
            }
        }
    }

    /// The depth buffer at a pixel (the nearest z drawn there; -infinity where nothing is).
    pub fn depth_at(&self, x: f64, y: f64) -> f32 {
        if x < 0.0 || y < 0.0 || x >= self.width as f64 || y >= self.height as f64 {
            return f32::NEG_INFINITY;
        }
        self.depth[y as usize * self.width + x as usize]
    }

    /// A filled disc (drawn over everything).
    pub fn dot(&mut self, x: f64, y: f64, r: f64, c: Rgb) {
        for py in Self::span(y - r - 1.0, y + r + 1.0, self.height) {
            for px in Self::span(x - r - 1.0, x + r + 1.0, self.width) {
                let d = ((px as f64 + 0.5 - x).powi(2) + (py as f64 + 0.5 - y).powi(2)).sqrt();
                let a = (r + 0.5 - d).clamp(0.0, 1.0);
                if a > 0.0 {
                    self.blend(px, py, c, a);
                }
            }
        }
    }

    /// An anti-aliased line of `width` pixels.
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], width: f64, c: Rgb) {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = (dx * dx + dy * dy).sqrt();
        let r = width / 2.0;
        // Coverage by distance to the segment, over its bounding box.
        let (x0, x1) = (a[0].min(b[0]) - r - 1.0, a[0].max(b[0]) + r + 1.0);
        let (y0, y1) = (a[1].min(b[1]) - r - 1.0, a[1].max(b[1]) + r + 1.0);
        for py in Self::span(y0, y1, self.height) {
            for px in Self::span(x0, x1, self.width) {
                let (qx, qy) = (px as f64 + 0.5, py as f64 + 0.5);
                let t =
                    if len > 0.0 { (((qx - a[0]) * dx + (qy - a[1]) * dy) / (len * len)).clamp(0.0, 1.0) } else { 0.0 };
                let d = ((qx - a[0] - t * dx).powi(2) + (qy - a[1] - t * dy).powi(2)).sqrt();
                let alpha = (r + 0.5 - d).clamp(0.0, 1.0);
                if alpha > 0.0 {
                    self.blend(px, py, c, alpha);
                }
            }
        }
    }

    /// A filled rectangle.
    pub fn fill(&mut self, r: Rect, c: Rgb) {
        let clip = |v: f64, size: usize| v.round().clamp(0.0, size as f64) as i64;
        for y in clip(r.y, self.height)..clip(r.y + r.h, self.height) {
            for x in clip(r.x, self.width)..clip(r.x + r.w, self.width) {
                self.put(x, y, c);
            }
        }
    }

    /// Text in the 8x8 font scaled by `scale`, top-left at (x, y). Returns its width.
    pub fn text(&mut self, x: f64, y: f64, s: &str, scale: usize, c: Rgb) -> f64 {
        let width = (s.chars().count() * 8 * scale) as f64;
        let (w, h) = (self.width as f64, self.height as f64);
        let on = x < w && y < h && x + width > 0.0 && y + 8.0 * scale as f64 > 0.0;
        if !on {
            return width;
        }
        let mut cx = x.round() as i64;
        for ch in s.chars() {
            let glyph = glyph(ch);
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.put(
                                    cx + (col * scale + dx) as i64,
                                    y.round() as i64 + (row * scale + dy) as i64,
                                    c,
                                );
                            }
                        }
                    }
                }
            }
            cx += 8 * scale as i64;
        }
        (s.chars().count() * 8 * scale) as f64
    }

    /// Writes the canvas as PNG, atomically.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        crate::output::atomically(|out| self.stage_png(out, path))
    }

    /// Stages the canvas as PNG among a command's [`Outputs`](crate::output::Outputs).
    pub fn stage_png(&self, out: &mut crate::output::Outputs, path: &Path) -> Result<()> {
        use image::ImageEncoder;
        out.write_with(path, |w| {
            image::codecs::png::PngEncoder::new(w)
                .write_image(&self.rgb, self.width as u32, self.height as u32, image::ExtendedColorType::Rgb8)
                .map_err(|e| match e {
                    image::ImageError::IoError(io) => Error::io(path, io),
                    other => Error::Invalid(format!("{}: cannot write PNG: {other}", path.display())),
                })
        })
    }
}

/// Groups target names `<region>_<k>` by region, in first-appearance order.
pub(crate) fn regions(names: &[String]) -> Vec<(String, Vec<usize>)> {
    let mut out: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, n) in names.iter().enumerate() {
        let region = n.rsplit_once('_').map_or(n.as_str(), |(r, _)| r).to_string();
        match out.iter_mut().find(|(r, _)| *r == region) {
            Some((_, v)) => v.push(i),
            None => out.push((region, vec![i])),
        }
    }
    out
}

/// A rig's shapes grouped by the part of the face their names start with (`brow`, `eye`, `jaw`,
/// `mouth`, `cheek`, `nose`, ...: the lowercase letters before the first capital or `_`), in
/// order of first appearance, each group cut into panels of at most `per_panel` shapes.
pub(crate) fn name_groups(names: &[String], per_panel: usize) -> Vec<(String, Vec<usize>)> {
    let mut groups: Vec<(String, Vec<usize>)> = Vec::new();
    for (i, n) in names.iter().enumerate() {
        let prefix: String = n.chars().take_while(|c| c.is_lowercase() || c.is_ascii_digit()).collect();
        let prefix = if prefix.is_empty() { n.clone() } else { prefix };
        match groups.iter_mut().find(|(p, _)| *p == prefix) {
            Some((_, v)) => v.push(i),
            None => groups.push((prefix, vec![i])),
        }
    }
    let per_panel = per_panel.max(1);
    let mut out = Vec::new();
    for (prefix, members) in groups {
        let parts = members.len().div_ceil(per_panel);
        for (k, chunk) in members.chunks(per_panel).enumerate() {
            let name = if parts > 1 { format!("{prefix} ({}/{parts})", k + 1) } else { prefix.clone() };
            out.push((name, chunk.to_vec()));
        }
    }
    out
}

/// The contact sheet's title for an asset file.
pub fn sheet_title(asset: &Path) -> String {
    let name = asset.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    format!("{name}: blendshapes at -2\u{3c3}, 0, +2\u{3c3}")
}

/// Width in pixels of `s` in the font at `scale`.
pub fn text_width(s: &str, scale: usize) -> f64 {
    (s.chars().count() * 8 * scale) as f64
}

fn glyph(c: char) -> [u8; 8] {
    let u = c as u32;
    if u < 128 {
        font8x8::legacy::BASIC_LEGACY[u as usize]
    } else if (0x390..0x390 + 58).contains(&u) {
        font8x8::legacy::GREEK_LEGACY[(u - 0x390) as usize]
    } else {
        font8x8::legacy::BASIC_LEGACY[b'?' as usize]
    }
}

/// Linear to sRGB.
fn srgb(v: f64) -> f64 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.0031308 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Parses `WxH`.
pub fn parse_size(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::Invalid(format!("size '{s}' is not WIDTHxHEIGHT (like 1024x1024)"));
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (usize, usize) = (w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?);
    if !(16..=16384).contains(&w) || !(16..=16384).contains(&h) {
        return Err(Error::Invalid(format!("size {w}x{h} is outside 16..16384 pixels a side")));
    }
    Ok((w, h))
}

#[cfg(test)]
mod tests {
    #[test]
    fn targets_group_by_region() {
        let names: Vec<String> = ["jaw_1", "jaw_2", "left_eye_1", "jaw_3"].map(String::from).to_vec();
        let g = super::regions(&names);
        assert_eq!(g, vec![("jaw".to_string(), vec![0, 1, 3]), ("left_eye".to_string(), vec![2])]);
    }

    #[test]
    fn rig_shapes_group_by_the_part_of_the_face_they_name() {
        let names: Vec<String> =
            ["browDown_L", "eyeBlink_L", "jawOpen", "mouthA", "mouthB", "mouthC", "eyeWide_R", "smile_left", "X"]
                .map(String::from)
                .to_vec();
        let g = super::name_groups(&names, 2);
        let expect = [
            ("brow", vec![0]),
            ("eye", vec![1, 6]),
            ("jaw", vec![2]),
            ("mouth (1/2)", vec![3, 4]),
            ("mouth (2/2)", vec![5]),
            ("smile", vec![7]),
            ("X", vec![8]),
        ];
        assert_eq!(g, expect.map(|(n, v)| (n.to_string(), v)).to_vec());
    }

    #[test]
    fn sizes_parse() {
        assert_eq!(super::parse_size("1024x768").unwrap(), (1024, 768));
        assert!(super::parse_size("1024").is_err());
        assert!(super::parse_size("0x10").is_err());
    }
}
