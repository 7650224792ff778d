//! The takes of a capture session as the command line names them: files, folders of takes, and
//! lists of takes (a text file with one path per line).

use std::path::{Path, PathBuf};

use super::Format;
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

/// The takes a list file names.
fn listed(list: &Path) -> Result<Vec<PathBuf>> {
    let bytes = std::fs::read(list).map_err(|e| Error::io(list, e))?;
    let text = String::from_utf8(bytes).map_err(|_| {
        Error::format(list, Location::File, "not a mocap file (.c3d, .trc, .csv) nor a text list of takes")
    })?;
    let folder = list.parent().unwrap_or(Path::new(""));
    let files: Vec<PathBuf> =
        text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).map(|l| folder.join(l)).collect();
    if files.is_empty() {
        return Err(Error::format(list, Location::File, "the list of takes names no file"));
    }
    Ok(files)
}

/// A take's clip name: its file's stem.
pub fn clip_name(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "take".into())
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
        std::fs::write(dir.join("empty.txt"), "# nothing\n").unwrap();
        let e = session_files(&[dir.join("empty.txt")]).unwrap_err().to_string();
        assert!(e.contains("empty.txt") && e.contains("names no file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
