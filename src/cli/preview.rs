//! `orthoblend preview`: the face as a PNG: one moment, panels side by side, or the blendshape
//! contact sheet.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::gltf::Posed;
use orthoblend::render::{self, PreviewOptions};

use orthoblend::output::Outputs;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The asset (.glb or .gltf).
    input: PathBuf,
    /// The picture to write (.png).
    #[arg(short, long)]
    output: PathBuf,
    /// The frame to show, at the capture's rate (30 Hz for assets without an orthoblend model;
    /// default: the mean face at rest).
    #[arg(long, conflicts_with = "time")]
    frame: Option<usize>,
    /// The time to show (seconds).
    #[arg(long)]
    time: Option<f64>,
    /// Other assets shown beside it at the same moment (original, edited, propagated, ...).
    #[arg(long)]
    compare: Vec<PathBuf>,
    /// Captions of the panels, comma separated (default: the file names).
    #[arg(long, value_delimiter = ',')]
    captions: Vec<String>,
    /// The blendshape contact sheet: every region's components at -2, 0 and +2 sigma.
    #[arg(long, conflicts_with_all = ["compare", "frame", "time"])]
    blendshapes: bool,
    /// Picture size, WIDTHxHEIGHT (default 1024x1024; 1536x1920 for the contact sheet).
    #[arg(long)]
    size: Option<String>,
    /// Leave the markers out.
    #[arg(long)]
    no_markers: bool,
    /// Label the markers.
    #[arg(long)]
    labels: bool,
    /// Colour the markers by region, with a legend of the regions and the hierarchy's nodes
    /// (an orthoblend asset's).
    #[arg(long, conflicts_with = "no_markers")]
    regions: bool,
    /// The animation to show (default: the one that drives the face).
    #[arg(long)]
    animation: Option<String>,
}

fn name(p: &std::path::Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let default = if a.blendshapes { (1536, 1920) } else { (1024, 1024) };
    let (width, height) = a.size.as_deref().map(render::parse_size).transpose()?.unwrap_or(default);
    let mut opts = PreviewOptions { width, height, markers: !a.no_markers, labels: a.labels, ..Default::default() };
    if a.regions {
        let layout = orthoblend::gltf::read_model(&a.input)?.model.layout;
        opts.regions = layout.regions.into_iter().map(|r| (r.name, r.markers)).collect();
        opts.groups = layout.nodes.into_iter().map(|n| (n.name, n.children)).collect();
    }
    let posed = Posed::load(&a.input, a.animation.as_deref())?;
    ui.notes(&a.input, &posed.notes);
    let picture = if a.blendshapes {
        render::blendshape_sheet(&posed, &render::sheet_title(&a.input), &opts)
    } else {
        let t = match (a.frame, a.time) {
            (Some(f), _) => Some(f as f64 / posed.rate.unwrap_or(30.0)),
            (_, Some(t)) => Some(t),
            _ => None,
        };
        if let (Some(t), Some(w)) = (t, &posed.weights) {
            // Past the last key the face would hold still: a time the animation does not have.
            let end = w.times.last().copied().unwrap_or(0.0) as f64;
            if !(-1e-6..=end + 0.5 / posed.rate.unwrap_or(30.0)).contains(&t) {
                let clip = a.animation.as_deref().map_or("its animation".to_string(), |n| format!("animation '{n}'"));
                anyhow::bail!(orthoblend::Error::Invalid(format!(
                    "{}: {t:.3} s is outside {clip}, which runs from 0 to {end:.3} s",
                    a.input.display()
                )));
            }
        }
        let others: Vec<Posed> =
            a.compare.iter().map(|p| Posed::load(p, a.animation.as_deref())).collect::<Result<_, _>>()?;
        let files: Vec<&PathBuf> = std::iter::once(&a.input).chain(&a.compare).collect();
        let moment = match t {
            Some(t) => format!(", {t:.2} s"),
            None => ", mean face".into(),
        };
        let panels: Vec<(&Posed, String)> = std::iter::once(&posed)
            .chain(&others)
            .zip(&files)
            .enumerate()
            .map(|(i, (p, f))| (p, a.captions.get(i).cloned().unwrap_or_else(|| name(f)) + &moment))
            .collect();
        render::compare(&panels, t, &opts)
    };
    let mut out = Outputs::protecting(std::iter::once(a.input.as_path()).chain(a.compare.iter().map(|p| p.as_path())));
    posed.files.iter().for_each(|f| out.protect(f));
    picture.stage_png(&mut out, &a.output)?;
    out.commit()?;
    if !ui.quiet {
        note_line!("orthoblend: wrote {} ({}x{})", a.output.display(), picture.width, picture.height);
    }
    Ok(ExitCode::SUCCESS)
}
