//! The one binary buffer of a written glTF file, and the container around it. The buffer is
//! built in memory, or, for an asset whose clips are too many to hold together, written to an
//! unnamed scratch file beside the output as it grows and copied into the file at the end.

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::output::Outputs;

/// The binary buffer as the writer appends to it. A write error on the scratch file is kept and
/// reported by [`Sink::finish`], so that appending stays infallible.
pub(crate) enum Sink {
    /// In memory.
    Held(Vec<u8>),
    /// In a scratch file.
    Spilled { w: BufWriter<File>, len: u64, folder: PathBuf, error: Option<std::io::Error> },
}

/// The finished buffer: bytes, or the scratch file holding them.
pub(crate) enum Buffer {
    /// In memory.
    Held(Vec<u8>),
    /// `len` bytes at the start of the file.
    Spilled(File, u64),
}

impl Buffer {
    /// Its length in bytes.
    pub(crate) fn len(&self) -> u64 {
        match self {
            Buffer::Held(b) => b.len() as u64,
            Buffer::Spilled(_, len) => *len,
        }
    }

    /// Copies the buffer to `w`.
    fn copy_to(&mut self, w: &mut impl Write) -> std::io::Result<()> {
        match self {
            Buffer::Held(b) => w.write_all(b),
            Buffer::Spilled(f, len) => {
                f.seek(SeekFrom::Start(0))?;
                let copied = std::io::copy(&mut (&mut *f).take(*len), w)?;
                if copied == *len {
                    Ok(())
                } else {
                    Err(std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "the scratch buffer came back short"))
                }
            }
        }
    }
}

impl Sink {
    /// A buffer in memory.
    pub(crate) fn held() -> Sink {
        Sink::Held(Vec::new())
    }

    /// A buffer in an unnamed scratch file in `folder` (gone when closed, whatever happens).
    pub(crate) fn spilled(folder: &Path) -> Result<Sink> {
        let folder = if folder.as_os_str().is_empty() { Path::new(".") } else { folder };
        let file = tempfile::tempfile_in(folder).map_err(|e| Error::io(folder, e))?;
        let w = BufWriter::with_capacity(1 << 20, file);
        Ok(Sink::Spilled { w, len: 0, folder: folder.to_path_buf(), error: None })
    }

    /// Bytes so far.
    pub(crate) fn len(&self) -> u64 {
        match self {
            Sink::Held(b) => b.len() as u64,
            Sink::Spilled { len, .. } => *len,
        }
    }

    /// Appends `bytes`.
    pub(crate) fn extend(&mut self, bytes: &[u8]) {
        match self {
            Sink::Held(b) => b.extend_from_slice(bytes),
            Sink::Spilled { w, len, error, .. } => {
                if error.is_none() {
                    if let Err(e) = w.write_all(bytes) {
                        *error = Some(e);
                    }
                }
                *len += bytes.len() as u64;
            }
        }
    }

    /// Pads with zeros to a multiple of `align` bytes.
    pub(crate) fn align(&mut self, align: u64) {
        let pad = (align - self.len() % align) % align;
        self.extend(&[0u8; 8][..pad as usize]);
    }

    /// The buffer, or the first error writing it.
    pub(crate) fn finish(self) -> Result<Buffer> {
        match self {
            Sink::Held(b) => Ok(Buffer::Held(b)),
            Sink::Spilled { w, len, folder, error } => {
                if let Some(e) = error {
                    return Err(Error::io(&folder, e));
                }
                let file = w.into_inner().map_err(|e| Error::io(&folder, e.into_error()))?;
                Ok(Buffer::Spilled(file, len))
            }
        }
    }
}

/// Writes glTF JSON and its one binary buffer: a GLB when `path` ends in `.glb`, else the JSON
/// with a `.bin` beside it (the JSON's buffer URI must already name it). Returns the bytes written.
pub(crate) fn write_container(out: &mut Outputs, path: &Path, text: Vec<u8>, bin: Vec<u8>) -> Result<u64> {
    write_buffer(out, path, text, Buffer::Held(bin))
}

/// [`write_container`] of a buffer in memory or in a scratch file.
pub(crate) fn write_buffer(out: &mut Outputs, path: &Path, mut text: Vec<u8>, mut bin: Buffer) -> Result<u64> {
    let glb = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    let io = |e| Error::io(path, e);
    let bin_len = bin.len();
    if glb {
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let total = 12 + 8 + text.len() as u64 + 8 + bin_len;
        let fits = |n: u64| u32::try_from(n).ok();
        let (Some(total32), Some(bin32)) = (fits(total), fits(bin_len)) else {
            return Err(Error::Invalid(format!(
                "{}: a GLB holds at most 4 GiB; this one would take {total} bytes (write .gltf)",
                path.display()
            )));
        };
        let mut head = Vec::with_capacity(28);
        head.extend_from_slice(b"glTF");
        head.extend_from_slice(&2u32.to_le_bytes());
        head.extend_from_slice(&total32.to_le_bytes());
        head.extend_from_slice(&(text.len() as u32).to_le_bytes());
        head.extend_from_slice(b"JSON");
        out.write_with(path, |w| {
            w.write_all(&head).map_err(io)?;
            w.write_all(&text).map_err(io)?;
            w.write_all(&bin32.to_le_bytes()).map_err(io)?;
            w.write_all(b"BIN\0").map_err(io)?;
            bin.copy_to(w).map_err(io)
        })?;
        Ok(total)
    } else {
        out.write(path, &text)?;
        let bin_path = path.with_extension("bin");
        out.write_with(&bin_path, |w| bin.copy_to(w).map_err(|e| Error::io(&bin_path, e)))?;
        Ok(text.len() as u64 + bin_len)
    }
}
