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

mod extras;
mod header;
mod layout;
mod params;
mod read;
mod write;

pub use extras::C3dExtras;
pub use header::Processor;
pub use read::{read, read_with_progress, C3dRead};
pub use write::{write, write_with_extras};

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
