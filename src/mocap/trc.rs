//! TRC (Motion Analysis "track row column") reader and writer.
//!
//! Five header lines: `PathFileType`, the names and values of `DataRate CameraRate NumFrames
//! NumMarkers Units OrigDataRate OrigDataStartFrame OrigNumFrames`, the marker labels (one per
//! X/Y/Z triple after `Frame#` and `Time`), and the `X1 Y1 Z1 ...` row; then one row per frame.
//! Tab- or comma-separated; empty cells are gaps. The reader trusts the rows over `NumFrames`.

use std::fmt::Write as _;
use std::path::Path;

use super::take::{Take, Units};
use super::text::{self, Sep};
use crate::error::{Error, Location, Result};
use crate::output::Outputs;

/// Reads a TRC file; returns the take and warnings about inconsistent headers.
pub fn read(path: &Path) -> Result<(Take, Vec<String>)> {
    let src = text::read_text(path)?;
    let lines: Vec<&str> = src.lines().collect();
    let at = |line: usize, msg: String| Error::format(path, Location::Line(line), msg);
    if lines.len() < 5 {
        return Err(at(lines.len().max(1), format!("a TRC file has 5 header lines, this one has {}", lines.len())));
    }
    if !lines[0].trim_start().starts_with("PathFileType") {
        return Err(at(1, format!("expected 'PathFileType', found '{}'", crate::error::quote(lines[0]))));
    }
    let sep = Sep::detect(lines[1]);
    let names = sep.split(lines[1]);
    let values = sep.split(lines[2]);
    let field =
        |name: &str| names.iter().position(|n| n.eq_ignore_ascii_case(name)).and_then(|i| values.get(i).copied());
    let mut warnings = Vec::new();
    let rate = match field("DataRate") {
        Some(v) => text::number(path, 3, "the DataRate value", v)?,
        None => return Err(at(2, "no DataRate column in the TRC header".into())),
    };
    if rate <= 0.0 {
        return Err(at(3, format!("DataRate is {rate}, expected a positive number")));
    }
    let units = match field("Units") {
        Some(u) => u.parse::<Units>().map_err(|e| at(3, e))?,
        None => {
            warnings.push("no Units in the TRC header; assuming mm".into());
            Units::Millimeters
        }
    };
    let declared_markers = field("NumMarkers").map(|v| text::number(path, 3, "the NumMarkers value", v)).transpose()?;
    let declared_frames = field("NumFrames").map(|v| text::number(path, 3, "the NumFrames value", v)).transpose()?;

    let label_cells = sep.split(lines[3]);
    if label_cells.len() < 2 || !label_cells[0].to_ascii_lowercase().starts_with("frame") {
        return Err(at(
            4,
            format!("expected 'Frame#' and 'Time' before the labels, found '{}'", crate::error::quote(lines[3])),
        ));
    }
    let mut labels: Vec<String> = Vec::new();
    for (i, c) in label_cells.iter().enumerate().skip(2) {
        if !c.is_empty() {
            if (i - 2) % 3 != 0 {
                return Err(at(
                    4,
                    format!(
                        "label '{}' in column {} is not at the start of an X/Y/Z triple",
                        crate::error::quote(c),
                        i + 1
                    ),
                ));
            }
            let k = (i - 2) / 3;
            while labels.len() < k {
                labels.push(format!("M{}", labels.len() + 1));
            }
            labels.push(c.to_string());
        }
    }
    if let Some(n) = declared_markers {
        if n as usize != labels.len() {
            warnings.push(format!("NumMarkers says {n}, the label row has {}", labels.len()));
        }
    }
    let m = labels.len();

    let rows = text::read_rows(path, &lines, 5, sep, m)?;
    let frames = rows.frames;
    if let Some(n) = declared_frames {
        if n as usize != frames {
            warnings.push(format!("NumFrames says {n}, the file has {frames} frame rows"));
        }
    }
    let take = Take {
        labels,
        rate,
        units,
        first_frame: rows.first_frame,
        frames,
        positions: rows.positions,
        valid: rows.valid,
    };
    Ok((take, warnings))
}

/// Writes a take as a tab-separated TRC file.
pub fn write(out: &mut Outputs, path: &Path, take: &Take) -> Result<()> {
    take.check()?;
    if let Some(l) = take.labels.iter().find(|l| l.contains(['\t', '\n', '\r'])) {
        return Err(Error::Invalid(format!("TRC labels cannot hold tabs or line breaks: {l:?}")));
    }
    let m = take.markers();
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut s = String::with_capacity(64 + take.frames * m * 30);
    let _ = writeln!(s, "PathFileType\t4\t(X/Y/Z)\t{name}");
    let _ = writeln!(
        s,
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames"
    );
    let r = take.rate;
    let _ = writeln!(s, "{r}\t{r}\t{}\t{m}\t{}\t{r}\t{}\t{}", take.frames, take.units, take.first_frame, take.frames);
    s.push_str("Frame#\tTime");
    for l in &take.labels {
        let _ = write!(s, "\t{l}\t\t");
    }
    s.push_str("\n\t");
    for k in 1..=m {
        let _ = write!(s, "\tX{k}\tY{k}\tZ{k}");
    }
    s.push('\n');
    for f in 0..take.frames {
        let _ = write!(s, "{}\t{}", take.first_frame as u64 + f as u64, f as f64 / r);
        for k in 0..m {
            let p = take.position(f, k);
            let v = take.is_valid(f, k);
            for c in p {
                s.push('\t');
                text::push_cell(&mut s, v.then_some(c));
            }
        }
        s.push('\n');
    }
    out.write(path, s.as_bytes())
}
