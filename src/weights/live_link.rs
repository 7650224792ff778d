//! The Live Link Face CSV, as Epic's iPhone app records a take: a header
//! `Timecode,BlendShapeCount,EyeBlinkLeft,...,TongueOut,HeadYaw,...,RightEyeRoll`, then one row a
//! tracked frame, its timecode `HH:MM:SS:FF.mmm` (the `FF` field counts frames of the timecode's
//! rate, with a fraction), the count of weights that follow (61, or 0 where the app lost the
//! face and wrote nothing else), the 52 ARKit weights in [0, 1] and the head's and eyes' yaw,
//! pitch and roll in radians.
//!
//! Rows are placed on a uniform grid at the take's rate (measured from the timecodes), so a
//! frame the phone dropped and a row without a face both become frames the tracker did not see.

use std::path::Path;

use super::WeightTake;
use crate::error::{quote, Error, Location, Result};
use crate::mocap::text::{self, Sep};

/// The head's angle columns, in the take's `head` order.
const HEAD: [&str; 3] = ["HeadYaw", "HeadPitch", "HeadRoll"];
/// The eyes' angle columns, in the take's `eyes` order.
const EYES: [&str; 6] = ["LeftEyeYaw", "LeftEyePitch", "LeftEyeRoll", "RightEyeYaw", "RightEyePitch", "RightEyeRoll"];
/// Timecode rates the `FF` field may count in.
const TIMECODE_RATES: [f64; 7] = [24.0, 25.0, 30.0, 48.0, 50.0, 60.0, 120.0];
/// Frame rates a measured rate is snapped to when it is within 0.1% of one.
const RATES: [f64; 10] = [24.0, 25.0, 29.97, 30.0, 48.0, 50.0, 59.94, 60.0, 100.0, 120.0];
/// The grid may hold at most this many frames per row (and 1,000 more): a timecode that jumps
/// further is refused rather than filled with lost frames.
const GRID_PER_ROW: usize = 4;

/// Whether `header` (a CSV's first line) is a Live Link Face header.
pub fn is_live_link(header: &str) -> bool {
    let cells = Sep::Comma.split(header.trim_start_matches('\u{feff}'));
    cells.len() > 2 && cells[0].eq_ignore_ascii_case("Timecode") && cells[1].eq_ignore_ascii_case("BlendShapeCount")
}

/// One row as read: its timecode (whole seconds since midnight and the frames field), and its
/// weights and angles where the app tracked the face.
struct Row {
    line: usize,
    whole: f64,
    ff: f64,
    values: Option<Vec<f32>>,
}

/// Which column holds what.
struct Columns {
    shapes: Vec<(usize, String)>,
    head: [Option<usize>; 3],
    eyes: [Option<usize>; 6],
    width: usize,
}

/// Reads a Live Link Face CSV. `timecode_rate` gives the `FF` field's rate where the take is too
/// short to tell it (the app's default is 60). Returns the take and what the reader noticed.
pub fn read(path: &Path, timecode_rate: Option<f64>) -> Result<(WeightTake, Vec<String>)> {
    let src = text::read_text(path)?;
    let mut lines = src.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| Error::format(path, Location::File, "file has no rows"))?;
    if !is_live_link(header) {
        return Err(Error::format(
            path,
            Location::Line(1),
            format!("expected a Live Link Face header 'Timecode,BlendShapeCount,...', found '{}'", quote(header)),
        ));
    }
    let columns = columns(path, header)?;
    let mut rows = Vec::new();
    let mut fields = Vec::new();
    for (i, line) in lines {
        rows.push(row(path, i + 1, line, &columns, &mut fields)?);
    }
    if rows.is_empty() {
        return Err(Error::format(path, Location::File, "the take has a header and no rows"));
    }
    grid(path, rows, &columns, timecode_rate)
}

fn columns(path: &Path, header: &str) -> Result<Columns> {
    let cells = Sep::Comma.split(header.trim_start_matches('\u{feff}'));
    let mut columns = Columns { shapes: Vec::new(), head: [None; 3], eyes: [None; 6], width: cells.len() };
    for (c, &name) in cells.iter().enumerate().skip(2) {
        if let Some(k) = HEAD.iter().position(|h| h.eq_ignore_ascii_case(name)) {
            columns.head[k] = Some(c);
        } else if let Some(k) = EYES.iter().position(|h| h.eq_ignore_ascii_case(name)) {
            columns.eyes[k] = Some(c);
        } else if name.is_empty() {
            return Err(Error::format(path, Location::Line(1), format!("column {} has no name", c + 1)));
        } else if columns.shapes.iter().any(|(_, n)| n == name) {
            return Err(Error::format(path, Location::Line(1), format!("shape '{}' has two columns", quote(name))));
        } else {
            columns.shapes.push((c, name.to_string()));
        }
    }
    if columns.shapes.is_empty() {
        return Err(Error::format(path, Location::Line(1), "the header names no blendshape columns"));
    }
    Ok(columns)
}

/// One data row; `fields` is scratch space for its cells.
fn row<'a>(path: &Path, line: usize, src: &'a str, columns: &Columns, fields: &mut Vec<&'a str>) -> Result<Row> {
    fields.clear();
    fields.extend(src.trim_end_matches('\r').split(',').map(str::trim));
    let (whole, ff) = timecode(fields[0]).ok_or_else(|| {
        Error::format(
            path,
            Location::Line(line),
            format!("expected a timecode HH:MM:SS:FF.mmm, found '{}'", quote(fields[0])),
        )
    })?;
    let count = fields.get(1).copied().unwrap_or("");
    let count = text::number(path, line, "the BlendShapeCount", count)?;
    if count == 0.0 {
        return Ok(Row { line, whole, ff, values: None });
    }
    if fields.len() < columns.width {
        return Err(Error::format(
            path,
            Location::Line(line),
            format!("{} cells, expected {} as the header has", fields.len(), columns.width),
        ));
    }
    let mut values = Vec::with_capacity(columns.width - 2);
    for (c, s) in fields.iter().enumerate().take(columns.width).skip(2) {
        let v = text::number(path, line, &format!("a number in column {}", c + 1), s)?;
        values.push(v as f32);
    }
    Ok(Row { line, whole, ff, values: Some(values) })
}

/// `HH:MM:SS:FF.mmm` (or `;` before the frames, as drop-frame timecode writes it) as the whole
/// seconds since midnight and the frames field.
fn timecode(s: &str) -> Option<(f64, f64)> {
    let mut it = s.split([':', ';']);
    let (h, m, sec, ff) = (it.next()?, it.next()?, it.next()?, it.next()?);
    if it.next().is_some() {
        return None;
    }
    let whole = |x: &str| x.parse::<u32>().ok().map(f64::from);
    let (h, m, sec) = (whole(h)?, whole(m)?, whole(sec)?);
    let ff = ff.parse::<f64>().ok().filter(|f| f.is_finite() && (0.0..1000.0).contains(f))?;
    (m < 60.0 && sec < 61.0 && h < 100.0).then_some((h * 3600.0 + m * 60.0 + sec, ff))
}

/// Places the rows on the take's grid.
fn grid(path: &Path, rows: Vec<Row>, columns: &Columns, given: Option<f64>) -> Result<(WeightTake, Vec<String>)> {
    let mut warnings = Vec::new();
    let largest_ff = rows.iter().map(|r| r.ff).fold(0.0, f64::max);
    let tc_rate = match given {
        Some(r) if r > largest_ff => r,
        Some(r) => {
            return Err(Error::format(
                path,
                Location::File,
                format!("a timecode's frames reach {largest_ff:.3}, more than the timecode rate {r} allows"),
            ))
        }
        None => timecode_rate(&rows, largest_ff).ok_or_else(|| {
            Error::format(
                path,
                Location::File,
                format!("timecode frames reach {largest_ff:.3}: no timecode rate allows it"),
            )
        })?,
    };
    let mut times: Vec<f64> = rows.iter().map(|r| r.whole + r.ff / tc_rate).collect();
    // A take that runs past midnight starts the clock again.
    for i in 1..times.len() {
        if times[i] < times[i - 1] - 43_200.0 {
            times[i..].iter_mut().for_each(|t| *t += 86_400.0);
        }
    }
    let rate = measured_rate(&times, tc_rate).ok_or_else(|| {
        Error::format(path, Location::File, "fewer than two rows with increasing timecodes: no frame rate")
    })?;
    let start = times[0];
    let limit = rows.len() * GRID_PER_ROW + 1000;
    let mut frames = 0usize;
    let mut at = Vec::with_capacity(rows.len());
    for (r, &t) in rows.iter().zip(&times) {
        let f = ((t - start) * rate).round();
        if f < 0.0 || f >= limit as f64 {
            return Err(Error::format(
                path,
                Location::Line(r.line),
                format!(
                    "the timecode is {:.3} s from the first row's: a jump the take's {} rows cannot span",
                    t - start,
                    rows.len()
                ),
            ));
        }
        at.push(f as usize);
        frames = frames.max(f as usize + 1);
    }
    let n = columns.shapes.len();
    let mut take = WeightTake {
        names: columns.shapes.iter().map(|(_, s)| s.clone()).collect(),
        rate,
        weights: vec![f32::NAN; frames * n],
        seen: vec![false; frames],
        head: vec![[0.0; 3]; frames],
        eyes: vec![[0.0; 6]; frames],
        start: Some(start),
        timecode_rate: Some(tc_rate),
    };
    let (mut duplicates, mut lost_rows) = (0usize, 0usize);
    let mut has_row = vec![false; frames];
    at.iter().for_each(|&f| has_row[f] = true);
    for (r, &f) in rows.iter().zip(&at) {
        let Some(values) = &r.values else {
            lost_rows += 1;
            continue;
        };
        if take.seen[f] {
            duplicates += 1;
            continue;
        }
        take.seen[f] = true;
        for (j, (c, _)) in columns.shapes.iter().enumerate() {
            take.weights[f * n + j] = values[c - 2];
        }
        let angle = |c: Option<usize>| c.map_or(0.0, |c| values[c - 2]);
        take.head[f] = columns.head.map(angle);
        take.eyes[f] = columns.eyes.map(angle);
    }
    let dropped = (0..frames).filter(|f| !has_row[*f]).count();
    if lost_rows > 0 {
        warnings
            .push(format!("{} without a face (BlendShapeCount 0): the tracker lost it there", count(lost_rows, "row")));
    }
    if dropped > 0 {
        warnings
            .push(format!("{} of the {rate} Hz grid without a row: the phone dropped them", count(dropped, "frame")));
    }
    if duplicates > 0 {
        warnings.push(format!("{} on a frame another row holds: the first is kept", count(duplicates, "row")));
    }
    if columns.head.iter().all(Option::is_none) {
        warnings.push("no head angle columns: the head is still".into());
    }
    Ok((take, warnings))
}

/// The `FF` field's rate: the smallest usual rate above its largest value, once the seconds
/// have rolled over at least once; else the app's default, 60.
fn timecode_rate(rows: &[Row], largest_ff: f64) -> Option<f64> {
    let rolled = rows.windows(2).any(|w| w[1].whole != w[0].whole);
    if !rolled {
        return (largest_ff < 60.0).then_some(60.0);
    }
    TIMECODE_RATES.iter().copied().find(|&r| r > largest_ff)
}

/// The median row-to-row interval as a rate, snapped to a usual one within 0.1%.
fn measured_rate(times: &[f64], tc_rate: f64) -> Option<f64> {
    let mut steps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    if steps.is_empty() {
        return None;
    }
    steps.sort_by(f64::total_cmp);
    let median = steps[(steps.len() - 1) / 2];
    // The typical steps, averaged: a dropped frame is a double step, the millisecond field jitters.
    let typical: Vec<f64> = steps.iter().copied().filter(|d| (0.75 * median..=1.25 * median).contains(d)).collect();
    let rate = typical.len() as f64 / typical.iter().sum::<f64>();
    let nearest = |candidates: &mut dyn Iterator<Item = f64>, within: f64| {
        candidates.map(|r| (r, (rate / r - 1.0).abs())).filter(|c| c.1 < within).min_by(|a, b| a.1.total_cmp(&b.1))
    };
    // Rows every k timecode frames first: a 60 fps timecode over rows at 30 Hz is 30, not 29.97.
    let by_timecode = nearest(&mut (1..=8).map(|k| tc_rate / k as f64), 5e-3);
    let usual = || nearest(&mut RATES.iter().copied(), 1e-3);
    Some(by_timecode.or_else(usual).map_or(rate, |c| c.0))
}

/// `n` things, singular or plural.
fn count(n: usize, thing: &str) -> String {
    if n == 1 {
        format!("1 {thing}")
    } else {
        format!("{n} {thing}s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("orthoblend-llf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    const HEADER: &str = "Timecode,BlendShapeCount,EyeBlinkLeft,JawOpen,HeadYaw,HeadPitch,HeadRoll\n";

    #[test]
    fn timecodes_become_seconds_on_a_grid_with_lost_and_dropped_frames() {
        let rows = [
            "10:00:00:58.100,5,0.1,0.2,0.01,0.02,0.03",
            "10:00:01:00.100,5,0.2,0.3,0,0,0",
            "10:00:01:02.101,0",
            // 10:00:01:04 was dropped by the phone.
            "10:00:01:06.099,5,0.4,0.5,0,0,0",
        ];
        let path = write("grid.csv", &format!("{HEADER}{}\n", rows.join("\n")));
        let (take, warnings) = read(&path, None).unwrap();
        assert_eq!(take.rate, 30.0);
        assert_eq!(take.timecode_rate, Some(60.0));
        assert_eq!(take.names, ["EyeBlinkLeft", "JawOpen"]);
        assert_eq!(take.seen, [true, true, false, false, true]);
        assert!((take.start.unwrap() - (36_000.0 + 58.1 / 60.0)).abs() < 1e-9);
        assert_eq!(take.frame(4), [0.4, 0.5]);
        assert_eq!(take.head[0], [0.01, 0.02, 0.03]);
        assert!(take.frame(2).iter().all(|w| w.is_nan()));
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        let filled = take.filled().unwrap();
        assert!((filled[2 * 2] - (0.2 + (0.4 - 0.2) / 3.0)).abs() < 1e-6);
        assert_eq!(take.quietest(), Some(0));
    }

    #[test]
    fn bad_rows_name_their_line() {
        let path = write("bad.csv", &format!("{HEADER}10:00:00:00.000,5,0.1,x,0,0,0\n"));
        let e = read(&path, None).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("column 4"), "{e}");
        let path = write("short.csv", &format!("{HEADER}10:00:00:00.000,5,0.1\n"));
        assert!(read(&path, None).unwrap_err().to_string().contains("3 cells, expected 7"));
        let path = write("tc.csv", &format!("{HEADER}10:00:00,5,0.1,0.2,0,0,0\n"));
        assert!(read(&path, None).unwrap_err().to_string().contains("timecode"));
        let path = write("plain.csv", "frame,time,A_x,A_y,A_z\n");
        assert!(read(&path, None).unwrap_err().to_string().contains("Live Link Face header"));
        let path = write(
            "jump.csv",
            &format!("{HEADER}10:00:00:00.000,5,0,0,0,0,0\n10:00:00:02.000,5,0,0,0,0,0\n23:00:00:00.000,5,0,0,0,0,0\n"),
        );
        assert!(read(&path, None).unwrap_err().to_string().contains("line 4"));
    }
}
