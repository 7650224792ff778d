//! CSV reader and writer.
//!
//! The plain layout, which the writer produces: a header `frame,time,LABEL_x,LABEL_y,LABEL_z,...`
//! (a field in double quotes per RFC 4180 when a label holds a comma, a quote, a line break or
//! an edge space) and one row per frame, coordinates in millimetres (CSV has no unit field, so the writer
//! converts and the reader assumes mm unless told otherwise), empty cells for gaps; the frame rate
//! comes from the time column. The reader also takes Vicon Nexus 'Trajectories' exports: a
//! `Trajectories` line, the rate, `subject:marker` labels, a `Frame,Sub Frame,X,Y,Z` row and a
//! units row, then the frames; and the same rows without that header, given the rate.

use std::fmt::Write as _;
use std::path::Path;

use super::take::{Take, Units};
use super::text::{self, Sep};
use crate::error::{Error, Location, Result};
use crate::output::Outputs;

/// Reads a CSV take. `rate` is needed only for header-less Vicon exports, which carry none.
pub fn read(path: &Path, rate: Option<f64>) -> Result<(Take, Vec<String>)> {
    let src = text::read_text(path)?;
    let lines: Vec<&str> = src.lines().collect();
    let first = lines
        .iter()
        .position(|l| !l.trim().is_empty())
        .ok_or_else(|| Error::format(path, Location::File, "file has no rows"))?;
    let head = lines[first].trim_start_matches('\u{feff}');
    let sep = if head.contains(',') { Sep::Comma } else { Sep::detect(head) };
    let cells = sep.split(head);
    if let Some(t) =
        lines.iter().position(|l| sep.split(l).first().is_some_and(|c| c.eq_ignore_ascii_case("Trajectories")))
    {
        return read_nexus(path, &lines, t, sep);
    }
    if cells.first().is_some_and(|c| c.eq_ignore_ascii_case("frame")) {
        return read_plain(path, &lines, first, sep);
    }
    if cells.first().is_some_and(|c| c.parse::<f64>().is_ok()) {
        let rate = rate.ok_or_else(|| {
            Error::format(
                path,
                Location::Line(first + 1),
                "CSV without a header carries no frame rate: give it (--rate)",
            )
        })?;
        let m = cells.len().saturating_sub(2) / 3;
        let labels = (1..=m).map(|k| format!("M{k}")).collect();
        let warnings = vec![format!("CSV has no header: {m} markers named M1..M{m}, rate {rate} Hz, mm")];
        return Ok((read_rows(path, &lines, first, sep, labels, rate, Units::Millimeters)?, warnings));
    }
    Err(Error::format(
        path,
        Location::Line(first + 1),
        format!(
            "expected a 'frame,time,...' header, a Vicon 'Trajectories' export or numeric rows, found '{}'",
            crate::error::quote(head)
        ),
    ))
}

/// The header record from line `header` on, with the lines it takes: a quoted comma-separated
/// field may hold line breaks (RFC 4180), so the record runs until its quotes balance.
fn header_record(path: &Path, lines: &[&str], header: usize, sep: Sep) -> Result<(Vec<String>, usize)> {
    if sep != Sep::Comma || !lines[header].contains('"') {
        return Ok((sep.split(lines[header]).into_iter().map(String::from).collect(), 1));
    }
    let mut record = lines[header].to_string();
    let mut taken = 1;
    while record.matches('"').count() % 2 == 1 && header + taken < lines.len() {
        record.push('\n');
        record.push_str(lines[header + taken]);
        taken += 1;
    }
    let cells = text::split_quoted(&record).map_err(|e| Error::format(path, Location::Line(header + 1), e))?;
    Ok((cells, taken))
}

fn read_plain(path: &Path, lines: &[&str], header: usize, sep: Sep) -> Result<(Take, Vec<String>)> {
    let at = |msg: String| Error::format(path, Location::Line(header + 1), msg);
    let (cells, taken) = header_record(path, lines, header, sep)?;
    if cells.len() < 2 || !cells[1].eq_ignore_ascii_case("time") {
        return Err(at("expected 'time' as the second column".into()));
    }
    let coords = &cells[2..];
    let coords = match coords.iter().rposition(|c| !c.is_empty()) {
        Some(i) => &coords[..=i],
        None => &coords[..0],
    };
    if coords.len() % 3 != 0 {
        return Err(at(format!(
            "{} coordinate columns, not a multiple of 3 (LABEL_x, LABEL_y, LABEL_z)",
            coords.len()
        )));
    }
    let mut labels = Vec::new();
    for (k, triple) in coords.chunks(3).enumerate() {
        let label = triple[0].strip_suffix("_x").or_else(|| triple[0].strip_suffix("_X")).ok_or_else(|| {
            at(format!("column {} is '{}', expected LABEL_x", 3 + 3 * k, crate::error::quote(&triple[0])))
        })?;
        for (a, axis) in ["y", "z"].iter().enumerate() {
            let want = format!("{label}_{axis}");
            if !triple[a + 1].eq_ignore_ascii_case(&want) {
                return Err(at(format!(
                    "column {} is '{}', expected '{}'",
                    4 + 3 * k + a,
                    crate::error::quote(&triple[a + 1]),
                    crate::error::quote(&want)
                )));
            }
        }
        labels.push(label.to_string());
    }
    // The rate from the time column: the mean step over the whole take.
    let data: Vec<(usize, Vec<&str>)> = lines
        .iter()
        .enumerate()
        .skip(header + taken)
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| (i, sep.split(l)))
        .collect();
    let time = |k: usize| -> Result<f64> {
        let (i, c) = &data[k];
        text::number(path, i + 1, "a time in seconds", c.get(1).copied().unwrap_or(""))
    };
    let rate = if data.len() >= 2 {
        let (t0, t1) = (time(0)?, time(data.len() - 1)?);
        if t1 <= t0 {
            return Err(Error::format(path, Location::Line(data[data.len() - 1].0 + 1), "time does not increase"));
        }
        snap_rate((data.len() - 1) as f64 / (t1 - t0), t1 - t0, data.len() - 1)
    } else {
        return Err(Error::format(path, Location::Line(header + 1), "a CSV take needs two frames to give its rate"));
    };
    Ok((read_rows(path, lines, header + taken, sep, labels, rate, Units::Millimeters)?, Vec::new()))
}

/// A rate computed from printed times, snapped to the value with four decimals when that value
/// explains the times as well (so 120 Hz reads back as exactly 120).
fn snap_rate(rate: f64, span: f64, steps: usize) -> f64 {
    let snapped = (rate * 1e4).round() / 1e4;
    if (steps as f64 / snapped - span).abs() < 1e-9 {
        snapped
    } else {
        rate
    }
}

fn read_nexus(path: &Path, lines: &[&str], t: usize, sep: Sep) -> Result<(Take, Vec<String>)> {
    let at = |line: usize, msg: String| Error::format(path, Location::Line(line + 1), msg);
    let get = |i: usize| lines.get(i).copied().ok_or_else(|| at(i, "the Trajectories header ends early".into()));
    let rate_cell = sep.split(get(t + 1)?).first().copied().unwrap_or("").to_string();
    let rate = text::number(path, t + 2, "the frame rate", &rate_cell)?;
    if rate <= 0.0 {
        return Err(at(t + 1, format!("frame rate {rate} is not positive")));
    }
    let label_cells = sep.split(get(t + 2)?);
    let axis_cells = sep.split(get(t + 3)?);
    if !axis_cells.first().is_some_and(|c| c.eq_ignore_ascii_case("frame")) {
        return Err(at(t + 3, "expected 'Frame,Sub Frame,X,Y,Z,...'".into()));
    }
    let mut labels = Vec::new();
    for (i, c) in label_cells.iter().enumerate().skip(2) {
        if !c.is_empty() {
            if (i - 2) % 3 != 0 {
                return Err(at(
                    t + 2,
                    format!(
                        "label '{}' in column {} is not at the start of an X/Y/Z triple",
                        crate::error::quote(c),
                        i + 1
                    ),
                ));
            }
            labels.push(c.to_string());
        }
    }
    let unit_cells = sep.split(get(t + 4)?);
    let units = match unit_cells.get(2).filter(|u| !u.is_empty()) {
        Some(u) => u.parse::<Units>().map_err(|e| at(t + 4, e))?,
        None => Units::Millimeters,
    };
    // The section ends at the first blank line (another section may follow).
    let end = lines[t + 5..]
        .iter()
        .position(|l| l.trim().is_empty() || l.trim_matches(',').is_empty())
        .map_or(lines.len(), |e| t + 5 + e);
    Ok((read_rows(path, &lines[..end], t + 5, sep, labels, rate, units)?, Vec::new()))
}

/// The take of the rows from line index `start` on.
fn read_rows(
    path: &Path,
    lines: &[&str],
    start: usize,
    sep: Sep,
    labels: Vec<String>,
    rate: f64,
    units: Units,
) -> Result<Take> {
    let rows = text::read_rows(path, lines, start, sep, labels.len())?;
    Ok(Take {
        labels,
        rate,
        units,
        first_frame: rows.first_frame,
        frames: rows.frames,
        positions: rows.positions,
        valid: rows.valid,
    })
}

/// Writes a take in the plain CSV layout, coordinates in millimetres.
pub fn write(out: &mut Outputs, path: &Path, take: &Take) -> Result<()> {
    take.check()?;
    let k = take.units.factor_to(Units::Millimeters) as f32;
    let m = take.markers();
    let mut s = String::with_capacity(64 + take.frames * m * 30);
    s.push_str("frame,time");
    for l in &take.labels {
        for axis in ["x", "y", "z"] {
            let _ = write!(s, ",{}", text::quote_field(&format!("{l}_{axis}")));
        }
    }
    s.push('\n');
    for f in 0..take.frames {
        let _ = write!(s, "{},{}", take.first_frame as u64 + f as u64, f as f64 / take.rate);
        for j in 0..m {
            let v = take.is_valid(f, j);
            for c in take.position(f, j) {
                s.push(',');
                text::push_cell(&mut s, v.then_some(if k == 1.0 { c } else { c * k }));
            }
        }
        s.push('\n');
    }
    out.write(path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_with_commas_quotes_line_breaks_and_edge_spaces_are_quoted_and_read_back() {
        let labels: Vec<String> =
            ["JAW12 ,x", "say \"hi\"", "two\nlines", " padded ", "plain"].iter().map(|s| s.to_string()).collect();
        let mut take = Take::empty(labels.clone(), 120.0, Units::Millimeters, 3);
        for (i, p) in take.positions.iter_mut().enumerate() {
            *p = i as f32 * 0.5;
        }
        take.valid.iter_mut().for_each(|v| *v = true);
        take.valid[4] = false;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        crate::mocap::write(&path, &take, None).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with("frame,time,\"JAW12 ,x_x\",\"JAW12 ,x_y\",\"JAW12 ,x_z\",\"say \"\"hi\"\"_x\""),
            "{text}"
        );
        let (back, warnings) = read(&path, None).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(back.labels, labels);
        assert_eq!((back.frames, back.rate), (3, 120.0));
        assert_eq!(
            back.positions,
            take.positions
                .iter()
                .zip(take.valid.iter().flat_map(|&v| [v; 3]))
                .map(|(&p, v)| if v { p } else { 0.0 })
                .collect::<Vec<_>>()
        );
        assert_eq!(back.valid, take.valid);
    }

    #[test]
    fn quoted_fields_split_as_rfc_4180_says() {
        let split = |s: &str| text::split_quoted(s);
        assert_eq!(split("a, \"b,c\" ,\"d\"\"e\",").unwrap(), ["a", "b,c", "d\"e", ""]);
        assert!(split("\"open").is_err());
        assert!(split("\"a\"b,c").is_err());
    }
}
