//! `orthoblend vat`: a vertex animation texture (float32 EXR) and its JSON sidecar.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::gltf::Posed;
use orthoblend::render::vat::{self, VatOptions};

use orthoblend::output::Outputs;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The asset (.glb or .gltf).
    input: PathBuf,
    /// The texture to write (.exr); the sidecar goes beside it as .json.
    #[arg(short, long)]
    output: PathBuf,
    /// Frames per second (default: the capture's rate).
    #[arg(long)]
    rate: Option<f64>,
    /// Store offsets from the rest positions instead of positions.
    #[arg(long)]
    offsets: bool,
    /// Also write the normals as <name>_normals.exr.
    #[arg(long)]
    normals: bool,
    /// Bake the head motion into the positions.
    #[arg(long)]
    head_motion: bool,
    /// Widest texture (vertices wrap onto more rows per frame).
    #[arg(long, default_value_t = vat::MAX_WIDTH)]
    max_width: usize,
    /// The animation to bake (default: the one that drives the face).
    #[arg(long)]
    animation: Option<String>,
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let posed = Posed::load(&a.input, a.animation.as_deref())?;
    ui.notes(&a.input, &posed.notes);
    let bar = ui.progress(2, "baking");
    let opts = VatOptions {
        rate: a.rate,
        offsets: a.offsets,
        normals: a.normals,
        head_motion: a.head_motion,
        max_width: Some(a.max_width),
    };
    let baked = super::naming(vat::bake(&posed, &opts), || a.input.display().to_string())?;
    bar.inc(1);
    let mut out = Outputs::protecting(posed.files.iter().map(|p| p.as_path()));
    let files = vat::write_to(&mut out, &baked, &a.output)?;
    out.commit()?;
    bar.finish_and_clear();
    if !ui.quiet {
        let l = &baked.layout;
        note_line!(
            "orthoblend: {} frames at {} Hz, {} vertices in {}x{} ({} rows per frame); wrote {}",
            l.frames,
            l.rate,
            l.vertices,
            l.width,
            l.height,
            l.rows_per_frame,
            files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    Ok(ExitCode::SUCCESS)
}
