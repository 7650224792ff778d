//! A clip finished for its asset. Once the face is known, each clip's weights are turned with
//! the blendshapes whose sign the build turned, the clip gains the head motion in the mesh frame,
//! and its weights move into the stored range. A clip held in memory is finished in place; a
//! build of many long takes keeps its clips in a scratch file ([`ClipSpill`]) and finishes each
//! as the writer reads it back ([`SpilledClips`]). Both give the same clip, bit for bit.

use std::borrow::Cow;
use std::path::Path;

use super::{animation, orient};
use crate::asset::{Clip, ClipSource, ClipSpill, UnitRange};
use crate::error::Result;
use crate::mesh::Similarity;
use crate::mocap::stabilize::HeadMotion;

/// What finishing does to every clip of one build.
#[derive(Debug, Clone, Default)]
pub(super) struct Finish {
    /// Weight indices of the blendshapes whose sign the build turned.
    pub(super) flipped: Vec<usize>,
    /// The capture-to-mesh similarity and metres per mesh unit for the head motion; none: the
    /// head motion is left out.
    pub(super) head: Option<(Similarity, f32)>,
    /// The unit range of each blendshape, when the asset stores weights in it.
    pub(super) ranges: Option<Vec<UnitRange>>,
}

impl Finish {
    /// Finishes `clip`, whose take moved the head by `motion`.
    pub(super) fn apply(&self, clip: &mut Clip, motion: &HeadMotion) {
        orient::flip(clip, &self.flipped);
        clip.head = self.head.as_ref().map(|(s, k)| animation::head_track(motion, s, *k, clip.weights.frames));
        if let Some(ranges) = &self.ranges {
            clip.to_unit_range(ranges);
        }
    }
}

/// Where a build keeps its clips as the takes are projected, in the takes' order whatever the
/// order they come in.
pub(super) enum Clips {
    Held(Vec<Option<Clip>>),
    Spilled(ClipSpill),
}

impl Clips {
    /// Room for `count` clips: in memory, or in a scratch file in `spill`.
    pub(super) fn new(count: usize, spill: Option<&Path>) -> Result<Clips> {
        Ok(match spill {
            None => Clips::Held(vec![None; count]),
            Some(folder) => Clips::Spilled(ClipSpill::in_folder(folder, count)?),
        })
    }

    /// Keeps clip `at`.
    pub(super) fn put(&mut self, at: usize, clip: Clip) -> Result<()> {
        match self {
            Clips::Held(clips) => {
                clips[at] = Some(clip);
                Ok(())
            }
            Clips::Spilled(spill) => spill.put(at, clip),
        }
    }
}

/// A build's clips in a scratch file, each finished as it is read back: what
/// [`crate::gltf::write_clips_to`] writes with memory for one clip, however many takes there are.
#[derive(Debug)]
pub struct SpilledClips {
    spill: ClipSpill,
    motions: Vec<HeadMotion>,
    finish: Finish,
}

impl SpilledClips {
    pub(super) fn new(spill: ClipSpill, motions: Vec<HeadMotion>, finish: Finish) -> SpilledClips {
        SpilledClips { spill, motions, finish }
    }
}

impl ClipSource for SpilledClips {
    fn count(&self) -> usize {
        self.spill.count()
    }

    fn clip(&mut self, i: usize) -> Result<Cow<'_, Clip>> {
        let mut clip = self.spill.read(i)?;
        let motion = self.motions.get(i).ok_or_else(|| {
            crate::error::Error::Invalid(format!("clip {i} has no head motion among {}", self.motions.len()))
        })?;
        self.finish.apply(&mut clip, motion);
        Ok(Cow::Owned(clip))
    }
}
