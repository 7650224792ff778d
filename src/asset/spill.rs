//! Clips kept in a scratch file instead of in memory. A build of many long takes spills each
//! clip's per-frame weights as soon as its take is projected, so that memory holds the take being
//! read and not every clip of the session; the glTF writer then reads them back one clip at a
//! time ([`ClipSource`]).

use std::borrow::Cow;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::Clip;
use crate::error::{Error, Result};

/// Where a writer finds an asset's clips, one at a time: the asset's own, held in memory, or
/// clips spilled to a scratch file and finished as they are read back.
pub trait ClipSource {
    /// How many clips there are.
    fn count(&self) -> usize;
    /// Clip `i`, whole.
    fn clip(&mut self, i: usize) -> Result<Cow<'_, Clip>>;
}

impl ClipSource for &[Clip] {
    fn count(&self) -> usize {
        self.len()
    }

    fn clip(&mut self, i: usize) -> Result<Cow<'_, Clip>> {
        self.get(i).map(Cow::Borrowed).ok_or_else(|| Error::Invalid(format!("the asset has no clip {i}")))
    }
}

/// One spilled clip: everything but its per-frame weights, and where those are in the file.
#[derive(Debug)]
struct Slot {
    clip: Clip,
    offset: u64,
    values: usize,
}

/// Clips whose per-frame weights live in an unnamed scratch file (removed by the system when it
/// is closed, whatever happens to the process), each clip kept in memory without them.
#[derive(Debug)]
pub struct ClipSpill {
    file: File,
    /// The scratch file's folder, for messages.
    folder: PathBuf,
    /// By clip index; filled in any order.
    slots: Vec<Option<Slot>>,
    end: u64,
    /// Per blendshape, the largest absolute weight over every clip pushed (frames and keys).
    peaks: Vec<f64>,
}

impl ClipSpill {
    /// An empty spill for `count` clips, its scratch file in `folder` (the output's, which has to
    /// hold the asset anyway).
    pub fn in_folder(folder: &Path, count: usize) -> Result<ClipSpill> {
        let folder = if folder.as_os_str().is_empty() { Path::new(".") } else { folder };
        let file = tempfile::tempfile_in(folder).map_err(|e| Error::io(folder, e))?;
        let slots = (0..count).map(|_| None).collect();
        Ok(ClipSpill { file, folder: folder.to_path_buf(), slots, end: 0, peaks: Vec::new() })
    }

    /// Spills clip `at`: its weights go to the file, the rest stays.
    pub fn put(&mut self, at: usize, mut clip: Clip) -> Result<()> {
        if at >= self.slots.len() {
            return Err(Error::Invalid(format!("a spill of {} clips has no clip {at}", self.slots.len())));
        }
        let peaks = clip.peak_weights();
        self.peaks.resize(peaks.len().max(self.peaks.len()), 0.0);
        self.peaks.iter_mut().zip(&peaks).for_each(|(p, &c)| *p = p.max(c));
        let values = std::mem::take(&mut clip.weights.values);
        let io = |e| Error::io(&self.folder, e);
        let mut w = std::io::BufWriter::with_capacity(1 << 16, &self.file);
        w.seek(SeekFrom::Start(self.end)).map_err(io)?;
        for block in values.chunks(1 << 14) {
            let bytes: Vec<u8> = block.iter().flat_map(|v| v.to_le_bytes()).collect();
            w.write_all(&bytes).map_err(io)?;
        }
        w.flush().map_err(io)?;
        self.slots[at] = Some(Slot { clip, offset: self.end, values: values.len() });
        self.end += values.len() as u64 * 4;
        Ok(())
    }

    /// Per blendshape, the largest absolute weight over every clip put: what a weight range
    /// has to cover.
    pub fn peak_weights(&self) -> &[f64] {
        &self.peaks
    }

    /// Clip `at`, whole, read back from the file.
    pub fn read(&self, at: usize) -> Result<Clip> {
        let slot = self.slot(at)?;
        let io = |e| Error::io(&self.folder, e);
        let mut f = &self.file;
        f.seek(SeekFrom::Start(slot.offset)).map_err(io)?;
        let mut values = Vec::with_capacity(slot.values);
        let mut bytes = vec![0u8; 1 << 16];
        let mut left = slot.values;
        while left > 0 {
            let n = left.min(bytes.len() / 4);
            f.read_exact(&mut bytes[..n * 4]).map_err(io)?;
            values.extend(bytes[..n * 4].chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])));
            left -= n;
        }
        let mut clip = slot.clip.clone();
        clip.weights.values = values;
        Ok(clip)
    }

    /// How many clips the spill is for.
    pub fn count(&self) -> usize {
        self.slots.len()
    }

    fn slot(&self, at: usize) -> Result<&Slot> {
        self.slots
            .get(at)
            .and_then(Option::as_ref)
            .ok_or_else(|| Error::Invalid(format!("clip {at} was never spilled")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Weights;

    fn clip(name: &str, frames: usize, seed: f32) -> Clip {
        let names = vec!["jaw_1".to_string(), "jaw_2".to_string(), "eye_1".to_string()];
        let values = (0..frames * 3).map(|i| (i as f32 * 0.37 + seed).sin() * 2.5).collect();
        Clip { name: name.into(), weights: Weights { names, frames, values }, curve: None, rate: 60.0, head: None }
    }

    #[test]
    fn clips_come_back_as_they_were_put_in_any_order() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (clip("a", 70_000, 0.0), clip("b", 3, 1.0));
        let mut spill = ClipSpill::in_folder(dir.path(), 2).unwrap();
        spill.put(1, b.clone()).unwrap();
        spill.put(0, a.clone()).unwrap();
        for (i, c) in [a.clone(), b.clone()].iter().enumerate() {
            let back = spill.read(i).unwrap();
            assert_eq!((back.name.as_str(), back.weights.frames), (c.name.as_str(), c.weights.frames));
            assert_eq!(back.weights.values, c.weights.values);
        }
        let peaks: Vec<f64> = (0..3).map(|j| a.peak_weights()[j].max(b.peak_weights()[j])).collect();
        assert_eq!(spill.peak_weights(), &peaks[..]);
        // Nothing is left in the folder: the scratch file has no name.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        assert!(spill.read(2).is_err());
    }
}
