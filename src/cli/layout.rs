//! `orthoblend layout suggest`: a layout from the capture itself, commented with its evidence.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::layout::suggest::{self, Options};
use orthoblend::output::Outputs;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(clap::Subcommand)]
enum Action {
    /// Suggest a layout from takes of one marker set: the head set, regions with their
    /// components and the hierarchy, each choice commented with the figure that decided it.
    Suggest(SuggestArgs),
}

#[derive(clap::Args)]
struct SuggestArgs {
    /// Takes of the marker set (.c3d, .trc, .csv): a marker is in the head set only if it is
    /// still in every one.
    #[arg(long, required = true, num_args = 1..)]
    mocap: Vec<PathBuf>,
    /// The layout file to write (TOML).
    #[arg(short, long)]
    out: PathBuf,
    /// Components over all regions.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u16).range(1..))]
    components: u16,
    /// Regions, instead of the count chosen on held-out frames.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    regions: Option<u16>,
    #[command(flatten)]
    read: super::MocapArgs,
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    match a.action {
        Action::Suggest(a) => run_suggest(a, ui),
    }
}

fn run_suggest(a: SuggestArgs, ui: &Ui) -> Result<ExitCode> {
    let opts = a.read.options(None);
    let takes = a.mocap.iter().map(|p| Ok(super::read_take(p, &opts, ui, true)?.take)).collect::<Result<Vec<_>>>()?;
    let bar = ui.progress(0, "suggesting");
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let options = Options { budget: a.components.into(), regions: a.regions.map(usize::from) };
    let files = || a.mocap.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
    let suggestion =
        super::naming(suggest::suggest(&takes, &options), || format!("suggesting a layout from {}", files()))?;
    bar.finish_and_clear();
    let mut out = Outputs::protecting(a.mocap.iter().map(|p| p.as_path()));
    out.write(&a.out, suggestion.to_toml().as_bytes())?;
    out.commit()?;
    if !ui.quiet {
        let l = &suggestion.layout;
        let components: usize = suggestion.chosen.components.iter().sum();
        note_line!(
            "orthoblend: wrote {}: a head set of {} markers, {} regions of {components} components (held-out RMSE {:.3} {}), {} nodes",
            a.out.display(),
            l.stabilize.len(),
            l.regions.len(),
            suggestion.chosen.rmse,
            l.mocap_units.map_or("", |u| u.as_str()),
            l.nodes.len()
        );
    }
    Ok(ExitCode::SUCCESS)
}
