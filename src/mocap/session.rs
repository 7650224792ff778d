//! The takes of a capture session: as the command line names them (files, folders of takes, and
//! lists of takes, a text file with one path per line), and as a build or an analysis reads them,
//! one at a time ([`Takes`]).

use std::path::{Path, PathBuf};

use super::{Format, Take, Units};
use crate::error::{Error, Location, Result};

/// The mocap files that `paths` name, in order: a mocap file as itself, a folder as its mocap
/// files sorted by name, any other file as a list of paths, one per line (blank lines and lines
/// starting with `#` skipped, relative paths from the list's folder).
pub fn session_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let entries = std::fs::read_dir(p).map_err(|e| Error::io(p, e))?;
            let mut files = Vec::new();
            for entry in entries {
                let path = entry.map_err(|e| Error::io(p, e))?.path();
                if path.is_file() && Format::from_path(&path).is_some() {
                    files.push(path);
                }
            }
            if files.is_empty() {
                return Err(Error::format(p, Location::File, "the folder has no .c3d, .trc or .csv takes"));
            }
            files.sort();
            out.extend(files);
        } else if Format::from_path(p).is_some() {
            out.push(p.clone());
        } else {
            out.extend(listed(p)?);
        }
    }
    Ok(out)
}

/// The takes a list file names: every line a mocap file (by its extension), so that another
/// file given by mistake is refused at its first line rather than read as paths.
fn listed(list: &Path) -> Result<Vec<PathBuf>> {
    let bytes = std::fs::read(list).map_err(|e| Error::io(list, e))?;
    let text = String::from_utf8(bytes).map_err(|_| {
        Error::format(list, Location::File, "not a mocap file (.c3d, .trc, .csv) nor a text list of takes")
    })?;
    let folder = list.parent().unwrap_or(Path::new(""));
    let mut files = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let path = folder.join(line);
        if Format::from_path(&path).is_none() {
            let message = format!("'{line}' is not a .c3d, .trc or .csv take (a list names one take per line)");
            return Err(Error::format(list, Location::Line(n + 1), message));
        }
        files.push(path);
    }
    if files.is_empty() {
        return Err(Error::format(list, Location::File, "the list of takes names no file"));
    }
    Ok(files)
}

/// A take's clip name: its file's stem.
pub fn clip_name(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "take".into())
}

/// The takes an asset is built from, each read when it is needed, so that memory holds one take
/// and not all of them. Each becomes a clip named by the take.
pub struct Takes<'a> {
    names: Vec<String>,
    read: Box<dyn FnMut(usize) -> Result<Take> + 'a>,
}

impl<'a> Takes<'a> {
    /// One take already in memory, as the clip `name`.
    pub fn one(name: impl Into<String>, take: Take) -> Takes<'a> {
        let mut slot = Some(take);
        let read = move |_| slot.take().ok_or_else(|| Error::Invalid("a take held in memory was read twice".into()));
        Takes { names: vec![name.into()], read: Box::new(read) }
    }

    /// The takes `names` (at least one, no name twice), take `i` read by `read(i)`: a file
    /// reader whose errors name the file.
    pub fn new(names: Vec<String>, read: impl FnMut(usize) -> Result<Take> + 'a) -> Result<Takes<'a>> {
        if names.is_empty() {
            return Err(Error::Invalid("a build needs at least one take".into()));
        }
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(Error::Invalid(format!(
                    "two takes are named '{n}': each take becomes an animation named by its file's stem, so the \
                     names must differ (rename one of the files)"
                )));
            }
        }
        Ok(Takes { names, read: Box::new(read) })
    }

    /// The takes' names, in order: the clips' names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Take `i`, its coordinates declared to be in `mocap_units` when given (a layout's, for files
    /// whose unit field is wrong), then converted to `units` (the first take's) when given.
    pub fn read(&mut self, i: usize, mocap_units: Option<Units>, units: Option<Units>) -> Result<Take> {
        let mut take = (self.read)(i)?;
        if let Some(u) = mocap_units {
            take.relabel_units(u);
        }
        if let Some(u) = units {
            take.convert_units(u);
        }
        Ok(take)
    }

    /// `e` said of take `i`, unless it already names it.
    pub fn naming(&self, i: usize, e: Error) -> Error {
        if self.names.len() == 1 {
            return e;
        }
        let name = &self.names[i];
        match e {
            Error::Invalid(m) => Error::Invalid(format!("take '{name}': {m}")),
            Error::Layout { path, at, message } => {
                Error::Layout { path, at, message: format!("take '{name}': {message}") }
            }
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_folders_and_lists_name_takes_in_order() {
        let dir = std::env::temp_dir().join(format!("orthoblend-session-{}", std::process::id()));
        let takes = dir.join("takes");
        std::fs::create_dir_all(&takes).unwrap();
        for name in ["b.c3d", "a.trc", "notes.md"] {
            std::fs::write(takes.join(name), b"").unwrap();
        }
        std::fs::write(dir.join("list.txt"), "# the session\n\ntakes/b.c3d\n  takes/a.trc\n").unwrap();
        let single = dir.join("c.csv");
        let found = session_files(&[single.clone(), takes.clone(), dir.join("list.txt")]).unwrap();
        assert_eq!(
            found,
            [single, takes.join("a.trc"), takes.join("b.c3d"), dir.join("takes/b.c3d"), dir.join("takes/a.trc")]
        );
        assert_eq!(clip_name(&found[1]), "a");
        std::fs::write(dir.join("layout.toml"), "mesh_units = \"cm\"\n").unwrap();
        let e = session_files(&[dir.join("layout.toml")]).unwrap_err().to_string();
        assert!(e.contains("layout.toml: line 1") && e.contains("not a .c3d"), "{e}");
        std::fs::write(dir.join("empty.txt"), "# nothing\n").unwrap();
        let e = session_files(&[dir.join("empty.txt")]).unwrap_err().to_string();
        assert!(e.contains("empty.txt") && e.contains("names no file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
