//! Vertex animation textures, for engines and effects tools that do not play morph targets (or
//! not 30 at once): each frame's vertex positions baked into a float32 RGB EXR, with a JSON
//! sidecar saying what a shader needs to sample it.
//!
//! Texel of vertex `v` at frame `f`: `x = v % width`, `y = f * rows_per_frame + v / width`
//! (row 0 at the top of the image). RGB is the position (or, with offsets, the position minus
//! the rest position) in metres, in the face node's parent frame (the `head` node's frame of an
//! orthoblend asset), so the head motion stays on the node unless it is baked in as well.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::gltf::Posed;
use crate::output::Outputs;

/// Widest texture written; wider meshes wrap onto more rows per frame.
pub const MAX_WIDTH: usize = 4096;

/// What to bake.
#[derive(Debug, Clone, Default)]
pub struct VatOptions {
    /// Frames per second (default: the capture's rate, or 30 without a model).
    pub rate: Option<f64>,
    /// Store offsets from the rest positions instead of positions.
    pub offsets: bool,
    /// Also bake unit normals.
    pub normals: bool,
    /// Apply the animated head motion to the positions.
    pub head_motion: bool,
    /// Texture width limit (default [`MAX_WIDTH`]).
    pub max_width: Option<usize>,
}

/// The sidecar: what a shader needs.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct VatLayout {
    /// Format version.
    pub version: u32,
    /// `position` or `offset` (from the rest positions).
    pub mode: String,
    /// Frames baked.
    pub frames: usize,
    /// Frames per second.
    pub rate: f64,
    /// Vertices per frame.
    pub vertices: usize,
    /// Texture width.
    pub width: usize,
    /// Texture rows per frame.
    pub rows_per_frame: usize,
    /// Texture height (`frames x rows_per_frame`).
    pub height: usize,
    /// Smallest value of each channel.
    pub min: [f32; 3],
    /// Largest value of each channel.
    pub max: [f32; 3],
    /// Whether the head motion is baked in.
    pub head_motion: bool,
    /// The normals texture beside it (same layout), when baked.
    pub normals: Option<String>,
    /// How to find a texel, in words.
    pub texel: String,
    /// Which vertices, in which order.
    pub vertex_order: String,
    /// Units and frame of the values.
    pub space: String,
}

/// A baked texture: `height x width x 3` floats, and the normals when asked for.
pub struct Baked {
    /// The layout.
    pub layout: VatLayout,
    /// Positions or offsets.
    pub values: Vec<f32>,
    /// Unit normals.
    pub normals: Option<Vec<f32>>,
}

/// Bakes the face's animation.
pub fn bake(posed: &Posed, opts: &VatOptions) -> Result<Baked> {
    let rate = opts.rate.or(posed.rate).unwrap_or(30.0);
    if !(rate.is_finite() && rate > 0.0) {
        return Err(Error::Invalid(format!("frame rate {rate} is not positive")));
    }
    let v = posed.vertices();
    if v == 0 {
        return Err(Error::Invalid("the face has no vertices".into()));
    }
    let width = v.min(opts.max_width.unwrap_or(MAX_WIDTH).max(1));
    let rows = v.div_ceil(width);
    let frame_len = width * rows * 3;
    let textures = if opts.normals { 2.0 } else { 1.0 };
    let frames = crate::limits::fit(
        (posed.last_key() * rate + 1e-6).floor() + 1.0,
        textures * 4.0 * frame_len as f64,
        "frames",
        || format!("a texture of {v} vertices over {:.3} s at {rate} Hz", posed.last_key()),
        " (lower --rate)",
    )?;
    // EXR sizes are 32-bit signed.
    if frames.checked_mul(rows).is_none_or(|h| h > i32::MAX as usize) {
        return Err(Error::Invalid(format!(
            "{frames} frames of {rows} rows each exceed an EXR's {} rows (lower --rate)",
            i32::MAX
        )));
    }
    let mut values = vec![0f32; frames * frame_len];
    let mut normals = opts.normals.then(|| vec![0f32; frames * frame_len]);
    let rest = posed.positions(&posed.default_weights);
    let pose = |f: usize| -> Vec<f32> {
        let t = f as f64 / rate;
        let p = posed.positions(&posed.weights_at(t));
        if opts.head_motion {
            Posed::apply(&posed.head_matrix(Some(t)), &p)
        } else {
            p
        }
    };
    match normals.as_mut() {
        Some(nrm) => values.par_chunks_mut(frame_len).zip(nrm.par_chunks_mut(frame_len)).enumerate().for_each(
            |(f, (out, nout))| {
                let p = pose(f);
                let n = posed.normals(&p);
                nout[..v * 3].copy_from_slice(&n);
                fill(out, &p, &rest, opts.offsets);
            },
        ),
        None => values.par_chunks_mut(frame_len).enumerate().for_each(|(f, out)| {
            fill(out, &pose(f), &rest, opts.offsets);
        }),
    }
    let (mut min, mut max) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for frame in values.chunks_exact(frame_len) {
        for p in frame[..v * 3].chunks_exact(3) {
            for k in 0..3 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
    }
    let layout = VatLayout {
        version: 1,
        mode: if opts.offsets { "offset" } else { "position" }.into(),
        frames,
        rate,
        vertices: v,
        width,
        rows_per_frame: rows,
        height: frames * rows,
        min,
        max,
        head_motion: opts.head_motion,
        normals: None,
        texel: "vertex v of frame f is the texel at x = v % width, y = f * rows_per_frame + v / width (row 0 at \
                the top); frame f is at time f / rate"
            .into(),
        vertex_order: "the face mesh's primitives in order, each primitive's vertices in glTF order".into(),
        space: if opts.head_motion {
            "metres, scene space (head motion included)".into()
        } else {
            "metres, the face node's parent frame (the head node's frame; head motion not included)".into()
        },
    };
    Ok(Baked { layout, values, normals })
}

fn fill(out: &mut [f32], p: &[f32], rest: &[f32], offsets: bool) {
    if offsets {
        for ((o, a), b) in out.iter_mut().zip(p).zip(rest) {
            *o = a - b;
        }
    } else {
        out[..p.len()].copy_from_slice(p);
    }
}

fn write_exr(out: &mut Outputs, path: &Path, width: usize, height: usize, data: &[f32]) -> Result<()> {
    use exr::prelude::{Image, SpecificChannels, Vec2, WritableImage};
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let i = (y * width + x) * 3;
        (data[i], data[i + 1], data[i + 2])
    });
    out.write_with(path, |w| {
        Image::from_channels((width, height), channels).write().to_buffered(w).map_err(|e| match e {
            exr::error::Error::Io(io) => Error::io(path, io),
            other => Error::Invalid(format!("{}: cannot write EXR: {other}", path.display())),
        })
    })
}

/// Where the sidecar and the normals go for a texture at `path`.
pub fn companions(path: &Path) -> (PathBuf, PathBuf) {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "vat".into());
    (path.with_extension("json"), path.with_file_name(format!("{stem}_normals.exr")))
}

/// Writes the texture, its normals (`<stem>_normals.exr`) and the sidecar (`<stem>.json`), all
/// or none. Returns the files written.
pub fn write(baked: &Baked, path: &Path) -> Result<Vec<PathBuf>> {
    crate::output::atomically(|out| write_to(out, baked, path))
}

/// [`write()`], staged among a command's [`Outputs`].
pub fn write_to(out: &mut Outputs, baked: &Baked, path: &Path) -> Result<Vec<PathBuf>> {
    let l = &baked.layout;
    write_exr(out, path, l.width, l.height, &baked.values)?;
    let (json, normals) = companions(path);
    let mut layout = l.clone();
    let mut written = vec![path.to_path_buf()];
    if let Some(n) = &baked.normals {
        write_exr(out, &normals, l.width, l.height, n)?;
        layout.normals = normals.file_name().map(|n| n.to_string_lossy().into_owned());
        written.push(normals);
    }
    let text = serde_json::to_string_pretty(&layout).map_err(|e| Error::Invalid(e.to_string()))?;
    out.write(&json, (text + "\n").as_bytes())?;
    written.push(json);
    Ok(written)
}

/// Reads a texture written by [`write()`] back: `height x width x 3` floats.
pub fn read_exr(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let image = exr::prelude::read_first_rgba_layer_from_file(
        path,
        |size, _| (size.0, vec![0f32; size.0 * size.1 * 3]),
        |(w, px): &mut (usize, Vec<f32>), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            let i = (pos.1 * *w + pos.0) * 3;
            px[i..i + 3].copy_from_slice(&[r, g, b]);
        },
    )
    .map_err(|e| match e {
        exr::error::Error::Io(io) => Error::io(path, io),
        other => Error::format(path, crate::error::Location::File, format!("not a readable EXR: {other}")),
    })?;
    let size = image.layer_data.size;
    Ok((size.0, size.1, image.layer_data.channel_data.pixels.1))
}
