//! The session's recovery file: its operations and settings, written atomically after every
//! change while some are unsaved and removed once they are saved, so that a studio that stops
//! (Ctrl+C, a closed terminal, a crash) loses nothing. `orthoblend studio ASSET` finds the file
//! beside the asset and offers it; the operations apply only to the bytes they were made on.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{spec, OpSpec, Open, Session, Settings, State};
use crate::error::{Error, Result};
use crate::roundtrip::edit::Op;

/// What a recovery file's name ends with, after the asset's own file name.
pub const SUFFIX: &str = ".recovery.json";
const FORMAT: &str = "orthoblend studio recovery";

/// One file a session read, as it was: a recovery applies to the same bytes only.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileMark {
    /// The file, absolute.
    pub path: PathBuf,
    /// Its length in bytes.
    pub bytes: u64,
    /// FNV-1a of its bytes, hex.
    pub fnv1a: String,
}

/// What a recovery file holds: enough to open the same session and replay its edit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recovery {
    /// Always "orthoblend studio recovery".
    pub format: String,
    /// The asset the studio was started on, absolute: the file is found beside it.
    pub asset: PathBuf,
    /// The file the operations apply to: the asset, or the save of it the session went on from.
    pub source: PathBuf,
    /// The source's files as they were read.
    pub files: Vec<FileMark>,
    /// The session's reference (captured values), absolute.
    pub reference: Option<PathBuf>,
    /// The asset the model came from, absolute.
    pub model: Option<PathBuf>,
    /// The clip edited.
    pub animation: String,
    /// The operations, in order.
    pub ops: Vec<OpSpec>,
    /// The propagation settings.
    pub settings: Settings,
    /// The same edit as `orthoblend edit SOURCE -o OUT` arguments, for a person reading it.
    pub command: Vec<String>,
    /// When it was written, in seconds since 1970 (UTC).
    pub written: u64,
}

/// "1 unsaved operation", "3 unsaved operations".
pub fn operations(n: usize) -> String {
    format!("{n} unsaved operation{}", if n == 1 { "" } else { "s" })
}

/// The recovery file of `asset`: beside it, named after it, absolute.
pub fn path_for(asset: &Path) -> Result<PathBuf> {
    let abs = std::path::absolute(asset).map_err(|e| Error::io(asset, e))?;
    let mut name = abs.file_name().unwrap_or_default().to_os_string();
    name.push(SUFFIX);
    Ok(abs.with_file_name(name))
}

/// Reads the recovery file at `path`; `None` when there is none.
pub fn find(path: &Path) -> Result<Option<Recovery>> {
    let text = match std::fs::read(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(path, e)),
    };
    let bad = |why: String| {
        Error::Invalid(format!(
            "{}: not a studio recovery file orthoblend can read ({why}): move it away to start afresh",
            path.display()
        ))
    };
    let r: Recovery = serde_json::from_slice(&text).map_err(|e| bad(e.to_string()))?;
    if r.format != FORMAT {
        return Err(bad(format!("its format is '{}'", r.format)));
    }
    Ok(Some(r))
}

impl Recovery {
    /// Refuses a recovery whose source changed since its operations were made: they would apply
    /// to other weights.
    pub fn check(&self, path: &Path) -> Result<()> {
        let now = marks(&self.files.iter().map(|f| f.path.clone()).collect::<Vec<_>>());
        if now.ok().as_ref() == Some(&self.files) {
            return Ok(());
        }
        Err(Error::Invalid(format!(
            "{}: its {} were made on {} as it was before it changed, and cannot be applied to it \
             now (they were: orthoblend edit {}); delete the file to start afresh",
            path.display(),
            operations(self.ops.len()),
            self.source.display(),
            self.command.join(" ")
        )))
    }
}

/// The marks of `files`, as they are now.
fn marks(files: &[PathBuf]) -> Result<Vec<FileMark>> {
    files
        .iter()
        .map(|f| {
            let bytes = std::fs::read(f).map_err(|e| Error::io(f, e))?;
            let path = std::path::absolute(f).map_err(|e| Error::io(f, e))?;
            Ok(FileMark {
                path,
                bytes: bytes.len() as u64,
                fnv1a: format!("{:016x}", crate::gltf::model::fnv1a(&bytes)),
            })
        })
        .collect()
}

fn absolute(p: &Option<PathBuf>) -> Option<PathBuf> {
    p.as_ref().map(|p| std::path::absolute(p).unwrap_or_else(|_| p.clone()))
}

/// Where a session keeps its recovery file, and what happened to the last write.
#[derive(Debug, Clone)]
pub(super) struct Keeper {
    pub(super) path: PathBuf,
    pub(super) asset: PathBuf,
    files: Vec<FileMark>,
    /// Why the file could not be written, when it could not.
    problem: Option<String>,
}

/// What the page shows of the recovery.
#[derive(Debug, Clone, Serialize)]
pub struct RecoveryView {
    /// Where unsaved edits are kept.
    pub path: PathBuf,
    /// Why the last write failed (the edits are then not kept).
    pub problem: Option<String>,
    /// A recovery found at the start, waiting for the user to recover or discard it.
    pub pending: Option<Pending>,
}

/// A recovery found at the start, as the page offers it.
#[derive(Debug, Clone, Serialize)]
pub struct Pending {
    /// How many operations it holds.
    pub ops: usize,
    /// The clip they edit.
    pub animation: String,
    /// When it was written (seconds since 1970).
    pub written: u64,
    /// The edit as `orthoblend edit` arguments.
    pub command: Vec<String>,
}

impl Session {
    /// Keeps the session's unsaved edits in the recovery file at `path` for `asset` (the file
    /// the studio was started on) from now on.
    pub fn keep_recovery(&mut self, path: PathBuf, asset: &Path) -> Result<()> {
        let asset = std::path::absolute(asset).map_err(|e| Error::io(asset, e))?;
        let files = marks(&self.imported.source.files)?;
        self.recovery = Some(Keeper { path, asset, files, problem: None });
        self.keep();
        Ok(())
    }

    /// Offers `found`, a recovery file's content: until it is recovered or discarded, the
    /// session refuses every change (the file would be overwritten).
    pub fn offer(&mut self, found: Recovery) {
        self.pending = Some(found);
    }

    /// Writes the recovery file when there are unsaved edits, removes it when there are none.
    pub(super) fn keep(&mut self) {
        if self.pending.is_some() {
            return;
        }
        let recovery = self.unsaved().then(|| self.recovery_now());
        let Some(k) = self.recovery.as_mut() else { return };
        let done = match recovery.flatten() {
            Some(r) => serde_json::to_vec_pretty(&r)
                .map_err(|e| Error::Invalid(e.to_string()))
                .and_then(|json| crate::output::atomically(|out| out.write(&k.path, &json))),
            // No file there (nor a folder to hold one) is nothing to remove.
            None => match std::fs::remove_file(&k.path) {
                Err(e) if !matches!(e.kind(), std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory) => {
                    Err(Error::io(&k.path, e))
                }
                _ => Ok(()),
            },
        };
        k.problem = done.err().map(|e| e.to_string());
    }

    fn recovery_now(&self) -> Option<Recovery> {
        let k = self.recovery.as_ref()?;
        Some(Recovery {
            format: FORMAT.into(),
            asset: k.asset.clone(),
            source: std::path::absolute(self.input()).unwrap_or_else(|_| self.input().to_path_buf()),
            files: k.files.clone(),
            reference: absolute(&self.reference),
            model: absolute(&self.model),
            animation: self.imported.animation.clone(),
            ops: self.state.ops.iter().map(spec).collect(),
            settings: self.state.settings.clone(),
            command: self.command(),
            written: std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()),
        })
    }

    /// The recovery as the page shows it, when the session keeps one.
    pub fn recovery(&self) -> Option<RecoveryView> {
        let k = self.recovery.as_ref()?;
        let pending = self.pending.as_ref().map(|r| Pending {
            ops: r.ops.len(),
            animation: r.animation.clone(),
            written: r.written,
            command: r.command.clone(),
        });
        Some(RecoveryView { path: k.path.clone(), problem: k.problem.clone(), pending })
    }

    /// Refuses a change while a recovery found at the start waits for an answer (every change
    /// would overwrite its file).
    pub fn no_pending(&self) -> Result<()> {
        match &self.pending {
            None => Ok(()),
            Some(r) => Err(Error::Invalid(format!(
                "{} were found in {}: recover or discard them first",
                operations(r.ops.len()),
                self.recovery.as_ref().map_or(PathBuf::new(), |k| k.path.clone()).display()
            ))),
        }
    }

    /// Opens the session `found` describes and replays its edit as one step of undo.
    pub fn restore(found: &Recovery) -> Result<Session> {
        // The file keeps absolute paths, to be found from anywhere; the page names the files as
        // the user does, from the current folder.
        let (reference, model) = (found.reference.as_deref().map(near), found.model.as_deref().map(near));
        let opts = Open {
            reference: reference.as_deref(),
            animation: Some(found.animation.as_str()),
            model: model.as_deref(),
        };
        let mut s = Session::open(&near(&found.source), &opts)?;
        let ops = found.ops.iter().map(|o| Op::parse(&o.kind, &o.spec)).collect::<Result<Vec<_>>>()?;
        s.change(State { ops, settings: found.settings.clone() }, true)?;
        Ok(s)
    }

    /// Takes back the recovery offered: the session becomes the one it describes.
    pub fn recover(&mut self) -> Result<()> {
        let Some(found) = self.pending.clone() else {
            return Err(Error::Invalid("there is no unsaved edit to recover".into()));
        };
        let path = self.recovery.as_ref().map(|k| k.path.clone());
        found.check(path.as_deref().unwrap_or(Path::new("the recovery file")))?;
        let mut next = Session::restore(&found)?;
        next.version = self.version + 1;
        let asset = found.asset.clone();
        *self = next;
        if let Some(path) = path {
            self.keep_recovery(path, &asset)?;
        }
        Ok(())
    }

    /// Drops the recovery offered and its file.
    pub fn discard(&mut self) -> Result<()> {
        if self.pending.take().is_none() {
            return Err(Error::Invalid("there is no unsaved edit to discard".into()));
        }
        self.keep();
        Ok(())
    }
}

/// `path` relative to the current folder when it is inside it, else as it is.
fn near(path: &Path) -> PathBuf {
    std::env::current_dir()
        .ok()
        .and_then(|cwd| path.strip_prefix(cwd).ok().filter(|p| !p.as_os_str().is_empty()).map(Path::to_path_buf))
        .unwrap_or_else(|| path.to_path_buf())
}
