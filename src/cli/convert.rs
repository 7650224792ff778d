//! `orthoblend convert`: C3D, TRC and CSV into one another, optionally without head motion.

use anyhow::{bail, Result};
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::layout::Layout;
use orthoblend::mocap::{self, stabilize, Format, Units};
use orthoblend::output::Outputs;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// Input mocap file (.c3d, .trc, .csv).
    input: PathBuf,
    /// Output mocap file; its extension picks the format.
    output: PathBuf,
    /// Marker layout (TOML): supplies mocap_units and the stabilization markers.
    #[arg(long)]
    layout: Option<PathBuf>,
    /// Remove head motion using the layout's stabilization markers (needs --layout).
    #[arg(long, requires = "layout")]
    stabilize: bool,
    #[command(flatten)]
    read: super::MocapArgs,
    /// Write the output as this format, whatever its extension.
    #[arg(long)]
    output_format: Option<Format>,
    /// Rescale the output to these units (mm, cm, m).
    #[arg(long)]
    units: Option<Units>,
    /// Write the points only: leave out a C3D input's analog samples, events and the parameters
    /// that are not about points (by default a C3D output keeps them all).
    #[arg(long)]
    drop_analog: bool,
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let layout = a.layout.as_deref().map(Layout::read).transpose()?;
    let opts = a.read.options(layout.as_ref().and_then(|l| l.mocap_units));
    let loaded = super::read_take(&a.input, &opts, ui, true)?;
    let (mut take, mut extras) = (loaded.take, loaded.extras);
    if a.stabilize {
        let Some(layout) = &layout else { bail!("--stabilize needs --layout") };
        let resolved = layout.resolve(&take)?;
        let motion = super::naming(stabilize::stabilize(&mut take, &resolved.stabilize), || {
            format!("removing head motion from {}", a.input.display())
        })?;
        if !ui.quiet {
            note_line!(
                "orthoblend: head motion removed with {} markers (rigidity residual {:.3} {}, {} frames interpolated)",
                resolved.stabilize.len(),
                motion.rms_residual,
                take.units,
                motion.interpolated_frames()
            );
        }
    }
    if let Some(u) = a.units {
        // Force plate corners and origins carried into a C3D are in the points' unit too.
        if let Some(e) = extras.as_mut() {
            e.scale_lengths(take.units.factor_to(u));
        }
        take.convert_units(u);
    }
    let mut out = Outputs::protecting([a.input.as_path()].into_iter().chain(a.layout.as_deref()));
    let format = Format::resolve(&a.output, a.output_format)?;
    let lost = extras.as_ref().and_then(|e| e.would_lose());
    match (&extras, format) {
        (Some(e), Format::C3d) if !a.drop_analog => {
            mocap::c3d::write_with_extras(&mut out, &a.output, &take, Some(e))?;
            if let Some(kept) = lost.filter(|_| !ui.quiet) {
                note_line!("orthoblend: kept the input's {kept}");
            }
        }
        _ => {
            mocap::write_to(&mut out, &a.output, &take, Some(format))?;
            if let Some(lost) = lost {
                let why = if a.drop_analog { "--drop-analog" } else { "the output format holds points only" };
                ui.note(&format!("left out the input's {lost} ({why})"));
            }
        }
    }
    out.commit()?;
    if !ui.quiet {
        note_line!(
            "orthoblend: wrote {} ({} frames, {} markers, {} gap samples, {})",
            a.output.display(),
            take.frames,
            take.markers(),
            take.gap_count(),
            take.units
        );
    }
    Ok(ExitCode::SUCCESS)
}
