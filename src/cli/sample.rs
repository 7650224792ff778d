//! `orthoblend sample`: write the embedded sample.

use anyhow::Result;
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
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let bar = ui.progress(2, "generating");
    let sample = orthoblend::sample::generate(a.seed)?;
    bar.inc(1);
    let files = orthoblend::sample::write(&sample, &a.out)?;
    bar.finish_and_clear();
    for f in files {
        let size = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
        println!("{:>10}  {}", size, f.display());
    }
    Ok(ExitCode::SUCCESS)
}
