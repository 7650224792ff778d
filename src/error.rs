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
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// Nowhere more precise than the file.
    File,
    /// A byte offset from the start of a binary file.
    Byte(u64),
    /// A 1-based line of a text file.
    Line(usize),
    /// A JSON path in the document, as the gltf crate writes them
    /// (`extras.orthoblend.model.regions[4].mean`).
    Json(String),
}

impl Location {
    /// The place alone (`byte 12`, `line 3`, a JSON path), empty for [`Location::File`].
    pub fn place(&self) -> String {
        match self {
            Location::File => String::new(),
            Location::Byte(b) => format!("byte {b}"),
            Location::Line(l) => format!("line {l}"),
            Location::Json(p) => p.clone(),
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::File => Ok(()),
            other => write!(f, ": {}", other.place()),
        }
    }
}

impl serde::Serialize for Location {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.place())
    }
}

/// One thing in a file that disagrees with another: where, what was found, and what was expected
/// there when that can be said.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Problem {
    /// Where in the file.
    pub at: Location,
    /// What was found (`0 values`).
    pub found: String,
    /// What was expected instead (`27 (9 markers x 3)`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expected: Option<String>,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let place = self.at.place();
        if !place.is_empty() {
            write!(f, "{place}: ")?;
        }
        write!(f, "{}", self.found)?;
        if let Some(e) = &self.expected {
            write!(f, ", expected {e}")?;
        }
        Ok(())
    }
}

/// Most problems a check keeps; past it they are only counted.
pub const MAX_PROBLEMS: usize = 100;

/// The problems a check collects, instead of stopping at the first.
#[derive(Debug, Default)]
pub(crate) struct Problems {
    /// The first [`MAX_PROBLEMS`].
    pub list: Vec<Problem>,
    /// How many more were found.
    pub more: usize,
}

impl Problems {
    /// Adds a problem at JSON path `at`.
    pub fn push(&mut self, at: impl Into<String>, found: impl Into<String>, expected: Option<String>) {
        self.add(Problem { at: Location::Json(at.into()), found: found.into(), expected });
    }

    /// Adds a problem found somewhere.
    pub fn add(&mut self, p: Problem) {
        if self.list.len() < MAX_PROBLEMS {
            self.list.push(p);
        } else {
            self.more += 1;
        }
    }

    /// True when nothing was found.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// `Ok` when nothing was found, else the first problem and how many more, as one line.
    pub fn into_message(self) -> std::result::Result<(), String> {
        if self.is_empty() {
            return Ok(());
        }
        Err(first_of(&self.list, self.more))
    }

    /// `Ok` when nothing was found, else the inconsistency of `path`.
    pub fn into_result(self, path: &std::path::Path) -> Result<()> {
        if self.is_empty() {
            return Ok(());
        }
        Err(Error::Inconsistent { path: path.to_path_buf(), problems: self.list, more: self.more })
    }
}

/// The first problem, and how many others there are.
fn first_of(problems: &[Problem], more: usize) -> String {
    let first = problems.first().map(|p| p.to_string()).unwrap_or_default();
    match problems.len().saturating_sub(1) + more {
        0 => first,
        n => format!("{first} ({n} more)"),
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
    /// The file asks for more than orthoblend reads (objects, values, sizes past a cap).
    #[error("{}{at}: {message}", path.display())]
    Limit {
        /// The file.
        path: PathBuf,
        /// Where in the file.
        at: Location,
        /// What was asked for, and the cap.
        message: String,
    },
    /// The file is valid but uses something orthoblend does not read (a compression, a newer
    /// model version).
    #[error("{}{at}: {message}", path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// Where in the file.
        at: Location,
        /// What it uses, and what to do instead.
        message: String,
    },
    /// The file reads, but its parts disagree (sizes, indices, ranges): every problem found,
    /// up to [`MAX_PROBLEMS`], with its place.
    #[error("{}: {}", path.display(), first_of(problems, *more))]
    Inconsistent {
        /// The file.
        path: PathBuf,
        /// The problems, in the order found.
        problems: Vec<Problem>,
        /// How many more were found past [`MAX_PROBLEMS`].
        more: usize,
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

    pub(crate) fn limit(path: impl Into<PathBuf>, at: Location, message: impl Into<String>) -> Self {
        Error::Limit { path: path.into(), at, message: message.into() }
    }

    pub(crate) fn unsupported(path: impl Into<PathBuf>, at: Location, message: impl Into<String>) -> Self {
        Error::Unsupported { path: path.into(), at, message: message.into() }
    }

    /// True when the error is the input's fault (exit code 2) rather than an internal failure.
    pub fn is_bad_input(&self) -> bool {
        match self {
            Error::Io { cause, .. } => cause.kind() != std::io::ErrorKind::OutOfMemory,
            _ => true,
        }
    }

    /// What kind of failure this is, for a caller to match on.
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::Io { .. } => ErrorKind::Io,
            Error::Format { .. } => ErrorKind::Format,
            Error::Limit { .. } => ErrorKind::Limit,
            Error::Unsupported { .. } => ErrorKind::Unsupported,
            Error::Inconsistent { .. } => ErrorKind::Inconsistent,
            Error::Layout { .. } => ErrorKind::Layout,
            Error::Invalid(_) => ErrorKind::Request,
        }
    }

    /// The file the error is about, when it names one.
    pub fn path(&self) -> Option<&std::path::Path> {
        match self {
            Error::Io { path, .. }
            | Error::Format { path, .. }
            | Error::Limit { path, .. }
            | Error::Unsupported { path, .. }
            | Error::Inconsistent { path, .. }
            | Error::Layout { path, .. } => Some(path),
            Error::Invalid(_) => None,
        }
    }

    /// Every problem the error stands for, with its place: the collected ones of an
    /// inconsistency, or the error itself as one.
    pub fn problems(&self) -> Vec<Problem> {
        match self {
            Error::Inconsistent { problems, .. } => problems.clone(),
            Error::Format { at, message, .. }
            | Error::Limit { at, message, .. }
            | Error::Unsupported { at, message, .. }
            | Error::Layout { at, message, .. } => {
                vec![Problem { at: at.clone(), found: message.clone(), expected: None }]
            }
            Error::Io { cause, .. } => vec![Problem { at: Location::File, found: cause.to_string(), expected: None }],
            Error::Invalid(m) => vec![Problem { at: Location::File, found: m.clone(), expected: None }],
        }
    }

    /// Problems found beyond those [`Error::problems`] lists.
    pub fn more(&self) -> usize {
        match self {
            Error::Inconsistent { more, .. } => *more,
            _ => 0,
        }
    }
}

/// The kinds of [`Error`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum ErrorKind {
    /// A file could not be opened, read or written.
    Io,
    /// A file is not what its format requires.
    Format,
    /// A file asks for more than orthoblend reads.
    Limit,
    /// A file uses what orthoblend does not read.
    Unsupported,
    /// A file's parts disagree.
    Inconsistent,
    /// A layout does not fit itself or the take.
    Layout,
    /// A request the data cannot satisfy.
    Request,
}

/// What a check of a file found: every problem with its place, or none.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CheckReport {
    /// The file.
    pub file: String,
    /// True when nothing was found.
    pub ok: bool,
    /// The kind of failure, when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kind: Option<ErrorKind>,
    /// Every problem found, up to [`MAX_PROBLEMS`].
    pub problems: Vec<Problem>,
    /// How many more were found.
    pub more: usize,
}

impl CheckReport {
    /// The report of reading `path` with `outcome`.
    pub fn new(path: &std::path::Path, outcome: Result<()>) -> CheckReport {
        let file = path.display().to_string();
        match outcome {
            Ok(()) => CheckReport { file, ok: true, kind: None, problems: Vec::new(), more: 0 },
            Err(e) => CheckReport { file, ok: false, kind: Some(e.kind()), problems: e.problems(), more: e.more() },
        }
    }
}
