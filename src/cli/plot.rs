//! `orthoblend plot`: the weight curves as a PNG.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::gltf::Posed;
use orthoblend::render::{self, PlotOptions};

use orthoblend::output::Outputs;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The asset (.glb or .gltf).
    input: PathBuf,
    /// The plot to write (.png).
    #[arg(short, long)]
    output: PathBuf,
    /// Only this region (for a rig: the shapes whose names start with this, such as `mouth`).
    #[arg(long)]
    region: Option<String>,
    /// Another asset whose curves are drawn underneath (the original of an edit).
    #[arg(long)]
    compare: Option<PathBuf>,
    /// Picture size, WIDTHxHEIGHT (default: 1400 wide, 190 pixels per region).
    #[arg(long)]
    size: Option<String>,
    /// The animation to plot (default: the one that drives the face).
    #[arg(long)]
    animation: Option<String>,
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let (width, height) = a.size.as_deref().map(render::parse_size).transpose()?.unwrap_or((1400, 0));
    let posed = Posed::load(&a.input, a.animation.as_deref())?;
    ui.notes(&a.input, &posed.notes);
    let other = a.compare.as_deref().map(|p| Posed::load(p, a.animation.as_deref())).transpose()?;
    let name = |p: &std::path::Path| p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let unit = if posed.rig { "the rig's weights" } else { "weights in \u{3c3}" };
    let clip = a.animation.as_deref().map(|n| format!(", {n}")).unwrap_or_default();
    let title = match &a.compare {
        Some(c) => format!("{}{clip} (colour) over {} (grey): {unit}", name(&a.input), name(c)),
        None => format!("{}{clip}: {unit}", name(&a.input)),
    };
    let plotted = render::plot(&posed, other.as_ref(), &title, &PlotOptions { width, height, region: a.region });
    let picture = super::naming(plotted, || a.input.display().to_string())?;
    let mut out =
        Outputs::protecting(posed.files.iter().chain(other.iter().flat_map(|o| &o.files)).map(|p| p.as_path()));
    picture.stage_png(&mut out, &a.output)?;
    out.commit()?;
    if !ui.quiet {
        note_line!("orthoblend: wrote {} ({}x{})", a.output.display(), picture.width, picture.height);
    }
    Ok(ExitCode::SUCCESS)
}
