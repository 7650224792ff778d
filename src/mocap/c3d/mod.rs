//! C3D reader and writer (the C3D.ORG format of 3D point and analog data).
//!
//! Reads all three processor types (Intel; DEC, whose floats need converting; MIPS/SGI,
//! big-endian), integer data scaled by `POINT:SCALE` and float data (negative scale), and frame
//! counts past 65,535 (`TRIAL:ACTUAL_START_FIELD`/`ACTUAL_END_FIELD`, `POINT:FRAMES` stored as
//! float, `POINT:LONG_FRAMES`). A sample is a gap when its residual word is negative, a coordinate
//! is not finite, or all three coordinates are exactly zero. The points are read in chunks
//! straight into the take, so the peak memory is the take itself; the header's claimed data size
//! is checked against the file size before anything is allocated. Analog samples, parameters and
//! the header's events are kept beside the take ([`C3dExtras`]).
//!
//! The writer produces Intel float files, residual -1 for gaps, with `POINT:LABELS` (and
//! `LABELS2`, ... beyond 255 markers), `UNITS`, `RATE` and frame counts past 65,535, and with a
//! source file's extras carries everything else it had.

use rayon::prelude::*;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use super::take::{Take, Units};
use crate::error::{Error, Location, Result};
use crate::output::Outputs;

mod extras;
pub use extras::C3dExtras;

const BLOCK: u64 = 512;
const KEY: u8 = 0x50;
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

/// The processor type a C3D file was written on, which fixes its byte order and float format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Processor {
    /// Little-endian, IEEE floats.
    Intel,
    /// Little-endian integers, VAX/DEC floats.
    Dec,
    /// Big-endian, IEEE floats (MIPS/SGI).
    Mips,
}

impl Processor {
    fn from_code(code: u8) -> Option<Processor> {
        match code {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Mips),
            _ => None,
        }
    }

    #[inline]
    fn u16(self, b: &[u8]) -> u16 {
        match self {
            Processor::Mips => u16::from_be_bytes([b[0], b[1]]),
            _ => u16::from_le_bytes([b[0], b[1]]),
        }
    }

    #[inline]
    fn i16(self, b: &[u8]) -> i16 {
        self.u16(b) as i16
    }

    #[inline]
    fn f32(self, b: &[u8]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            Processor::Mips => f32::from_be_bytes([b[0], b[1], b[2], b[3]]),
            Processor::Dec => dec_f32([b[0], b[1], b[2], b[3]]),
        }
    }
}

/// Converts a VAX F-float (as stored in DEC C3D files) to IEEE: swap the 16-bit halves, then the
/// exponent bias is 2 larger and the implied fraction one bit shifted, i.e. a factor of 4.
#[inline]
fn dec_f32(b: [u8; 4]) -> f32 {
    if b[0] == 0 && b[1] == 0 && b[2] == 0 && b[3] == 0 {
        return 0.0;
    }
    f32::from_le_bytes([b[2], b[3], b[0], b[1]]) * 0.25
}

/// What a C3D file's header and parameters say about its point data, for `inspect`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct C3dInfo {
    /// Processor type.
    pub processor: Processor,
    /// `POINT:SCALE` (negative: float data).
    pub scale: f32,
    /// Analog words stored per point frame.
    pub analog_words_per_frame: usize,
    /// Byte offset of the data section.
    pub data_offset: u64,
    /// Parameter groups in the file.
    pub groups: Vec<String>,
}

/// One parameter of the parameter section: its raw data stays in the file's byte order.
#[derive(Debug, Clone)]
struct Param {
    group: i8,
    /// Upper case, for lookups.
    name: String,
    /// As stored, for rewriting (readers such as ezc3d keep the case).
    stored: String,
    /// -1 char, 1 byte, 2 int16, 4 float.
    kind: i8,
    dims: Vec<usize>,
    data: Vec<u8>,
    /// The description, as stored.
    desc: Vec<u8>,
}

impl Param {
    fn count(&self) -> usize {
        self.dims.iter().product()
    }

    fn ints(&self, p: Processor) -> Vec<i64> {
        match self.kind {
            1 => self.data.iter().map(|&b| b as i64).collect(),
            2 => self.data.chunks_exact(2).map(|c| p.u16(c) as i64).collect(),
            4 => self.data.chunks_exact(4).map(|c| p.f32(c) as i64).collect(),
            _ => Vec::new(),
        }
    }

    fn floats(&self, p: Processor) -> Vec<f32> {
        match self.kind {
            1 => self.data.iter().map(|&b| b as f32).collect(),
            2 => self.data.chunks_exact(2).map(|c| p.i16(c) as f32).collect(),
            4 => self.data.chunks_exact(4).map(|c| p.f32(c)).collect(),
            _ => Vec::new(),
        }
    }

    /// The data in Intel byte order and IEEE floats.
    fn intel(&self, p: Processor) -> Vec<u8> {
        match self.kind {
            2 => self.data.chunks_exact(2).flat_map(|c| p.u16(c).to_le_bytes()).collect(),
            4 => self.data.chunks_exact(4).flat_map(|c| p.f32(c).to_le_bytes()).collect(),
            _ => self.data.clone(),
        }
    }

    fn strings(&self) -> Vec<String> {
        if self.kind != -1 {
            return Vec::new();
        }
        let len = self.dims.first().copied().unwrap_or(self.data.len()).max(1);
        self.data
            .chunks(len)
            .map(|c| {
                let s: String = c.iter().map(|&b| if b.is_ascii() { b as char } else { '?' }).collect();
                s.trim_end_matches(['\0', ' ']).trim_start().to_string()
            })
            .collect()
    }
}

/// A parameter group: its id, name and description, in file order.
#[derive(Debug, Clone)]
struct Group {
    id: i8,
    /// Upper case, for lookups.
    name: String,
    /// As stored, for rewriting.
    stored: String,
    desc: Vec<u8>,
}

/// The parsed parameter section.
struct Params {
    /// In file order; a group id defined twice keeps its last definition.
    groups: Vec<Group>,
    params: Vec<Param>,
}

impl Params {
    fn get(&self, group: &str, name: &str) -> Option<&Param> {
        self.params.iter().find(|p| {
            p.name.eq_ignore_ascii_case(name)
                && self.groups.iter().any(|g| g.id == p.group && g.name.eq_ignore_ascii_case(group))
        })
    }
}

fn parse_params(path: &Path, region: &[u8], base: u64, p: Processor, warnings: &mut Vec<String>) -> Result<Params> {
    let bad = |at: usize, msg: String| Error::format(path, Location::Byte(base + at as u64), msg);
    let mut groups: Vec<Group> = Vec::new();
    let mut params = Vec::new();
    let mut pos = 4usize;
    // A description is a length byte and that many characters; one cut off is kept short.
    let desc = |at: usize| -> Vec<u8> {
        let len = region.get(at).copied().unwrap_or(0) as usize;
        region.get(at + 1..(at + 1 + len).min(region.len())).unwrap_or_default().to_vec()
    };
    loop {
        if pos + 2 > region.len() {
            warnings.push(format!("parameter section ends at byte {} without a closing entry", base + pos as u64));
            break;
        }
        let nlen = (region[pos] as i8).unsigned_abs() as usize;
        let gid = region[pos + 1] as i8;
        if nlen == 0 || gid == 0 {
            break;
        }
        let name_end = pos + 2 + nlen;
        let off_at = name_end;
        if off_at + 2 > region.len() {
            return Err(bad(pos, format!("parameter entry of {nlen}-character name runs past the parameter section")));
        }
        let name: String = region[pos + 2..name_end].iter().map(|&b| b as char).collect();
        let quoted = crate::error::quote(&name);
        let next = p.i16(&region[off_at..]);
        let body = off_at + 2;
        if gid == i8::MIN {
            // -128 names no parameter id (those are 1..=127).
            warnings.push(format!("group '{quoted}' at byte {} has id -128; it is ignored", base + pos as u64));
        } else if gid < 0 {
            let g = Group { id: -gid, name: name.trim().to_ascii_uppercase(), stored: name.clone(), desc: desc(body) };
            match groups.iter_mut().find(|o| o.id == g.id) {
                Some(old) => *old = g,
                None => groups.push(g),
            }
        } else {
            if body + 2 > region.len() {
                return Err(bad(pos, format!("parameter '{quoted}' is cut off by the end of the parameter section")));
            }
            let kind = region[body] as i8;
            let ndims = region[body + 1] as usize;
            let dims_at = body + 2;
            if !matches!(kind, -1 | 1 | 2 | 4) {
                return Err(bad(body, format!("parameter '{quoted}' has data type {kind} (expected -1, 1, 2 or 4)")));
            }
            if dims_at + ndims > region.len() {
                return Err(bad(body, format!("parameter '{quoted}' dimensions run past the parameter section")));
            }
            let dims: Vec<usize> = region[dims_at..dims_at + ndims].iter().map(|&d| d as usize).collect();
            let len = dims.iter().try_fold(kind.unsigned_abs() as usize, |n, &d| n.checked_mul(d));
            let data_at = dims_at + ndims;
            let Some(len) = len.filter(|&len| data_at + len <= region.len()) else {
                return Err(bad(
                    data_at,
                    format!(
                        "parameter '{quoted}' has {} dimensions whose data runs past the parameter section",
                        dims.len()
                    ),
                ));
            };
            params.push(Param {
                group: gid,
                name: name.trim().to_ascii_uppercase(),
                stored: name.clone(),
                kind,
                dims,
                data: region[data_at..data_at + len].to_vec(),
                desc: desc(data_at + len),
            });
        }
        if next == 0 {
            break;
        }
        let to = off_at as i64 + next as i64;
        if to <= pos as i64 {
            warnings.push(format!(
                "parameter '{quoted}' at byte {} points backwards to the next entry; parameters after it are ignored",
                base + pos as u64
            ));
            break;
        }
        pos = to as usize;
    }
    Ok(Params { groups, params })
}

/// Header and parameters of a file, all that is needed to read its point data.
struct Layout {
    info: C3dInfo,
    points: usize,
    frames: usize,
    first_frame: u32,
    rate: f64,
    units: Units,
    labels: Vec<String>,
    frame_bytes: usize,
    params: Params,
    header: [u8; BLOCK as usize],
}

fn read_layout(path: &Path, file: &mut File, file_len: u64, warnings: &mut Vec<String>) -> Result<Layout> {
    let io = |e| Error::io(path, e);
    let fmt = |at: u64, msg: String| Error::format(path, Location::Byte(at), msg);
    if file_len < BLOCK {
        return Err(fmt(0, format!("file is {file_len} bytes; a C3D file starts with a {BLOCK}-byte header")));
    }
    let mut header = [0u8; BLOCK as usize];
    file.read_exact(&mut header).map_err(io)?;
    if header[1] != KEY {
        return Err(fmt(1, format!("expected the C3D key 0x50 at byte 1, found 0x{:02x}: not a C3D file", header[1])));
    }
    let param_block = header[0] as u64;
    if param_block == 0 {
        return Err(fmt(0, "parameter section pointer is 0 (blocks count from 1)".into()));
    }
    let param_start = (param_block - 1) * BLOCK;
    if param_start + 4 > file_len {
        return Err(fmt(
            0,
            format!("parameter section at byte {param_start} is past the end of the {file_len}-byte file"),
        ));
    }
    let mut phead = [0u8; 4];
    file.seek(SeekFrom::Start(param_start)).map_err(io)?;
    file.read_exact(&mut phead).map_err(io)?;
    let processor = Processor::from_code(phead[3]).ok_or_else(|| {
        fmt(param_start + 3, format!("processor type {} (expected 84 Intel, 85 DEC or 86 MIPS)", phead[3]))
    })?;
    let p = processor;
    let h_points = p.u16(&header[2..]) as usize;
    let h_analog = p.u16(&header[4..]) as usize;
    let h_analog_per_frame = p.u16(&header[18..]) as usize;
    let h_first = p.u16(&header[6..]) as u32;
    let h_last = p.u16(&header[8..]) as u32;
    let h_scale = p.f32(&header[12..]);
    let h_data_start = p.u16(&header[16..]) as u64;
    let h_rate = p.f32(&header[20..]);

    let blocks = (phead[2] as u64).max(1);
    let mut region_end = param_start + blocks * BLOCK;
    if h_data_start > param_block {
        region_end = region_end.max((h_data_start - 1) * BLOCK);
    }
    let region_end = region_end.min(file_len);
    let mut region = vec![0u8; (region_end - param_start) as usize];
    file.seek(SeekFrom::Start(param_start)).map_err(io)?;
    file.read_exact(&mut region).map_err(io)?;
    let params = parse_params(path, &region, param_start, p, warnings)?;

    let int = |g: &str, n: &str| params.get(g, n).and_then(|q| q.ints(p).first().copied());
    let float = |g: &str, n: &str| params.get(g, n).and_then(|q| q.floats(p).first().copied());

    let points = match int("POINT", "USED") {
        Some(n) => {
            if n as usize != h_points {
                warnings.push(format!("header says {h_points} points, POINT:USED {n}; using POINT:USED"));
            }
            n as usize
        }
        None => {
            warnings.push("no POINT:USED parameter; using the header's point count".into());
            h_points
        }
    };
    let scale = match float("POINT", "SCALE") {
        Some(s) if s.is_finite() && s != 0.0 => {
            if s != h_scale {
                warnings.push(format!("header scale {h_scale} differs from POINT:SCALE {s}; using POINT:SCALE"));
            }
            s
        }
        _ if h_scale.is_finite() && h_scale != 0.0 => h_scale,
        _ => return Err(fmt(12, format!("point scale is {h_scale} and POINT:SCALE is missing or zero"))),
    };
    let rate = match float("POINT", "RATE") {
        Some(r) if r.is_finite() && r > 0.0 => r as f64,
        _ if h_rate.is_finite() && h_rate > 0.0 => {
            warnings.push("no usable POINT:RATE parameter; using the header's frame rate".into());
            h_rate as f64
        }
        _ => return Err(fmt(20, format!("frame rate {h_rate} is not positive and POINT:RATE is missing"))),
    };
    let data_start = if h_data_start > 0 {
        if let Some(d) = int("POINT", "DATA_START") {
            if d as u64 != h_data_start {
                warnings.push(format!("header data start block {h_data_start} differs from POINT:DATA_START {d}"));
            }
        }
        h_data_start
    } else {
        match int("POINT", "DATA_START") {
            Some(d) if d > 0 => d as u64,
            _ => return Err(fmt(16, "data section pointer is 0 and POINT:DATA_START is missing".into())),
        }
    };
    let data_offset = (data_start - 1) * BLOCK;
    if data_offset < param_start + 4 {
        return Err(fmt(16, format!("data section (block {data_start}) starts before the parameter section")));
    }

    let word = if scale < 0.0 { 4 } else { 2 };
    let available = file_len.saturating_sub(data_offset);

    // Frame counts, most trusted first: the long-count parameters (the only ones that can say more
    // than 65,535), the header's 16-bit range, then shorter parameter counts.
    let pair = |n: &str| {
        params.get("TRIAL", n).filter(|q| q.kind == 2 && q.count() >= 2).map(|q| {
            let w = q.ints(p);
            (w[0] as u64 + w[1] as u64 * 65536) as u32
        })
    };
    let count = |name: &str| {
        params.get("POINT", name).and_then(|q| match q.kind {
            4 => q.floats(p).first().filter(|f| f.is_finite() && **f >= 0.0).map(|&f| f as u64),
            2 => q.ints(p).first().map(|&i| i as u64),
            _ => None,
        })
    };
    let h_first = h_first.max(1);
    let header_frames = if h_last >= h_first { (h_last - h_first + 1) as u64 } else { 0 };
    let mut frame_counts: Vec<(u64, u32, &str)> = Vec::new();
    if let (Some(s), Some(e)) = (pair("ACTUAL_START_FIELD"), pair("ACTUAL_END_FIELD")) {
        if e >= s && s > 0 && (e - s + 1) as u64 > header_frames {
            frame_counts.push(((e - s + 1) as u64, s, "TRIAL:ACTUAL_START_FIELD/END_FIELD"));
        }
    }
    for (name, what) in [("LONG_FRAMES", "POINT:LONG_FRAMES"), ("FRAMES", "POINT:FRAMES")] {
        if let Some(n) = count(name).filter(|&n| n > header_frames) {
            frame_counts.push((n, h_first, what));
        }
    }
    frame_counts.push((header_frames, h_first, "the header"));
    for (name, what) in [("FRAMES", "POINT:FRAMES"), ("LONG_FRAMES", "POINT:LONG_FRAMES")] {
        if let Some(n) = count(name).filter(|&n| n < header_frames) {
            frame_counts.push((n, h_first, what));
        }
    }

    // Analog words stored after each frame's points. Files get the header's total wrong (and
    // sometimes its samples per frame too), so the parameters come first: ANALOG:USED channels
    // times whole analog samples per point frame (ANALOG:RATE / POINT:RATE, rounded down), as
    // ezc3d reads them; then the header's total; then ANALOG:USED times the header's samples.
    let mut analog_counts: Vec<(usize, &str)> = Vec::new();
    let used = int("ANALOG", "USED").filter(|&u| u > 0).map(|u| u as usize);
    if let (Some(used), Some(ar)) = (used, float("ANALOG", "RATE").filter(|r| r.is_finite() && *r > 0.0)) {
        let per = (ar as f64 / rate + 1e-6).floor() as usize;
        analog_counts.push((used.saturating_mul(per), "ANALOG:USED x ANALOG:RATE / POINT:RATE"));
    }
    analog_counts.push((h_analog, "the header"));
    if let Some(used) = used.filter(|_| h_analog_per_frame > 0) {
        analog_counts.push((used.saturating_mul(h_analog_per_frame), "ANALOG:USED x the header's samples per frame"));
    }
    let bytes_of = |analog: usize| points.saturating_mul(4).saturating_add(analog).saturating_mul(word);
    let needed = |frames: u64, analog: usize| frames.checked_mul(bytes_of(analog) as u64);
    // A file of no frames says nothing about its analog words: take the header's then (a count
    // from the parameters could be anything, up to one no frame could ever hold).
    let chosen = analog_counts.iter().find_map(|&(a, afrom)| {
        frame_counts.iter().find_map(|&(n, s, from)| match needed(n, a) {
            Some(b) if b <= available && (n > 0 || a == h_analog) => Some((a, afrom, n, s, from)),
            _ => None,
        })
    });
    let (analog_words, frames, first) = match chosen {
        Some((a, afrom, n, s, from)) => {
            if a != h_analog {
                warnings.push(format!("header says {h_analog} analog words per frame, {afrom} gives {a}; using {a}"));
            }
            if from != "the header" && !(n > header_frames && header_frames == u16::MAX as u64 + 1 - h_first as u64) {
                warnings.push(format!("{header_frames} frames in the header, {n} in {from}; reading {n}"));
            }
            (a, n, s)
        }
        None => {
            let a = analog_counts[0].0;
            let fb = bytes_of(a) as u64;
            if fb > 0 && available / fb > 0 {
                let n = available / fb;
                warnings.push(format!(
                    "the header claims {header_frames} frames but the file holds only {n} whole frames \
                     (truncated?); reading {n}"
                ));
                (a, n, h_first)
            } else {
                return Err(fmt(
                    data_offset,
                    format!(
                        "header claims {header_frames} frames of {fb} bytes from byte {data_offset}, \
                         but the {file_len}-byte file holds no whole frame"
                    ),
                ));
            }
        }
    };
    let frame_bytes = bytes_of(analog_words);
    let frames = usize::try_from(frames).map_err(|_| fmt(8, "frame count too large".into()))?;

    let units = match params.get("POINT", "UNITS").map(|q| q.strings()) {
        Some(u) if !u.is_empty() => match u[0].parse::<Units>() {
            Ok(u) => u,
            Err(e) => {
                warnings.push(format!("POINT:UNITS: {e}; assuming mm"));
                Units::Millimeters
            }
        },
        _ => {
            if points > 0 {
                warnings.push("no POINT:UNITS parameter; assuming mm".into());
            }
            Units::Millimeters
        }
    };

    let mut labels = Vec::with_capacity(points);
    for k in 1.. {
        let name = if k == 1 { "LABELS".to_string() } else { format!("LABELS{k}") };
        match params.get("POINT", &name) {
            Some(q) => labels.extend(q.strings()),
            None => break,
        }
        if labels.len() >= points {
            break;
        }
    }
    if labels.len() < points {
        if points > 0 {
            warnings.push(format!("{} labels for {points} points; the rest are named by number", labels.len()));
        }
        for i in labels.len()..points {
            labels.push(format!("POINT{}", i + 1));
        }
    }
    labels.truncate(points);

    let mut group_names: Vec<String> = params.groups.iter().map(|g| g.name.clone()).collect();
    group_names.sort();
    Ok(Layout {
        info: C3dInfo { processor, scale, analog_words_per_frame: analog_words, data_offset, groups: group_names },
        points,
        frames,
        first_frame: first,
        rate,
        units,
        labels,
        frame_bytes,
        params,
        header,
    })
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

/// Builds a parameter section: groups and parameters in the C3D entry format (Intel).
struct ParamWriter {
    bytes: Vec<u8>,
    last_offset_at: Option<usize>,
}

enum Value<'a> {
    I16(&'a [i16]),
    F32(&'a [f32]),
    Strings(&'a [String], usize),
}

impl ParamWriter {
    fn new() -> Self {
        ParamWriter { bytes: vec![0x01, KEY, 0, 84], last_offset_at: None }
    }

    fn entry_head(&mut self, name: &str, id: i8) -> usize {
        self.bytes.push(name.len() as u8);
        self.bytes.push(id as u8);
        self.bytes.extend_from_slice(name.as_bytes());
        let at = self.bytes.len();
        self.bytes.extend_from_slice(&[0, 0]);
        self.last_offset_at = Some(at);
        at
    }

    fn close_entry(&mut self, at: usize) {
        let next = (self.bytes.len() - at) as i16;
        self.bytes[at..at + 2].copy_from_slice(&next.to_le_bytes());
    }

    fn group(&mut self, id: i8, name: &str, desc: &[u8]) {
        let at = self.entry_head(name, -id);
        self.desc(desc);
        self.close_entry(at);
    }

    fn desc(&mut self, desc: &[u8]) {
        let desc = &desc[..desc.len().min(255)];
        self.bytes.push(desc.len() as u8);
        self.bytes.extend_from_slice(desc);
    }

    /// A parameter carried from another file (data already in Intel order).
    fn raw(&mut self, id: i8, q: &Param) {
        let at = self.entry_head(&q.stored, id);
        self.bytes.push(q.kind as u8);
        self.bytes.push(q.dims.len() as u8);
        self.bytes.extend(q.dims.iter().map(|&d| d as u8));
        self.bytes.extend_from_slice(&q.data);
        self.desc(&q.desc);
        self.close_entry(at);
    }

    fn param(&mut self, id: i8, name: &str, desc: &[u8], value: &Value) {
        let at = self.entry_head(name, id);
        match value {
            Value::I16(v) => {
                self.bytes.push(2);
                self.push_dims(v.len(), &[]);
                v.iter().for_each(|x| self.bytes.extend_from_slice(&x.to_le_bytes()));
            }
            Value::F32(v) => {
                self.bytes.push(4);
                self.push_dims(v.len(), &[]);
                v.iter().for_each(|x| self.bytes.extend_from_slice(&x.to_le_bytes()));
            }
            &Value::Strings(v, len) => {
                self.bytes.push(-1i8 as u8);
                if v.len() == 1 {
                    self.bytes.extend_from_slice(&[1, len as u8]);
                } else {
                    self.bytes.extend_from_slice(&[2, len as u8, v.len() as u8]);
                }
                for s in v {
                    let b = &s.as_bytes()[..s.len().min(len)];
                    self.bytes.extend_from_slice(b);
                    self.bytes.resize(self.bytes.len() + len - b.len(), b' ');
                }
            }
        }
        self.desc(desc);
        self.close_entry(at);
    }

    fn push_dims(&mut self, n: usize, _: &[usize]) {
        if n == 1 {
            self.bytes.push(0);
        } else {
            self.bytes.extend_from_slice(&[1, n as u8]);
        }
    }

    /// Ends the section: the last entry's offset is zero, and the length pads to whole blocks.
    fn finish(mut self) -> Vec<u8> {
        if let Some(at) = self.last_offset_at {
            self.bytes[at..at + 2].copy_from_slice(&[0, 0]);
        }
        let blocks = self.bytes.len().div_ceil(BLOCK as usize);
        self.bytes.resize(blocks * BLOCK as usize, 0);
        self.bytes[2] = blocks as u8;
        self.bytes
    }
}

/// Most labels per `POINT:LABELS` parameter: parameter dimensions are single bytes.
const LABELS_PER_PARAM: usize = 255;

/// Writes a take as an Intel float C3D file (gaps: residual -1), readable by other C3D readers.
pub fn write(out: &mut Outputs, path: &Path, take: &Take) -> Result<()> {
    write_with_extras(out, path, take, None)
}

/// A parameter the point writer sets: group, name, description, value.
type Own<'a> = (&'static str, String, &'static str, Value<'a>);

/// [`write()`], carrying `extras` from the file the take was read from: its analog samples, its
/// events and every parameter the point data does not decide. The take must still have the
/// frames and rate they belong to.
pub fn write_with_extras(out: &mut Outputs, path: &Path, take: &Take, extras: Option<&C3dExtras>) -> Result<()> {
    take.check()?;
    let points = take.markers();
    if points > u16::MAX as usize {
        return Err(Error::Invalid(format!("C3D holds at most 65535 points, the take has {points}")));
    }
    let label_len = take.labels.iter().map(|l| l.len()).max().unwrap_or(0).clamp(1, 255);
    if let Some(l) = take.labels.iter().find(|l| !l.is_ascii()) {
        return Err(Error::Invalid(format!("C3D labels are ASCII; '{}' is not", crate::error::quote(l))));
    }
    if let Some(e) = extras {
        if e.frames != take.frames || (e.rate - take.rate).abs() > 1e-6 * e.rate {
            return Err(Error::Invalid(format!(
                "{}: the input's analog samples and events belong to {} frames at {} Hz, the take has {} at {} Hz",
                path.display(),
                e.frames,
                e.rate,
                take.frames,
                take.rate
            )));
        }
    }
    let first = take.first_frame.max(1);
    let last = first as u64 + take.frames as u64 - 1;
    let last32 = u32::try_from(last).map_err(|_| Error::Invalid("too many frames for C3D".into()))?;
    let rate = take.rate as f32;
    let carried_analog = extras.filter(|e| e.find("ANALOG", "USED").is_some());
    let analog_words = carried_analog.map_or(0, |e| e.analog_words);
    // Point descriptions follow the labels: they stay only while the labels do.
    let same_points = extras.is_some_and(|e| e.labels == take.labels);
    let units = [take.units.as_str().to_string()];
    let split = |v: u32| [(v & 0xffff) as u16 as i16, (v >> 16) as u16 as i16];
    let (start_field, end_field) = (split(first), split(last32));
    let empty = [String::new()];

    // Data-start depends on the parameter section's size, which holds the data start: write with a
    // placeholder, measure, then write again with the real value.
    let build = |data_start: u16| {
        let used = [points as u16 as i16];
        let frames16 = [take.frames.min(u16::MAX as usize) as u16 as i16];
        let long = [take.frames as f32];
        let start = [data_start as i16];
        let mut own: Vec<Own> = vec![
            ("POINT", "USED".into(), "Number of points", Value::I16(&used)),
            ("POINT", "SCALE".into(), "Negative: float data", Value::F32(&[-1.0])),
            ("POINT", "RATE".into(), "Frames per second", Value::F32(std::slice::from_ref(&rate))),
            ("POINT", "DATA_START".into(), "First data block", Value::I16(&start)),
            // Past 65,535 frames: FRAMES saturates (ezc3d refuses a float FRAMES), LONG_FRAMES and
            // the TRIAL fields carry the count, which py-c3d, ezc3d and our reader all use.
            ("POINT", "FRAMES".into(), "Number of frames", Value::I16(&frames16)),
        ];
        if take.frames > u16::MAX as usize {
            own.push(("POINT", "LONG_FRAMES".into(), "Number of frames", Value::F32(&long)));
        }
        own.push(("POINT", "UNITS".into(), "Length units", Value::Strings(&units, 2.max(units[0].len()))));
        for (k, chunk) in take.labels.chunks(LABELS_PER_PARAM).enumerate() {
            let name = if k == 0 { "LABELS".to_string() } else { format!("LABELS{}", k + 1) };
            own.push(("POINT", name, "Point labels", Value::Strings(chunk, label_len)));
        }
        if take.labels.is_empty() {
            own.push(("POINT", "LABELS".into(), "Point labels", Value::Strings(&empty, 1)));
        }
        if carried_analog.is_none() {
            own.push(("ANALOG", "USED".into(), "Number of analog channels", Value::I16(&[0])));
            // No analog samples per frame: readers check RATE / POINT:RATE against the header's 0.
            own.push(("ANALOG", "RATE".into(), "Analog samples per second", Value::F32(&[0.0])));
        }
        own.push(("TRIAL", "ACTUAL_START_FIELD".into(), "First frame", Value::I16(&start_field)));
        own.push(("TRIAL", "ACTUAL_END_FIELD".into(), "Last frame", Value::I16(&end_field)));

        let mut groups: Vec<Group> = extras.map(|e| e.groups.clone()).unwrap_or_default();
        for (name, desc) in
            [("POINT", "3-D point parameters"), ("ANALOG", "Analog data parameters"), ("TRIAL", "Trial parameters")]
        {
            if !groups.iter().any(|g| g.name == name) {
                let id = (1..=i8::MAX).find(|id| !groups.iter().any(|g| g.id == *id)).unwrap_or(i8::MAX);
                groups.push(Group { id, name: name.into(), stored: name.into(), desc: desc.as_bytes().to_vec() });
            }
        }
        let mut w = ParamWriter::new();
        for g in &groups {
            w.group(g.id, &g.stored, &g.desc);
            for (_, name, desc, value) in own.iter().filter(|o| o.0 == g.name) {
                w.param(g.id, name, desc.as_bytes(), value);
            }
            for q in extras.iter().flat_map(|e| &e.params).filter(|q| q.group == g.id) {
                let descriptions = g.name == "POINT" && q.name.starts_with("DESCRIPTIONS");
                if !extras::owned(&g.name, &q.name) && (same_points || !descriptions) {
                    w.raw(g.id, q);
                }
            }
        }
        w.finish()
    };
    let probe = build(0);
    let data_start = 2 + probe.len() as u64 / BLOCK;
    let data_start16 = u16::try_from(data_start).map_err(|_| Error::Invalid("too many labels for C3D".into()))?;
    let params = build(data_start16);
    if params.len() / BLOCK as usize > 255 {
        return Err(Error::Invalid("C3D parameter section over 255 blocks".into()));
    }

    let mut header = [0u8; BLOCK as usize];
    header[0] = 2;
    header[1] = KEY;
    header[2..4].copy_from_slice(&(points as u16).to_le_bytes());
    header[4..6].copy_from_slice(&(analog_words.min(u16::MAX as usize) as u16).to_le_bytes());
    header[6..8].copy_from_slice(&(first.min(u16::MAX as u32) as u16).to_le_bytes());
    header[8..10].copy_from_slice(&(last.min(u16::MAX as u64) as u16).to_le_bytes());
    header[12..16].copy_from_slice(&(-1.0f32).to_le_bytes());
    header[16..18].copy_from_slice(&data_start16.to_le_bytes());
    header[18..20].copy_from_slice(&carried_analog.map_or(0, |e| e.analog_per_frame).to_le_bytes());
    header[20..24].copy_from_slice(&rate.to_le_bytes());
    match extras {
        Some(e) => header[298..512].copy_from_slice(&e.events),
        // Word 150: this file supports 4-character event labels (none are written).
        None => header[298..300].copy_from_slice(&12345u16.to_le_bytes()),
    }
    let analog = carried_analog.map_or(&[][..], |e| &e.analog[..]);
    out.write_with(path, |out| write_data(out, path, take, &header, &params, (analog_words, analog)))
}

fn write_data(
    out: &mut impl Write,
    path: &Path,
    take: &Take,
    header: &[u8],
    params: &[u8],
    (aw, analog): (usize, &[f32]),
) -> Result<()> {
    let io = |e| Error::io(path, e);
    let points = take.markers();
    let frame_bytes = points
        .checked_mul(16)
        .and_then(|p| aw.checked_mul(4)?.checked_add(p))
        .filter(|b| b.checked_mul(take.frames).is_some())
        .ok_or_else(|| Error::Invalid(format!("a C3D frame of {points} points and {aw} analog words is too large")))?;
    out.write_all(header).map_err(io)?;
    out.write_all(params).map_err(io)?;
    // Frames are encoded in parallel chunks and written in order.
    const FRAMES_PER_CHUNK: usize = 16384;
    let mut chunk = Vec::new();
    for start in (0..take.frames).step_by(FRAMES_PER_CHUNK) {
        let end = (start + FRAMES_PER_CHUNK).min(take.frames);
        chunk.resize((end - start) * frame_bytes, 0);
        chunk.par_chunks_mut(frame_bytes.max(1)).enumerate().for_each(|(i, out)| {
            let f = start + i;
            let (pts, rest) = out.split_at_mut(points * 16);
            for (m, s) in pts.chunks_exact_mut(16).enumerate() {
                let (xyz, r) = if take.is_valid(f, m) { (take.position(f, m), 0.0f32) } else { ([0.0; 3], -1.0) };
                for (k, v) in [xyz[0], xyz[1], xyz[2], r].iter().enumerate() {
                    s[k * 4..k * 4 + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            for (s, v) in rest.chunks_exact_mut(4).zip(&analog[f * aw..(f + 1) * aw]) {
                s.copy_from_slice(&v.to_le_bytes());
            }
        });
        out.write_all(&chunk).map_err(io)?;
    }
    // No padding after the last frame: ezc3d counts frames past 65,535 from the file size.
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dec_floats_convert() {
        // 1.0 in VAX F-float is 0x4080 0x0000 (word order swapped against IEEE's 0x3f800000 * 4).
        assert_eq!(dec_f32([0x80, 0x40, 0, 0]), 1.0);
        assert_eq!(dec_f32([0x80, 0xc0, 0, 0]), -1.0);
        assert_eq!(dec_f32([0; 4]), 0.0);
    }
}
