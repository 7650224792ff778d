//! `orthoblend studio`: serve the interactive editor for one asset on 127.0.0.1.

use anyhow::Result;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::studio::{Open, Server, Session};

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
    let opts = Open { reference: a.reference.as_deref(), animation: a.animation.as_deref(), model: a.model.as_deref() };
    let mut session = Session::open(&a.input, &opts)?;
    ui.notes(&a.input, &session.info().notes);
    let server = Server::bind(a.port)?;
    let url = server.url();
    // The address is the one line on stdout, for scripts; the rest goes to stderr.
    writeln!(std::io::stdout(), "{url}")?;
    std::io::stdout().flush()?;
    if !ui.quiet {
        eprintln!("orthoblend: studio for {} at the address above (Ctrl+C to stop)", a.input.display());
    }
    if a.open {
        if let Err(e) = open(&url) {
            ui.note(&format!("could not open a browser ({e}): open the address by hand"));
        }
    }
    let quiet = ui.quiet;
    server.run(&mut session, &mut |line| {
        if !quiet {
            eprintln!("orthoblend: studio: {line}");
        }
    })?;
    Ok(ExitCode::SUCCESS)
}
