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
    #[arg(long, required_unless_present = "model", conflicts_with = "model")]
    layout: Option<PathBuf>,
    /// Test the takes against the model of an asset built before (.glb or .gltf) instead: how
    /// well each new take fits it, against a model of the take alone, and propagation on it.
    #[arg(long, value_name = "ASSET")]
    model: Option<PathBuf>,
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
    print_shrinkage(out, p, None)?;
    print_leaks(out, r)
}

/// The conditional estimator's mean RMSE at each shrinkage tried, and the take's best: what a
/// build stores, or against the asset's own (`stored`).
fn print_shrinkage(out: &mut impl Write, p: &orthoblend::model::PropagationCheck, stored: Option<f64>) -> Result<()> {
    let c = &p.shrinkage;
    let cells: Vec<String> = c.tried.iter().zip(&c.rmse).map(|(s, r)| format!("{s}: {r:.3}")).collect();
    writeln!(out, "  conditional by shrinkage: {}", cells.join(", "))?;
    match stored {
        None => {
            writeln!(out, "  best shrinkage: {} (a build stores it as the asset's; --shrinkage S for another)", c.best)?
        }
        Some(s) => writeln!(out, "  best shrinkage on this take: {} (the asset's is {s})", c.best)?,
    }
    Ok(())
}

/// How far an edit of each region moves the others: its worst blendshape per estimator.
fn print_leaks(out: &mut impl Write, r: &orthoblend::model::Analysis) -> Result<()> {
    let u = r.units;
    writeln!(
        out,
        "
leakage: a +1 sigma edit of one blendshape, propagated; the largest motion ({u}) it gives a marker of another region"
    )?;
    writeln!(out, "  {:<16} {:>10} {:>26} {:>26}", "edited region", "own", "projection", "conditional")?;
    // The motion, the marker, and the largest weight given to another region's blendshape.
    let cell = |m: &orthoblend::model::Moved| format!("{:.3} {}, {:.2}σ", m.largest_motion, m.marker, m.largest);
    for region in &r.regions {
        let prefix = format!("{}_", region.name);
        let of: Vec<_> = r.propagation.leaks.iter().filter(|l| l.blendshape.starts_with(&prefix)).collect();
        let worst = |f: fn(&orthoblend::model::Leak) -> &orthoblend::model::Moved| {
            of.iter().map(|l| f(l)).max_by(|a, b| a.largest_motion.total_cmp(&b.largest_motion))
        };
        let own = of.iter().map(|l| l.own_motion).fold(0.0, f64::max);
        if let (Some(p), Some(c)) = (worst(|l| &l.projection), worst(|l| &l.conditional)) {
            writeln!(out, "  {:<16} {:>10.3} {:>26} {:>26}", region.name, own, cell(p), cell(c))?;
        }
    }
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
    if let Some(asset) = &a.model {
        return run_model(&a, asset, ui);
    }
    let Some(layout_path) = &a.layout else {
        anyhow::bail!(orthoblend::Error::Invalid("analyze needs --layout LAYOUT.toml or --model ASSET.glb".into()))
    };
    let layout = Layout::read(layout_path)?;
    let opts = a.read.options(layout.mocap_units);
    let files = orthoblend::mocap::session_files(&a.mocap)?;
    let takes = super::session_takes(&files, &opts, ui)?;
    let sources = files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
    let bar = ui.progress(1, "analyzing");
    let (_, r) = super::naming(orthoblend::model::analyze_takes(takes, &layout), || {
        format!("{sources} with {}", layout_path.display())
    })?;
    bar.finish_and_clear();
    if a.json {
        return print_json(&r);
    }
    let mut out = std::io::stdout().lock();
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

/// `analyze --model`: the new takes against an asset's model.
fn run_model(a: &Args, asset: &std::path::Path, ui: &Ui) -> Result<ExitCode> {
    let model = super::build_model::saved_model(asset)?;
    let files = orthoblend::mocap::session_files(&a.mocap)?;
    let read = a.read.options(model.layout.mocap_units);
    let mut takes = super::session_takes(&files, &read, ui)?;
    let sources = files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
    let bar = ui.progress(1, "analyzing");
    let r = super::naming(orthoblend::model::fit_new_takes(&model, &mut takes), || {
        format!("{sources} against the model of {}", asset.display())
    })?;
    bar.finish_and_clear();
    if a.json {
        return print_json(&r);
    }
    let mut out = std::io::stdout().lock();
    print_model_fit(&mut out, &r, (&sources, asset))?;
    Ok(ExitCode::SUCCESS)
}

/// Prints `r` as JSON on stdout.
fn print_json(r: &impl serde::Serialize) -> Result<ExitCode> {
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, r)?;
    writeln!(out)?;
    Ok(ExitCode::SUCCESS)
}

/// Each new take against the asset's model: per region, its RMSE by the model and by its own.
fn print_model_fit(
    out: &mut impl Write,
    r: &orthoblend::model::ModelFit,
    (sources, asset): (&str, &std::path::Path),
) -> Result<()> {
    let u = r.units;
    writeln!(out, "{sources} against the model of {} ({} frames):", asset.display(), r.model_frames)?;
    for t in &r.takes {
        let f = &t.fit;
        writeln!(
            out,
            "
{}: {} frames at {} Hz, head rigidity {:.3} {u}",
            f.name, f.frames, f.rate, f.head_rms_residual
        )?;
        writeln!(out, "  {:<16} {:>10} {:>10} {:>6}", "region", "rmse", "own model", "ratio")?;
        for ((name, &rmse), &own) in r.regions.iter().zip(&f.region_rmse).zip(&t.own_rmse) {
            writeln!(out, "  {name:<16} {rmse:>10.3} {own:>10.3} {:>6.2}", rmse / own.max(f64::MIN_POSITIVE))?;
        }
        let p = &t.propagation;
        let mean = |of: fn(&orthoblend::model::RegionCheck) -> f64| {
            p.regions.iter().map(of).sum::<f64>() / p.regions.len().max(1) as f64
        };
        writeln!(
            out,
            "  propagation ({} frames): other regions' RMSE {:.3} {u} without, {:.3} by projection, {:.3} conditional; \
             better: {:?}",
            p.test_frames,
            mean(|c| c.without),
            mean(|c| c.projection),
            mean(|c| c.conditional),
            p.better
        )?;
        print_shrinkage(out, p, Some(r.shrinkage))?;
    }
    writeln!(out, "\nrmse: the take's reconstruction by the model ({u}); own model: a model of the take alone with as many components")?;
    Ok(())
}
