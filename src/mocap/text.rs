//! Helpers shared by the text formats (TRC, CSV): reading the file, splitting rows, parsing cells.

use std::path::Path;

use crate::error::{Error, Location, Result};

/// Reads a text file; bytes that are not UTF-8 become U+FFFD (labels survive, numbers then fail
/// with a line number).
pub(crate) fn read_text(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if bytes.is_empty() {
        return Err(Error::format(path, Location::File, "file is empty"));
    }
    if bytes.contains(&0) {
        return Err(Error::format(path, Location::File, "file contains NUL bytes: not a text file"));
    }
    Ok(match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => String::from_utf8_lossy(e.as_bytes()).into_owned(),
    })
}

/// Field separator of a delimited text file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Sep {
    Tab,
    Comma,
    Whitespace,
}

impl Sep {
    /// The separator a header line uses: tabs, else commas, else runs of spaces.
    pub(crate) fn detect(line: &str) -> Sep {
        if line.contains('\t') {
            Sep::Tab
        } else if line.contains(',') {
            Sep::Comma
        } else {
            Sep::Whitespace
        }
    }

    pub(crate) fn split(self, line: &str) -> Vec<&str> {
        let line = line.trim_end_matches(['\r', '\n']);
        match self {
            Sep::Tab => line.split('\t').map(str::trim).collect(),
            Sep::Comma => line.split(',').map(str::trim).collect(),
            Sep::Whitespace => line.split_whitespace().collect(),
        }
    }
}

/// Splits one CSV record per RFC 4180: a field in double quotes may hold commas, line breaks and
/// quotes (doubled), and keeps its spaces; an unquoted field is trimmed.
pub(crate) fn split_quoted(record: &str) -> std::result::Result<Vec<String>, &'static str> {
    let mut fields = Vec::new();
    let mut rest = record.trim_end_matches(['\r', '\n']);
    loop {
        let Some(quoted) = rest.trim_start_matches([' ', '\t']).strip_prefix('"') else {
            let (field, next) = rest.split_once(',').map_or((rest, None), |(f, n)| (f, Some(n)));
            fields.push(field.trim().to_string());
            match next {
                Some(n) => rest = n,
                None => return Ok(fields),
            }
            continue;
        };
        let mut field = String::new();
        let mut chars = quoted.char_indices().peekable();
        let mut end = None;
        while let Some((i, c)) = chars.next() {
            match c {
                '"' if chars.peek().is_some_and(|&(_, n)| n == '"') => {
                    field.push('"');
                    chars.next();
                }
                '"' => {
                    end = Some(i + 1);
                    break;
                }
                _ => field.push(c),
            }
        }
        let after = quoted[end.ok_or("a quoted field is not closed")?..].trim_start_matches([' ', '\t']);
        fields.push(field);
        match after.strip_prefix(',') {
            Some(n) => rest = n,
            None if after.is_empty() => return Ok(fields),
            None => return Err("text between a quoted field's closing quote and the next comma"),
        }
    }
}

/// A CSV field as RFC 4180 writes it: in double quotes (quotes doubled) when it holds a comma, a
/// quote or a line break, or starts or ends with a space that reading would trim.
pub(crate) fn quote_field(field: &str) -> std::borrow::Cow<'_, str> {
    if field.contains([',', '"', '\n', '\r']) || field.trim() != field {
        format!("\"{}\"", field.replace('"', "\"\"")).into()
    } else {
        field.into()
    }
}

/// A coordinate cell: empty or NaN is a gap (`None`), anything else must be a number.
pub(crate) fn cell(path: &Path, line: usize, column: usize, s: &str) -> Result<Option<f32>> {
    if s.is_empty() {
        return Ok(None);
    }
    match s.parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(Some(v)),
        Ok(_) => Ok(None),
        Err(_) => Err(Error::format(
            path,
            Location::Line(line),
            format!("column {column}: expected a number or an empty cell, found '{}'", crate::error::quote(s)),
        )),
    }
}

/// A required number in a header or index column.
pub(crate) fn number(path: &Path, line: usize, what: &str, s: &str) -> Result<f64> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(Error::format(
            path,
            Location::Line(line),
            format!("expected {what}, found '{}'", crate::error::quote(s)),
        )),
    }
}

/// Stores one marker sample of a row (x, y, z cells) into a take's arrays; a sample with any
/// coordinate missing is a gap.
pub(crate) fn store(xyz: [Option<f32>; 3], out: &mut [f32], valid: &mut bool) {
    if let [Some(x), Some(y), Some(z)] = xyz {
        out.copy_from_slice(&[x, y, z]);
        *valid = true;
    } else {
        out.fill(0.0);
        *valid = false;
    }
}

/// Appends a coordinate cell: the shortest text that reads back to the same f32, or nothing for
/// a gap.
pub(crate) fn push_cell(out: &mut String, v: Option<f32>) {
    use std::fmt::Write;
    if let Some(v) = v {
        let _ = write!(out, "{v}");
    }
}

/// The frame rows of a text take: `frame, (time or sub frame), x, y, z, ...` per line.
pub(crate) struct Rows {
    pub positions: Vec<f32>,
    pub valid: Vec<bool>,
    pub frames: usize,
    /// The frame number of the first row (1 when there is none or it is out of range).
    pub first_frame: u32,
}

/// Reads the rows of `m` markers from line index `start` on; blank rows (also rows of empty
/// cells) are skipped, a cell that is not a number is an error naming its line and column.
pub(crate) fn read_rows(path: &Path, lines: &[&str], start: usize, sep: Sep, m: usize) -> Result<Rows> {
    let mut positions = Vec::new();
    let mut valid = Vec::new();
    let mut first = None;
    let mut frames = 0usize;
    for (i, line) in lines.iter().enumerate().skip(start) {
        let ln = i + 1;
        let cells = sep.split(line);
        if cells.iter().all(|c| c.is_empty()) {
            continue;
        }
        let frame_no = number(path, ln, "a frame number", cells[0])?;
        first.get_or_insert(frame_no);
        if cells.len() > 2 + 3 * m && cells[2 + 3 * m..].iter().any(|c| !c.is_empty()) {
            return Err(Error::format(
                path,
                Location::Line(ln),
                format!("{} cells, more than the {} that {m} markers need", cells.len(), 2 + 3 * m),
            ));
        }
        positions.resize((frames + 1) * m * 3, 0.0);
        valid.resize((frames + 1) * m, false);
        for k in 0..m {
            let mut xyz = [None; 3];
            for (a, v) in xyz.iter_mut().enumerate() {
                let col = 2 + 3 * k + a;
                *v = cell(path, ln, col + 1, cells.get(col).copied().unwrap_or(""))?;
            }
            let s = (frames * m + k) * 3;
            store(xyz, &mut positions[s..s + 3], &mut valid[frames * m + k]);
        }
        frames += 1;
    }
    let first = first.unwrap_or(1.0);
    let first_frame = if (0.0..=u32::MAX as f64).contains(&first) { first as u32 } else { 1 };
    Ok(Rows { positions, valid, frames, first_frame })
}
