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
    #[arg(long, conflicts_with = "from_weights")]
    frames: Option<usize>,
    /// A take of blendshape weights (Live Link Face CSV) to play on `--rig` as a marker capture
    /// with `--layout`'s markers: writes `<stem>.c3d` and the rig's weights per frame, its
    /// truth, as `<stem>-weights.csv`.
    #[arg(long, requires_all = ["rig", "layout"])]
    from_weights: Option<PathBuf>,
    /// The glTF rig the weights are played on (with `--from-weights`).
    #[arg(long)]
    rig: Option<PathBuf>,
    /// The rig's mesh, by name, when it has more than one with morph targets.
    #[arg(long)]
    rig_mesh: Option<String>,
    /// The layout whose markers are placed: each face marker bound to a rig vertex.
    #[arg(long)]
    layout: Option<PathBuf>,
    /// Marker noise, standard deviation (mm).
    #[arg(long, default_value_t = orthoblend::sample::NOISE_MM)]
    noise: f64,
    /// Occlusions per face marker per minute (0.05 to 0.5 s each, drawn afresh per marker).
    #[arg(long, default_value_t = 6.0)]
    gaps_per_minute: f64,
    /// Keep the head still but for the take's own head angles (no seated sway and drift).
    #[arg(long)]
    still: bool,
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    if let Some(weights) = &a.from_weights {
        return from_weights(&a, weights, ui);
    }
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

/// `--from-weights`: the take of weights played on the rig.
fn from_weights(a: &Args, path: &std::path::Path, ui: &Ui) -> Result<ExitCode> {
    let (Some(rig_path), Some(layout_path)) = (&a.rig, &a.layout) else {
        anyhow::bail!(orthoblend::Error::Invalid("--from-weights needs --rig and --layout".into()));
    };
    if !(a.noise >= 0.0 && a.gaps_per_minute >= 0.0) {
        anyhow::bail!(orthoblend::Error::Invalid("--noise and --gaps-per-minute must be 0 or more".into()));
    }
    let bar = ui.progress(3, "playing");
    let (weights, warnings) = orthoblend::weights::live_link::read(path, None)?;
    let rig = orthoblend::gltf::load_rig(rig_path, a.rig_mesh.as_deref())?;
    let layout = orthoblend::layout::Layout::read(layout_path)?;
    bar.inc(1);
    let opts = orthoblend::sample::PlayOptions {
        noise_mm: a.noise,
        gaps_per_minute: a.gaps_per_minute,
        sway: !a.still,
        seed: a.seed,
    };
    // What the layout cannot do on the rig (a marker unbound, a vertex the rig lacks) is said of
    // the layout.
    let played = orthoblend::sample::play(&weights, &rig.face, &layout, &opts).map_err(|e| match e {
        orthoblend::Error::Invalid(message) => orthoblend::Error::Layout {
            path: layout_path.clone(),
            at: orthoblend::error::Location::File,
            message: format!("on {}: {message}", rig_path.display()),
        },
        e => e,
    })?;
    bar.inc(1);
    let stem = path.file_stem().map_or("take".into(), |s| s.to_string_lossy().into_owned());
    let inputs = [path, rig_path.as_path(), layout_path.as_path()];
    let files = orthoblend::sample::write_played(&played, &rig.face.names, &a.out, &stem, &inputs)?;
    bar.finish_and_clear();
    ui.notes(path, &warnings);
    let names = &played.names;
    if !names.unmatched_take.is_empty() {
        let lost: Vec<&str> = names.unmatched_take.iter().map(|&i| weights.names[i].as_str()).collect();
        ui.note(&format!("the rig has no shape for {} of the take's: {}", lost.len(), lost.join(", ")));
    }
    if !ui.quiet {
        note_line!(
            "orthoblend: {} frames at {} Hz ({} without a face) played on {} of the rig's {} shapes, {} markers",
            weights.frames(),
            weights.rate,
            weights.lost(),
            names.pairs.iter().map(|p| p.1).collect::<std::collections::BTreeSet<_>>().len(),
            rig.face.names.len(),
            played.take.markers()
        );
    }
    for f in files {
        let size = std::fs::metadata(&f).map(|m| m.len()).unwrap_or(0);
        writeln!(std::io::stdout(), "{:>10}  {}", size, f.display())?;
    }
    Ok(ExitCode::SUCCESS)
}
