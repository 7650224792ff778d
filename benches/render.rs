//! Speed of the pictures (`make bench`; figures in docs/performance.md): a 1024x1024 preview of
//! the 26,719-vertex ICT-FaceKit head (needs ../shared), built from two seconds of the sample
//! take; and the sample's blendshape contact sheet.

use divan::Bencher;
use orthoblend::gltf::Posed;
use orthoblend::render::{self, PreviewOptions};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn main() {
    divan::main();
}

fn ict_asset() -> Option<&'static PathBuf> {
    static P: OnceLock<Option<PathBuf>> = OnceLock::new();
    P.get_or_init(|| {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mesh =
            orthoblend::mesh::obj::read(&root.join("../shared/data/meshes/ict-facekit/generic_neutral_mesh.obj"))
                .ok()?
                .mesh;
        let sample = orthoblend::sample::generate(1).ok()?;
        let layout = orthoblend::sample::rebind(&sample, &mesh, 0..6706);
        let take = orthoblend::sample::long_take(240, 1).ok()?;
        let asset = orthoblend::build::build(take, &mesh, &layout, &Default::default()).ok()?.asset;
        let out = root.join("target/bench/render_ict.glb");
        let _ = std::fs::create_dir_all(out.parent()?);
        orthoblend::gltf::write(&asset, &out).ok()?;
        Some(out)
    })
    .as_ref()
}

fn options() -> PreviewOptions {
    PreviewOptions { width: 1024, height: 1024, ..Default::default() }
}

#[divan::bench(sample_count = 20, sample_size = 1)]
fn render_1024_ict(bencher: Bencher) {
    let Some(path) = ict_asset() else { return };
    let posed = Posed::load(path, None).expect("load");
    bencher.bench(|| render::frame_picture(&posed, Some(1.0), "ICT", &options()));
}

#[divan::bench(sample_count = 10, sample_size = 1)]
fn preview_command_1024_ict(bencher: Bencher) {
    let Some(path) = ict_asset() else { return };
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench/render_ict.png");
    bencher.bench(|| {
        let posed = Posed::load(path, None).expect("load");
        render::frame_picture(&posed, Some(1.0), "ICT", &options()).save_png(&out).expect("png");
    });
}

#[divan::bench(sample_count = 5, sample_size = 1)]
fn blendshape_sheet_sample(bencher: Bencher) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = root.join("target/bench/sheet.glb");
    let layout = orthoblend::layout::Layout::read(&root.join("samples/layout.toml")).expect("layout");
    let mesh = orthoblend::mesh::obj::read(&root.join("samples/face.obj")).expect("mesh").mesh;
    let take = orthoblend::sample::long_take(240, 1).expect("take");
    let asset = orthoblend::build::build(take, &mesh, &layout, &Default::default()).expect("build").asset;
    let _ = std::fs::create_dir_all(out.parent().expect("dir"));
    orthoblend::gltf::write(&asset, &out).expect("write");
    let posed = Posed::load(&out, None).expect("load");
    let opts = PreviewOptions { width: 1536, height: 1920, ..Default::default() };
    bencher.bench(|| render::blendshape_sheet(&posed, "sample", &opts));
}
