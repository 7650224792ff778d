//! A session's clips kept in a scratch file while the takes are projected, and written from it:
//! the same file as a build that holds every clip in memory, whatever the options.

use crate::common;

use std::path::{Path, PathBuf};

use orthoblend::build::{BuildOptions, Interpolation, Tolerance, WeightRange};
use orthoblend::mocap::{self, Takes};

fn takes(files: &[PathBuf]) -> Takes<'_> {
    let names = files.iter().map(|f| mocap::clip_name(f)).collect();
    Takes::new(names, |i| Ok(mocap::read(&files[i], &Default::default())?.take)).unwrap()
}

/// The bytes of the session's asset at `out`, built with `opts`, its clips spilled to `out`'s
/// folder or held.
fn written(files: &[PathBuf], opts: &BuildOptions, spill: bool, out: &Path) -> Vec<u8> {
    written_onto(None, files, opts, spill, out)
}

/// [`written`], on `model` when given (a fresh asset from a saved model).
fn written_onto(
    model: Option<&orthoblend::model::Model>,
    files: &[PathBuf],
    opts: &BuildOptions,
    spill: bool,
    out: &Path,
) -> Vec<u8> {
    let root = common::root().join("samples");
    let layout = orthoblend::layout::Layout::read(&root.join("layout.toml")).unwrap();
    let mesh = orthoblend::mesh::obj::read(&root.join("face.obj")).unwrap().mesh;
    let opts = BuildOptions { spill: spill.then(|| out.parent().unwrap().to_path_buf()), ..opts.clone() };
    let mut built = match model {
        Some(m) => orthoblend::build::build_onto(m.clone(), takes(files), &mesh, &layout, &opts),
        None => orthoblend::build::build_takes(takes(files), &mesh, &layout, &opts),
    }
    .unwrap();
    assert_eq!(built.spilled.is_some(), spill);
    assert_eq!(built.asset.clips.is_empty(), spill, "spilled clips are not also held");
    orthoblend::output::atomically(|o| built.write_to(o, out)).unwrap();
    let mut bytes = std::fs::read(out).unwrap();
    let bin = out.with_extension("bin");
    if bin.exists() {
        bytes.extend(std::fs::read(bin).unwrap());
    }
    bytes
}

#[test]
fn spilled_clips_write_the_same_asset_as_held_ones_whatever_the_options() {
    let dir = tempfile::tempdir().unwrap();
    let files = common::cut_sample(dir.path(), &super::takes::PARTS);
    let keyed = BuildOptions {
        interpolation: Interpolation::CatmullRom(Tolerance::Millimetres(0.5)),
        smooth: true,
        ..Default::default()
    };
    let sigma = BuildOptions { weights: WeightRange::Sigma, remove_head_motion: true, ..Default::default() };
    for (name, opts, ext) in
        [("default", BuildOptions::default(), "glb"), ("keyed", keyed, "gltf"), ("sigma", sigma, "glb")]
    {
        let (held, spilled) = (dir.path().join("held"), dir.path().join("spilled"));
        std::fs::create_dir_all(&held).unwrap();
        std::fs::create_dir_all(&spilled).unwrap();
        let a = written(&files, &opts, false, &held.join(format!("{name}.{ext}")));
        let b = written(&files, &opts, true, &spilled.join(format!("{name}.{ext}")));
        assert!(a == b, "{name}: the spilled build wrote other bytes ({} against {})", b.len(), a.len());
        // The scratch files leave nothing behind: only what was written is in the folder.
        let mut left: Vec<String> =
            std::fs::read_dir(&spilled).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into()).collect();
        left.sort();
        let mut expect = vec![format!("{name}.{ext}")];
        if ext == "gltf" {
            expect.insert(0, format!("{name}.bin"));
        }
        assert_eq!(left, expect, "{name}");
        std::fs::remove_dir_all(&spilled).unwrap();
        std::fs::remove_dir_all(&held).unwrap();
    }
}

#[test]
fn takes_onto_a_saved_model_spill_to_the_same_asset() {
    let dir = tempfile::tempdir().unwrap();
    let files = common::cut_sample(dir.path(), &super::takes::PARTS);
    let lib = dir.path().join("lib.glb");
    written(&files[..1], &BuildOptions::default(), false, &lib);
    let model = orthoblend::gltf::read_model(&lib).unwrap().model;
    let a = written_onto(Some(&model), &files[1..], &BuildOptions::default(), false, &dir.path().join("held.glb"));
    let b = written_onto(Some(&model), &files[1..], &BuildOptions::default(), true, &dir.path().join("spilled.glb"));
    assert!(a == b, "the spilled build onto the model wrote other bytes");
}
