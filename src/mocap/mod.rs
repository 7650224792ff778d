//! Marker motion capture: the [`Take`] and its file formats (C3D, TRC, CSV), and head-motion
//! removal.

pub mod c3d;
pub mod csv;
mod session;
pub mod stabilize;
pub(crate) mod straight;
mod take;
pub(crate) mod text;
pub mod trc;

use std::path::Path;

pub use session::{clip_name, session_files, Takes};
pub use take::{Bounds, MarkerSummary, Take, Units};

use crate::error::{Error, Location, Result};

/// A mocap file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// C3D binary (C3D.ORG).
    C3d,
    /// TRC text (Motion Analysis track row column).
    Trc,
    /// CSV text: `frame,time,LABEL_x,LABEL_y,LABEL_z,...`, or a Vicon Nexus export (read only).
    Csv,
}

impl Format {
    /// The format a file name's extension names.
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "c3d" => Some(Format::C3d),
            "trc" => Some(Format::Trc),
            "csv" => Some(Format::Csv),
            _ => None,
        }
    }

    /// `format` when given, else the one the extension names; an error otherwise.
    pub fn resolve(path: &Path, format: Option<Format>) -> Result<Format> {
        format.or_else(|| Format::from_path(path)).ok_or_else(|| {
            Error::format(path, Location::File, "unknown mocap format: use a .c3d, .trc or .csv extension or --format")
        })
    }
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "c3d" => Ok(Format::C3d),
            "trc" => Ok(Format::Trc),
            "csv" => Ok(Format::Csv),
            _ => Err(format!("unknown format '{}' (expected c3d, trc or csv)", crate::error::quote(s))),
        }
    }
}

/// A take read from a file, with the inconsistencies the reader worked around.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The take.
    pub take: Take,
    /// The format it was read as.
    pub format: Format,
    /// What the reader noticed and worked around (one line each).
    pub warnings: Vec<String>,
    /// Header facts, for C3D files.
    pub c3d: Option<c3d::C3dInfo>,
    /// A C3D file's parameters, analog samples and events, for rewriting it without loss.
    pub extras: Option<c3d::C3dExtras>,
}

/// How to read a mocap file when the file does not say everything itself.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReadOptions {
    /// Overrides the format the extension names.
    pub format: Option<Format>,
    /// Frame rate for files that carry none (header-less CSV).
    pub rate: Option<f64>,
    /// Declares the coordinates to be in these units, whatever the file says (no rescaling).
    pub units: Option<Units>,
}

/// Reads a take.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Loaded> {
    read_with_progress(path, opts, &mut |_, _| {})
}

/// Reads a take, reporting `(frames done, frames)` as it goes (C3D only; text formats report once).
pub fn read_with_progress(path: &Path, opts: &ReadOptions, progress: &mut dyn FnMut(usize, usize)) -> Result<Loaded> {
    let format = Format::resolve(path, opts.format)?;
    if std::fs::metadata(path).map_err(|e| Error::io(path, e))?.is_dir() {
        return Err(Error::format(path, Location::File, "is a directory, not a mocap file"));
    }
    let mut loaded = match format {
        Format::C3d => {
            let r = c3d::read_with_progress(path, progress)?;
            Loaded { take: r.take, format, warnings: r.warnings, c3d: Some(r.info), extras: Some(r.extras) }
        }
        Format::Trc => {
            let (take, warnings) = trc::read(path)?;
            Loaded { take, format, warnings, c3d: None, extras: None }
        }
        Format::Csv => {
            let (take, warnings) = csv::read(path, opts.rate)?;
            Loaded { take, format, warnings, c3d: None, extras: None }
        }
    };
    if format != Format::C3d {
        loaded.warnings.extend(loaded.take.duplicate_labels_note());
        progress(loaded.take.frames, loaded.take.frames);
    }
    if let Some(u) = opts.units {
        loaded.take.relabel_units(u);
    }
    Ok(loaded)
}

/// Writes a take, atomically; `format` overrides the extension.
pub fn write(path: &Path, take: &Take, format: Option<Format>) -> Result<()> {
    crate::output::atomically(|out| write_to(out, path, take, format))
}

/// Stages a take among a command's [`Outputs`](crate::output::Outputs); `format` overrides the
/// extension.
pub fn write_to(out: &mut crate::output::Outputs, path: &Path, take: &Take, format: Option<Format>) -> Result<()> {
    let format = Format::resolve(path, format)?;
    let written = match format {
        Format::C3d => c3d::write(out, path, take),
        Format::Trc => trc::write(out, path, take),
        Format::Csv => csv::write(out, path, take),
    };
    // What the format cannot hold is said of the file it was to go into, with the way out.
    let (name, way_out) = match format {
        Format::C3d => ("C3D", " (TRC and CSV have no such limits)"),
        Format::Trc => ("TRC", " (CSV quotes any label)"),
        Format::Csv => ("CSV", ""),
    };
    written.map_err(|e| match e {
        Error::Invalid(m) => Error::format(path, Location::File, format!("cannot be written as {name}: {m}{way_out}")),
        e => e,
    })
}

/// What `inspect` reports about a mocap file.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TakeReport {
    /// The file.
    pub file: String,
    /// Its format.
    pub format: Format,
    /// Number of frames.
    pub frames: usize,
    /// Frames per second.
    pub rate: f64,
    /// Seconds.
    pub duration: f64,
    /// Length units.
    pub units: Units,
    /// The file's number of its first frame.
    pub first_frame: u32,
    /// Number of markers.
    pub markers: usize,
    /// Gap samples over all markers.
    pub gaps: usize,
    /// Fraction of samples that are gaps.
    pub gap_fraction: f64,
    /// Bounds of the valid samples.
    pub bounds: Option<Bounds>,
    /// Per marker: label and gaps.
    pub marker_gaps: Vec<MarkerSummary>,
    /// C3D header facts.
    pub c3d: Option<c3d::C3dInfo>,
    /// What the reader worked around.
    pub warnings: Vec<String>,
}

impl TakeReport {
    /// Summarises a loaded take.
    pub fn new(path: &Path, loaded: &Loaded) -> TakeReport {
        let t = &loaded.take;
        let gaps = t.gap_count();
        let samples = t.frames * t.markers();
        TakeReport {
            file: path.display().to_string(),
            format: loaded.format,
            frames: t.frames,
            rate: t.rate,
            duration: t.duration(),
            units: t.units,
            first_frame: t.first_frame,
            markers: t.markers(),
            gaps,
            gap_fraction: if samples > 0 { gaps as f64 / samples as f64 } else { 0.0 },
            bounds: t.bounds(),
            marker_gaps: t.marker_summaries(),
            c3d: loaded.c3d.clone(),
            warnings: loaded.warnings.clone(),
        }
    }
}
