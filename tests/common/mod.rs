//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::io::Write;
use std::path::PathBuf;

/// Why a test could not run, as the summary at the end of `make test` groups them.
#[derive(Clone, Copy)]
pub enum Missing {
    /// `../shared`, the real data.
    Shared,
    /// The Python venv with the reference C3D readers.
    Venv,
    /// The npm glTF clients.
    Clients,
    /// Debian's Blender.
    Blender,
    /// Debian's Chromium.
    Chromium,
}

impl Missing {
    /// The line the summary prints for this reason.
    fn reason(self) -> &'static str {
        match self {
            Missing::Shared => "../shared not found (see README, Real data)",
            Missing::Venv => "the Python venv tests/venv is missing (make test creates it)",
            Missing::Clients => "the npm clients in tests/clients are not installed (make test installs them)",
            Missing::Blender => "blender is not installed (make test installs it when run as root)",
            Missing::Chromium => "chromium is not installed (make test installs it when run as root)",
        }
    }

    /// The variable that turns this skip into a failure.
    fn required_by(self) -> &'static str {
        match self {
            Missing::Shared => "ORTHOBLEND_REQUIRE_SHARED",
            _ => "ORTHOBLEND_REQUIRE_CLIENTS",
        }
    }
}

/// The list of skipped tests that `make test` summarises at its end: `target/skipped-tests.txt`,
/// a line per skip (`test name`, a tab, the reason).
pub fn skip_list() -> PathBuf {
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    tmp.parent().map_or(tmp.clone(), |t| t.to_path_buf()).join("skipped-tests.txt")
}

/// Gives up on the running test (or the part of it that needs `what`): fails under the
/// variable that requires it, else prints a notice and records the skip in [`skip_list`], so
/// that a test which passed by skipping is not counted as passed.
pub fn skip(missing: Missing, what: &str) {
    let var = missing.required_by();
    if std::env::var(var).as_deref() == Ok("1") {
        panic!("{var}=1 but {what} is missing");
    }
    eprintln!("notice: skipping, {what} is absent: {}", missing.reason());
    let test = std::thread::current().name().unwrap_or("an unnamed test").to_string();
    let binary = std::env::args().next().and_then(|a| {
        let stem = std::path::Path::new(&a).file_stem()?.to_string_lossy().into_owned();
        Some(stem.rsplit_once('-').map_or(stem.clone(), |(s, _)| s.to_string()))
    });
    let line = format!("{}::{test}\t{}\n", binary.unwrap_or_default(), missing.reason());
    let file = std::fs::OpenOptions::new().create(true).append(true).open(skip_list());
    // One write of one short line: appends from parallel tests do not interleave.
    if let Err(e) = file.and_then(|mut f| f.write_all(line.as_bytes())) {
        eprintln!("notice: could not record the skip in {}: {e}", skip_list().display());
    }
}

/// The project's `../shared` folder of third-party test data, or `None` (with a printed notice)
/// when it is absent. With `ORTHOBLEND_REQUIRE_SHARED=1` an absent folder fails the test.
pub fn shared(what: &str) -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared");
    let p = dir.join(what);
    if p.exists() {
        return Some(p);
    }
    skip(Missing::Shared, &p.display().to_string());
    None
}

/// The project root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The Python of the test venv with the reference C3D readers (`make test` creates it), or `None`
/// with a notice. With `ORTHOBLEND_REQUIRE_CLIENTS=1` a missing venv fails the test.
pub fn reference_python() -> Option<PathBuf> {
    let p = root().join("tests/venv/bin/python");
    if p.exists() {
        return Some(p);
    }
    skip(Missing::Venv, &p.display().to_string());
    None
}

/// The test suite's own glTF clients (`tests/clients`, installed by `make test` with npm), or
/// `None` with a notice. With `ORTHOBLEND_REQUIRE_CLIENTS=1` missing clients fail the test.
pub fn clients() -> Option<PathBuf> {
    let dir = root().join("tests/clients");
    if dir.join("node_modules/gltf-validator").exists() {
        return Some(dir);
    }
    skip(Missing::Clients, &dir.join("node_modules").display().to_string());
    None
}

/// The sample's layout re-bound to another face mesh (see `sample::rebind`).
pub fn layout_for(mesh: &orthoblend::mesh::Mesh, candidates: std::ops::Range<usize>) -> orthoblend::layout::Layout {
    let s = orthoblend::sample::generate(1).unwrap();
    orthoblend::sample::rebind(&s, mesh, candidates)
}

/// A vendor's sparser marker set on the ICT head, for captures made from the shared
/// performances: 32 of `docs/ict-layout.toml`'s face markers (spread evenly over its regions)
/// renamed `section<r>-<k>`, and six head markers `root-1` to `root-6` left to the skull.
pub fn vendor_layout() -> orthoblend::layout::Layout {
    let ict = orthoblend::layout::Layout::read(&root().join("docs/ict-layout.toml")).unwrap();
    let all: Vec<(usize, &String)> =
        ict.regions.iter().enumerate().flat_map(|(r, region)| region.markers.iter().map(move |m| (r, m))).collect();
    let kept: Vec<(usize, &String)> = (0..32).map(|j| all[j * all.len() / 32]).collect();
    let mut layout = ict.clone();
    layout.bind.clear();
    layout.nodes.clear();
    layout.attach.clear();
    layout.transfer.neutral = None;
    layout.stabilize = (1..=6).map(|k| format!("root-{k}")).collect();
    for (r, region) in layout.regions.iter_mut().enumerate() {
        region.markers.clear();
        for (k, (_, m)) in kept.iter().filter(|(of, _)| *of == r).enumerate() {
            let label = format!("section{}-{}", r + 1, k + 1);
            layout.bind.insert(label.clone(), ict.bind[*m]);
            region.markers.push(label);
        }
    }
    layout.regions.retain(|r| !r.markers.is_empty());
    layout
}

/// Blender on the PATH (`make test` installs Debian's package when it runs as root), or `None`
/// with a notice. With `ORTHOBLEND_REQUIRE_CLIENTS=1` a missing Blender fails the test.
pub fn blender() -> Option<PathBuf> {
    let found = std::env::var_os("PATH")
        .and_then(|p| std::env::split_paths(&p).map(|d| d.join("blender")).find(|b| b.is_file()));
    if found.is_some() {
        return found;
    }
    skip(Missing::Blender, "blender");
    None
}

/// Builds the sample asset with extra `build` arguments.
pub fn build_sample(out: &std::path::Path, extra: &[&str]) {
    build_sample_command(out).args(extra).assert().success();
}

/// The `orthoblend -q build` command over the sample, writing `out`, for more arguments.
pub fn build_sample_command(out: &std::path::Path) -> assert_cmd::Command {
    let dir = root().join("samples");
    build_command(&dir.join("take.c3d"), &dir.join("face.obj"), out)
}

/// The `orthoblend -q build` command of `mocap` on `mesh` with the sample's layout, writing `out`.
pub fn build_command(mocap: &std::path::Path, mesh: &std::path::Path, out: &std::path::Path) -> assert_cmd::Command {
    build_takes_command(&[mocap], mesh, out)
}

/// As [`build_command`], of the takes `mocap` (files, folders or lists) into one asset.
pub fn build_takes_command(
    mocap: &[&std::path::Path],
    mesh: &std::path::Path,
    out: &std::path::Path,
) -> assert_cmd::Command {
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.args(["-q", "build", "--mocap"])
        .args(mocap)
        .arg("--mesh")
        .arg(mesh)
        .arg("--layout")
        .arg(root().join("samples/layout.toml"))
        .arg("-o")
        .arg(out);
    c
}

/// The sample take cut into `parts` (name, frames), each written as `DIR/NAME.c3d`: the takes of
/// a session, named by the clips they become.
pub fn cut_sample(dir: &std::path::Path, parts: &[(&str, std::ops::Range<usize>)]) -> Vec<std::path::PathBuf> {
    let take = orthoblend::mocap::read(&root().join("samples/take.c3d"), &Default::default()).unwrap().take;
    let write = |(name, range): &(&str, std::ops::Range<usize>)| {
        let path = dir.join(format!("{name}.c3d"));
        orthoblend::mocap::write(&path, &take.select_frames(&range.clone().collect::<Vec<_>>()), None).unwrap();
        path
    };
    parts.iter().map(write).collect()
}

/// The sample as an asset of two clips, `smile` and `talk` (its two halves), in `dir/lib.glb`.
pub fn two_clip_sample(dir: &std::path::Path) -> std::path::PathBuf {
    let parts = cut_sample(dir, &[("smile", 0..600), ("talk", 600..1200)]);
    let lib = dir.join("lib.glb");
    let parts: Vec<&std::path::Path> = parts.iter().map(|p| p.as_path()).collect();
    build_takes_command(&parts, &root().join("samples/face.obj"), &lib).assert().success();
    lib
}

/// Per marker, the largest distance between two takes of the same labels (their units), over
/// the frames `frames` selects.
pub fn marker_errors(
    a: &orthoblend::mocap::Take,
    b: &orthoblend::mocap::Take,
    frames: impl Fn(usize) -> bool,
) -> Vec<f64> {
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.frames, b.frames);
    let m = a.markers();
    let mut out = vec![0f64; m];
    for f in (0..a.frames).filter(|&f| frames(f)) {
        for (i, o) in out.iter_mut().enumerate() {
            let p = &a.positions[(f * m + i) * 3..(f * m + i) * 3 + 3];
            let q = &b.positions[(f * m + i) * 3..(f * m + i) * 3 + 3];
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt() as f64;
            *o = o.max(d);
        }
    }
    out
}

/// RMS and largest marker distance between two takes.
pub fn take_error(a: &orthoblend::mocap::Take, b: &orthoblend::mocap::Take) -> (f64, f64) {
    assert_eq!(a.positions.len(), b.positions.len());
    let (mut sum, mut max) = (0f64, 0f64);
    for (p, q) in a.positions.chunks_exact(3).zip(b.positions.chunks_exact(3)) {
        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)) as f64;
        sum += d;
        max = max.max(d.sqrt());
    }
    ((sum / (a.positions.len() / 3) as f64).sqrt(), max)
}

/// RMS distance (the takes' units) of `a` from `b` over the samples of markers `labels` that
/// both have.
pub fn valid_rms(a: &orthoblend::mocap::Take, b: &orthoblend::mocap::Take, labels: &[String]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for l in labels {
        let (i, j) = (a.marker(l).unwrap(), b.marker(l).unwrap());
        for f in (0..a.frames).filter(|&f| a.is_valid(f, i) && b.is_valid(f, j)) {
            let (p, q) = (a.position(f, i), b.position(f, j));
            sum += (0..3).map(|k| ((p[k] - q[k]) as f64).powi(2)).sum::<f64>();
            n += 1;
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

/// Reconstructs an asset through the library, the model taken from `model` when given.
pub fn reconstruct(path: &std::path::Path, model: Option<&std::path::Path>) -> orthoblend::mocap::Take {
    let model = model.map(|m| orthoblend::gltf::read_model(m).unwrap());
    let imported = orthoblend::gltf::import_with_model(path, None, model).unwrap();
    orthoblend::roundtrip::reconstruct::reconstruct(&imported, None).unwrap().0
}

/// A GLB of `json` and binary chunk `bin`.
pub fn glb(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut text = serde_json::to_vec(json).unwrap();
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend(((28 + text.len() + bin.len()) as u32).to_le_bytes());
    out.extend((text.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&text);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

/// The JSON and binary chunk of a GLB.
pub fn glb_parts(bytes: &[u8]) -> (serde_json::Value, Vec<u8>) {
    let n = u32::from_le_bytes([bytes[12], bytes[13], bytes[14], bytes[15]]) as usize;
    (serde_json::from_slice(&bytes[20..20 + n]).unwrap(), bytes[20 + n + 8..].to_vec())
}

/// How closely a surface follows the sample's truth over the face: error (mm) and crease (the
/// mean norm of the Laplacian of the error field, mm/cm^2).
pub struct Quality {
    pub mean: f64,
    pub p95: f64,
    pub crease: f64,
}

/// The vertices the sample's truth moves (its actions and the jaw): the face.
pub fn face_vertices(s: &orthoblend::sample::Sample) -> Vec<usize> {
    let mut moving = vec![false; s.mesh.vertices()];
    for a in &s.truth.actions {
        a.vertices.iter().for_each(|&v| moving[v as usize] = true);
    }
    s.truth.jaw_vertices.iter().for_each(|&v| moving[v as usize] = true);
    (0..moving.len()).filter(|&v| moving[v]).collect()
}

/// The [`Quality`] of per-frame error fields (`vertices x 3`, mm) over the `face` vertices.
pub fn quality(mesh: &orthoblend::mesh::Mesh, face: &[usize], fields: impl Iterator<Item = Vec<f64>>) -> Quality {
    let tris = mesh.triangles();
    let (mut errors, mut creases) = (Vec::new(), Vec::new());
    for field in fields {
        let lap = orthoblend::mesh::biharmonic::laplacian_norms(&mesh.positions, &tris, &field);
        for &v in face {
            errors.push((0..3).map(|a| field[v * 3 + a].powi(2)).sum::<f64>().sqrt());
            creases.push(lap[v]);
        }
    }
    errors.sort_by(f64::total_cmp);
    Quality {
        mean: errors.iter().sum::<f64>() / errors.len() as f64,
        p95: errors[errors.len() * 95 / 100],
        crease: creases.iter().sum::<f64>() / creases.len() as f64,
    }
}

/// The written asset's error against the sample's truth over the face vertices (mm), every
/// `step`th frame, and the mean norm of
/// the Laplacian of the error field (mm/cm^2).
pub fn written_quality(
    s: &orthoblend::sample::Sample,
    mesh: &orthoblend::mesh::Mesh,
    opts: &orthoblend::build::BuildOptions,
    step: usize,
) -> Quality {
    let out = tempfile::tempdir().unwrap();
    let glb = out.path().join("face.glb");
    let asset = orthoblend::build::build(s.take.clone(), mesh, &s.layout, opts).unwrap().asset;
    orthoblend::gltf::write(&asset, &glb).unwrap();

    let bytes = std::fs::read(&glb).unwrap();
    let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
    let blob = gltf.blob.as_deref().unwrap();
    let get = |_: gltf::Buffer| Some(blob);
    let doc = &gltf.document;
    let face = doc.meshes().find(|m| m.name() == Some("face")).unwrap();
    let names: Vec<String> = serde_json::from_str::<serde_json::Value>(face.extras().as_ref().unwrap().get()).unwrap()
        ["targetNames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(names.len(), 30);
    // Per OBJ vertex: base position and target deltas, from the file (sparse accessors included).
    let n = mesh.vertices();
    let mut base = vec![[0.0f32; 3]; n];
    let mut targets = vec![vec![[0.0f32; 3]; n]; names.len()];
    let mut seen = vec![false; n];
    for p in face.primitives() {
        let obj = p.attributes().find(|(s, _)| s.to_string() == "_OBJ_VERTEX").unwrap().1;
        let obj: Vec<usize> = gltf::accessor::Iter::<f32>::new(obj, get).unwrap().map(|v| v as usize).collect();
        let r = p.reader(get);
        for (i, pos) in r.read_positions().unwrap().enumerate() {
            base[obj[i]] = pos;
            seen[obj[i]] = true;
        }
        let morphs: gltf::mesh::util::ReadMorphTargets<_> = r.read_morph_targets();
        for (t, (pos, _, _)) in morphs.enumerate() {
            for (i, d) in pos.unwrap().enumerate() {
                targets[t][obj[i]] = d;
            }
        }
    }
    // The weights of node "face" at every frame, as a player evaluates them (CUBICSPLINE too).
    let posed = orthoblend::gltf::Posed::load(&glb, None).unwrap();
    let frames = s.take.frames;
    let weights: Vec<f32> = (0..frames).flat_map(|f| posed.weights_at(f as f64 / s.take.rate)).collect();
    let face_vertices: Vec<usize> = face_vertices(s).into_iter().filter(|&v| seen[v]).collect();
    assert!(face_vertices.len() > 5000);
    let fields = (0..frames).step_by(step).map(|f| {
        let truth = s.truth.frame(f);
        let w = &weights[f * names.len()..(f + 1) * names.len()];
        // glTF is in metres, the truth in the mesh's centimetres; the error field in mm.
        let mut field = vec![0.0f64; n * 3];
        for v in (0..n).filter(|&v| seen[v]) {
            let mut p = base[v].map(f64::from);
            for (t, &wt) in w.iter().enumerate() {
                for a in 0..3 {
                    p[a] += wt as f64 * targets[t][v][a] as f64;
                }
            }
            for a in 0..3 {
                field[v * 3 + a] = (p[a] - truth[v * 3 + a] as f64 * 0.01) * 1000.0;
            }
        }
        field
    });
    quality(mesh, &face_vertices, fields)
}

/// Prints a line of progress from a slow test where the user sees it, past the test harness's
/// capture (which holds a passing test's output back), so that no phase of `make test` is
/// silent for long: `test name: what`.
pub fn progress(what: &str) {
    let test = std::thread::current().name().unwrap_or("a test").to_string();
    let _ = writeln!(std::io::stderr(), "  {test}: {what}");
}
