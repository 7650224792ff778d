//! `orthoblend build --rig`: mocap + the user's blendshape rig + layout -> the rig with the
//! capture solved for its own shapes' weights, as one more animation.

use anyhow::Result;
use std::process::ExitCode;

use orthoblend::build::{build_rig, RigOptions, RigReport};
use orthoblend::layout::Layout;
use orthoblend::output::Outputs;

use super::build::{Args, HeadMotion, Keys};
use super::Ui;

pub fn run(a: &Args, ui: &Ui) -> Result<ExitCode> {
    // Usage errors: exit 2, as bad input.
    let usage = |msg: &str| anyhow::Error::new(orthoblend::Error::Invalid(msg.into()));
    let Some(rig_path) = &a.rig else { return Err(usage("build --rig needs the rig")) };
    let keys = match a.interpolation {
        Keys::CatmullRom => Some(a.tolerance.rig().map_err(|e| usage(&e))?),
        Keys::Linear => None,
    };
    if a.preview.is_some() {
        return Err(usage("--preview draws orthoblend's own blendshapes; for a rig, use `orthoblend preview OUT.glb`"));
    }
    let files = orthoblend::mocap::session_files(&a.mocap)?;
    let [mocap] = &files[..] else {
        return Err(usage(&format!(
            "build --rig solves one take ({} given): run it once per take, or build orthoblend's own blendshapes \
             (--mesh) for one asset of many takes",
            files.len()
        )));
    };
    // A saved model (any asset's, a rig's too) brings its markers, head reference and layout.
    let saved = a.model.as_deref().map(orthoblend::gltf::read_model).transpose()?.map(|m| m.model);
    let rig = orthoblend::gltf::load_rig(rig_path, a.rig_mesh.as_deref())?;
    ui.notes(rig_path, &rig.notes);
    let suggested_path = a.suggested_layout_path();
    let mut suggested = None;
    let (layout, layout_path) = match (&a.layout, &saved) {
        (None, Some(m)) => (m.layout.clone(), a.model.as_deref().unwrap_or(mocap.as_path())),
        (None, None) => {
            let face = (&rig.face.mesh, Some(orthoblend::mocap::Units::Meters), rig_path.as_path());
            let (layout, text) = super::build::suggest_layout(a, &files, face, ui)?;
            suggested = Some(text);
            (layout, suggested_path.as_path())
        }
        (Some(p), _) => (Layout::read(p)?, p.as_path()),
    };
    let mocap_units = saved.as_ref().map_or(layout.mocap_units, |m| m.layout.mocap_units);
    let loaded = super::read_take(mocap, &a.read.options(mocap_units), ui, true)?;
    let layout_input = [layout_path].into_iter().filter(|_| suggested.is_none());
    let inputs = [mocap.as_path()].into_iter().chain(layout_input).chain(a.model.as_deref());
    let mut out = Outputs::protecting(inputs.chain(rig.files().iter().map(|p| p.as_path())));
    if let Some(text) = &suggested {
        out.write(layout_path, text.as_bytes())?;
    }
    let name = orthoblend::mocap::clip_name(mocap);
    let opts = RigOptions {
        name,
        smooth: a.smooth,
        keys,
        neutral: a.neutral,
        remove_head_motion: matches!(a.head_motion, HeadMotion::Remove),
        warn_distance: None,
        model: saved,
    };
    let bar = ui.progress(2, "solving the rig");
    let built = super::naming(build_rig(loaded.take, &rig.face, &layout, &opts), || {
        format!(
            "building {} from {}, {} and {}",
            a.output.display(),
            mocap.display(),
            rig_path.display(),
            layout_path.display()
        )
    })?;
    bar.inc(1);
    let bytes = orthoblend::gltf::write_rig_to(&mut out, &rig, &built.clip, &a.output)?;
    if let Some(p) = &a.report {
        let json = serde_json::json!({ "rig": &built.report, "bytes": bytes });
        out.write(p, &serde_json::to_vec_pretty(&json)?)?;
    }
    out.commit()?;
    bar.finish_and_clear();
    let r = &built.report;
    for w in &r.warnings {
        ui.note(w);
    }
    if rig.skinned && built.clip.head.is_some() {
        ui.note(
            "the rig's face is skinned: glTF ignores a skinned mesh's node transforms, so the head motion on node \
             'head' does not move it; animate the head joint from the head track, or use --head-motion remove",
        );
    }
    if !ui.quiet {
        print_report(r, &built.clip.name, a, bytes);
    }
    Ok(ExitCode::SUCCESS)
}

/// The binding, the solve and what was written, for the terminal.
fn print_report(r: &RigReport, clip: &str, a: &Args, bytes: u64) {
    let farthest = r.markers.iter().map(|m| m.distance * 1000.0).fold(0.0, f64::max);
    note_line!(
        "orthoblend: {} markers on the rig (farthest {farthest:.2} mm from the surface); capture x, y, z -> rig {}, \
         {}, {} at scale {:.5}",
        r.markers.len(),
        r.axes[0],
        r.axes[1],
        r.axes[2],
        r.scale
    );
    let face = if r.actor_rig { "the actor's face" } else { "another face than the actor's" };
    let origin = match r.origin {
        orthoblend::build::Origin::Rig => "from the rig's rest face",
        orthoblend::build::Origin::Neutral => "from the actor's neutral",
        orthoblend::build::Origin::Mean => "from the take's mean face",
    };
    note_line!(
        "orthoblend: shape residual {:.2} mm RMS: the rig is taken for {face}; displacements measured {origin}",
        r.shape_residual_mm
    );
    if !r.fitted_expression.is_empty() {
        let top: Vec<String> = r.fitted_expression.iter().take(5).map(|(n, w)| format!("{n} {w:.2}")).collect();
        let what = if r.neutral.is_some() { "the neutral" } else { "the take's mean" };
        note_line!(
            "orthoblend: {what} carries an expression of {} shapes on the rig ({}{}), kept out of the similarity",
            r.fitted_expression.len(),
            top.join(", "),
            if r.fitted_expression.len() > 5 { ", ..." } else { "" }
        );
    }
    note_line!(
        "orthoblend: {} of the rig's {} shapes solved (condition {:.0} at the markers; ridge {} mm², sparsity {} mm), {} held",
        r.solved.len(),
        r.shapes,
        r.condition,
        r.terms.ridge,
        r.terms.sparsity_mm,
        r.held.len()
    );
    for h in &r.held {
        let why = match h.reason {
            "layout" => "as [rig] hold says".to_string(),
            _ => {
                format!("the markers cannot see it: it moves them {:.2} mm at most beyond the other shapes", h.moves_mm)
            }
        };
        note_line!("orthoblend:   {} held at {}: {why}", h.name, h.value);
    }
    let worst: Vec<String> =
        r.residual.worst.iter().take(3).map(|(_, t, mm)| format!("{t:.2} s ({mm:.2} mm)")).collect();
    note_line!(
        "orthoblend: marker residual {:.3} mm mean, {:.3} mm p95, {:.3} mm worst; worst frames at {}",
        r.residual.mean_mm,
        r.residual.p95_mm,
        r.residual.max_mm,
        worst.join(", ")
    );
    note_line!(
        "orthoblend: {} frames solved in {:.2} s ({:.1} subsystem solves per frame, {} frames re-solved for \
         exclusive pairs, {} stopped at the iteration limit)",
        r.frames,
        r.solve_seconds,
        r.iterations_per_frame,
        r.exclusive_frames,
        r.unconverged
    );
    if r.empty_frames > 0 {
        note_line!(
            "orthoblend: {} frames without a face marker: their weights run straight between the frames around them",
            r.empty_frames
        );
    }
    if let Some(sm) = &r.smoothing {
        note_line!(
            "orthoblend: smoothing: the markers' noise is {:.3} mm, {:.0}% of it left once their curves are smoothed; \
             solved again with sparsity {:.3} mm, the fitted markers moved {:.3} mm RMS, {:.3} mm at most",
            sm.marker_noise_mm,
            100.0 * sm.noise_left,
            sm.sparsity_mm,
            sm.moved_rms_mm,
            sm.moved_max_mm
        );
    }
    if let Some(k) = &r.keys {
        super::build::print_keys(k, a.tolerance);
    }
    note_line!(
        "orthoblend: wrote {} ({bytes} bytes): the rig with animation '{clip}'{}",
        a.output.display(),
        if matches!(a.head_motion, HeadMotion::Keep) { " and the head motion on node 'head'" } else { "" }
    );
}
