//! The fuzz targets: one function per parser and command entry point, each taking arbitrary
//! bytes. An error is a fine answer to any input; a panic, a hang or an abort is a bug.
//! `fuzz/` runs them under libFuzzer (`make fuzz`), and `tests/fuzz_corpus.rs` replays the
//! committed corpus through the same functions in `make test`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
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
];

/// This process's scratch folder (in /dev/shm where there is one: inputs are files).
fn scratch_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let shm = Path::new("/dev/shm");
        let base = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
        let d = base.join(format!("orthoblend-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("scratch folder");
        d
    })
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
        let _ = orthoblend::reconstruct::frame_count(&imported, imported.model.model.rate.max(1e-3));
    }
    if let Ok(posed) = Posed::load(p, None) {
        let w = posed.weights_at(0.5);
        let _ = posed.positions(&w);
    }
    let _ = orthoblend::diff::diff(p, p, 1e-6);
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
    if let Ok(op) = orthoblend::edit::Op::parse(kind, spec) {
        let _ = orthoblend::edit::edit(golden(), &[op], None);
    }
}
