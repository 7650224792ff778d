//! `orthoblend studio`: serve the interactive editor for one asset on 127.0.0.1.

use anyhow::Result;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::studio::{recovery, Open, Server, Session};

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The asset to edit (.glb or .gltf, with the orthoblend model).
    input: PathBuf,
    /// The original asset: its weights are the captured values the page marks (default: the
    /// input's own).
    #[arg(long, value_name = "ORIGINAL.glb")]
    reference: Option<PathBuf>,
    /// The animation to edit (default: the one that drives the face's weights).
    #[arg(long)]
    animation: Option<String>,
    /// Take the model from this asset (the original) when a tool dropped it from the input.
    #[arg(long, value_name = "ORIGINAL.glb")]
    model: Option<PathBuf>,
    /// Port on 127.0.0.1 (0: any free port).
    #[arg(long, default_value_t = 0)]
    port: u16,
    /// Open the page in the system's browser.
    #[arg(long)]
    open: bool,
    /// Take back the unsaved edits a studio on this asset left in its recovery file.
    #[arg(long)]
    recover: bool,
    /// Keep unsaved edits in this file (default: beside the asset, named after it with
    /// `.recovery.json`).
    #[arg(long, value_name = "FILE")]
    recovery_file: Option<PathBuf>,
}

/// Opens `url` with the desktop's handler for web pages.
fn open(url: &str) -> std::io::Result<()> {
    #[cfg(target_os = "macos")]
    let mut cmd = std::process::Command::new("open");
    #[cfg(target_os = "windows")]
    let mut cmd = {
        let mut c = std::process::Command::new("cmd");
        c.args(["/C", "start", ""]);
        c
    };
    #[cfg(not(any(target_os = "macos", target_os = "windows")))]
    let mut cmd = std::process::Command::new("xdg-open");
    cmd.arg(url).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().map(drop)
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let kept = match &a.recovery_file {
        Some(f) => std::path::absolute(f)?,
        None => recovery::path_for(&a.input)?,
    };
    let mut session = open_session(&a, &kept, ui)?;
    let server = Server::bind(a.port)?;
    let url = server.url();
    // Ctrl+C and SIGTERM stop the server after the request it is answering: what the session
    // holds is then known, and said.
    let stopper = server.stopper();
    ctrlc::set_handler(move || stopper.stop())?;
    // The address is the one line on stdout, for scripts; the rest goes to stderr.
    writeln!(std::io::stdout(), "{url}")?;
    std::io::stdout().flush()?;
    if !ui.quiet {
        note_line!("orthoblend: studio for {} at the address above (Ctrl+C to stop)", a.input.display());
    }
    if a.open {
        if let Err(e) = open(&url) {
            ui.note(&format!("could not open a browser ({e}): open the address by hand"));
        }
    }
    let quiet = ui.quiet;
    server.run(&mut session, &mut |line| {
        if !quiet {
            note_line!("orthoblend: studio: {line}");
        }
    })?;
    Ok(stopped(&session, &a))
}

/// The session: the one the recovery file describes with `--recover`; otherwise the asset's,
/// with a recovery found there offered on the page.
fn open_session(a: &Args, kept: &std::path::Path, ui: &Ui) -> Result<Session> {
    let found = recovery::find(kept)?;
    if let Some(r) = &found {
        r.check(kept)?;
    }
    let mut session = match (found, a.recover) {
        (Some(r), true) => {
            let s = Session::restore(&r)?;
            note_line!("orthoblend: studio: took back {} from {}", recovery::operations(r.ops.len()), kept.display());
            s
        }
        (None, true) => anyhow::bail!(orthoblend::Error::Invalid(format!(
            "{}: no unsaved edits to recover (no file {})",
            a.input.display(),
            kept.display()
        ))),
        (found, false) => {
            let opts = Open {
                reference: a.reference.as_deref(),
                animation: a.animation.as_deref(),
                model: a.model.as_deref(),
            };
            let mut s = Session::open(&a.input, &opts)?;
            if let Some(r) = found {
                note_line!(
                    "orthoblend: studio: {} holds {} from an earlier studio: the page offers them (or start with --recover)",
                    kept.display(),
                    recovery::operations(r.ops.len())
                );
                s.offer(r);
            }
            s
        }
    };
    ui.notes(&a.input, &session.info().notes);
    session.keep_recovery(kept.to_path_buf(), &a.input)?;
    Ok(session)
}

/// What a stop says: unsaved edits and where they are (exit 1), or nothing (exit 0).
fn stopped(session: &Session, a: &Args) -> ExitCode {
    let input = &a.input;
    if !session.unsaved() {
        if let Some(r) = session.recovery().filter(|r| r.pending.is_some()) {
            note_line!(
                "orthoblend: studio: the unsaved edits in {} are left there, neither recovered nor discarded",
                r.path.display()
            );
        }
        return ExitCode::SUCCESS;
    }
    let ops = session.view().ops.len();
    match session.recovery() {
        Some(r) if r.problem.is_none() => note_line!(
            "orthoblend: studio stopped with unsaved edits to {}: {} in the recovery file {} (orthoblend studio {}{} --recover takes them back)",
            input.display(),
            recovery::operations(ops),
            r.path.display(),
            input.display(),
            a.recovery_file.as_ref().map_or(String::new(), |f| format!(" --recovery-file {}", f.display()))
        ),
        r => note_line!(
            "orthoblend: studio stopped with unsaved edits to {}, and its recovery file could not be written ({}): they are lost",
            input.display(),
            r.and_then(|r| r.problem).unwrap_or_else(|| "none was kept".into())
        ),
    }
    ExitCode::from(1)
}
