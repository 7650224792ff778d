//! `orthoblend diff`: two glTF files compared by meaning.

use anyhow::Result;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The first file (A).
    a: PathBuf,
    /// The second file (B).
    b: PathBuf,
    /// Largest difference that still counts as equal, in each quantity's own unit, which every
    /// line names (metres for geometry, sigmas for the weights of an asset with its model,
    /// seconds for times).
    #[arg(long, default_value_t = 1e-6)]
    tolerance: f64,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args, _ui: &Ui) -> Result<ExitCode> {
    if !(a.tolerance >= 0.0 && a.tolerance.is_finite()) {
        return Err(
            orthoblend::Error::Invalid(format!("tolerance {} is not a non-negative number", a.tolerance)).into()
        );
    }
    let report = orthoblend::roundtrip::diff::diff(&a.a, &a.b, a.tolerance)?;
    if a.json {
        writeln!(std::io::stdout(), "{}", serde_json::to_string_pretty(&report)?)?;
    } else {
        let compared: Vec<String> = report.compared.iter().map(|(k, v)| format!("{v} {k}")).collect();
        writeln!(
            std::io::stdout(),
            "compared {} (tolerance {} in each line's unit)",
            compared.join(", "),
            report.tolerance
        )?;
        for d in &report.differences {
            writeln!(std::io::stdout(), "  {}: {}", d.what, d.detail)?;
        }
        writeln!(std::io::stdout(), "{}", if report.equal { "equal" } else { "different" })?;
    }
    Ok(if report.equal { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
