//! `orthoblend analyze`: the blendshape model of a take, as a report.

use anyhow::Result;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::layout::Layout;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The capture (.c3d, .trc, .csv), or the takes of one session (several files, a folder, a
    /// list): one model over all of them, each take's fit, and propagation tested on the last
    /// take against the model of the others.
    #[arg(long, required = true, num_args = 1..)]
    mocap: Vec<PathBuf>,
    /// The marker layout (TOML).
    #[arg(long)]
    layout: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    read: super::MocapArgs,
}

/// Whether propagation helps: on the held-out frames, or on the last take of a session.
fn print_propagation(out: &mut impl Write, r: &orthoblend::model::Analysis) -> Result<()> {
    let u = r.units;
    let p = &r.propagation;
    match r.takes.last() {
        Some(last) => writeln!(
            out,
            "\npropagation on a new take ('{}', {} frames tested, against the model of the other takes' {} frames):",
            last.name, p.test_frames, p.train_frames
        )?,
        None => writeln!(
            out,
            "\npropagation on held-out frames (trained on the first {} frames, tested on {}):",
            p.train_frames, p.test_frames
        )?,
    }
    writeln!(out, "  RMSE ({u}) of the other regions' markers when one region is set to the true weights")?;
    writeln!(out, "  {:<16} {:>12} {:>12} {:>12}", "edited region", "no propagation", "projection", "conditional")?;
    for c in &p.regions {
        writeln!(out, "  {:<16} {:>12.3} {:>12.3} {:>12.3}", c.region, c.without, c.projection, c.conditional)?;
    }
    writeln!(out, "  better estimator on this take: {:?}", p.better)?;
    Ok(())
}

/// For a session: how well the one model fits each take (its worst region).
fn print_takes(out: &mut impl Write, r: &orthoblend::model::Analysis) -> Result<()> {
    if r.takes.is_empty() {
        return Ok(());
    }
    writeln!(out, "takes (the RMSE of each take's reconstruction, its worst region):")?;
    for t in &r.takes {
        let (worst, rmse) = (r.regions.iter().zip(&t.region_rmse))
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or(("", 0.0), |(g, &e)| (g.name.as_str(), e));
        writeln!(
            out,
            "  {:<16} {:>7} frames at {} Hz, {worst} {rmse:.3} {}, head rigidity {:.3}",
            t.name, t.frames, t.rate, r.units, t.head_rms_residual
        )?;
    }
    Ok(())
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let layout = Layout::read(&a.layout)?;
    let opts = a.read.options(layout.mocap_units);
    let files = orthoblend::mocap::session_files(&a.mocap)?;
    let takes = super::session_takes(&files, &opts, ui)?;
    let sources = files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
    let bar = ui.progress(1, "analyzing");
    let (_, r) = super::naming(orthoblend::model::analyze_takes(takes, &layout), || {
        format!("{sources} with {}", a.layout.display())
    })?;
    bar.finish_and_clear();
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &r)?;
        writeln!(out)?;
        return Ok(ExitCode::SUCCESS);
    }
    let u = r.units;
    writeln!(out, "{sources}: {} frames at {} Hz, {}", r.frames, r.rate, u)?;
    print_takes(&mut out, &r)?;
    let s = &r.stabilization;
    writeln!(
        out,
        "head motion removed with {} ({} markers): rigidity residual {:.3} {u}, {} frames interpolated",
        s.markers.join(", "),
        s.markers.len(),
        s.rms_residual,
        s.interpolated_frames
    )?;
    writeln!(out, "\nregions (variance explained by 1, 2, ... components; RMSE of the reconstruction)")?;
    writeln!(
        out,
        "  {:<16} {:>7} {:>6} {:>4}  {:<28} {:>9} {:>9}",
        "region", "markers", "frames", "k", "explained", "rmse", "predicted"
    )?;
    let pct = |v: &[f64]| v.iter().map(|x| format!("{:.1}%", 100.0 * x)).collect::<Vec<_>>().join(" ");
    for g in &r.regions {
        writeln!(
            out,
            "  {:<16} {:>7} {:>6} {:>4}  {:<28} {:>9.3} {:>9.3}",
            g.name,
            g.markers,
            g.frames,
            g.components,
            pct(&g.explained),
            g.rmse.unwrap_or(0.0),
            g.predicted_rmse
        )?;
    }
    writeln!(out, "\nhierarchy nodes")?;
    for g in &r.nodes {
        let last = g.explained.last().copied().unwrap_or(1.0);
        writeln!(
            out,
            "  {:<16} {:>7} {:>6} {:>4}  {:.1}% explained, predicted rmse {:.3} {u}",
            g.name,
            g.markers,
            g.frames,
            g.components,
            100.0 * last,
            g.predicted_rmse
        )?;
        // Above rounding: the pairwise-complete covariance was not positive semi-definite.
        if let Some(c) = g.clamped.filter(|c| *c > 1e-9) {
            writeln!(
                out,
                "  {:<16} {:.2e} of its variance was in negative eigenvalues, set to zero (regions miss markers in different frames)",
                "", c
            )?;
        }
    }
    writeln!(out, "\n{} blendshapes, orthogonality error {:.1e}", r.blendshapes, r.orthogonality_error)?;
    writeln!(
        out,
        "gaps: {} marker samples filled ({} region-frames fitted to partial markers, {} interpolated in time)",
        r.filled_samples, r.partial_fits, r.interpolated_region_frames
    )?;
    print_propagation(&mut out, &r)?;
    Ok(ExitCode::SUCCESS)
}
