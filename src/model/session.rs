//! One model over the takes of a capture session: each take stabilized onto one head reference
//! (the first take's), and the model fitted once on the sum of the takes' moments. The covariance
//! is a sum over frames, so the fit adds each take's moments as it is read and never holds more
//! than one take.

use super::Model;
use crate::error::{Error, Result};
use crate::layout::Layout;
use crate::mocap::stabilize::{self, HeadMotion};
use crate::mocap::{Take, Takes, Units};

/// What the first pass over the takes found.
pub struct Session {
    /// The model over every take, with the first take's stabilization reference.
    pub model: Model,
    /// Per node of `model`, the share of its covariance's variance clamped (see
    /// [`super::Holdout::clamped`]).
    pub clamped: Vec<f64>,
    /// When asked for, the model over every take but the last (or, of a single take, over its
    /// first 80%): the rest is then new to it.
    pub trained: Option<Model>,
    /// Per take, its head motion onto the shared reference.
    pub motions: Vec<HeadMotion>,
    /// Per take, its frames.
    pub frames: Vec<usize>,
    /// The last take's first frame that `trained` has not seen (0 of two takes or more).
    pub held_out_from: usize,
    /// The last take read, stabilized, until [`Session::revisit`] hands it on: the second pass
    /// starts with it instead of reading it again (one take is read once).
    kept: Option<Take>,
}

/// The first pass: every take read, stabilized onto the first take's head reference, and its
/// moments added to the session's; then the model of their sum (and, with `hold_out`, of
/// every take's but the last, or of a single take's first 80%).
pub fn fit(takes: &mut Takes, layout: &Layout, hold_out: bool) -> Result<Session> {
    let count = takes.names().len();
    let mut motions: Vec<HeadMotion> = Vec::with_capacity(count);
    let (mut sum, mut before_last): (Option<super::Moments>, Option<super::Moments>) = (None, None);
    let mut first: Option<(f64, Units)> = None;
    let (mut kept, mut frames, mut held_out_from) = (None, Vec::with_capacity(count), 0);
    for i in 0..count {
        // The take before is no longer needed: it goes before the next one is read.
        drop(kept.take());
        let mut take = takes.read(i, layout.mocap_units, first.map(|f| f.1))?;
        let resolved = layout.resolve(&take).map_err(|e| takes.naming(i, e))?;
        let motion = match motions.first() {
            None => stabilize::stabilize(&mut take, &resolved.stabilize),
            Some(reference) => stabilize::estimate_onto(&take, &resolved.stabilize, &reference.reference)
                .and_then(|m| stabilize::remove(&mut take, &m).map(|()| m)),
        }
        .map_err(|e| takes.naming(i, e))?;
        let centre = sum.as_ref().map(|m| m.centre.as_slice());
        let split = super::holdout_split(take.frames, 0.8).ok().filter(|_| hold_out && count == 1);
        let part = match split {
            // One take: its first part and the rest, about the same centre, in one pass.
            Some(split) => {
                let (first, all) = super::pca::split_moments(&take, &resolved.regions, split, centre);
                (before_last, held_out_from) = (Some(first), split);
                all
            }
            None => Model::moments(&take, &resolved.regions, centre),
        };
        if hold_out && i + 1 == count && count > 1 {
            before_last = sum.clone();
        }
        match &mut sum {
            None => sum = Some(part),
            Some(s) => s.add(&part),
        }
        first.get_or_insert((take.rate, take.units));
        motions.push(motion);
        frames.push(take.frames);
        kept = Some(take);
    }
    let (Some(sum), Some((rate, units))) = (sum, first) else {
        return Err(Error::Invalid("a session needs at least one take".into()));
    };
    let (mut model, clamped) = Model::from_sum(&sum, rate, units, layout)?;
    model.stabilization = motions.first().map(Into::into);
    let trained = before_last.map(|m| Model::from_sum(&m, rate, units, layout)).transpose()?;
    let trained = trained.map(|(mut t, _)| {
        t.stabilization.clone_from(&model.stabilization);
        t
    });
    Ok(Session { model, clamped, trained, motions, frames, held_out_from, kept })
}

/// Take `i` of `takes` as a new take for `model`: read in the model's units, its head motion
/// estimated onto the model's head reference and removed, so that it projects onto the model's
/// blendshapes as the model's own takes did. Returns the stabilized take and its head motion.
pub fn onto(model: &Model, takes: &mut Takes, i: usize) -> Result<(Take, HeadMotion)> {
    let mut take = takes.read(i, model.layout.mocap_units, Some(model.units))?;
    let motion = stabilize_onto(model, &mut take).map_err(|e| takes.naming(i, e))?;
    Ok((take, motion))
}

/// Removes the head motion of `take` (in the model's units), estimated onto `model`'s head
/// reference, and returns it: the take then meets the model as the model's own takes did.
pub fn stabilize_onto(model: &Model, take: &mut Take) -> Result<HeadMotion> {
    let resolved = model.layout.resolve(take)?;
    let reference = model.stabilization.as_ref().ok_or_else(|| {
        Error::Invalid("the model records no head reference, so a new take cannot share its head frame".into())
    })?;
    let motion = stabilize::estimate_onto(take, &resolved.stabilize, &reference.reference)?;
    stabilize::remove(take, &motion)?;
    Ok(motion)
}

/// An RMS figure over the takes, each `(rms, frames)` weighted by its frames; 0 with no frames.
pub fn pooled_rms(takes: impl Iterator<Item = (f64, usize)> + Clone) -> f64 {
    let frames: usize = takes.clone().map(|t| t.1).sum();
    let sum: f64 = takes.map(|(rms, frames)| rms * rms * frames as f64).sum();
    if frames == 0 {
        0.0
    } else {
        (sum / frames as f64).sqrt()
    }
}

impl Session {
    /// Chooses the model's shrinkage on the frames `trained` has not seen
    /// ([`super::choose_shrinkage`]) and stores it in `model`: `None` when nothing was held out.
    pub fn choose_shrinkage(&mut self) -> Result<Option<super::ShrinkageChoice>> {
        let (Some(trained), Some(take)) = (&self.trained, &self.kept) else { return Ok(None) };
        let choice = super::choose_shrinkage(trained, take, self.held_out_from)?;
        self.model.shrinkage = choice.best;
        Ok(Some(choice))
    }

    /// The second pass: every take again, stabilized as the first pass found it, handed to `f`
    /// with its index; the take kept from the first pass first, then the others read again in
    /// order, one at a time.
    pub fn revisit(
        &mut self,
        takes: &mut Takes,
        layout: &Layout,
        mut f: impl FnMut(&Session, usize, &Take) -> Result<()>,
    ) -> Result<()> {
        let count = takes.names().len();
        let kept = self.kept.take();
        if let Some(take) = kept {
            f(self, count - 1, &take)?;
        }
        for at in 0..count - 1 {
            let mut take = takes.read(at, layout.mocap_units, Some(self.model.units))?;
            stabilize::remove(&mut take, &self.motions[at]).map_err(|e| takes.naming(at, e))?;
            f(self, at, &take)?;
        }
        Ok(())
    }
}
