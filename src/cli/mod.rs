//! Subcommands: one file each, an args struct plus `run`.

/// A line on stderr that is not a crash when stderr is closed (`eprintln!` panics then): a
/// warning that cannot be shown is lost, the command goes on.
macro_rules! note_line {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

mod analyze;
mod build;
mod build_model;
mod build_rig;
mod convert;
mod diff;
mod edit;
mod inspect;
mod layout;
mod plot;
mod preview;
mod reconstruct;
mod sample;
mod studio;
mod vat;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::process::ExitCode;

/// Orthogonal per-region blendshapes from facial marker motion capture.
#[derive(Parser)]
#[command(name = "orthoblend", version, about, long_about = None, propagate_version = true)]
struct Cli {
    /// No progress bars or notes on stderr.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// Worker threads for the parallel stages (default: one per core; also RAYON_NUM_THREADS).
    /// The output is the same on any number.
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    threads: Option<u16>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Summarise a mocap file (labels, frames, rate, units, gaps, bounds) or a glTF file (nodes,
    /// meshes and morph targets, animations, extensions, the orthoblend model).
    Inspect(inspect::Args),
    /// Convert between C3D, TRC and CSV, optionally removing head motion.
    Convert(convert::Args),
    /// Write the embedded sample: face mesh, layout, take (C3D and TRC) and ground truth.
    Sample(sample::Args),
    /// Work with layout files: suggest one from the capture itself.
    Layout(layout::Args),
    /// Fit the orthogonal blendshape model to a take and report what it explains.
    Analyze(analyze::Args),
    /// Build a glTF with per-region morph targets and the capture as weight animation.
    Build(build::Args),
    /// Turn an (edited) asset back into marker mocap, with head motion, in the capture's frame,
    /// optionally propagating the edit through the hierarchy.
    Reconstruct(reconstruct::Args),
    /// Edit an asset's weight curves (set, offset, scale over a time range; move or insert keys),
    /// optionally propagating the edit.
    Edit(edit::Args),
    /// Compare two glTF files by meaning: nodes, meshes, morph targets, animations, model.
    /// Exit 0 when equal within tolerance, 1 when different.
    Diff(diff::Args),
    /// Draw the face as a PNG: a moment of the animation, assets side by side, or the
    /// blendshape contact sheet.
    Preview(preview::Args),
    /// Plot the weight curves as a PNG, one panel per region.
    Plot(plot::Args),
    /// Bake a vertex animation texture (float32 EXR) with a JSON sidecar for engine shaders.
    Vat(vat::Args),
    /// Edit an asset interactively in a local web page: sliders, curves, locks and live
    /// propagation; saves what `orthoblend edit` would write.
    Studio(studio::Args),
}

/// How to read a mocap input when the file does not say everything itself.
#[derive(clap::Args)]
pub struct MocapArgs {
    /// Read the capture as this format (c3d, trc, csv), whatever its extension.
    #[arg(long)]
    pub format: Option<orthoblend::mocap::Format>,
    /// Frame rate for captures that carry none (header-less CSV).
    #[arg(long)]
    pub rate: Option<f64>,
}

impl MocapArgs {
    /// The read options, with `units` declared when given.
    pub fn options(&self, units: Option<orthoblend::mocap::Units>) -> orthoblend::mocap::ReadOptions {
        orthoblend::mocap::ReadOptions { format: self.format, rate: self.rate, units }
    }
}

/// Output settings every subcommand shares.
pub struct Ui {
    pub quiet: bool,
}

impl Ui {
    /// A progress bar for `len` steps, hidden when quiet (indicatif hides it off a terminal).
    pub fn progress(&self, len: u64, what: &str) -> ProgressBar {
        if self.quiet {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template("{msg:12} [{bar:40}] {percent:>3}% {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_message(what.to_string());
        bar
    }

    /// A note on stderr (warnings the library returned), unless quiet.
    pub fn note(&self, msg: &str) {
        if !self.quiet {
            note_line!("orthoblend: warning: {msg}");
        }
    }

    /// The notes a reader returned about `path`, one line each.
    pub fn notes(&self, path: &std::path::Path, notes: &[String]) {
        for n in notes {
            self.note(&format!("{}: {n}", path.display()));
        }
    }
}

/// A bad value (`-o ""`, `--rate x`) is one line naming the option; other usage errors keep
/// clap's own multi-line form with the usage.
fn usage_error(e: clap::Error) -> ! {
    use clap::error::ErrorKind;
    if matches!(e.kind(), ErrorKind::InvalidValue | ErrorKind::ValueValidation | ErrorKind::InvalidUtf8) {
        let text = e.render().to_string();
        let first = text.lines().next().unwrap_or_default();
        note_line!("orthoblend: {}", first.strip_prefix("error: ").unwrap_or(first));
        std::process::exit(2);
    }
    e.exit()
}

pub fn main() -> ExitCode {
    // Past a file-size limit a write then fails with an error, which the output writer cleans up
    // after, instead of the signal killing the process with a temporary file left behind.
    #[cfg(unix)]
    // SAFETY: sets the disposition of one signal before any thread starts; no handler runs.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let matches = Cli::command().try_get_matches().unwrap_or_else(|e| usage_error(e));
    let cli = match Cli::from_arg_matches(&matches) {
        Ok(c) => c,
        Err(e) => usage_error(e),
    };
    let ui = Ui { quiet: cli.quiet };
    if let Some(n) = cli.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new().num_threads(n.into()).build_global() {
            note_line!("orthoblend: cannot start {n} threads: {e}");
            return ExitCode::from(1);
        }
    }
    let result = match cli.command {
        Command::Inspect(a) => inspect::run(a, &ui),
        Command::Convert(a) => convert::run(a, &ui),
        Command::Sample(a) => sample::run(a, &ui),
        Command::Analyze(a) => analyze::run(a, &ui),
        Command::Build(a) => build::run(a, &ui),
        Command::Reconstruct(a) => reconstruct::run(a, &ui),
        Command::Edit(a) => {
            let sub = matches.subcommand_matches("edit").cloned().unwrap_or_default();
            edit::run(a, &sub, &ui)
        }
        Command::Diff(a) => diff::run(a, &ui),
        Command::Preview(a) => preview::run(a, &ui),
        Command::Layout(a) => layout::run(a, &ui),
        Command::Plot(a) => plot::run(a, &ui),
        Command::Vat(a) => vat::run(a, &ui),
        Command::Studio(a) => studio::run(a, &ui),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            if is_broken_pipe(&err) {
                return ExitCode::SUCCESS;
            }
            note_line!("orthoblend: {}", one_line(&err));
            let bad_input = err.chain().any(|e| {
                e.downcast_ref::<orthoblend::Error>().is_some_and(|e| e.is_bad_input())
                    || e.downcast_ref::<std::io::Error>().is_some()
            });
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}

/// The error on one line; for a file with several problems, the first and where to see them all.
fn one_line(err: &anyhow::Error) -> String {
    let text = format!("{err:#}");
    let inconsistent = err.chain().find_map(|e| match e.downcast_ref::<orthoblend::Error>() {
        Some(e @ orthoblend::Error::Inconsistent { path, problems, .. }) => Some((path, problems.len() + e.more())),
        _ => None,
    });
    match inconsistent {
        Some((path, n)) if n > 1 => {
            let short = format!(" ({} more)", n - 1);
            let long = format!(" ({} more: orthoblend inspect --check {})", n - 1, path.display());
            match text.rfind(&short) {
                Some(i) => format!("{}{long}{}", &text[..i], &text[i + short.len()..]),
                None => text,
            }
        }
        _ => text,
    }
}

fn is_broken_pipe(err: &anyhow::Error) -> bool {
    let broken = Some(std::io::ErrorKind::BrokenPipe);
    err.chain().any(|e| {
        e.downcast_ref::<std::io::Error>().map(|e| e.kind()) == broken
            || e.downcast_ref::<serde_json::Error>().and_then(|e| e.io_error_kind()) == broken
    })
}

/// A library error that names no file itself (a request the data cannot satisfy) gets `what`,
/// the files the step works on, in front: every refusal says which files it is about.
pub fn naming<T>(r: orthoblend::Result<T>, what: impl FnOnce() -> String) -> anyhow::Result<T> {
    r.map_err(|e| match e {
        orthoblend::Error::Invalid(_) => anyhow::Error::new(e).context(what()),
        other => other.into(),
    })
}

/// Reads a take with a progress bar; prints the reader's warnings when `notes`.
pub fn read_take(
    path: &std::path::Path,
    opts: &orthoblend::mocap::ReadOptions,
    ui: &Ui,
    notes: bool,
) -> anyhow::Result<orthoblend::mocap::Loaded> {
    Ok(load_take(path, opts, ui, notes)?)
}

/// The takes `--mocap` names (files, folders, lists), each read with [`read_take`]'s progress
/// and notes when a build or an analysis comes to it, named by its file's stem.
pub fn session_takes<'a>(
    files: &'a [std::path::PathBuf],
    opts: &'a orthoblend::mocap::ReadOptions,
    ui: &'a Ui,
) -> anyhow::Result<orthoblend::mocap::Takes<'a>> {
    let names = files.iter().map(|p| orthoblend::mocap::clip_name(p)).collect();
    Ok(orthoblend::mocap::Takes::new(names, |i| Ok(load_take(&files[i], opts, ui, true)?.take))?)
}

/// [`read_take`] with the library's error.
fn load_take(
    path: &std::path::Path,
    opts: &orthoblend::mocap::ReadOptions,
    ui: &Ui,
    notes: bool,
) -> orthoblend::Result<orthoblend::mocap::Loaded> {
    let bar = ui.progress(0, "reading");
    let loaded = orthoblend::mocap::read_with_progress(path, opts, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    if notes {
        ui.notes(path, &loaded.warnings);
    }
    Ok(loaded)
}
