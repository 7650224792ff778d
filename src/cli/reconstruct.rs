//! `orthoblend reconstruct`: an (edited) asset back to marker mocap.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::mocap::{self, Format};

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
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let model = a.model.as_deref().map(orthoblend::gltf::read_model).transpose()?;
    let imported = orthoblend::gltf::import_with_model(&a.input, a.animation.as_deref(), model)?;
    let (take, report) = orthoblend::reconstruct::reconstruct(&imported, a.rate)?;
    if !report.missing.is_empty() {
        ui.note(&format!("the asset has no targets for {} (their weights are 0)", report.missing.join(", ")));
    }
    if !report.extra.is_empty() {
        ui.note(&format!("targets the model does not know are ignored: {}", report.extra.join(", ")));
    }
    mocap::write(&a.output, &take, a.output_format)?;
    if !ui.quiet {
        eprintln!(
            "orthoblend: wrote {} ({} frames at {} Hz, {} markers, {}; animation '{}', head motion {})",
            a.output.display(),
            report.frames,
            report.rate,
            take.markers(),
            take.units,
            imported.animation,
            if report.head_motion { "re-applied" } else { "absent" }
        );
    }
    Ok(ExitCode::SUCCESS)
}
