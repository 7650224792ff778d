//! `orthoblend reconstruct`: an (edited) asset back to marker mocap, optionally propagating the
//! edit through the model's hierarchy.

use anyhow::{bail, Result};
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::mocap::{self, Format};
use orthoblend::model::{Estimate, Estimator};
use orthoblend::roundtrip::reconstruct::{self, PropagateOptions};

use orthoblend::output::Outputs;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The asset (.glb or .gltf), as orthoblend wrote it or as a tool re-exported it.
    input: PathBuf,
    /// The mocap file to write (.c3d, .trc, .csv).
    #[arg(short, long)]
    output: PathBuf,
    /// Frame rate of the output (default: the capture's).
    #[arg(long)]
    rate: Option<f64>,
    /// The animation to read (default: the one that drives the face's weights).
    #[arg(long)]
    animation: Option<String>,
    /// Take the model from this asset (the original) when a tool dropped it from the input.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Write the output as this format, whatever its extension.
    #[arg(long)]
    output_format: Option<Format>,
    /// The original capture (.c3d): a C3D output carries its analog samples, events and the
    /// parameters that are not about points (the output must keep its frames and rate).
    #[arg(long, value_name = "ORIGINAL.c3d")]
    capture: Option<PathBuf>,
    #[command(flatten)]
    propagation: PropagationArgs,
    /// Also write the propagated weights back as a glTF (.glb or .gltf), to keep editing it.
    #[arg(long, requires = "propagate")]
    write_glb: Option<PathBuf>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Propagation options shared by `reconstruct` and `edit`.
#[derive(clap::Args)]
pub struct PropagationArgs {
    /// Propagate the edit (the weights that differ from the reference) through the hierarchy.
    #[arg(long)]
    pub propagate: bool,
    /// The original asset the edit is measured against (reconstruct only).
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Regions locked in place while propagating (comma separated).
    #[arg(long, value_delimiter = ',', requires = "propagate")]
    pub constrain: Vec<String>,
    /// How each node re-estimates the edit.
    #[arg(long, default_value = "projection", requires = "propagate")]
    pub estimator: Estimator,
    /// The conditional estimator's shrinkage of each node's covariance toward the identity, 0 to
    /// 1: larger keeps an edit nearer its region (`analyze` says which suits a take best).
    #[arg(long, value_name = "S", value_parser = parse_shrinkage, requires = "propagate")]
    pub shrinkage: Option<f64>,
    /// A weight that differs from the reference by more than this (sigmas) is an edit.
    #[arg(long, default_value_t = 1e-3, requires = "propagate")]
    pub edit_tolerance: f64,
}

fn parse_shrinkage(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    orthoblend::model::checked_shrinkage(v).map_err(|e| e.to_string())
}

impl PropagationArgs {
    /// The options, or a refusal of a shrinkage given to the projection estimator (which has none).
    pub fn options(&self) -> orthoblend::Result<PropagateOptions> {
        let mut estimate = Estimate::from(self.estimator);
        if let Some(s) = self.shrinkage {
            if self.estimator != Estimator::Conditional {
                return Err(orthoblend::Error::Invalid(
                    "--shrinkage is for --estimator conditional (projection has none)".into(),
                ));
            }
            estimate.shrinkage = Some(s);
        }
        Ok(PropagateOptions { constrain: self.constrain.clone(), estimate, tolerance: self.edit_tolerance })
    }
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let model = a.model.as_deref().map(orthoblend::gltf::read_model).transpose()?;
    let imported = orthoblend::gltf::import_with_model(&a.input, a.animation.as_deref(), model.clone())?;
    ui.notes(&a.input, &imported.warnings);
    let m = &imported.matching;
    if !m.missing.is_empty() {
        ui.note(&format!("the asset has no targets for {} (their weights are 0)", m.missing.join(", ")));
    }
    for (want, got) in &m.renamed {
        ui.note(&format!("target '{got}' stands where the model has '{want}': renamed by a tool? (not matched)"));
    }
    if !m.extra.is_empty() {
        ui.note(&format!("targets the model does not know are ignored: {}", m.extra.join(", ")));
    }
    let mut out = Outputs::protecting(imported.source.files.iter().map(|p| p.as_path()).chain(a.model.as_deref()));
    let (take, report) = if a.propagation.propagate {
        let Some(reference) = &a.propagation.reference else {
            bail!(orthoblend::Error::Invalid("--propagate needs --reference ORIGINAL.glb".into()));
        };
        let reference = orthoblend::gltf::import_reference(reference, &imported.animation, model)?;
        reference.source.files.iter().for_each(|f| out.protect(f));
        let (take, weights, report) = super::naming(
            reconstruct::reconstruct_propagated(&imported, &reference, a.rate, &a.propagation.options()?),
            || a.input.display().to_string(),
        )?;
        if let Some(glb) = &a.write_glb {
            let track = reconstruct::weights_track(&imported, &weights, report.rate);
            orthoblend::gltf::write_weights_to(&mut out, &imported, &track, glb)?;
        }
        (take, report)
    } else {
        super::naming(reconstruct::reconstruct(&imported, a.rate), || a.input.display().to_string())?
    };
    let format = Format::resolve(&a.output, a.output_format)?;
    match &a.capture {
        Some(capture) => {
            out.protect(capture);
            let extras = mocap::c3d::read(capture)?.extras;
            if format != Format::C3d {
                bail!(orthoblend::Error::Invalid(format!(
                    "--capture carries C3D analog data and parameters, which a {format:?} file cannot hold"
                )));
            }
            mocap::c3d::write_with_extras(&mut out, &a.output, &take, Some(&extras))?;
            if let Some(kept) = extras.would_lose().filter(|_| !ui.quiet) {
                note_line!("orthoblend: kept the capture's {kept}");
            }
        }
        None => mocap::write_to(&mut out, &a.output, &take, Some(format))?,
    }
    out.commit()?;
    if let Some(glb) = a.write_glb.as_ref().filter(|_| !ui.quiet) {
        note_line!("orthoblend: wrote the propagated weights to {}", glb.display());
    }
    if a.json {
        writeln!(std::io::stdout(), "{}", serde_json::to_string_pretty(&report)?)?;
    }
    if !ui.quiet {
        note_line!(
            "orthoblend: wrote {} ({} frames at {} Hz, {} markers, {}; animation '{}', head motion {})",
            a.output.display(),
            report.frames,
            report.rate,
            take.markers(),
            take.units,
            imported.animation,
            if report.head_motion { "re-applied" } else { "absent" }
        );
        if let Some(p) = &report.propagation {
            let regions: Vec<String> = p.edited_regions.iter().map(|(r, n)| format!("{r} ({n} frames)")).collect();
            note_line!(
                "orthoblend: propagated edits in {} frames: {}{}",
                p.edited_frames,
                if regions.is_empty() { "none".into() } else { regions.join(", ") },
                if p.constrained.is_empty() { String::new() } else { format!("; locked {}", p.constrained.join(", ")) }
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
