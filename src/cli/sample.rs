//! `orthoblend sample`: write the embedded sample.

use anyhow::Result;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// Folder to write into.
    #[arg(long, short, default_value = "samples")]
    out: PathBuf,
    /// Seed of the random parts (speech rhythm, drift, noise, occlusions).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Frames of a long take instead of the sample's own 1,200: its motion played at a varying
    /// speed with fresh noise and occlusions that do not repeat (a benchmark input; writes the
    /// face, the layout and take.c3d only).
    #[arg(long)]
    frames: Option<usize>,
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let bar = ui.progress(2, "generating");
    let sample = orthoblend::sample::generate(a.seed)?;
    bar.inc(1);
    let files = match a.frames {
        Some(frames) => {
            let take = orthoblend::sample::long_take(frames, a.seed)?;
            orthoblend::sample::write_long(&sample, &take, &a.out)?
        }
        None => orthoblend::sample::write(&sample, &a.out)?,
    };
    bar.finish_and_clear();
    for f in files {
        let size = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
        writeln!(std::io::stdout(), "{:>10}  {}", size, f.display())?;
    }
    Ok(ExitCode::SUCCESS)
}
