//! The parameter section: groups and parameters as stored, looked up by name.

use std::path::Path;

use super::header::Processor;
use crate::error::{Error, Location, Result};

/// One parameter of the parameter section: its raw data stays in the file's byte order.
#[derive(Debug, Clone)]
pub(super) struct Param {
    pub(super) group: i8,
    /// Upper case, for lookups.
    pub(super) name: String,
    /// As stored, for rewriting (readers such as ezc3d keep the case).
    pub(super) stored: String,
    /// -1 char, 1 byte, 2 int16, 4 float.
    pub(super) kind: i8,
    pub(super) dims: Vec<usize>,
    pub(super) data: Vec<u8>,
    /// The description, as stored.
    pub(super) desc: Vec<u8>,
}

impl Param {
    pub(super) fn count(&self) -> usize {
        self.dims.iter().product()
    }

    pub(super) fn ints(&self, p: Processor) -> Vec<i64> {
        match self.kind {
            1 => self.data.iter().map(|&b| b as i64).collect(),
            2 => self.data.chunks_exact(2).map(|c| p.u16(c) as i64).collect(),
            4 => self.data.chunks_exact(4).map(|c| p.f32(c) as i64).collect(),
            _ => Vec::new(),
        }
    }

    pub(super) fn floats(&self, p: Processor) -> Vec<f32> {
        match self.kind {
            1 => self.data.iter().map(|&b| b as f32).collect(),
            2 => self.data.chunks_exact(2).map(|c| p.i16(c) as f32).collect(),
            4 => self.data.chunks_exact(4).map(|c| p.f32(c)).collect(),
            _ => Vec::new(),
        }
    }

    /// The data in Intel byte order and IEEE floats.
    pub(super) fn intel(&self, p: Processor) -> Vec<u8> {
        match self.kind {
            2 => self.data.chunks_exact(2).flat_map(|c| p.u16(c).to_le_bytes()).collect(),
            4 => self.data.chunks_exact(4).flat_map(|c| p.f32(c).to_le_bytes()).collect(),
            _ => self.data.clone(),
        }
    }

    pub(super) fn strings(&self) -> Vec<String> {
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
pub(super) struct Group {
    pub(super) id: i8,
    /// Upper case, for lookups.
    pub(super) name: String,
    /// As stored, for rewriting.
    pub(super) stored: String,
    pub(super) desc: Vec<u8>,
}

/// The parsed parameter section.
pub(super) struct Params {
    /// In file order; a group id defined twice keeps its last definition.
    pub(super) groups: Vec<Group>,
    pub(super) params: Vec<Param>,
}

impl Params {
    pub(super) fn get(&self, group: &str, name: &str) -> Option<&Param> {
        self.params.iter().find(|p| {
            p.name.eq_ignore_ascii_case(name)
                && self.groups.iter().any(|g| g.id == p.group && g.name.eq_ignore_ascii_case(group))
        })
    }
}

pub(super) fn parse_params(
    path: &Path,
    region: &[u8],
    base: u64,
    p: Processor,
    warnings: &mut Vec<String>,
) -> Result<Params> {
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
