//! Reading a file's point and analog data: in chunks straight into the take, each task reading
//! its own frames at their offset and decoding them.

use std::fs::File;
use std::path::Path;

use rayon::prelude::*;

use super::header::{dec_f32, Processor};
use super::layout::{read_layout, Layout};
use super::{C3dExtras, C3dInfo};
use crate::error::{Error, Location, Result};
use crate::mocap::take::Take;

/// Point data per progress step.
const CHUNK_BYTES: usize = 8 << 20;
/// Point data each reading task reads and decodes: large enough for few system calls, small
/// enough to stay in the L2 cache.
const TASK_BYTES: usize = 256 << 10;

/// Reads `buf.len()` bytes at `offset` without moving the file's cursor, so tasks can read
/// different parts of one file at once.
fn read_at(file: &File, buf: &mut [u8], offset: u64) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        std::os::unix::fs::FileExt::read_exact_at(file, buf, offset)
    }
    #[cfg(windows)]
    {
        let mut done = 0;
        while done < buf.len() {
            match std::os::windows::fs::FileExt::seek_read(file, &mut buf[done..], offset + done as u64)? {
                0 => return Err(std::io::ErrorKind::UnexpectedEof.into()),
                k => done += k,
            }
        }
        Ok(())
    }
    #[cfg(not(any(unix, windows)))]
    {
        static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
        let mut f = file;
        f.seek(SeekFrom::Start(offset))?;
        f.read_exact(buf)
    }
}

/// The raw analog values of every frame (`frames x analog words`), as stored: ints (signed,
/// or unsigned when `ANALOG:FORMAT` says so) or floats, before offset and scales.
fn read_analog(path: &Path, file: &File, l: &Layout) -> Result<Vec<f32>> {
    let aw = l.info.analog_words_per_frame;
    if aw == 0 || l.frames == 0 {
        return Ok(Vec::new());
    }
    let p = l.info.processor;
    let float = l.info.scale < 0.0;
    let unsigned =
        l.params.get("ANALOG", "FORMAT").and_then(|q| q.strings().into_iter().next()).as_deref() == Some("UNSIGNED");
    let word = if float { 4 } else { 2 };
    let skip = l.points * 4 * word;
    let mut out = vec![0f32; l.frames * aw];
    let frames_per_read = (CHUNK_BYTES / l.frame_bytes).max(1);
    let mut buf = Vec::new();
    for (k, chunk) in out.chunks_mut(frames_per_read * aw).enumerate() {
        let frames = chunk.len() / aw;
        buf.resize(frames * l.frame_bytes, 0);
        read_at(file, &mut buf, l.info.data_offset + (k * frames_per_read * l.frame_bytes) as u64)
            .map_err(|e| Error::io(path, e))?;
        for (frame, o) in buf.chunks_exact(l.frame_bytes).zip(chunk.chunks_exact_mut(aw)) {
            for (b, v) in frame[skip..].chunks_exact(word).zip(o.iter_mut()) {
                *v = match (float, unsigned) {
                    (true, _) => p.f32(b),
                    (false, true) => p.u16(b) as f32,
                    (false, false) => p.i16(b) as f32,
                };
            }
        }
    }
    Ok(out)
}

/// Decodes whole frames of point data from `buf` into `positions` (`frames x points x 3`) and
/// `valid` (`frames x points`), with the sample format chosen once, outside the loop.
fn decode_frames(l: &Layout, buf: &[u8], positions: &mut [f32], valid: &mut [bool]) {
    let s = l.info.scale.abs();
    let le = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    let be = |b: &[u8]| f32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    let dec = |b: &[u8]| dec_f32([b[0], b[1], b[2], b[3]]);
    let ile = |b: &[u8]| i16::from_le_bytes([b[0], b[1]]);
    let ibe = |b: &[u8]| i16::from_be_bytes([b[0], b[1]]);
    match (l.info.scale < 0.0, l.info.processor) {
        (true, Processor::Intel) => decode(l, buf, positions, valid, 16, float(le)),
        (true, Processor::Mips) => decode(l, buf, positions, valid, 16, float(be)),
        (true, Processor::Dec) => decode(l, buf, positions, valid, 16, float(dec)),
        (false, Processor::Mips) => decode(l, buf, positions, valid, 8, int(ibe, s)),
        (false, _) => decode(l, buf, positions, valid, 8, int(ile, s)),
    }
}

/// A float sample: x, y, z and the residual as 4-byte floats.
#[inline(always)]
fn float(f: impl Fn(&[u8]) -> f32) -> impl Fn(&[u8]) -> ([f32; 3], bool) {
    move |b| ([f(&b[0..]), f(&b[4..]), f(&b[8..])], f(&b[12..]) >= 0.0)
}

/// An integer sample: x, y, z and the residual as 2-byte integers, the coordinates scaled.
#[inline(always)]
fn int(i: impl Fn(&[u8]) -> i16, s: f32) -> impl Fn(&[u8]) -> ([f32; 3], bool) {
    move |b| ([i(&b[0..]) as f32 * s, i(&b[2..]) as f32 * s, i(&b[4..]) as f32 * s], i(&b[6..]) >= 0)
}

/// The frame loop of [`decode_frames`] for one sample format: `sample` reads a sample's
/// coordinates and whether its residual says it was seen.
#[inline(always)]
fn decode(
    l: &Layout,
    buf: &[u8],
    positions: &mut [f32],
    valid: &mut [bool],
    sample_bytes: usize,
    sample: impl Fn(&[u8]) -> ([f32; 3], bool),
) {
    let n = l.points;
    for ((frame, pos), val) in
        buf.chunks_exact(l.frame_bytes).zip(positions.chunks_exact_mut(n * 3)).zip(valid.chunks_exact_mut(n))
    {
        for ((b, o), v) in frame.chunks_exact(sample_bytes).zip(pos.chunks_exact_mut(3)).zip(val.iter_mut()) {
            let ([x, y, z], seen) = sample(b);
            store(o, v, x, y, z, seen);
        }
    }
}

#[inline(always)]
fn store(o: &mut [f32], v: &mut bool, x: f32, y: f32, z: f32, seen: bool) {
    let ok = seen && x.is_finite() && y.is_finite() && z.is_finite() && !(x == 0.0 && y == 0.0 && z == 0.0);
    *v = ok;
    if ok {
        o.copy_from_slice(&[x, y, z]);
    } else {
        o.fill(0.0);
    }
}

/// A C3D file read into a take, with what the reader noticed on the way.
#[derive(Debug, Clone)]
pub struct C3dRead {
    /// The point data.
    pub take: Take,
    /// Header and parameter facts.
    pub info: C3dInfo,
    /// Inconsistencies that were worked around.
    pub warnings: Vec<String>,
    /// Everything besides the points (parameters, analog samples, events), for rewriting.
    pub extras: C3dExtras,
}

/// Reads the point data of a C3D file.
pub fn read(path: &Path) -> Result<C3dRead> {
    read_with_progress(path, &mut |_, _| {})
}

/// Reads the point data of a C3D file, calling `progress(frames_done, frames)` after each chunk.
pub fn read_with_progress(path: &Path, progress: &mut dyn FnMut(usize, usize)) -> Result<C3dRead> {
    let io = |e| Error::io(path, e);
    let mut file = File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if meta.is_dir() {
        return Err(Error::format(path, Location::File, "is a directory, not a C3D file"));
    }
    let file_len = meta.len();
    let mut warnings = Vec::new();
    let l = read_layout(path, &mut file, file_len, &mut warnings)?;
    let n = l.points * l.frames;
    // Zeroed allocations come from the system as untouched zero pages: the decoding tasks touch
    // them first, on every core, instead of a serial fill.
    let mut positions = vec![0.0f32; n * 3];
    let mut valid = vec![false; n];
    if n > 0 {
        // Each task reads its own frames at their offset and decodes them, so reading overlaps
        // decoding on every core; chunks of tasks run in order, for the progress.
        let task_frames = (TASK_BYTES / l.frame_bytes).max(1);
        let chunk_frames = task_frames * (CHUNK_BYTES / TASK_BYTES).max(1);
        let (pn, data) = (l.points, l.info.data_offset);
        let mut done = 0;
        for (pos, val) in positions.chunks_mut(chunk_frames * pn * 3).zip(valid.chunks_mut(chunk_frames * pn)) {
            let first = done;
            pos.par_chunks_mut(task_frames * pn * 3)
                .zip(val.par_chunks_mut(task_frames * pn))
                .enumerate()
                .try_for_each_init(Vec::new, |buf, (t, (pos, val))| {
                    let frames = val.len() / pn;
                    let at = data + ((first + t * task_frames) * l.frame_bytes) as u64;
                    buf.resize(frames * l.frame_bytes, 0);
                    read_at(&file, buf, at).map_err(io)?;
                    decode_frames(&l, buf, pos, val);
                    Ok::<(), Error>(())
                })?;
            done += val.len() / pn;
            progress(done, l.frames);
        }
    }
    let analog = read_analog(path, &file, &l)?;
    let extras = C3dExtras::new(
        &l.params,
        l.info.processor,
        &l.header,
        &l.labels,
        (l.info.analog_words_per_frame, analog),
        l.frames,
        l.rate,
    );
    let take = Take {
        labels: l.labels,
        rate: l.rate,
        units: l.units,
        first_frame: l.first_frame,
        frames: l.frames,
        positions,
        valid,
    };
    warnings.extend(take.duplicate_labels_note());
    Ok(C3dRead { take, info: l.info, warnings, extras })
}
