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
    /// The model over every take but the last, when asked for and there are two or more: the
    /// last take is then a new take for it.
    pub trained: Option<Model>,
    /// Per take, its head motion onto the shared reference.
    pub motions: Vec<HeadMotion>,
    /// Per take, its frames.
    pub frames: Vec<usize>,
    /// The last take read, stabilized, until [`Session::revisit`] hands it on: the second pass
    /// starts with it instead of reading it again (one take is read once).
    kept: Option<Take>,
}

/// The first pass: every take read, stabilized onto the first take's head reference, and its
/// moments added to the session's; then the model of their sum (and, with `hold_out_last`, of
/// every take's but the last).
pub fn fit(takes: &mut Takes, layout: &Layout, hold_out_last: bool) -> Result<Session> {
    let count = takes.names().len();
    let mut motions: Vec<HeadMotion> = Vec::with_capacity(count);
    let (mut sum, mut before_last): (Option<super::Moments>, Option<super::Moments>) = (None, None);
    let mut first: Option<(f64, Units)> = None;
    let (mut kept, mut frames) = (None, Vec::with_capacity(count));
    for i in 0..count {
        let mut take = takes.read(i, layout.mocap_units, first.map(|f| f.1))?;
        let resolved = layout.resolve(&take).map_err(|e| takes.naming(i, e))?;
        let motion = match motions.first() {
            None => stabilize::stabilize(&mut take, &resolved.stabilize),
            Some(reference) => stabilize::estimate_onto(&take, &resolved.stabilize, &reference.reference)
                .and_then(|m| stabilize::remove(&mut take, &m).map(|()| m)),
        }
        .map_err(|e| takes.naming(i, e))?;
        let centre = sum.as_ref().map(|m| m.centre.as_slice());
        let part = Model::moments(&take, &resolved.regions, centre);
        if hold_out_last && i + 1 == count && count > 1 {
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
    Ok(Session { model, clamped, trained, motions, frames, kept })
}

/// Take `i` of `takes` as a new take for `model`: read in the model's units, its head motion
/// estimated onto the model's head reference and removed, so that it projects onto the model's
/// blendshapes as the model's own takes did. Returns the stabilized take and its head motion.
pub fn onto(model: &Model, takes: &mut Takes, i: usize) -> Result<(Take, HeadMotion)> {
    let mut take = takes.read(i, model.layout.mocap_units, Some(model.units))?;
    let resolved = model.layout.resolve(&take).map_err(|e| takes.naming(i, e))?;
    let reference = model.stabilization.as_ref().ok_or_else(|| {
        Error::Invalid("the model records no head reference, so a new take cannot share its head frame".into())
    })?;
    let motion = stabilize::estimate_onto(&take, &resolved.stabilize, &reference.reference)
        .and_then(|m| stabilize::remove(&mut take, &m).map(|()| m))
        .map_err(|e| takes.naming(i, e))?;
    Ok((take, motion))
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
