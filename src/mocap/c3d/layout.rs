//! What a file's header and parameters say about its point data: the counts, rate, units and
//! labels, and where the frames are, with the inconsistencies of real files worked around.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use super::header::{Processor, BLOCK, KEY};
use super::params::{parse_params, Params};
use super::C3dInfo;
use crate::error::{Error, Location, Result};
use crate::mocap::take::Units;

/// Header and parameters of a file, all that is needed to read its point data.
pub(super) struct Layout {
    pub(super) info: C3dInfo,
    pub(super) points: usize,
    pub(super) frames: usize,
    pub(super) first_frame: u32,
    pub(super) rate: f64,
    pub(super) units: Units,
    pub(super) labels: Vec<String>,
    pub(super) frame_bytes: usize,
    pub(super) params: Params,
    pub(super) header: [u8; BLOCK as usize],
}

/// The header's own words, read in the file's byte order.
struct HeaderWords {
    points: usize,
    analog: usize,
    analog_per_frame: usize,
    first: u32,
    last: u32,
    scale: f32,
    data_start: u64,
    rate: f32,
}

impl HeaderWords {
    fn parse(header: &[u8], p: Processor) -> HeaderWords {
        HeaderWords {
            points: p.u16(&header[2..]) as usize,
            analog: p.u16(&header[4..]) as usize,
            analog_per_frame: p.u16(&header[18..]) as usize,
            first: p.u16(&header[6..]) as u32,
            last: p.u16(&header[8..]) as u32,
            scale: p.f32(&header[12..]),
            data_start: p.u16(&header[16..]) as u64,
            rate: p.f32(&header[20..]),
        }
    }
}

/// The header block and the parsed parameter section, with where the parameters start.
struct Sections {
    header: [u8; BLOCK as usize],
    processor: Processor,
    words: HeaderWords,
    param_start: u64,
    params: Params,
}

/// What the point data's size depends on: the points, how they are stored and where.
struct PointData {
    points: usize,
    scale: f32,
    rate: f64,
    data_offset: u64,
}

/// A frame count a file gives, the first frame it implies and where it was found.
type FrameCount = (u64, u32, &'static str);

pub(super) fn read_layout(path: &Path, file: &mut File, file_len: u64, warnings: &mut Vec<String>) -> Result<Layout> {
    let fmt = |at: u64, msg: String| Error::format(path, Location::Byte(at), msg);
    let sections = read_sections(path, file, file_len, warnings)?;
    let (p, h, params) = (sections.processor, &sections.words, &sections.params);
    let data = point_data(path, &sections, warnings)?;
    let word = if data.scale < 0.0 { 4 } else { 2 };
    let available = file_len.saturating_sub(data.data_offset);
    let frame_counts = frame_counts(params, p, h);
    let analog_counts = analog_counts(params, p, h, data.rate);
    let header_frames = frame_counts.iter().find(|c| c.2 == "the header").map_or(0, |c| c.0);
    let bytes_of = |analog: usize| data.points.saturating_mul(4).saturating_add(analog).saturating_mul(word);
    let needed = |frames: u64, analog: usize| frames.checked_mul(bytes_of(analog) as u64);
    // A file of no frames says nothing about its analog words: take the header's then (a count
    // from the parameters could be anything, up to one no frame could ever hold).
    let chosen = analog_counts.iter().find_map(|&(a, afrom)| {
        frame_counts.iter().find_map(|&(n, s, from)| match needed(n, a) {
            Some(b) if b <= available && (n > 0 || a == h.analog) => Some((a, afrom, n, s, from)),
            _ => None,
        })
    });
    let (analog_words, frames, first) = match chosen {
        Some((a, afrom, n, s, from)) => {
            if a != h.analog {
                warnings.push(format!("header says {} analog words per frame, {afrom} gives {a}; using {a}", h.analog));
            }
            let first = h.first.max(1);
            if from != "the header" && !(n > header_frames && header_frames == u16::MAX as u64 + 1 - first as u64) {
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
                (a, n, h.first.max(1))
            } else {
                return Err(fmt(
                    data.data_offset,
                    format!(
                        "header claims {header_frames} frames of {fb} bytes from byte {}, \
                         but the {file_len}-byte file holds no whole frame",
                        data.data_offset
                    ),
                ));
            }
        }
    };
    let frame_bytes = bytes_of(analog_words);
    let frames = usize::try_from(frames).map_err(|_| fmt(8, "frame count too large".into()))?;
    let units = units(params, data.points, warnings);
    let labels = labels(params, data.points, warnings);
    let mut group_names: Vec<String> = params.groups.iter().map(|g| g.name.clone()).collect();
    group_names.sort();
    let info = C3dInfo {
        processor: p,
        scale: data.scale,
        analog_words_per_frame: analog_words,
        data_offset: data.data_offset,
        groups: group_names,
    };
    Ok(Layout {
        info,
        points: data.points,
        frames,
        first_frame: first,
        rate: data.rate,
        units,
        labels,
        frame_bytes,
        params: sections.params,
        header: sections.header,
    })
}

/// Reads the header block and the parameter section it points to.
fn read_sections(path: &Path, file: &mut File, file_len: u64, warnings: &mut Vec<String>) -> Result<Sections> {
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
    let words = HeaderWords::parse(&header, processor);
    let blocks = (phead[2] as u64).max(1);
    let mut region_end = param_start + blocks * BLOCK;
    if words.data_start > param_block {
        region_end = region_end.max((words.data_start - 1) * BLOCK);
    }
    let region_end = region_end.min(file_len);
    let mut region = vec![0u8; (region_end - param_start) as usize];
    file.seek(SeekFrom::Start(param_start)).map_err(io)?;
    file.read_exact(&mut region).map_err(io)?;
    let params = parse_params(path, &region, param_start, processor, warnings)?;
    Ok(Sections { header, processor, words, param_start, params })
}

/// The point count, scale, rate and data offset, the parameters trusted over the header.
fn point_data(path: &Path, s: &Sections, warnings: &mut Vec<String>) -> Result<PointData> {
    let fmt = |at: u64, msg: String| Error::format(path, Location::Byte(at), msg);
    let (p, h, params) = (s.processor, &s.words, &s.params);
    let int = |g: &str, n: &str| params.get(g, n).and_then(|q| q.ints(p).first().copied());
    let float = |g: &str, n: &str| params.get(g, n).and_then(|q| q.floats(p).first().copied());
    let points = match int("POINT", "USED") {
        Some(n) => {
            if n as usize != h.points {
                warnings.push(format!("header says {} points, POINT:USED {n}; using POINT:USED", h.points));
            }
            n as usize
        }
        None => {
            warnings.push("no POINT:USED parameter; using the header's point count".into());
            h.points
        }
    };
    let scale = match float("POINT", "SCALE") {
        Some(s) if s.is_finite() && s != 0.0 => {
            if s != h.scale {
                warnings.push(format!("header scale {} differs from POINT:SCALE {s}; using POINT:SCALE", h.scale));
            }
            s
        }
        _ if h.scale.is_finite() && h.scale != 0.0 => h.scale,
        _ => return Err(fmt(12, format!("point scale is {} and POINT:SCALE is missing or zero", h.scale))),
    };
    let rate = match float("POINT", "RATE") {
        Some(r) if r.is_finite() && r > 0.0 => r as f64,
        _ if h.rate.is_finite() && h.rate > 0.0 => {
            warnings.push("no usable POINT:RATE parameter; using the header's frame rate".into());
            h.rate as f64
        }
        _ => return Err(fmt(20, format!("frame rate {} is not positive and POINT:RATE is missing", h.rate))),
    };
    let data_start = if h.data_start > 0 {
        if let Some(d) = int("POINT", "DATA_START") {
            if d as u64 != h.data_start {
                warnings.push(format!("header data start block {} differs from POINT:DATA_START {d}", h.data_start));
            }
        }
        h.data_start
    } else {
        match int("POINT", "DATA_START") {
            Some(d) if d > 0 => d as u64,
            _ => return Err(fmt(16, "data section pointer is 0 and POINT:DATA_START is missing".into())),
        }
    };
    let data_offset = (data_start - 1) * BLOCK;
    if data_offset < s.param_start + 4 {
        return Err(fmt(16, format!("data section (block {data_start}) starts before the parameter section")));
    }
    Ok(PointData { points, scale, rate, data_offset })
}

/// Frame counts, most trusted first: the long-count parameters (the only ones that can say more
/// than 65,535), the header's 16-bit range, then shorter parameter counts.
fn frame_counts(params: &Params, p: Processor, h: &HeaderWords) -> Vec<FrameCount> {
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
    let first = h.first.max(1);
    let header_frames = if h.last >= first { (h.last - first + 1) as u64 } else { 0 };
    let mut counts: Vec<FrameCount> = Vec::new();
    if let (Some(s), Some(e)) = (pair("ACTUAL_START_FIELD"), pair("ACTUAL_END_FIELD")) {
        if e >= s && s > 0 && (e - s + 1) as u64 > header_frames {
            counts.push(((e - s + 1) as u64, s, "TRIAL:ACTUAL_START_FIELD/END_FIELD"));
        }
    }
    for (name, what) in [("LONG_FRAMES", "POINT:LONG_FRAMES"), ("FRAMES", "POINT:FRAMES")] {
        if let Some(n) = count(name).filter(|&n| n > header_frames) {
            counts.push((n, first, what));
        }
    }
    counts.push((header_frames, first, "the header"));
    for (name, what) in [("FRAMES", "POINT:FRAMES"), ("LONG_FRAMES", "POINT:LONG_FRAMES")] {
        if let Some(n) = count(name).filter(|&n| n < header_frames) {
            counts.push((n, first, what));
        }
    }
    counts
}

/// Analog words stored after each frame's points, most trusted first. Files get the header's
/// total wrong (and sometimes its samples per frame too), so the parameters come first:
/// ANALOG:USED channels times whole analog samples per point frame (ANALOG:RATE / POINT:RATE,
/// rounded down), as ezc3d reads them; then the header's total; then ANALOG:USED times the
/// header's samples.
fn analog_counts(params: &Params, p: Processor, h: &HeaderWords, rate: f64) -> Vec<(usize, &'static str)> {
    let int = |g: &str, n: &str| params.get(g, n).and_then(|q| q.ints(p).first().copied());
    let float = |g: &str, n: &str| params.get(g, n).and_then(|q| q.floats(p).first().copied());
    let mut counts: Vec<(usize, &'static str)> = Vec::new();
    let used = int("ANALOG", "USED").filter(|&u| u > 0).map(|u| u as usize);
    if let (Some(used), Some(ar)) = (used, float("ANALOG", "RATE").filter(|r| r.is_finite() && *r > 0.0)) {
        let per = (ar as f64 / rate + 1e-6).floor() as usize;
        counts.push((used.saturating_mul(per), "ANALOG:USED x ANALOG:RATE / POINT:RATE"));
    }
    counts.push((h.analog, "the header"));
    if let Some(used) = used.filter(|_| h.analog_per_frame > 0) {
        counts.push((used.saturating_mul(h.analog_per_frame), "ANALOG:USED x the header's samples per frame"));
    }
    counts
}

/// `POINT:UNITS`, millimetres when it is missing or unknown.
fn units(params: &Params, points: usize, warnings: &mut Vec<String>) -> Units {
    match params.get("POINT", "UNITS").map(|q| q.strings()) {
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
    }
}

/// One label a point from `POINT:LABELS`, `LABELS2`, ...; points without one are named by number.
fn labels(params: &Params, points: usize, warnings: &mut Vec<String>) -> Vec<String> {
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
    labels
}
