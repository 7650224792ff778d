//! The library's error type: every variant names the file and where in it the problem is.

use std::fmt;
use std::path::PathBuf;

/// Text from a file quoted in a message: at most 40 characters, control characters escaped
/// (`\r`, `\u{1b}`), so that a corrupt or hostile file can neither flood nor garble a terminal.
pub(crate) fn quote(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars().take(40) {
        if c.is_control() {
            out.extend(c.escape_debug());
        } else {
            out.push(c);
        }
    }
    if s.chars().nth(40).is_some() {
        out.push_str("...");
    }
    out
}

/// Where in a file a problem was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// Nowhere more precise than the file.
    File,
    /// A byte offset from the start of a binary file.
    Byte(u64),
    /// A 1-based line of a text file.
    Line(usize),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::File => Ok(()),
            Location::Byte(b) => write!(f, ": byte {b}"),
            Location::Line(l) => write!(f, ": line {l}"),
        }
    }
}

/// Errors of the orthoblend library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The file could not be opened, read or written.
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        cause: std::io::Error,
    },
    /// The file's contents are not what its format requires.
    #[error("{}{at}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// Where in the file.
        at: Location,
        /// What was expected and what was found.
        message: String,
    },
    /// The layout file is inconsistent with itself or with the take.
    #[error("{}{at}: {message}", path.display())]
    Layout {
        /// The layout file.
        path: PathBuf,
        /// Where in the file.
        at: Location,
        /// What is wrong.
        message: String,
    },
    /// A request that the data cannot satisfy (an unknown marker, too few markers, ...).
    #[error("{0}")]
    Invalid(String),
}

/// Result with the library's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), cause: source }
    }

    pub(crate) fn format(path: impl Into<PathBuf>, at: Location, message: impl Into<String>) -> Self {
        Error::Format { path: path.into(), at, message: message.into() }
    }

    /// True when the error is the input's fault (exit code 2) rather than an internal failure.
    pub fn is_bad_input(&self) -> bool {
        match self {
            Error::Io { cause, .. } => cause.kind() != std::io::ErrorKind::OutOfMemory,
            Error::Format { .. } | Error::Layout { .. } | Error::Invalid(_) => true,
        }
    }
}
