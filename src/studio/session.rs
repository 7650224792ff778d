//! One editing session: the asset, the operations so far and the propagation settings, with
//! undo and redo. The session's result is always `edit::edit` of its operations, so what the
//! studio saves is what `orthoblend edit` writes given the same operations (the session's
//! [`Session::command`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::groups::{self, RegionInfo};
use crate::asset::TargetMap;
use crate::error::{Error, Result};
use crate::gltf::{Imported, Posed};
use crate::mocap::Format;
use crate::model::{checked_shrinkage, Estimate, Estimator};
use crate::model::{Interpolation, Track};
use crate::output::Outputs;
use crate::roundtrip::edit::{self, EditReport, Op};
use crate::roundtrip::reconstruct::{self, PropagateOptions};

mod mesh;
pub mod recovery;

pub use recovery::{Recovery, RecoveryView};

/// How edits propagate: the options of `edit --propagate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Propagate the edits through the hierarchy.
    pub propagate: bool,
    /// How each node re-estimates the edit.
    pub estimator: Estimator,
    /// The conditional estimator's shrinkage (`--shrinkage`); `None` is the model's own.
    #[serde(default)]
    pub shrinkage: Option<f64>,
    /// Regions locked in place while propagating (`--constrain`).
    pub locked: Vec<String>,
    /// A weight that moves by more than this (sigmas) is an edit (`--edit-tolerance`).
    pub tolerance: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            propagate: false,
            estimator: Estimator::Projection,
            shrinkage: None,
            locked: Vec::new(),
            tolerance: 1e-3,
        }
    }
}

/// What undo and redo step through.
#[derive(Debug, Clone, PartialEq)]
struct State {
    ops: Vec<Op>,
    settings: Settings,
}

/// An operation as the page and the command line spell it: `kind` is the flag of
/// `orthoblend edit` without `--`, `spec` its argument.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpSpec {
    /// `set`, `offset`, `scale`, `key` or `delete`.
    pub kind: String,
    /// The flag's argument, e.g. `jaw_1=2@1.5..2`.
    pub spec: String,
}

/// What the page needs to lay itself out, besides the binary arrays.
#[derive(Debug, Clone, Serialize)]
pub struct Info {
    /// The asset edited.
    pub input: PathBuf,
    /// The reference the captured values come from, when given.
    pub reference: Option<PathBuf>,
    /// The asset's target names, in target order (the columns of the weight arrays).
    pub names: Vec<String>,
    /// The model's regions, or a rig's shapes grouped by name.
    pub regions: Vec<RegionInfo>,
    /// What the weights are in: `sigma` (orthoblend's blendshapes: sigmas of the capture) or
    /// `weight` (a rig's own weights).
    pub unit: &'static str,
    /// Per target, the range its slider and curve span: -4 to 4 sigmas, or a rig shape's range.
    pub ranges: Vec<[f64; 2]>,
    /// Per target, what +1 sigma does ("JAW8 moves 5.7 mm down and 4.1 mm back"); none for a
    /// rig's shapes, whose names say it.
    pub descriptions: Vec<Option<String>>,
    /// Whether edits can propagate through the hierarchy (orthoblend's blendshapes; a rig's
    /// shapes have none).
    pub propagation: bool,
    /// The model's own shrinkage for the conditional estimator (what `None` in [`Settings`] is).
    pub shrinkage: f64,
    /// Hierarchy nodes: name and the regions under each.
    pub nodes: Vec<(String, Vec<String>)>,
    /// Frames of the timeline (the capture's rate over the animation).
    pub frames: usize,
    /// The capture's rate (Hz).
    pub rate: f64,
    /// The default ease of a slider's edit at a frame (s): it blends in and out over this on
    /// either side of the frame, so the curve changes by at most 0.19 of the edit between two
    /// frames or keys.
    pub frame_ease: f64,
    /// Vertices, triangles and markers of the mesh arrays.
    pub vertices: usize,
    /// Triangles.
    pub triangles: usize,
    /// Marker points (0 when the asset has none).
    pub markers: usize,
    /// Whether the head node is animated.
    pub head_motion: bool,
    /// The animation edited.
    pub animation: String,
    /// Every animation of the file: the clips the page can switch to.
    pub animations: Vec<String>,
    /// What the reader noticed about the file.
    pub notes: Vec<String>,
}

/// The session as the page shows it.
#[derive(Debug, Clone, Serialize)]
pub struct View {
    /// Changes whenever the result does.
    pub version: u64,
    /// The operations, in order.
    pub ops: Vec<OpSpec>,
    /// Propagation settings.
    pub settings: Settings,
    /// Whether undo and redo have anything to do.
    pub can_undo: bool,
    /// See `can_undo`.
    pub can_redo: bool,
    /// Whether some edits are not yet in a saved file.
    pub unsaved: bool,
    /// The `orthoblend edit` arguments that write the same asset (after the input and `-o`).
    pub command: Vec<String>,
    /// What the last edit did.
    pub report: EditReport,
    /// Where the unsaved edits are kept, and a recovery found at the start that waits for an
    /// answer.
    pub recovery: Option<RecoveryView>,
}

/// How to open a session.
#[derive(Debug, Clone, Copy, Default)]
pub struct Open<'a> {
    /// The asset whose weights are the captured values shown beside the edit (default: the
    /// input's own).
    pub reference: Option<&'a Path>,
    /// The animation to edit (default: the one that drives the face's weights).
    pub animation: Option<&'a str>,
    /// Take the model from this asset, for inputs a tool dropped it from.
    pub model: Option<&'a Path>,
}

/// An editing session over one asset.
pub struct Session {
    imported: Imported,
    reference: Option<PathBuf>,
    model: Option<PathBuf>,
    posed: Posed,
    /// The captured weights, `frames x width` sigmas (from the reference when given).
    original: Vec<f32>,
    frames: usize,
    rate: f64,
    state: State,
    undo: Vec<State>,
    redo: Vec<State>,
    gesture: Option<u64>,
    result: Track,
    report: EditReport,
    version: u64,
    /// The edit last saved and where: a clip opened next comes from that file.
    saved: Option<(State, PathBuf)>,
    /// Where the unsaved edits are kept.
    recovery: Option<recovery::Keeper>,
    /// A recovery found at the start, not yet recovered or discarded.
    pending: Option<Recovery>,
}

impl Session {
    /// Opens `input` as `opts` say.
    pub fn open(input: &Path, opts: &Open) -> Result<Session> {
        let model = opts.model.map(crate::gltf::read_model).transpose()?;
        let imported = crate::gltf::import_with_model(input, opts.animation, model)?;
        // Saving rewrites the file: one that could not be is refused before any edit is made.
        imported.source.rewritable()?;
        let reference = opts.reference;
        let posed = Posed::from_source(&imported.source, Some(imported.animation.as_str()).filter(|a| !a.is_empty()))?;
        let rate = imported.take_frames().1;
        let frames = reconstruct::frame_count(&imported, rate)?;
        let original = match reference {
            None => sample(&imported.weights, frames, rate),
            Some(r) => {
                let reference = crate::gltf::import_reference(r, &imported.animation, Some(imported.model.clone()))?;
                let index = TargetMap::new(&imported.names, &reference.names).of_blendshape;
                let theirs = sample(&reference.weights, frames, rate);
                let (w, wr) = (imported.names.len(), reference.names.len());
                (0..frames * w).map(|i| index[i % w].map_or(0.0, |j| theirs[(i / w) * wr + j])).collect()
            }
        };
        let state = State { ops: Vec::new(), settings: Settings::default() };
        let (result, report) = edit::edit(&imported, &[], None)?;
        Ok(Session {
            reference: reference.map(Path::to_path_buf),
            model: opts.model.map(Path::to_path_buf),
            imported,
            posed,
            original,
            frames,
            rate,
            state,
            undo: Vec::new(),
            redo: Vec::new(),
            gesture: None,
            result,
            report,
            version: 0,
            saved: None,
            recovery: None,
            pending: None,
        })
    }

    /// Whether there are edits that no save has written: the edit differs from the one last
    /// saved (or, before a save, has an operation). An undo back to what was saved is saved.
    pub fn unsaved(&self) -> bool {
        match &self.saved {
            Some((state, _)) => *state != self.state,
            None => !self.state.ops.is_empty(),
        }
    }

    /// Opens another clip of the asset for editing, refused while the edits of this one are
    /// unsaved (a session edits one clip). After a save, the clip comes from the file saved, so
    /// a later save holds the edits of both; its captured values still come from the original.
    pub fn switch(&mut self, animation: &str) -> Result<()> {
        self.no_pending()?;
        if animation == self.imported.animation {
            return Ok(());
        }
        if self.unsaved() {
            return Err(Error::Invalid(format!(
                "the edits of '{}' are not saved: save or undo them before opening '{animation}'",
                self.imported.animation
            )));
        }
        let input = self.input().to_path_buf();
        let source = self.saved.as_ref().map_or(input.clone(), |s| s.1.clone());
        let reference = self.reference.clone().or_else(|| (source != input).then_some(input));
        let model = self.model.clone();
        let opts = Open { reference: reference.as_deref(), animation: Some(animation), model: model.as_deref() };
        let mut next = Session::open(&source, &opts)?;
        next.version = self.version + 1;
        let keeper = self.recovery.take();
        *self = next;
        if let Some(k) = keeper {
            // The edits from here on apply to the file the clip came from.
            self.keep_recovery(k.path, &k.asset)?;
        }
        Ok(())
    }

    /// The asset edited.
    pub fn input(&self) -> &Path {
        &self.imported.source.path
    }

    /// The files the session read (the asset, its external buffers, the reference, the model).
    pub fn inputs(&self) -> Vec<PathBuf> {
        let mut v = self.imported.source.files.clone();
        v.extend(self.reference.clone());
        v.extend(self.model.clone());
        v
    }

    /// The page's layout data.
    pub fn info(&self) -> Info {
        let m = &self.imported.model.model;
        let rig = self.imported.model.rig.as_ref();
        let ranges = self
            .imported
            .targets
            .of_target
            .iter()
            .map(|b| match (rig, b) {
                (Some(r), Some(j)) => r.bounds[*j],
                (Some(_), None) => [0.0, 1.0],
                (None, _) => [-4.0, 4.0],
            })
            .collect();
        let nodes = m
            .nodes
            .iter()
            .map(|n| (n.space.name.clone(), n.space.regions.iter().map(|&r| m.regions[r].name.clone()).collect()))
            .collect();
        Info {
            input: self.input().to_path_buf(),
            reference: self.reference.clone(),
            names: self.imported.names.clone(),
            regions: groups::regions(&self.imported),
            unit: if rig.is_some() { "weight" } else { "sigma" },
            ranges,
            descriptions: self.descriptions(),
            propagation: rig.is_none(),
            shrinkage: self.imported.model.model.shrinkage,
            nodes,
            frames: self.frames,
            rate: self.rate,
            frame_ease: frame_ease(&self.imported.weights.times, self.rate),
            vertices: self.posed.vertices(),
            triangles: self.posed.triangles.len(),
            markers: self.posed.markers.as_ref().map_or(0, |p| p.base.len() / 3),
            head_motion: self.imported.head_rotation.is_some() || self.imported.head_translation.is_some(),
            animation: self.imported.animation.clone(),
            animations: self.imported.animations.clone(),
            notes: self.imported.warnings.clone(),
        }
    }

    /// What each target's +1 sigma does, in the order of the weights.
    fn descriptions(&self) -> Vec<Option<String>> {
        let m = &self.imported.model;
        let motions =
            if m.rig.is_some() { Vec::new() } else { crate::asset::motion::shape_motions(&m.model, &m.similarity) };
        let of = |name: &String| motions.iter().find(|x| &x.name == name).map(crate::asset::motion::describe);
        self.imported.names.iter().map(of).collect()
    }

    /// The session as the page shows it.
    pub fn view(&self) -> View {
        View {
            version: self.version,
            ops: self.state.ops.iter().map(spec).collect(),
            settings: self.state.settings.clone(),
            can_undo: !self.undo.is_empty(),
            can_redo: !self.redo.is_empty(),
            unsaved: self.unsaved(),
            command: self.command(),
            report: self.report.clone(),
            recovery: self.recovery(),
        }
    }

    /// The `orthoblend edit` arguments (after `INPUT -o OUTPUT`) that write what
    /// [`Session::save`] writes.
    pub fn command(&self) -> Vec<String> {
        let mut args = Vec::new();
        for op in &self.state.ops {
            let (kind, spec) = op.spec();
            args.push(format!("--{kind}"));
            args.push(spec);
        }
        let s = &self.state.settings;
        if s.propagate {
            args.push("--propagate".into());
            if !s.locked.is_empty() {
                args.push("--constrain".into());
                args.push(s.locked.join(","));
            }
            if s.estimator != Estimator::Projection {
                args.extend(["--estimator".into(), "conditional".into()]);
                if let Some(v) = s.shrinkage {
                    args.extend(["--shrinkage".into(), v.to_string()]);
                }
            }
            if s.tolerance != Settings::default().tolerance {
                args.extend(["--edit-tolerance".into(), s.tolerance.to_string()]);
            }
        }
        args
    }

    /// Adds an operation. Operations of one `gesture` (a slider drag, a key drag) replace each
    /// other, so the gesture is one step of undo.
    pub fn apply(&mut self, op: &OpSpec, gesture: Option<u64>) -> Result<()> {
        if !Op::KINDS.contains(&op.kind.as_str()) {
            return Err(Error::Invalid(format!(
                "unknown operation '{}' (expected one of {})",
                op.kind,
                Op::KINDS.join(", ")
            )));
        }
        self.no_pending()?;
        let parsed = Op::parse(&op.kind, &op.spec)?;
        let mut next = self.state.clone();
        let same = gesture.is_some() && gesture == self.gesture && !next.ops.is_empty();
        match next.ops.last_mut() {
            Some(last) if same => *last = parsed,
            _ => next.ops.push(parsed),
        }
        self.change(next, !same)?;
        self.gesture = gesture;
        Ok(())
    }

    /// Changes the propagation settings.
    pub fn set(&mut self, settings: Settings) -> Result<()> {
        if self.imported.model.rig.is_some() && (settings.propagate || !settings.locked.is_empty()) {
            let path = &self.imported.source.path;
            return Err(crate::roundtrip::no_propagation_on_rig(path, "the studio edits a rig's shapes without it"));
        }
        self.no_pending()?;
        let m = &self.imported.model.model;
        for r in &settings.locked {
            m.region(r)?;
        }
        if !(settings.tolerance.is_finite() && settings.tolerance >= 0.0) {
            return Err(Error::Invalid(format!("edit tolerance {} is not a non-negative number", settings.tolerance)));
        }
        settings.shrinkage.map(checked_shrinkage).transpose()?;
        let mut next = self.state.clone();
        next.settings = settings;
        self.gesture = None;
        if next == self.state {
            return Ok(());
        }
        self.change(next, true)
    }

    /// Steps back one change; false when there is none.
    pub fn undo(&mut self) -> Result<bool> {
        self.step(true)
    }

    /// Steps forward one undone change; false when there is none.
    pub fn redo(&mut self) -> Result<bool> {
        self.step(false)
    }

    fn step(&mut self, back: bool) -> Result<bool> {
        self.no_pending()?;
        self.gesture = None;
        let popped = if back { self.undo.pop() } else { self.redo.pop() };
        let Some(target) = popped else { return Ok(false) };
        let now = self.state.clone();
        if let Err(e) = self.change(target.clone(), false) {
            (if back { &mut self.undo } else { &mut self.redo }).push(target);
            return Err(e);
        }
        (if back { &mut self.redo } else { &mut self.undo }).push(now);
        Ok(true)
    }

    fn change(&mut self, next: State, record: bool) -> Result<()> {
        let opts = next.settings.propagate.then(|| PropagateOptions {
            constrain: next.settings.locked.clone(),
            estimate: Estimate { estimator: next.settings.estimator, shrinkage: next.settings.shrinkage },
            tolerance: next.settings.tolerance,
        });
        let (result, report) = edit::edit(&self.imported, &next.ops, opts.as_ref())?;
        if record {
            self.undo.push(std::mem::replace(&mut self.state, next));
            self.redo.clear();
        } else {
            self.state = next;
        }
        self.result = result;
        self.report = report;
        self.version += 1;
        self.keep();
        Ok(())
    }

    /// The edited weights at every frame, `frames x targets` sigmas.
    pub fn weights(&self) -> Vec<f32> {
        sample(&self.result, self.frames, self.rate)
    }

    /// Frames of the timeline.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The edited weights at frame `f` (sigmas, one per target).
    pub fn weights_at(&self, f: usize) -> Vec<f32> {
        let mut v = vec![0.0; self.result.width];
        self.result.eval(f as f64 / self.rate, &mut v);
        v.into_iter().map(|x| x as f32).collect()
    }

    /// The captured weights at every frame, `frames x targets` sigmas.
    pub fn original(&self) -> &[f32] {
        &self.original
    }

    /// The edited track's keys for the targets `names`: key times and, per name, the values.
    pub fn keys(&self, names: &[String]) -> Result<Keys> {
        let t = &self.result;
        let values = names
            .iter()
            .map(|n| {
                let c = self
                    .imported
                    .names
                    .iter()
                    .position(|x| x == n)
                    .ok_or_else(|| Error::Invalid(format!("no blendshape '{n}' in the asset")))?;
                Ok((0..t.times.len()).map(|k| t.values[t.slot(k, 1, c)]).collect())
            })
            .collect::<Result<Vec<Vec<f32>>>>()?;
        Ok(Keys {
            times: t.times.clone(),
            interpolation: match t.interpolation {
                Interpolation::Step => "STEP",
                Interpolation::Linear => "LINEAR",
                Interpolation::CubicSpline => "CUBICSPLINE",
            },
            values,
        })
    }

    /// Writes the edited asset to `path` (refusing the inputs unless `in_place`).
    pub fn save(&mut self, path: &Path, in_place: bool) -> Result<()> {
        let mut out = self.outputs(in_place);
        crate::gltf::write_weights_to(&mut out, &self.imported, &self.result, path)?;
        out.commit()?;
        self.saved = Some((self.state.clone(), path.to_path_buf()));
        self.keep();
        Ok(())
    }

    /// Writes the edited take as mocap, as `orthoblend reconstruct` of the saved asset does.
    pub fn export(&self, path: &Path, format: Option<Format>) -> Result<(usize, usize)> {
        let format = Format::resolve(path, format)?;
        // What `reconstruct` of the saved asset computes: the weights as the file keeps them.
        let stored = self.imported.as_stored(&self.result);
        let weights = reconstruct::sample_track(&self.imported, &stored, self.rate, self.frames);
        let take = reconstruct::markers(&self.imported, &weights, self.rate);
        let mut out = self.outputs(false);
        crate::mocap::write_to(&mut out, path, &take, Some(format))?;
        out.commit()?;
        Ok((take.frames, take.markers()))
    }

    fn outputs(&self, in_place: bool) -> Outputs {
        let inputs = self.inputs();
        let mut out = Outputs::protecting(inputs.iter().map(PathBuf::as_path));
        out.in_place_flag("'over the input' (in_place)");
        if in_place {
            out.allow_in_place();
        }
        out
    }
}

/// Keys of some of the edited track's curves.
#[derive(Debug, Clone, Serialize)]
pub struct Keys {
    /// Key times (s).
    pub times: Vec<f32>,
    /// `STEP`, `LINEAR` or `CUBICSPLINE`.
    pub interpolation: &'static str,
    /// Per requested name, the value at each key (sigmas).
    pub values: Vec<Vec<f32>>,
}

fn spec(op: &Op) -> OpSpec {
    let (kind, spec) = op.spec();
    OpSpec { kind: kind.to_string(), spec }
}

/// The ease of a frame edit (s): eight of the track's median key spacing and eight frames of
/// `rate`, at least a quarter of a second. A smoothstep over `E` changes by at most `1.5 dt / E`
/// of the edit over a step `dt`: 0.19 of it between two keys or frames.
fn frame_ease(times: &[f32], rate: f64) -> f64 {
    let mut gaps: Vec<f64> = times.windows(2).map(|w| (w[1] - w[0]) as f64).filter(|&d| d > 0.0).collect();
    gaps.sort_by(f64::total_cmp);
    let key = gaps.get(gaps.len() / 2).copied().unwrap_or(0.0);
    let frame = if rate > 0.0 { 1.0 / rate } else { 0.0 };
    let e = (8.0 * key).max(8.0 * frame).max(0.25);
    (e * 100.0).ceil() / 100.0
}

/// A track at every frame of `rate`, `frames x width`.
fn sample(track: &Track, frames: usize, rate: f64) -> Vec<f32> {
    let w = track.width;
    let mut out = vec![0f32; frames * w];
    let mut v = vec![0.0; w];
    for (f, row) in out.chunks_exact_mut(w.max(1)).enumerate() {
        // As weights_at: the same times, so a frame's weights agree whichever way they came.
        track.eval(f as f64 / rate, &mut v);
        for (o, x) in row.iter_mut().zip(&v) {
            *o = *x as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::frame_ease;

    #[test]
    fn a_frame_edit_eases_over_eight_keys_or_frames_and_at_least_a_quarter_second() {
        let every = |n: usize, dt: f32| (0..n).map(|k| k as f32 * dt).collect::<Vec<f32>>();
        // A key per frame at 120 Hz: the quarter second (30 frames).
        assert_eq!(frame_ease(&every(600, 1.0 / 120.0), 120.0), 0.25);
        // At 24 Hz eight frames are a third of a second.
        assert_eq!(frame_ease(&every(100, 1.0 / 24.0), 24.0), 0.34);
        // Keys every tenth of a second on a 120 Hz take: eight of their spacing.
        assert_eq!(frame_ease(&every(50, 0.1), 120.0), 0.8);
        // A smoothstep over the ease changes by at most 1.5 dt / E between two keys: under a quarter.
        for (dt, rate) in [(1.0 / 24.0, 24.0), (1.0 / 30.0, 30.0), (0.1, 120.0)] {
            assert!(1.5 * dt / frame_ease(&every(50, dt as f32), rate) <= 0.25);
        }
        // One key, or none: the frames decide.
        assert_eq!(frame_ease(&[0.0], 60.0), 0.25);
        assert_eq!(frame_ease(&[], 0.0), 0.25);
    }
}
