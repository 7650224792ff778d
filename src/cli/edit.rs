//! `orthoblend edit`: the paper's frame- and sequence-level edits on an asset's weight curves.

use anyhow::Result;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::output::Outputs;
use orthoblend::roundtrip::edit::{self, Op};

use super::reconstruct::PropagationArgs;
use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The asset (.glb or .gltf).
    input: PathBuf,
    /// The edited asset to write (.glb, or .gltf with a .bin beside it).
    #[arg(short, long, required_unless_present = "in_place")]
    output: Option<PathBuf>,
    /// Write the edit over the input (atomically: an interrupted edit leaves it as it was).
    #[arg(long)]
    in_place: bool,
    /// Set weights: `PATTERN=VALUE[@T0..T1]` (sigmas; PATTERN a glob over blendshape names,
    /// e.g. `jaw_1=2@1.5..2.0`; either end of the range may be left out).
    #[arg(long, value_name = "SPEC")]
    set: Vec<String>,
    /// Add to weights: `PATTERN=DELTA[@T0..T1]`.
    #[arg(long, value_name = "SPEC")]
    offset: Vec<String>,
    /// Multiply weights: `PATTERN=FACTOR[@T0..T1]`, e.g. `'left_cheek_*=1.5'` to exaggerate.
    #[arg(long, value_name = "SPEC")]
    scale: Vec<String>,
    /// Blend every --set, --offset and --scale over a time range in and out over this many
    /// seconds inside the range (smoothstep), so the curve has no step at the range's ends;
    /// `~SECONDS` after one operation's range sets its own (`'jaw_1=1.5@2..3~0.25'`).
    /// Catmull-Rom curves get keys where the blends start and end. Default: no blend.
    #[arg(long, value_name = "SECONDS", value_parser = parse_ease)]
    ease: Option<f64>,
    /// Move or insert a control point: `NAME@TIME=VALUE`.
    #[arg(long, value_name = "SPEC")]
    key: Vec<String>,
    /// Take a control point out of one curve: `NAME@TIME` (the curve then follows its
    /// neighbours there).
    #[arg(long, value_name = "SPEC")]
    delete: Vec<String>,
    /// The animation to edit (default: the one that drives the face's weights).
    #[arg(long)]
    animation: Option<String>,
    /// Take the model from this asset when a tool dropped it from the input.
    #[arg(long)]
    model: Option<PathBuf>,
    #[command(flatten)]
    propagation: PropagationArgs,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// The operations in command-line order, whatever flag each came from.
fn ordered(a: &Args, matches: &clap::ArgMatches) -> Result<Vec<Op>> {
    let mut ops = Vec::new();
    for (kind, specs) in
        [("set", &a.set), ("offset", &a.offset), ("scale", &a.scale), ("key", &a.key), ("delete", &a.delete)]
    {
        let at = matches.indices_of(kind).map(|i| i.collect::<Vec<_>>()).unwrap_or_default();
        for (i, spec) in specs.iter().enumerate() {
            ops.push((at.get(i).copied().unwrap_or(usize::MAX), Op::parse(kind, spec)?));
        }
    }
    ops.sort_by_key(|o| o.0);
    let mut ops: Vec<Op> = ops.into_iter().map(|o| o.1).collect();
    if let Some(e) = a.ease {
        for op in &mut ops {
            if let Op::Range { ease: ease @ None, .. } = op {
                *ease = Some(e);
            }
        }
    }
    Ok(ops)
}

fn parse_ease(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(e) if e.is_finite() && e >= 0.0 => Ok(e),
        _ => Err(format!("'{s}' is not a number of seconds (0 or more)")),
    }
}

pub fn run(a: Args, matches: &clap::ArgMatches, ui: &Ui) -> Result<ExitCode> {
    let ops = ordered(&a, matches)?;
    if ops.is_empty() && !a.propagation.propagate {
        return Err(orthoblend::Error::Invalid(
            "nothing to do: give --set, --offset, --scale, --key or --delete".into(),
        )
        .into());
    }
    let model = a.model.as_deref().map(orthoblend::gltf::read_model).transpose()?;
    let imported = orthoblend::gltf::import_with_model(&a.input, a.animation.as_deref(), model)?;
    imported.source.rewritable()?;
    ui.notes(&a.input, &imported.warnings);
    let opts = a.propagation.propagate.then(|| a.propagation.options()).transpose()?;
    let (track, report) = super::naming(edit::edit(&imported, &ops, opts.as_ref()), || a.input.display().to_string())?;
    let mut out = Outputs::protecting(imported.source.files.iter().map(|p| p.as_path()).chain(a.model.as_deref()));
    out.in_place_flag("--in-place");
    if a.in_place {
        out.allow_in_place();
    }
    let output = a.output.as_ref().unwrap_or(&a.input);
    orthoblend::gltf::write_weights_to(&mut out, &imported, &track, output)?;
    out.commit()?;
    if a.json {
        writeln!(std::io::stdout(), "{}", serde_json::to_string_pretty(&report)?)?;
    }
    if !ui.quiet {
        for (op, n) in &report.operations {
            note_line!("orthoblend: {op}: {n} key values changed");
        }
        if let Some(k) = report.propagated_keys {
            note_line!("orthoblend: propagated the edit at {k} keys");
        }
        if report.clamped > 0 {
            note_line!(
                "orthoblend: {} key values left their shape's range and were put back at its nearest end",
                report.clamped
            );
        }
        note_line!("orthoblend: wrote {} ({} keys)", output.display(), report.keys);
    }
    Ok(ExitCode::SUCCESS)
}
