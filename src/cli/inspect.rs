//! `orthoblend inspect`: what is in a mocap file.

use anyhow::Result;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use orthoblend::mocap::{TakeReport, Units};

use super::Ui;

#[derive(clap::Args)]
pub struct Args {
    /// The file: mocap (.c3d, .trc, .csv) or glTF (.glb, .gltf).
    file: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    read: super::MocapArgs,
    /// Declare the coordinates to be in these units (mm, cm, m), whatever the file says.
    #[arg(long)]
    units: Option<Units>,
    /// List every marker, not only those with gaps.
    #[arg(long)]
    all: bool,
    /// Check the file through and list every problem found, with its place (exit 2 if any).
    #[arg(long)]
    check: bool,
}

fn is_gltf(path: &std::path::Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("glb") || e.eq_ignore_ascii_case("gltf"))
}

fn run_gltf(a: &Args) -> Result<ExitCode> {
    let r = orthoblend::gltf::inspect(&a.file)?;
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &r)?;
        writeln!(out)?;
        return Ok(ExitCode::SUCCESS);
    }
    writeln!(out, "{}", r.file)?;
    if let Some(g) = &r.generator {
        writeln!(out, "  generator   {g}")?;
    }
    let shown = r.nodes.len().min(24);
    let more = if r.nodes.len() > shown { format!(" and {} more", r.nodes.len() - shown) } else { String::new() };
    writeln!(out, "  nodes       {}{more}", r.nodes[..shown].join(", "))?;
    for m in &r.meshes {
        writeln!(
            out,
            "  mesh        {}: {} primitives, {} vertices, {} morph targets",
            m.name.as_deref().unwrap_or("(unnamed)"),
            m.primitives,
            m.vertices,
            m.targets
        )?;
        if !m.target_names.is_empty() {
            writeln!(out, "              targets: {}", m.target_names.join(" "))?;
        }
    }
    for an in &r.animations {
        let name = an.name.as_deref().unwrap_or("(unnamed)");
        match an.frames {
            Some(f) => {
                writeln!(out, "  animation   {name}: {:.3} s, {f} frames (keys to {:.3} s)", an.duration, an.last_key)?
            }
            None => writeln!(out, "  animation   {name}: {:.3} s (to the last key)", an.duration)?,
        }
        for c in &an.channels {
            writeln!(out, "              {} {} {} ({} keys)", c.node, c.path, c.interpolation, c.keys)?;
        }
    }
    if !r.extensions_used.is_empty() {
        writeln!(
            out,
            "  extensions  used {}; required {}",
            r.extensions_used.join(", "),
            r.extensions_required.join(", ")
        )?;
    }
    if let Some(m) = &r.model {
        let regions: Vec<String> = m.regions.iter().map(|(n, k)| format!("{n} ({k})")).collect();
        let nodes: Vec<String> = m.nodes.iter().map(|(n, k)| format!("{n} ({k})")).collect();
        writeln!(
            out,
            "  orthoblend  {} markers, {}{} Hz, capture in {}, mesh in {}, weights {}",
            m.markers,
            m.frames.map(|f| format!("{f} frames at ")).unwrap_or_default(),
            m.rate,
            m.units,
            m.mesh_units,
            match m.weights.as_str() {
                "rig" => "the rig's own".to_string(),
                w => format!("in the {w} range"),
            }
        )?;
        if let Some(rig) = &m.rig {
            let held = if rig.held.is_empty() { "none".to_string() } else { rig.held.join(", ") };
            writeln!(out, "              rig: {} shapes solved from the markers; held: {held}", rig.shapes)?;
            writeln!(out, "              the capture's regions: {}", regions.join(", "))?;
        } else {
            writeln!(out, "              regions: {}", regions.join(", "))?;
            writeln!(out, "              hierarchy: {}", nodes.join(", "))?;
            let width = m.blendshapes.iter().map(|b| b.name.len()).max().unwrap_or(0);
            for (i, b) in m.blendshapes.iter().enumerate() {
                let head = if i == 0 { "blendshapes at +1 sigma:" } else { "" };
                writeln!(out, "              {head:<24} {:<width$}  {}", b.name, b.description)?;
            }
        }
        writeln!(
            out,
            "              model: {} bytes of JSON, {} bytes of arrays in accessor 'orthoblend.model'",
            m.json_bytes, m.binary_bytes
        )?;
    }
    if let Some(p) = &r.model_problem {
        writeln!(out, "  orthoblend  {p}")?;
    }
    for n in &r.notes {
        writeln!(out, "  note        {n}")?;
    }
    Ok(ExitCode::SUCCESS)
}

/// `--check`: every problem of the file, or that there are none.
fn run_check(a: &Args) -> Result<ExitCode> {
    let report = if is_gltf(&a.file) && a.read.format.is_none() {
        orthoblend::gltf::check(&a.file)
    } else {
        let loaded = orthoblend::mocap::read(&a.file, &a.read.options(a.units)).map(|_| ());
        orthoblend::CheckReport::new(&a.file, loaded)
    };
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
    } else if report.ok {
        writeln!(out, "{}: no problems found", report.file)?;
    } else {
        let n = report.problems.len() + report.more;
        writeln!(out, "{}: {n} problem{}", report.file, if n == 1 { "" } else { "s" })?;
        for p in &report.problems {
            writeln!(out, "  {p}")?;
        }
        if report.more > 0 {
            writeln!(out, "  ... and {} more", report.more)?;
        }
    }
    Ok(ExitCode::from(if report.ok { 0 } else { 2 }))
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    if a.check {
        return run_check(&a);
    }
    if is_gltf(&a.file) && a.read.format.is_none() {
        return run_gltf(&a);
    }
    let loaded = super::read_take(&a.file, &a.read.options(a.units), ui, false)?;
    let report = TakeReport::new(&a.file, &loaded);
    let mut out = std::io::stdout().lock();
    if a.json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
        return Ok(ExitCode::SUCCESS);
    }
    let r = &report;
    writeln!(out, "{}", r.file)?;
    writeln!(out, "  format      {:?}", r.format)?;
    if let Some(c) = &r.c3d {
        let data = if c.scale < 0.0 { "float".to_string() } else { format!("integer, scale {}", c.scale) };
        writeln!(
            out,
            "  c3d         {:?} processor, {data} data, {} analog words per frame",
            c.processor, c.analog_words_per_frame
        )?;
    }
    writeln!(out, "  frames      {} (from {}) at {} Hz, {:.3} s", r.frames, r.first_frame, r.rate, r.duration)?;
    writeln!(out, "  markers     {}", r.markers)?;
    writeln!(out, "  units       {}", r.units)?;
    writeln!(out, "  gaps        {} samples ({:.2}%)", r.gaps, 100.0 * r.gap_fraction)?;
    if let Some(b) = &r.bounds {
        writeln!(
            out,
            "  bounds      x {:.2} .. {:.2}, y {:.2} .. {:.2}, z {:.2} .. {:.2} {}",
            b.min[0], b.max[0], b.min[1], b.max[1], b.min[2], b.max[2], r.units
        )?;
    }
    let shown: Vec<_> = r.marker_gaps.iter().filter(|m| a.all || m.gaps > 0).collect();
    if !shown.is_empty() {
        writeln!(out, "  {:<24} {:>8} {:>8}", if a.all { "marker" } else { "marker (with gaps)" }, "gaps", "longest")?;
        for m in shown {
            writeln!(out, "  {:<24} {:>8} {:>8}", m.label, m.gaps, m.longest_gap)?;
        }
    }
    for w in &r.warnings {
        writeln!(out, "  warning: {w}")?;
    }
    Ok(ExitCode::SUCCESS)
}
