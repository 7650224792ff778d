//! `orthoblend analyze`: the blendshape model of a take, as a report.

use anyhow::Result;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::layout::Layout;

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The capture (.c3d, .trc, .csv).
    #[arg(long)]
    mocap: PathBuf,
    /// The marker layout (TOML).
    #[arg(long)]
    layout: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    read: super::MocapArgs,
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let layout = Layout::read(&a.layout)?;
    let opts = a.read.options(layout.mocap_units);
    let take = super::read_take(&a.mocap, &opts, ui, true)?.take;
    let bar = ui.progress(1, "analyzing");
    let (_, r) = super::naming(orthoblend::model::analyze(take, &layout), || {
        format!("{} with {}", a.mocap.display(), a.layout.display())
    })?;
    bar.finish_and_clear();
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &r)?;
        writeln!(out)?;
        return Ok(ExitCode::SUCCESS);
    }
    let u = r.units;
    writeln!(out, "{}: {} frames at {} Hz, {}", a.mocap.display(), r.frames, r.rate, u)?;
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
    let p = &r.propagation;
    writeln!(
        out,
        "\npropagation on held-out frames (trained on the first {} frames, tested on {}):",
        p.train_frames, p.test_frames
    )?;
    writeln!(out, "  RMSE ({u}) of the other regions' markers when one region is set to the true weights")?;
    writeln!(out, "  {:<16} {:>12} {:>12} {:>12}", "edited region", "no propagation", "projection", "conditional")?;
    for c in &p.regions {
        writeln!(out, "  {:<16} {:>12.3} {:>12.3} {:>12.3}", c.region, c.without, c.projection, c.conditional)?;
    }
    writeln!(out, "  better estimator on this take: {:?}", p.better)?;
    Ok(ExitCode::SUCCESS)
}
