//! `orthoblend build --model ASSET --mocap TAKE...`: new takes of the same actor projected onto
//! an asset's model and added to it as clips, its mesh, targets and clips kept as they are.

use anyhow::Result;
use std::process::ExitCode;

use orthoblend::output::Outputs;

use super::build::Args;
use super::Ui;

/// The model an asset carries, for a build on a new mesh or new takes to meet; a rig's asset is
/// refused.
pub(super) fn saved_model(asset: &std::path::Path) -> Result<orthoblend::model::Model> {
    let model = orthoblend::gltf::read_model(asset)?;
    if model.rig.is_some() {
        anyhow::bail!(orthoblend::Error::Invalid(format!(
            "{}: drives a rig, whose weights are solved per take, not projected onto a model",
            asset.display()
        )));
    }
    Ok(model.model)
}

pub fn run(a: &Args, ui: &Ui) -> Result<ExitCode> {
    let Some(asset_path) = &a.model else {
        anyhow::bail!(orthoblend::Error::Invalid("build --model needs the asset".into()))
    };
    // What makes a face has no say over one kept as it is.
    let given = [
        ("--layout", a.layout.is_some()),
        ("--deform", a.deform.is_some()),
        ("--weights", a.weights.is_some()),
        ("--neutral", a.neutral.is_some()),
        ("--preview", a.preview.is_some()),
    ];
    if let Some((flag, _)) = given.iter().find(|g| g.1) {
        anyhow::bail!(orthoblend::Error::Invalid(format!(
            "{flag} makes a new face: adding takes to {} keeps its face as it is (give --mesh to build a new one \
             from its model)",
            asset_path.display()
        )));
    }
    let files = orthoblend::mocap::session_files(&a.mocap)?;
    let imported = orthoblend::gltf::import(asset_path, None)?;
    ui.notes(asset_path, &imported.warnings);
    let mut out = Outputs::protecting(
        files.iter().chain(&a.mocap).map(|p| p.as_path()).chain(imported.source.files.iter().map(|p| p.as_path())),
    );
    let read = a.read.options(imported.model.model.layout.mocap_units);
    let mut takes = super::session_takes(&files, &read, ui)?;
    let opts = super::build::options(a);
    let bar = ui.progress(2, "projecting");
    let sources: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
    let extended = super::naming(orthoblend::build::extend(&imported.model, &mut takes, &opts), || {
        format!("adding {} to {}", sources.join(", "), asset_path.display())
    })?;
    bar.inc(1);
    let written = orthoblend::gltf::add_clips_to(&mut out, &imported, &extended.clips, a.replace, &a.output)?;
    if let Some(p) = &a.report {
        let json = serde_json::json!({ "extend": &extended.report, "written": &written });
        out.write(p, &serde_json::to_vec_pretty(&json)?)?;
    }
    out.commit()?;
    bar.finish_and_clear();
    for w in extended.report.warnings.iter().chain(&written.warnings) {
        ui.note(w);
    }
    if !ui.quiet {
        print(a, &extended.report, &written, &imported);
    }
    Ok(ExitCode::SUCCESS)
}

/// Each added clip, how well the model fits it, and what was written.
fn print(
    a: &Args,
    r: &orthoblend::build::ExtendReport,
    w: &orthoblend::gltf::ClipsReport,
    imported: &orthoblend::gltf::Imported,
) {
    let units = imported.model.model.units;
    let regions: Vec<&str> = imported.model.model.regions.iter().map(|r| r.name.as_str()).collect();
    for (c, (region, ratio)) in r.clips.iter().zip(&r.fit_ratio) {
        let worst = c.region_rmse.iter().enumerate().max_by(|x, y| x.1.total_cmp(y.1));
        let worst = worst.map(|(i, e)| format!("{e:.3} {units} ({})", regions[i])).unwrap_or_default();
        let at = regions.iter().position(|n| n == region).unwrap_or(0);
        let (own, mine) = (r.model_rmse.get(at).copied().unwrap_or(0.0), c.region_rmse.get(at).copied().unwrap_or(0.0));
        let verb = if w.replaced.contains(&c.name) { "replaced" } else { "added" };
        note_line!(
            "orthoblend: {verb} clip {}: {} frames at {} Hz, {} gap samples filled, worst region RMSE {worst}, head \
             residual {:.3} {units}",
            c.name,
            c.frames,
            c.rate,
            c.filled_samples,
            c.head_rms_residual
        );
        note_line!(
            "orthoblend:   against the model's fit of its own takes, at worst {ratio:.2}x (region {region}: {mine:.3} \
             {units} RMSE, its own takes {own:.3})"
        );
        if let Some(sm) = &c.smoothing {
            note_line!(
                "orthoblend:   smoothing moved the markers {:.3} mm RMS, {:.3} mm at most",
                sm.removed_rms_mm,
                sm.removed_max_mm
            );
        }
        if let Some(k) = &c.keys {
            super::build::print_keys(k, a.tolerance);
        }
    }
    note_line!(
        "orthoblend: wrote {} ({} bytes; {} clips, the mesh and targets of {} unchanged)",
        a.output.display(),
        w.bytes,
        imported.animations.len() + w.added.len(),
        imported.source.path.display()
    );
}
