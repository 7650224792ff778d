//! The fuzz targets: one function per parser and command entry point, each taking arbitrary
//! bytes. An error is a fine answer to any input; a panic, a hang or an abort is a bug.
//! `fuzz/` runs them under libFuzzer (`make fuzz`), and `tests/io/fuzz_corpus.rs` replays the
//! committed corpus through the same functions in `make test`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

use orthoblend::gltf::{self, Posed};
use orthoblend::mocap::{self, ReadOptions};

/// A target: arbitrary bytes in, any answer but a panic.
pub type Target = fn(&[u8]);

/// Every target, by name.
pub const TARGETS: &[(&str, Target)] = &[
    ("c3d", c3d),
    ("trc", trc),
    ("csv", csv),
    ("obj", obj),
    ("mtl", mtl),
    ("layout", layout),
    ("gltf_json", gltf_json),
    ("glb", glb),
    ("accessor", accessor),
    ("edit_ops", edit_ops),
    ("build_mesh", build_mesh),
    ("edit", edit),
    ("asset", asset),
    ("http", http),
];

/// A scratch folder, removed with its files when its thread ends.
struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// This thread's scratch folder (in /dev/shm where there is one: inputs are files). Each thread
/// has its own, so tests replaying targets side by side never read each other's inputs.
fn scratch_dir() -> PathBuf {
    static NEXT: AtomicUsize = AtomicUsize::new(0);
    thread_local! {
        static DIR: Scratch = {
            let shm = Path::new("/dev/shm");
            let base = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
            let n = NEXT.fetch_add(1, Ordering::Relaxed);
            let d = base.join(format!("orthoblend-fuzz-{}-{n}", std::process::id()));
            std::fs::create_dir_all(&d).expect("scratch folder");
            Scratch(d)
        };
    }
    DIR.with(|d| d.0.clone())
}

fn scratch(name: &str, bytes: &[u8]) -> PathBuf {
    let p = scratch_dir().join(name);
    std::fs::write(&p, bytes).expect("scratch file");
    p
}

/// The project's `samples/` and `tests/golden/`, from the test crate or from `fuzz/`.
fn project(rel: &str) -> PathBuf {
    let m = Path::new(env!("CARGO_MANIFEST_DIR"));
    let here = m.join(rel);
    if here.exists() {
        here
    } else {
        m.join("..").join(rel)
    }
}

pub fn c3d(data: &[u8]) {
    let p = scratch("in.c3d", data);
    if let Ok(loaded) = mocap::read(&p, &ReadOptions::default()) {
        let _ = loaded.take.check();
        // What was read can be written back, extras and all.
        if let Some(extras) = &loaded.extras {
            let mut out = orthoblend::output::Outputs::new();
            let _ = mocap::c3d::write_with_extras(&mut out, &scratch_dir().join("out.c3d"), &loaded.take, Some(extras));
        }
    }
}

pub fn trc(data: &[u8]) {
    let p = scratch("in.trc", data);
    let _ = mocap::read(&p, &ReadOptions::default());
}

pub fn csv(data: &[u8]) {
    let p = scratch("in.csv", data);
    let _ = mocap::read(&p, &ReadOptions::default());
    let _ = mocap::read(&p, &ReadOptions { rate: Some(120.0), ..Default::default() });
}

pub fn obj(data: &[u8]) {
    let p = scratch("in.obj", data);
    if let Ok(r) = orthoblend::mesh::obj::read(&p) {
        let _ = r.mesh.triangles();
    }
}

pub fn mtl(data: &[u8]) {
    scratch("in.mtl", data);
    let obj = scratch("mtl.obj", b"mtllib in.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl skin\nf 1 2 3\n");
    let _ = orthoblend::mesh::obj::read(&obj);
}

fn sample_take() -> &'static mocap::Take {
    static TAKE: OnceLock<mocap::Take> = OnceLock::new();
    TAKE.get_or_init(|| {
        mocap::read(&project("samples/take.c3d"), &ReadOptions::default()).expect("the sample take").take
    })
}

pub fn layout(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(l) = orthoblend::layout::Layout::parse(text, Path::new("fuzz.toml")) {
        let _ = l.resolve(sample_take());
        let _ = l.to_toml();
    }
}

/// The commands' ways into a glTF file: inspect, import, pose, diff.
fn gltf_entry_points(p: &Path) {
    let _ = gltf::inspect(p);
    if let Ok(imported) = gltf::import(p, None) {
        let _ = orthoblend::roundtrip::reconstruct::frame_count(&imported, imported.model.model.rate.max(1e-3));
    }
    if let Ok(posed) = Posed::load(p, None) {
        let w = posed.weights_at(0.5);
        let _ = posed.positions(&w);
    }
    let _ = orthoblend::roundtrip::diff::diff(p, p, 1e-6);
}

pub fn gltf_json(data: &[u8]) {
    scratch("in.bin", &[0u8; 1024]);
    gltf_entry_points(&scratch("in.gltf", data));
}

pub fn glb(data: &[u8]) {
    gltf_entry_points(&scratch("in.glb", data));
}

/// One accessor whose description comes from the first bytes and whose data is the rest.
pub fn accessor(data: &[u8]) {
    if data.len() < 10 {
        return;
    }
    let (head, bin) = data.split_at(10);
    let component = [5120, 5121, 5122, 5123, 5125, 5126][head[0] as usize % 6];
    let ty = ["SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4"][head[1] as usize % 7];
    let count = u16::from_le_bytes([head[2], head[3]]) as usize;
    let mut a = serde_json::json!({
        "bufferView": 0, "componentType": component, "type": ty, "count": count,
        "byteOffset": head[4] as usize % 64, "normalized": head[5] & 1 == 1,
    });
    if head[5] & 2 == 2 {
        let index_type = [5121, 5123, 5125][head[8] as usize % 3];
        a["sparse"] = serde_json::json!({
            "count": (head[6] as usize).max(1),
            "indices": { "bufferView": 0, "byteOffset": head[7] as usize % 32,
                         "componentType": index_type },
            "values": { "bufferView": 0, "byteOffset": head[9] as usize % 32 },
        });
    }
    let mut view = serde_json::json!({ "buffer": 0, "byteLength": bin.len() });
    if head[5] & 4 == 4 {
        view["byteStride"] = (4 * (1 + head[9] as usize % 63)).into();
    }
    let doc = serde_json::json!({
        "asset": { "version": "2.0" },
        "buffers": [{ "uri": "acc.bin", "byteLength": bin.len() }],
        "bufferViews": [view],
        "accessors": [a],
    });
    scratch("acc.bin", bin);
    let p = scratch("acc.gltf", &serde_json::to_vec(&doc).unwrap_or_default());
    if let Ok(src) = gltf::Source::open(&p) {
        for a in src.doc.accessors() {
            let _ = src.read(&a);
        }
    }
}

fn golden() -> &'static gltf::Imported {
    static ASSET: OnceLock<gltf::Imported> = OnceLock::new();
    ASSET.get_or_init(|| gltf::import(&project("tests/golden/build.glb"), None).expect("the golden asset"))
}

/// `edit`'s operation grammar (`PATTERN=V@T0..T1`, `NAME@T=V`), applied to a real asset.
pub fn edit_ops(data: &[u8]) {
    let Some((&k, spec)) = data.split_first() else { return };
    let Ok(spec) = std::str::from_utf8(spec) else { return };
    let kind = ["set", "offset", "scale", "key"][k as usize % 4];
    if let Ok(op) = orthoblend::roundtrip::edit::Op::parse(kind, spec) {
        let _ = orthoblend::roundtrip::edit::edit(golden(), &[op], None);
    }
}

/// The small take of the mesh targets: 4 rigid head markers and 8 face markers in two regions,
/// 40 frames at 30 Hz in mm, over a spherical cap of radius 100 mm (the shape of
/// [`tiny_mesh_obj`]).
fn tiny_take() -> &'static mocap::Take {
    static TAKE: OnceLock<mocap::Take> = OnceLock::new();
    TAKE.get_or_init(|| {
        let labels: Vec<String> = (1..=4).map(|i| format!("HEAD{i}")).chain((1..=8).map(|i| format!("F{i}"))).collect();
        let mut text = String::from("PathFileType\t4\t(X/Y/Z)\ttiny.trc\n");
        text += "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n";
        text += "30\t30\t40\t12\tmm\t30\t1\t40\nFrame#\tTime";
        labels.iter().for_each(|l| text += &format!("\t{l}\t\t"));
        text += "\n\t";
        (1..=12).for_each(|i| text += &format!("\tX{i}\tY{i}\tZ{i}"));
        text += "\n";
        for f in 0..40 {
            let t = f as f64 / 30.0;
            text += &format!("{}\t{t}", f + 1);
            for k in 0..12 {
                // Head markers high on the cap, face markers around it, each moving its own way.
                let (a, b): (f64, f64) = if k < 4 { (0.3, k as f64 * 1.57) } else { (0.8, k as f64 * 0.785) };
                let open = if k < 4 { 0.0 } else { 4.0 * (t * (2.0 + k as f64)).sin() };
                let (x, y, z) = (100.0 * a.sin() * b.cos(), 100.0 * a.sin() * b.sin() + open, 100.0 * a.cos());
                text += &format!("\t{x:.3}\t{y:.3}\t{z:.3}");
            }
            text += "\n";
        }
        let p = scratch("tiny.trc", text.as_bytes());
        mocap::read(&p, &ReadOptions::default()).expect("the tiny take").take
    })
}

/// A spherical cap of radius 10 cm in a 9 x 9 grid, with a small separate part `teeth`: the seed
/// of the mesh target and the face of [`tiny_asset`].
pub fn tiny_mesh_obj() -> String {
    let mut text = String::from("o face\n");
    for i in 0..9 {
        for j in 0..9 {
            let (a, b) = (i as f64 * 0.11, j as f64 * 0.785);
            text +=
                &format!("v {:.4} {:.4} {:.4}\n", 10.0 * a.sin() * b.cos(), 10.0 * a.sin() * b.sin(), 10.0 * a.cos());
        }
    }
    for i in 0..8 {
        for j in 0..8 {
            let v = |i: usize, j: usize| i * 9 + j + 1;
            text += &format!(
                "f {} {} {}\nf {} {} {}\n",
                v(i, j),
                v(i + 1, j),
                v(i + 1, j + 1),
                v(i, j),
                v(i + 1, j + 1),
                v(i, j + 1)
            );
        }
    }
    text += "o teeth\nv 0 -5 8\nv 1 -5 8\nv 0 -4 8\nf 82 83 84\n";
    text
}

/// The layout of the mesh target over a mesh of `vertices`: every marker bound (`flags` bit 0
/// clear) or six landmarks and the rest placed by registration, the teeth attached to the
/// markers (bit 1), a neutral at the first frame (bit 2).
fn tiny_layout(flags: u8, vertices: usize) -> String {
    let mut text = String::from(
        "mocap_units = \"mm\"\nmesh_units = \"cm\"\n[stabilize]\nmarkers = [\"HEAD1\", \"HEAD2\", \"HEAD3\", \"HEAD4\"]\n\
         [[region]]\nname = \"jaw\"\nmarkers = [\"F1\", \"F2\", \"F3\", \"F4\"]\ncomponents = 2\n\
         [[region]]\nname = \"mouth\"\nmarkers = [\"F5\", \"F6\", \"F7\", \"F8\"]\ncomponents = 2\n",
    );
    if flags & 2 != 0 {
        text += "[[attach]]\npart = \"teeth\"\nfollow = \"markers\"\nmarkers = [\"F1\", \"F2\", \"F3\"]\n";
    }
    if flags & 4 != 0 {
        text += "[neutral]\ntime = 0.0\n";
    }
    text += "[bind]\n";
    let labels = ["HEAD1", "HEAD2", "HEAD3", "HEAD4", "F1", "F2", "F3", "F4", "F5", "F6", "F7", "F8"];
    let landmark = |k: usize| [0, 4, 6, 8, 10, 11].contains(&k);
    for (k, l) in labels.iter().enumerate().filter(|&(k, _)| flags & 1 == 0 || landmark(k)) {
        text += &format!("{l} = {}\n", k * vertices.max(1) / 12);
    }
    text
}

/// The mesh path of `build` on a small mesh: the first byte picks the binding, the attached
/// part, the neutral and the deformation; the rest is the OBJ (parse, weld, bind, register,
/// deform, attach, targets).
pub fn build_mesh(data: &[u8]) {
    let _ = build_mesh_result(data);
}

/// [`build_mesh`]'s build, `None` where the OBJ or the layout is refused before it.
pub fn build_mesh_result(data: &[u8]) -> Option<orthoblend::Result<orthoblend::build::Built>> {
    let (&flags, obj) = data.split_first()?;
    let p = scratch("mesh.obj", obj);
    let mesh = orthoblend::mesh::obj::read(&p).ok()?.mesh;
    let layout =
        orthoblend::layout::Layout::parse(&tiny_layout(flags, mesh.vertices()), Path::new("tiny.toml")).ok()?;
    let deform = if flags & 8 != 0 { orthoblend::build::Deform::Fpd } else { orthoblend::build::Deform::Biharmonic };
    let opts = orthoblend::build::BuildOptions { deform, ..Default::default() };
    Some(orthoblend::build::build(tiny_take().clone(), &mesh, &layout, &opts))
}

/// A small asset: the tiny take built on [`tiny_mesh_obj`], as GLB bytes (the seed of the
/// `edit` target).
pub fn tiny_asset() -> Vec<u8> {
    let p = scratch("tiny.obj", tiny_mesh_obj().as_bytes());
    let mesh = orthoblend::mesh::obj::read(&p).expect("the tiny mesh").mesh;
    let layout = orthoblend::layout::Layout::parse(&tiny_layout(2, mesh.vertices()), Path::new("tiny.toml"))
        .expect("the tiny layout");
    let built =
        orthoblend::build::build(tiny_take().clone(), &mesh, &layout, &Default::default()).expect("the tiny asset");
    let out = scratch_dir().join("tiny.glb");
    gltf::write(&built.asset, &out).expect("the tiny asset written");
    std::fs::read(&out).expect("the tiny asset read")
}

/// `edit` on a glTF file: import, a set, a key and a scale with propagation, the edited file
/// written, and the mocap reconstructed from it.
pub fn edit(data: &[u8]) {
    let p = scratch("edit.glb", data);
    let Ok(imported) = gltf::import(&p, None) else { return };
    let ops: Vec<_> = [("set", "*_1=1.5@0.2..0.8"), ("key", "jaw_1@0.5=2"), ("scale", "mouth_*=0.5@..")]
        .iter()
        .filter_map(|(k, s)| orthoblend::roundtrip::edit::Op::parse(k, s).ok())
        .collect();
    let propagate = orthoblend::roundtrip::reconstruct::PropagateOptions::default();
    if let Ok((track, _)) = orthoblend::roundtrip::edit::edit(&imported, &ops, Some(&propagate)) {
        let _ = gltf::write_weights(&imported, &track, &scratch_dir().join("edited.glb"));
    }
    let _ = orthoblend::roundtrip::reconstruct::reconstruct(&imported, None);
}

/// The read-only commands' library paths on an asset: `inspect` and its `--check`, `diff`
/// against itself, `preview` of the mean face and of a frame and the blendshape sheet at a small
/// size, `plot`, and `vat` (within a million values: the command's own bound is the machine's
/// memory).
pub fn asset(data: &[u8]) {
    let p = scratch("asset.glb", data);
    let _ = gltf::inspect(&p);
    let _ = gltf::check(&p);
    let _ = orthoblend::roundtrip::diff::diff(&p, &p, 1e-6);
    let Ok(posed) = Posed::load(&p, None) else { return };
    let opts =
        orthoblend::render::PreviewOptions { width: 48, height: 48, markers: true, labels: true, ..Default::default() };
    let _ = orthoblend::render::compare(&[(&posed, "a".to_string())], None, &opts);
    let _ = orthoblend::render::compare(&[(&posed, "b".to_string()), (&posed, "c".to_string())], Some(0.25), &opts);
    let _ = orthoblend::render::blendshape_sheet(&posed, "sheet", &opts);
    let plot = orthoblend::render::PlotOptions { width: 96, height: 0, region: None };
    let _ = orthoblend::render::plot(&posed, Some(&posed), "plot", &plot);
    let frames = (posed.last_key().max(0.0) * 10.0).min(1e9) as usize + 1;
    if frames.saturating_mul(posed.vertices()) <= 1 << 20 {
        let opts = orthoblend::render::vat::VatOptions {
            rate: Some(10.0),
            offsets: true,
            normals: true,
            head_motion: true,
            max_width: Some(64),
        };
        let _ = orthoblend::render::vat::bake(&posed, &opts);
    }
}

/// A byte stream handed over in pieces: the studio's request reader sees a request split
/// across reads as a slow client sends it.
struct Pieces<'a> {
    data: &'a [u8],
    sizes: &'a [u8],
    next: usize,
}

impl std::io::Read for Pieces<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let size = self.sizes.get(self.next % self.sizes.len().max(1)).map_or(usize::MAX, |&s| 1 + s as usize * 97);
        self.next += 1;
        let n = size.min(buf.len()).min(self.data.len());
        buf[..n].copy_from_slice(&self.data[..n]);
        self.data = &self.data[n..];
        Ok(n)
    }
}

/// The studio's HTTP/1.1 request reader: the first byte says how many of the next bytes give
/// the sizes of the reads the request arrives in, the rest is the request.
pub fn http(data: &[u8]) {
    let Some((&k, rest)) = data.split_first() else { return };
    let (sizes, request) = rest.split_at((k as usize % 16).min(rest.len()));
    let _ = orthoblend::studio::read_request(Pieces { data: request, sizes, next: 0 });
}
