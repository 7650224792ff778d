//! Writing a take as an Intel float C3D file, carrying a source file's extras.

use std::io::Write;
use std::path::Path;

use rayon::prelude::*;

use super::extras;
use super::header::{BLOCK, KEY};
use super::params::{Group, Param};
use super::C3dExtras;
use crate::error::{Error, Result};
use crate::mocap::take::Take;
use crate::output::Outputs;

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

    let analog_per_frame = carried_analog.map_or(0, |e| e.analog_per_frame);
    let counts = HeaderCounts { points, analog_words, first, last, data_start: data_start16, analog_per_frame, rate };
    let header = header(&counts, extras.map(|e| &e.events[..]));
    let analog = carried_analog.map_or(&[][..], |e| &e.analog[..]);
    out.write_with(path, |out| write_data(out, path, take, &header, &params, (analog_words, analog)))
}

/// What the header block says of the point data.
struct HeaderCounts {
    points: usize,
    analog_words: usize,
    first: u32,
    last: u64,
    data_start: u16,
    analog_per_frame: u16,
    rate: f32,
}

/// The header block (Intel, float data), with a source file's events (its words 150 on) when
/// there is one.
fn header(c: &HeaderCounts, events: Option<&[u8]>) -> [u8; BLOCK as usize] {
    let mut header = [0u8; BLOCK as usize];
    header[0] = 2;
    header[1] = KEY;
    header[2..4].copy_from_slice(&(c.points as u16).to_le_bytes());
    header[4..6].copy_from_slice(&(c.analog_words.min(u16::MAX as usize) as u16).to_le_bytes());
    header[6..8].copy_from_slice(&(c.first.min(u16::MAX as u32) as u16).to_le_bytes());
    header[8..10].copy_from_slice(&(c.last.min(u16::MAX as u64) as u16).to_le_bytes());
    header[12..16].copy_from_slice(&(-1.0f32).to_le_bytes());
    header[16..18].copy_from_slice(&c.data_start.to_le_bytes());
    header[18..20].copy_from_slice(&c.analog_per_frame.to_le_bytes());
    header[20..24].copy_from_slice(&c.rate.to_le_bytes());
    match events {
        Some(e) => header[298..512].copy_from_slice(e),
        // Word 150: this file supports 4-character event labels (none are written).
        None => header[298..300].copy_from_slice(&12345u16.to_le_bytes()),
    }
    header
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
