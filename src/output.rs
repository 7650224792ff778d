//! Every file orthoblend writes goes through [`Outputs`]: each output is written to a temporary
//! file beside its destination and synced, and only when all of a command's outputs are complete
//! are they renamed into place. A failure part way leaves every destination as it was and no
//! temporary behind, and no output may replace one of the command's inputs.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{Error, Result};

/// The identity of a file on disk, the same through symlinks and hard links.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FileId {
    dev: u64,
    ino: u64,
}

#[cfg(unix)]
fn file_id(path: &Path) -> Option<FileId> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(path).ok().map(|m| FileId { dev: m.dev(), ino: m.ino() })
}

#[cfg(not(unix))]
fn file_id(path: &Path) -> Option<FileId> {
    use std::hash::{Hash, Hasher};
    let real = std::fs::canonicalize(path).ok()?;
    let mut h = std::collections::hash_map::DefaultHasher::new();
    real.hash(&mut h);
    Some(FileId { dev: 0, ino: h.finish() })
}

struct Staged {
    temp: PathBuf,
    /// Where the temporary goes: the destination with symlinks resolved, so a link keeps pointing
    /// at the file it named.
    target: PathBuf,
    /// The destination as the caller named it, for messages.
    dest: PathBuf,
}

/// A command's outputs, staged as temporaries until [`Outputs::commit`] renames them all.
/// Dropping it without committing removes the temporaries.
#[derive(Default)]
pub struct Outputs {
    inputs: Vec<(PathBuf, FileId)>,
    in_place: bool,
    in_place_flag: Option<&'static str>,
    staged: Vec<Staged>,
}

static TEMPORARIES: AtomicU64 = AtomicU64::new(0);

impl Outputs {
    /// No outputs yet, no inputs protected.
    pub fn new() -> Self {
        Self::default()
    }

    /// Outputs that must not replace any of `inputs` (files that do not exist are ignored).
    pub fn protecting<'a>(inputs: impl IntoIterator<Item = &'a Path>) -> Self {
        let mut out = Self::new();
        for p in inputs {
            out.protect(p);
        }
        out
    }

    /// Adds `input` to the files no output may replace.
    pub fn protect(&mut self, input: &Path) {
        if let Some(id) = file_id(input) {
            self.inputs.push((input.to_path_buf(), id));
        }
    }

    /// Lets outputs replace inputs (a command's explicit in-place mode); still atomic.
    pub fn allow_in_place(&mut self) {
        self.in_place = true;
    }

    /// Names the command's in-place flag in the refusal to write over an input.
    pub fn in_place_flag(&mut self, flag: &'static str) {
        self.in_place_flag = Some(flag);
    }

    /// Stages `dest`, filled by `fill` through a buffered writer, synced to disk.
    /// Errors from `fill` pass through; the temporary is removed.
    pub fn write_with(&mut self, dest: &Path, fill: impl FnOnce(&mut BufWriter<File>) -> Result<()>) -> Result<()> {
        let target = self.check(dest)?;
        let dir = match target.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let mut name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        // Room for the suffix under a 255-byte file name limit, whatever the destination's length.
        let mut cut = name.len().min(96);
        while !name.is_char_boundary(cut) {
            cut -= 1;
        }
        name.truncate(cut);
        let n = TEMPORARIES.fetch_add(1, Ordering::Relaxed);
        let temp = dir.join(format!(".{name}.{}-{n}.orthoblend-tmp", std::process::id()));
        let file =
            std::fs::OpenOptions::new().write(true).create_new(true).open(&temp).map_err(|e| Error::io(dest, e))?;
        // From here on the temporary is ours to remove, whatever happens.
        self.staged.push(Staged { temp: temp.clone(), target: target.clone(), dest: dest.to_path_buf() });
        let result = Self::fill(file, dest, &target, fill);
        if result.is_err() {
            // Never committed, even if the caller goes on.
            if let Some(s) = self.staged.pop() {
                let _ = std::fs::remove_file(&s.temp);
            }
        }
        result
    }

    fn fill(
        file: File,
        dest: &Path,
        target: &Path,
        fill: impl FnOnce(&mut BufWriter<File>) -> Result<()>,
    ) -> Result<()> {
        let mut w = BufWriter::with_capacity(1 << 20, file);
        fill(&mut w)?;
        let file = w.into_inner().map_err(|e| Error::io(dest, e.into_error()))?;
        if let Ok(meta) = std::fs::metadata(target) {
            // A replaced file keeps its permissions.
            let _ = file.set_permissions(meta.permissions());
        }
        file.sync_all().map_err(|e| Error::io(dest, e))
    }

    /// Stages `dest` with `bytes` as its content.
    pub fn write(&mut self, dest: &Path, bytes: &[u8]) -> Result<()> {
        self.write_with(dest, |w| w.write_all(bytes).map_err(|e| Error::io(dest, e)))
    }

    /// Renames every staged temporary over its destination, in the order staged, and returns
    /// the destinations.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        let staged = std::mem::take(&mut self.staged);
        let mut done = Vec::with_capacity(staged.len());
        let mut dirs: Vec<PathBuf> = Vec::new();
        let mut rest = staged.into_iter();
        while let Some(s) = rest.next() {
            if let Err(e) = std::fs::rename(&s.temp, &s.target) {
                let _ = std::fs::remove_file(&s.temp);
                for r in rest {
                    let _ = std::fs::remove_file(&r.temp);
                }
                return Err(Error::io(&s.dest, e));
            }
            let dir = s.target.parent().map(Path::to_path_buf).unwrap_or_default();
            if !dirs.contains(&dir) {
                dirs.push(dir);
            }
            done.push(s.dest);
        }
        // The renames themselves reach the disk with their folders.
        for d in dirs {
            let d = if d.as_os_str().is_empty() { PathBuf::from(".") } else { d };
            if let Ok(f) = File::open(&d) {
                let _ = f.sync_all();
            }
        }
        Ok(done)
    }

    /// Where `dest` is written, once it is known not to be an input or a folder or staged twice.
    fn check(&self, dest: &Path) -> Result<PathBuf> {
        if dest.as_os_str().is_empty() {
            return Err(Error::Invalid("the output path is empty".into()));
        }
        if dest.is_dir() {
            return Err(Error::Invalid(format!("{}: is a folder, not a file to write", dest.display())));
        }
        let target = std::fs::canonicalize(dest).unwrap_or_else(|_| dest.to_path_buf());
        if let Some(id) = file_id(dest) {
            if !self.in_place {
                if let Some((input, _)) = self.inputs.iter().find(|(_, i)| *i == id) {
                    let same =
                        if input == dest { String::new() } else { format!(" (the same file as {})", input.display()) };
                    let or = self.in_place_flag.map(|f| format!(", or give {f}")).unwrap_or_default();
                    return Err(Error::Invalid(format!(
                        "{}: is an input of this command{same}; refusing to write over it (choose another output{or})",
                        dest.display()
                    )));
                }
            }
            if self.staged.iter().any(|s| file_id(&s.target) == Some(id)) {
                return Err(Error::Invalid(format!(
                    "{}: two outputs of this command would be this file",
                    dest.display()
                )));
            }
        }
        if self.staged.iter().any(|s| s.target == target) {
            return Err(Error::Invalid(format!("{}: two outputs of this command would be this file", dest.display())));
        }
        Ok(target)
    }
}

impl Drop for Outputs {
    fn drop(&mut self) {
        for s in &self.staged {
            let _ = std::fs::remove_file(&s.temp);
        }
    }
}

/// Writes the files `write` stages, all or none: for a library call that writes on its own.
pub fn atomically<T>(write: impl FnOnce(&mut Outputs) -> Result<T>) -> Result<T> {
    let mut out = Outputs::new();
    let value = write(&mut out)?;
    out.commit()?;
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A folder of the test's own, removed with what is left in it when the test ends.
    fn scratch() -> tempfile::TempDir {
        tempfile::tempdir().unwrap()
    }

    fn entries(d: &Path) -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    }

    #[test]
    fn a_failure_part_way_leaves_every_destination_as_it_was() {
        let dir = scratch();
        let d = dir.path();
        std::fs::write(d.join("a.txt"), "old a").unwrap();
        std::fs::write(d.join("b.txt"), "old b").unwrap();
        let mut out = Outputs::new();
        out.write(&d.join("a.txt"), b"new a").unwrap();
        let r = out.write_with(&d.join("b.txt"), |w| {
            w.write_all(b"half").unwrap();
            Err(Error::Invalid("disk full".into()))
        });
        assert!(r.is_err());
        assert_eq!(entries(d).len(), 3, "the failed output's temporary is gone at once");
        drop(out);
        assert_eq!(std::fs::read_to_string(d.join("a.txt")).unwrap(), "old a");
        assert_eq!(std::fs::read_to_string(d.join("b.txt")).unwrap(), "old b");
        assert_eq!(entries(d), ["a.txt", "b.txt"], "no temporary or partial file is left");
    }

    #[test]
    fn commit_writes_all_outputs_and_keeps_a_symlink() {
        let dir = scratch();
        let d = dir.path();
        std::fs::write(d.join("real.txt"), "old").unwrap();
        #[cfg(unix)]
        std::os::unix::fs::symlink(d.join("real.txt"), d.join("link.txt")).unwrap();
        let mut out = Outputs::new();
        out.write(&d.join("new.txt"), b"one").unwrap();
        #[cfg(unix)]
        out.write(&d.join("link.txt"), b"two").unwrap();
        out.commit().unwrap();
        assert_eq!(std::fs::read_to_string(d.join("new.txt")).unwrap(), "one");
        #[cfg(unix)]
        {
            assert!(std::fs::symlink_metadata(d.join("link.txt")).unwrap().file_type().is_symlink());
            assert_eq!(std::fs::read_to_string(d.join("real.txt")).unwrap(), "two");
        }
    }

    #[test]
    fn an_input_is_refused_through_links_unless_in_place() {
        let dir = scratch();
        let d = dir.path();
        let input = d.join("take.c3d");
        std::fs::write(&input, "capture").unwrap();
        std::fs::hard_link(&input, d.join("hard.c3d")).unwrap();
        let mut out = Outputs::protecting([input.as_path()]);
        for dest in [input.clone(), d.join("hard.c3d"), d.join(".").join("take.c3d")] {
            let e = out.write(&dest, b"json").unwrap_err();
            assert!(e.to_string().contains("refusing to write over it"), "{e}");
        }
        assert_eq!(std::fs::read_to_string(&input).unwrap(), "capture");
        out.allow_in_place();
        out.write(&input, b"edited").unwrap();
        out.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&input).unwrap(), "edited");
    }

    #[test]
    fn a_destination_name_at_the_length_limit_is_written() {
        let dir = scratch();
        let d = dir.path();
        let name = format!("{}.glb", "\u{e9}".repeat(125));
        assert_eq!(name.len(), 254);
        atomically(|out| out.write(&d.join(&name), b"asset")).unwrap();
        assert_eq!(entries(d), [name]);
    }

    #[test]
    fn the_same_destination_twice_and_folders_are_refused() {
        let dir = scratch();
        let d = dir.path();
        let mut out = Outputs::new();
        out.write(&d.join("x.json"), b"1").unwrap();
        assert!(out.write(&d.join("x.json"), b"2").is_err());
        assert!(out.write(d, b"2").is_err());
        assert!(out.write(Path::new(""), b"2").is_err());
    }
}
