//! The takes of one capture session, for one asset: read one at a time, stabilized onto one
//! head reference (the first take's), and one blendshape model fitted over all of them. The
//! covariance is a sum over frames, so the fit sums each take's moments as it is read and never
//! holds more than one take.

use crate::error::{Error, Result};
use crate::layout::Layout;
use crate::mocap::stabilize::{self, HeadMotion};
use crate::mocap::{Take, Units};
use crate::model::Model;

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

    /// Take `i`, in the layout's mocap units when it gives them and in the first take's units
    /// (`units`) when the session mixes them.
    pub(super) fn read(&mut self, i: usize, layout: &Layout, units: Option<Units>) -> Result<Take> {
        let mut take = (self.read)(i)?;
        if let Some(u) = layout.mocap_units {
            take.relabel_units(u);
        }
        if let Some(u) = units {
            take.convert_units(u);
        }
        Ok(take)
    }

    /// `e` said of take `i`, unless it already names it.
    pub(super) fn naming(&self, i: usize, e: Error) -> Error {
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

/// What the first pass over the takes found.
pub(super) struct Session {
    /// The model over every take, with the first take's stabilization reference.
    pub model: Model,
    /// Per take, its head motion onto the shared reference.
    pub motions: Vec<HeadMotion>,
    /// The last take read, stabilized: the second pass starts with it instead of reading it again
    /// (a build of one take reads it once).
    pub kept: Take,
}

/// The first pass: every take read, stabilized onto the first take's head reference, and its
/// moments added to the session's; then the model of their sum.
pub(super) fn fit(takes: &mut Takes, layout: &Layout) -> Result<Session> {
    let mut motions: Vec<HeadMotion> = Vec::with_capacity(takes.names.len());
    let mut sum: Option<crate::model::Moments> = None;
    let mut first: Option<(f64, Units)> = None;
    let mut kept = None;
    for i in 0..takes.names.len() {
        let mut take = takes.read(i, layout, first.map(|f| f.1))?;
        let resolved = layout.resolve(&take).map_err(|e| takes.naming(i, e))?;
        let motion = match motions.first() {
            None => stabilize::stabilize(&mut take, &resolved.stabilize),
            Some(reference) => stabilize::estimate_onto(&take, &resolved.stabilize, &reference.reference)
                .and_then(|m| stabilize::remove(&mut take, &m).map(|()| m)),
        }
        .map_err(|e| takes.naming(i, e))?;
        let centre = sum.as_ref().map(|m| m.centre.as_slice());
        let part = Model::moments(&take, &resolved.regions, centre);
        match &mut sum {
            None => sum = Some(part),
            Some(s) => s.add(&part),
        }
        first.get_or_insert((take.rate, take.units));
        motions.push(motion);
        kept = Some(take);
    }
    let (Some(sum), Some((rate, units)), Some(kept)) = (sum, first, kept) else {
        return Err(Error::Invalid("a build needs at least one take".into()));
    };
    let mut model = Model::from_sum(&sum, rate, units, layout)?;
    model.stabilization = motions.first().map(Into::into);
    Ok(Session { model, motions, kept })
}
