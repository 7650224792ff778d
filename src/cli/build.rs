//! `orthoblend build`: mocap + face mesh + layout -> glTF with per-region morph targets and the
//! capture as weight animation.

use anyhow::Result;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use orthoblend::asset::Asset;
use orthoblend::build::{
    build_takes, BuildOptions, BuildReport, Deform, Interpolation, KeyReport, RigTolerance, Tolerance,
};
use orthoblend::gltf::WriteReport;
use orthoblend::layout::Layout;
use orthoblend::output::Outputs;

use super::Ui;

#[derive(Clone, Copy, clap::ValueEnum)]
pub(super) enum HeadMotion {
    /// Animate node `head` with the captured head motion.
    Keep,
    /// Leave head motion out (the face stays still, only expressions play).
    Remove,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(super) enum Keys {
    /// A LINEAR key per captured frame.
    Linear,
    /// Reduced Catmull-Rom keys (CUBICSPLINE).
    CatmullRom,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(super) enum WeightRange {
    /// Weights in [0, 1] (0.5 = the mean face), which every client keeps: Blender's sliders and
    /// gltfpack's 8-bit weights clamp to [0, 1]. The range of each blendshape is in the model.
    Unit,
    /// Weights in standard deviations of the capture (1.0 = one sigma, 0 = the mean face).
    Sigma,
}

/// `--tolerance` as given: a plain number is in the curves' own unit, sigmas of the capture for
/// orthoblend's blendshapes and the rig's weights for a rig.
#[derive(Clone, Copy, Debug)]
pub(super) enum ToleranceArg {
    Plain(f64),
    Sigma(f64),
    Millimetres(f64),
}

impl ToleranceArg {
    fn blendshapes(self) -> Tolerance {
        match self {
            ToleranceArg::Plain(x) | ToleranceArg::Sigma(x) => Tolerance::Sigma(x),
            ToleranceArg::Millimetres(mm) => Tolerance::Millimetres(mm),
        }
    }

    /// The tolerance on a rig's curves; sigmas are refused (a rig's weights are not in them).
    pub(super) fn rig(self) -> Result<RigTolerance, String> {
        match self {
            ToleranceArg::Plain(x) => Ok(RigTolerance::Weight(x)),
            ToleranceArg::Millimetres(mm) => Ok(RigTolerance::Millimetres(mm)),
            ToleranceArg::Sigma(x) => Err(format!(
                "--tolerance {x}sigma: a rig's weights are not in sigmas; give a weight ({x}) or millimetres at the \
                 markers (0.1mm)"
            )),
        }
    }

    pub(super) fn describe(self) -> String {
        match self {
            ToleranceArg::Plain(x) => format!("{x}"),
            ToleranceArg::Sigma(x) => format!("{x} sigma"),
            ToleranceArg::Millimetres(mm) => format!("{mm} mm"),
        }
    }
}

fn parse_tolerance(s: &str) -> Result<ToleranceArg, String> {
    let (number, unit) = match s.find(|c: char| c.is_ascii_alphabetic()) {
        Some(i) => s.split_at(i),
        None => (s, ""),
    };
    let x: f64 = number.trim().parse().map_err(|_| format!("'{s}' is not a tolerance such as 0.3mm or 0.01"))?;
    if !(x.is_finite() && x > 0.0) {
        return Err(format!("the tolerance must be positive, got {s}"));
    }
    match unit.trim() {
        "" => Ok(ToleranceArg::Plain(x)),
        "mm" => Ok(ToleranceArg::Millimetres(x)),
        "sigma" | "sigmas" => Ok(ToleranceArg::Sigma(x)),
        other => Err(format!("unknown tolerance unit '{other}' (mm or sigma)")),
    }
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(super) enum DeformMethod {
    /// Biharmonic interpolation: the skin follows every marker exactly and smoothly; skin far
    /// from every marker holds still ([deform] radius in the layout).
    Biharmonic,
    /// The paper's feature-point deformation (geodesic sine falloff, Kshirsagar et al.).
    Fpd,
}

#[derive(clap::Args)]
pub struct Args {
    /// The capture (.c3d, .trc, .csv), or the takes of one session: several files, a folder of
    /// them, or a text file with one path per line. One model is fitted over every take, and
    /// each becomes an animation named by its file's stem.
    #[arg(long, required = true, num_args = 1..)]
    pub(super) mocap: Vec<PathBuf>,
    /// The static face mesh (.obj).
    #[arg(long, required_unless_present_any = ["rig", "model"], conflicts_with = "rig")]
    mesh: Option<PathBuf>,
    /// The model of an asset built before (.glb or .gltf), instead of one fitted to the takes.
    /// Alone, the takes are added to that asset: each projected onto its model as a new clip,
    /// its mesh, targets and clips kept as they are. With --mesh, a fresh asset is built on that
    /// mesh from the model, so its clips mean the same blendshapes as the asset's (--layout
    /// then binds the new mesh; default: the model's own layout). With --rig, the take is
    /// stabilized onto the model's head reference and measured from its mean (any asset's
    /// model, a rig asset's too), so every take's rig asset shares one head frame and rest.
    #[arg(long, value_name = "ASSET")]
    pub(super) model: Option<PathBuf>,
    /// With --model: a take named like one of the asset's clips replaces that clip (otherwise it
    /// is refused).
    #[arg(long, requires = "model")]
    pub(super) replace: bool,
    /// Drive your own blendshape rig instead (.glb or .gltf with morph targets): the output is
    /// the rig with the capture solved for its shapes' weights, as one more animation. The
    /// layout's [bind] names vertices of the rig's face; [rig] sets ranges, held shapes and
    /// exclusive pairs.
    #[arg(long)]
    pub(super) rig: Option<PathBuf>,
    /// With --rig: the rig's face mesh by name (default: the mesh with the most targets).
    #[arg(long, requires = "rig", value_name = "NAME")]
    pub(super) rig_mesh: Option<String>,
    /// The marker layout (TOML) with the [bind] table. Without it (and without --model), a
    /// layout is suggested from the takes and bound to --mesh or --rig, as `layout suggest`
    /// does, and written beside the output (`face.glb` gives `face.layout.toml`).
    #[arg(long)]
    pub(super) layout: Option<PathBuf>,
    /// Output: .glb, or .gltf with a .bin beside it.
    #[arg(short, long)]
    pub(super) output: PathBuf,
    /// Keys of the weight animation: one per frame (linear), or reduced Catmull-Rom keys written
    /// as glTF CUBICSPLINE.
    #[arg(long, value_enum, default_value = "linear")]
    pub(super) interpolation: Keys,
    /// With catmull-rom: how far the reduced curves may stray from the captured frames, at every
    /// frame: `0.3mm` bounds every reconstructed marker (and so the face) in millimetres; a plain
    /// number bounds every weight curve in its own unit: sigmas of the capture (`0.01sigma`), or
    /// with --rig the rig's weights.
    #[arg(long, default_value = "0.01", value_parser = parse_tolerance)]
    pub(super) tolerance: ToleranceArg,
    /// Remove frame-to-frame noise below the capture's noise level from the weight curves before
    /// they are keyed; the report says how much it moved the markers.
    #[arg(long)]
    pub(super) smooth: bool,
    /// Head motion in the asset.
    #[arg(long, value_enum, default_value = "keep")]
    pub(super) head_motion: HeadMotion,
    /// How the mesh follows the markers (default: biharmonic).
    #[arg(long, value_enum, conflicts_with = "rig")]
    pub(super) deform: Option<DeformMethod>,
    /// How weights are stored (default: unit; a rig keeps its own range).
    #[arg(long, value_enum, conflicts_with = "rig")]
    pub(super) weights: Option<WeightRange>,
    /// Where the actor holds a neutral face: seconds into the capture (`T`), or a still span to
    /// average (`T0..T1`). The mesh then keeps its own shape and takes the actor's motion from
    /// the neutral; needed when the mesh is a character, not the actor (overrides [neutral]).
    #[arg(long, value_name = "SECONDS")]
    pub(super) neutral: Option<orthoblend::layout::Neutral>,
    /// Also write the build report as JSON.
    #[arg(long)]
    pub(super) report: Option<PathBuf>,
    /// Also write the blendshape contact sheet (PNG): every region's components at -2, 0 and
    /// +2 sigma.
    #[arg(long)]
    pub(super) preview: Option<PathBuf>,
    #[command(flatten)]
    pub(super) read: super::MocapArgs,
}

pub fn run(a: Args, ui: &Ui) -> Result<ExitCode> {
    let mesh_path = match (&a.mesh, &a.rig, &a.model) {
        (_, Some(_), _) => return super::build_rig::run(&a, ui),
        (None, None, Some(_)) => return super::build_model::run(&a, ui),
        (Some(m), None, _) => m.clone(),
        (None, None, None) => anyhow::bail!(orthoblend::Error::Invalid(
            "build needs --mesh FACE.obj, --rig RIG.glb or --model ASSET.glb".into()
        )),
    };
    let model = a.model.as_deref().map(super::build_model::saved_model).transpose()?;
    let files = orthoblend::mocap::session_files(&a.mocap)?;
    let mesh = orthoblend::mesh::obj::read(&mesh_path)?;
    ui.notes(&mesh_path, &mesh.warnings);
    let mut suggested = None;
    let (layout, layout_path) = match (&a.layout, &model) {
        (Some(p), _) => (Layout::read(p)?, p.clone()),
        (None, Some(m)) => (m.layout.clone(), a.model.clone().unwrap_or_default()),
        (None, None) => {
            let (layout, text) = suggest_layout(&a, &files, (&mesh.mesh, None, &mesh_path), ui)?;
            suggested = Some(text);
            (layout, a.suggested_layout_path())
        }
    };
    let mut out = Outputs::protecting(
        files
            .iter()
            .chain(&a.mocap)
            .map(|p| p.as_path())
            .chain([layout_path.as_path()].into_iter().filter(|_| suggested.is_none()))
            .chain(a.model.as_deref())
            .chain(mesh.files.iter().map(|p| p.as_path())),
    );
    if let Some(text) = &suggested {
        out.write(&layout_path, text.as_bytes())?;
    }
    let read = a.read.options(layout.mocap_units);
    let takes = super::session_takes(&files, &read, ui)?;
    let bar = ui.progress(2, "building");
    let mut opts = options(&a);
    if files.len() > 1 {
        // A session's clips wait in a scratch file beside the output, so that memory holds one
        // take and not every clip.
        opts.spill = Some(a.output.parent().map(Path::to_path_buf).unwrap_or_default());
    }
    let sources: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
    let built = match model {
        Some(model) => orthoblend::build::build_onto(model, takes, &mesh.mesh, &layout, &opts),
        None => build_takes(takes, &mesh.mesh, &layout, &opts),
    };
    let mut built = super::naming(built, || {
        format!(
            "building {} from {}, {} and {}",
            a.output.display(),
            sources.join(", "),
            mesh_path.display(),
            layout_path.display()
        )
    })?;
    bar.inc(1);
    let written = built.write_to(&mut out, &a.output)?;
    let (asset, report) = (&built.asset, &built.report);
    if let Some(p) = &a.preview {
        let posed = orthoblend::gltf::Posed::of_asset(asset)?;
        let sheet = orthoblend::render::blendshape_sheet(
            &posed,
            &orthoblend::render::sheet_title(&a.output),
            &orthoblend::render::PreviewOptions { width: 1536, height: 1920, ..Default::default() },
        );
        sheet.stage_png(&mut out, p)?;
    }
    if let Some(p) = &a.report {
        let json = serde_json::json!({ "build": report, "written": &written });
        out.write(p, &serde_json::to_vec_pretty(&json)?)?;
    }
    out.commit()?;
    bar.finish_and_clear();
    for w in report.warnings.iter().chain(&written.warnings) {
        ui.note(w);
    }
    if !ui.quiet {
        print_mesh(report, asset);
        print_animation(&a, report, asset, &written);
    }
    if let Some(p) = a.preview.as_ref().filter(|_| !ui.quiet) {
        note_line!("orthoblend: wrote the blendshape contact sheet to {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}

impl Args {
    /// Where a build without --layout writes the layout it suggests: beside the output,
    /// `face.glb` giving `face.layout.toml`.
    pub(super) fn suggested_layout_path(&self) -> PathBuf {
        self.output.with_extension("layout.toml")
    }
}

/// A build without a layout: the layout suggested from the takes and bound to the face (a mesh,
/// its units when known, its file), as it is read back from the text that will be written
/// beside the output, and that text; one line says so.
pub(super) fn suggest_layout(
    a: &Args,
    files: &[PathBuf],
    face: (&orthoblend::mesh::Mesh, Option<orthoblend::mocap::Units>, &Path),
    ui: &Ui,
) -> Result<(Layout, String)> {
    let options = orthoblend::layout::suggest::Options::default();
    let suggestion = super::layout::suggested(files, &a.read, Some(face), options, ui)?;
    let path = a.suggested_layout_path();
    let text = suggestion.to_toml();
    let layout = Layout::parse(&text, &path)?;
    if !ui.quiet {
        note_line!(
            "orthoblend: no --layout: writing the layout suggested from the capture to {} (review it): {}",
            path.display(),
            super::layout::summary(&suggestion)
        );
    }
    Ok((layout, text))
}

/// The library's build options from the command line's.
pub(super) fn options(a: &Args) -> BuildOptions {
    let interpolation = match a.interpolation {
        Keys::Linear => Interpolation::Linear,
        Keys::CatmullRom => Interpolation::CatmullRom(a.tolerance.blendshapes()),
    };
    BuildOptions {
        interpolation,
        smooth: a.smooth,
        remove_head_motion: matches!(a.head_motion, HeadMotion::Remove),
        weights: match a.weights.unwrap_or(WeightRange::Unit) {
            WeightRange::Unit => orthoblend::asset::WeightRange::Unit,
            WeightRange::Sigma => orthoblend::asset::WeightRange::Sigma,
        },
        deform: match a.deform.unwrap_or(DeformMethod::Biharmonic) {
            DeformMethod::Biharmonic => Deform::Biharmonic,
            DeformMethod::Fpd => Deform::Fpd,
        },
        neutral: a.neutral,
        ..Default::default()
    }
}

/// How the markers sit on the mesh, how the capture was carried onto it and how it deforms.
fn print_mesh(r: &BuildReport, asset: &Asset) {
    let bound = r.markers.iter().filter(|m| m.bound).count();
    let worst = r.markers.iter().map(|m| m.distance).fold(0.0, f64::max);
    note_line!(
        "orthoblend: {} markers on the mesh ({bound} bound, {} placed by registration; farthest {worst:.3} {} from \
         the surface)",
        r.markers.len(),
        r.markers.len() - bound,
        asset.model.mesh_units,
    );
    let placed: Vec<_> = r.markers.iter().filter_map(|m| m.placed.map(|p| (m, p))).collect();
    if let Some((far, p)) = placed.iter().max_by(|a, b| a.1.distance.total_cmp(&b.1.distance)) {
        let moved = placed.iter().map(|(_, p)| p.last_move).fold(0.0, f64::max);
        note_line!(
            "orthoblend:   placed markers: {} farthest from the surface after the warp ({:.3} {}); the last \
             iteration moved them {moved:.4} at most (per marker in the report)",
            far.label,
            p.distance,
            asset.model.mesh_units
        );
    }
    note_line!(
        "orthoblend: capture to mesh: scale {:.5} ({} to {}), capture x, y, z -> mesh {}, {}, {}",
        r.scale,
        asset.model.model.units,
        asset.model.mesh_units,
        r.axes[0],
        r.axes[1],
        r.axes[2]
    );
    let units = asset.model.mesh_units;
    note_line!(
        "orthoblend: fitted to the {} {} markers ({}), residual {:.4} {units} RMS, {:.4} at most",
        r.binding.markers.len(),
        r.binding.source,
        orthoblend::mesh::bind::list_labels(&r.binding.markers),
        r.binding.rms_residual,
        r.binding.max_residual,
    );
    print_transfer(&r.transfer, units);
    let d = &r.deformation;
    match (d.radius, d.spacing, d.solved, d.held) {
        (Some(radius), Some(spacing), Some(solved), Some(held)) => note_line!(
            "orthoblend: biharmonic deformation: {solved} vertices solved, {held} held still (farther than \
             {radius:.3} {units} from every marker; marker spacing {spacing:.3}), {} parts without markers, \
             {:.2} s",
            d.still_parts.unwrap_or(0),
            d.seconds
        ),
        _ => note_line!("orthoblend: feature-point deformation (geodesic falloff), {:.2} s", d.seconds),
    }
    if d.largest_dropped > 0.0 {
        note_line!(
            "orthoblend: target offsets up to {} um stored as zero (the largest dropped: {:.3} um)",
            orthoblend::build::ZERO_OFFSET * 1e6,
            d.largest_dropped * 1e6
        );
    }
    for (part, n) in &d.attached {
        note_line!("orthoblend:   part '{part}' ({n} vertices) attached as the layout says");
    }
}

/// The model, the animation and what was written.
fn print_animation(a: &Args, r: &BuildReport, asset: &Asset, written: &WriteReport) {
    for (name, explained, rmse) in &r.regions {
        note_line!(
            "orthoblend:   {name:<16} {:>5.1}% of its variance, reconstruction RMSE {rmse:.3} {}",
            100.0 * explained,
            asset.model.model.units
        );
    }
    let head = if matches!(a.head_motion, HeadMotion::Keep) { "animated on node 'head'" } else { "removed" };
    match &r.clips[..] {
        [clip] => note_line!(
            "orthoblend: {} morph targets, {} frames at {} Hz, {} gap samples filled, head motion {head}",
            r.targets,
            r.frames,
            clip.rate,
            r.filled_samples,
        ),
        clips => {
            note_line!(
                "orthoblend: {} morph targets, {} clips ({} frames), {} gap samples filled, head motion {head}",
                r.targets,
                clips.len(),
                r.frames,
                r.filled_samples
            );
            for c in &r.clips {
                let worst = c.region_rmse.iter().copied().fold(0.0, f64::max);
                note_line!(
                    "orthoblend:   clip {:<16} {} frames at {} Hz, worst region RMSE {worst:.3} {}",
                    c.name,
                    c.frames,
                    c.rate,
                    asset.model.model.units
                );
            }
        }
    }
    if let Some(sm) = &r.smoothing {
        note_line!(
            "orthoblend: smoothing moved the markers {:.3} mm RMS, {:.3} mm at most (noise below the capture's \
             own level)",
            sm.removed_rms_mm,
            sm.removed_max_mm
        );
    }
    if let Some(k) = &r.keys {
        print_keys(k, a.tolerance);
    }
    if let Some(c) = &r.shrinkage {
        note_line!(
            "orthoblend: propagation: the conditional estimator's shrinkage is {}, the best on {} held-out frames",
            c.best,
            c.test_frames
        );
    }
    note_line!(
        "orthoblend: wrote {} ({} bytes; morph-target accessors: {} sparse, {} dense, {} zero without data; \
         {} bytes saved against dense)",
        a.output.display(),
        written.bytes,
        written.sparse_accessors,
        written.dense_accessors,
        written.zero_accessors,
        written.sparse_saved_bytes
    );
}

/// How the capture was carried onto the mesh, for the terminal.
fn print_transfer(t: &orthoblend::build::TransferReport, units: orthoblend::mocap::Units) {
    use orthoblend::build::Base;
    let face = if t.actor_mesh { "the actor's face" } else { "another face than the actor's" };
    note_line!(
        "orthoblend: shape residual {:.2} mm RMS ({:.2} mm at most): the mesh is taken for {face}",
        t.shape_residual_mm,
        t.shape_residual_max_mm
    );
    if let Some(n) = &t.neutral {
        let filled = if n.filled.is_empty() { String::new() } else { format!(", {} markers filled", n.filled.len()) };
        note_line!("orthoblend: neutral at {} (frames {}-{}{filled})", n.asked, n.frames[0], n.frames[1]);
    }
    let base = match t.base {
        Base::MeanMarkers => "the mesh deformed to the mean marker shape".to_string(),
        Base::Neutral => "the mesh plus the transferred mean expression (mean - neutral)".to_string(),
        Base::Mesh => format!("the mesh as it is ({units}), taken as the mean face"),
    };
    note_line!("orthoblend: base face: {base}");
    if t.scale == orthoblend::layout::TransferScale::Region {
        let scales: Vec<String> = t.region_scales.iter().map(|(r, x)| format!("{r} {x:.3}")).collect();
        note_line!("orthoblend: displacements scaled per region: {}", scales.join(", "));
    }
}

/// What key reduction kept and what it cost at the markers, for the terminal.
pub(super) fn print_keys(k: &KeyReport, tolerance: ToleranceArg) {
    let mut busiest: Vec<&(String, usize)> = k.limited_by.iter().filter(|(_, n)| *n > 0).collect();
    busiest.sort_by_key(|b| std::cmp::Reverse(b.1));
    let busiest: Vec<String> = busiest.iter().take(3).map(|(name, n)| format!("{name} {n}")).collect();
    note_line!(
        "orthoblend: {} keys for {} frames (tolerance {}); the worst marker is {:.3} mm from its unreduced \
         position; the curves that need the most keys: {}",
        k.keys,
        k.frames,
        tolerance.describe(),
        k.worst_marker_mm,
        busiest.join(", ")
    );
}
