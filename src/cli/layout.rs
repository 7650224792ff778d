//! `orthoblend layout suggest`: a layout from the capture itself, commented with its evidence.

use anyhow::Result;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use orthoblend::layout::suggest::{self, Options, Suggestion};
use orthoblend::mesh::Mesh;
use orthoblend::mocap::Units;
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
    /// Also bind every marker to a vertex of this face mesh (.obj), with no marker bound by
    /// hand: [bind] with each marker's distance from the surface and a confidence.
    #[arg(long, conflicts_with = "rig")]
    mesh: Option<PathBuf>,
    /// Bind the markers to the face of this blendshape rig (.glb or .gltf) instead.
    #[arg(long)]
    rig: Option<PathBuf>,
    /// With --mesh: its units, mm, cm or m (default: found from its size).
    #[arg(long, requires = "mesh")]
    mesh_units: Option<Units>,
    #[command(flatten)]
    read: super::MocapArgs,
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    match a.action {
        Action::Suggest(a) => run_suggest(a, ui),
    }
}

fn run_suggest(a: SuggestArgs, ui: &Ui) -> Result<ExitCode> {
    let options = Options { budget: a.components.into(), regions: a.regions.map(usize::from) };
    let face = match (&a.mesh, &a.rig) {
        (Some(p), _) => {
            let read = orthoblend::mesh::obj::read(p)?;
            ui.notes(p, &read.warnings);
            Some((read.mesh, a.mesh_units, p.clone(), read.files))
        }
        (None, Some(p)) => {
            let rig = orthoblend::gltf::load_rig(p, None)?;
            ui.notes(p, &rig.notes);
            let files = rig.files().to_vec();
            Some((rig.face.mesh, Some(Units::Meters), p.clone(), files))
        }
        (None, None) => None,
    };
    let bound = face.as_ref().map(|(mesh, units, path, _)| (mesh, *units, path.as_path()));
    let suggestion = suggested(&a.mocap, &a.read, bound, options, ui)?;
    let inputs = a.mocap.iter().map(|p| p.as_path());
    let mut out = Outputs::protecting(inputs.chain(face.iter().flat_map(|f| f.3.iter().map(|p| p.as_path()))));
    out.write(&a.out, suggestion.to_toml().as_bytes())?;
    out.commit()?;
    if !ui.quiet {
        note_line!("orthoblend: wrote {}: {}", a.out.display(), summary(&suggestion));
    }
    Ok(ExitCode::SUCCESS)
}

/// What a suggestion chose, in one line.
pub(super) fn summary(s: &Suggestion) -> String {
    let l = &s.layout;
    let components: usize = s.chosen.components.iter().sum();
    let mut line = format!(
        "a head set of {} markers, {} regions of {components} components (held-out RMSE {:.3} {}), {} nodes",
        l.stabilize.len(),
        l.regions.len(),
        s.chosen.rmse,
        l.mocap_units.map_or("", |u| u.as_str()),
        l.nodes.len()
    );
    if let Some(b) = &s.binding {
        let mm = b.alignment.rms * b.mesh_units.0.factor_to(Units::Millimeters);
        let low = b.markers.iter().filter(|m| m.confidence < 0.5).count();
        line.push_str(&format!(", every marker bound ({mm:.2} mm RMS from the surface, {low} of low confidence)"));
    }
    line
}

/// The layout suggested from the takes at `mocap`, bound to `mesh` (in its units, or found from
/// its size) when one is given.
pub(super) fn suggested(
    mocap: &[PathBuf],
    read: &super::MocapArgs,
    mesh: Option<(&Mesh, Option<Units>, &Path)>,
    options: Options,
    ui: &Ui,
) -> Result<Suggestion> {
    let opts = read.options(None);
    let takes = mocap.iter().map(|p| Ok(super::read_take(p, &opts, ui, true)?.take)).collect::<Result<Vec<_>>>()?;
    let bar = ui.progress(0, "suggesting a layout");
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let files = || mocap.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
    let mut suggestion =
        super::naming(suggest::suggest(&takes, &options), || format!("suggesting a layout from {}", files()))?;
    if let Some((mesh, units, path)) = mesh {
        super::naming(suggestion.bind(mesh, units).map(|_| ()), || {
            format!("binding the markers of {} to {}", files(), path.display())
        })?;
    }
    bar.finish_and_clear();
    Ok(suggestion)
}
