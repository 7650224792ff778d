//! The pictures and vertex animation textures: a known mesh rendered and measured, the
//! commands on the golden asset, a VAT read back against the asset's own evaluated positions.

use crate::common;

use std::path::Path;

use orthoblend::gltf::Posed;
use orthoblend::render::{self, PreviewOptions};

/// A UV sphere of radius `r` facing +Z, one morph target that pushes it along +X, and three
/// marker points: two on the front, one on the back. Written as .gltf + .bin.
fn sphere(dir: &Path, r: f32) -> std::path::PathBuf {
    let (rings, segs) = (24usize, 48usize);
    let mut pos: Vec<f32> = Vec::new();
    for i in 0..=rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..=segs {
            let ph = std::f32::consts::TAU * j as f32 / segs as f32;
            pos.extend([r * th.sin() * ph.sin(), r * th.cos(), r * th.sin() * ph.cos()]);
        }
    }
    let mut idx: Vec<u32> = Vec::new();
    for i in 0..rings as u32 {
        for j in 0..segs as u32 {
            let (a, b) = (i * (segs as u32 + 1) + j, (i + 1) * (segs as u32 + 1) + j);
            idx.extend([a, b, a + 1, a + 1, b, b + 1]);
        }
    }
    let n = pos.len() / 3;
    let delta: Vec<f32> = (0..n).flat_map(|_| [0.01f32, 0.0, 0.0]).collect();
    let h = r * std::f32::consts::FRAC_1_SQRT_2;
    let markers: Vec<f32> = vec![0.0, 0.0, r, 0.5 * r, 0.5 * r, h, 0.5 * r, -0.5 * r, -h];
    let marker_delta = vec![0f32; 9];
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    for part in [
        f32s(&pos),
        idx.iter().flat_map(|x| x.to_le_bytes()).collect(),
        f32s(&delta),
        f32s(&markers),
        f32s(&marker_delta),
    ] {
        views.push(serde_json::json!({ "buffer": 0, "byteOffset": bin.len(), "byteLength": part.len() }));
        bin.extend(part);
    }
    std::fs::write(dir.join("sphere.bin"), &bin).unwrap();
    let vec3 = |view: usize, count: usize, min: [f32; 3], max: [f32; 3]| serde_json::json!({ "bufferView": view, "componentType": 5126, "count": count, "type": "VEC3", "min": min, "max": max });
    let gltf = serde_json::json!({
        "asset": { "version": "2.0" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "name": "head", "children": [1, 2] }, { "name": "face", "mesh": 0 }, { "name": "markers", "mesh": 1 }],
        "meshes": [
            { "name": "face", "extras": { "targetNames": ["push_1"] }, "weights": [0.0],
              "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1, "targets": [{ "POSITION": 2 }] }] },
            { "name": "markers", "extras": { "targetNames": ["push_1"], "markerLabels": ["front", "upper", "back"] }, "weights": [0.0],
              "primitives": [{ "attributes": { "POSITION": 3 }, "mode": 0, "targets": [{ "POSITION": 4 }] }] }
        ],
        "accessors": [
            vec3(0, n, [-r, -r, -r], [r, r, r]),
            { "bufferView": 1, "componentType": 5125, "count": idx.len(), "type": "SCALAR" },
            vec3(2, n, [0.01, 0.0, 0.0], [0.01, 0.0, 0.0]),
            vec3(3, 3, [0.0, -0.5 * r, -h], [0.5 * r, 0.5 * r, r]),
            vec3(4, 3, [0.0; 3], [0.0; 3]),
        ],
        "bufferViews": views,
        "buffers": [{ "uri": "sphere.bin", "byteLength": bin.len() }],
    });
    let path = dir.join("sphere.gltf");
    std::fs::write(&path, serde_json::to_vec(&gltf).unwrap()).unwrap();
    path
}

fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn luminance(p: [u8; 3]) -> f64 {
    0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64
}

#[test]
fn a_sphere_covers_its_disc_is_shaded_from_the_light_and_shows_its_front_markers() {
    let dir = tempfile::tempdir().unwrap();
    let r = 0.1f64;
    let posed = Posed::load(&sphere(dir.path(), r as f32), None).unwrap();
    let (w, h) = (512, 512);
    let c = render::frame_picture(
        &posed,
        None,
        "sphere",
        &PreviewOptions { width: w, height: h, markers: true, labels: false, ..Default::default() },
    );
    let background = c.pixel(2, h - 2);
    // The panel below the caption (2x scale: 16 px text + 16 px) frames the sphere with a 6%
    // margin, so its disc has radius 0.44 of the panel's smaller side.
    let top = 32.0;
    let panel_h = h as f64 - top;
    let radius = 0.44 * panel_h;
    let (cx, cy) = (w as f64 / 2.0, top + panel_h / 2.0);
    let mut covered = 0usize;
    let mut lum = Vec::new();
    let (mut ul, mut lr) = (Vec::new(), Vec::new());
    for y in 0..h {
        for x in 0..w {
            let p = c.pixel(x, y);
            if p != background && y as f64 > top {
                covered += 1;
                let l = luminance(p);
                lum.push(l);
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx < -radius * 0.3 && dy < -radius * 0.3 {
                    ul.push(l);
                } else if dx > radius * 0.3 && dy > radius * 0.3 {
                    lr.push(l);
                }
            }
        }
    }
    // A 48-gon outline covers 0.997 of the disc.
    let expected = std::f64::consts::PI * radius * radius * 0.997;
    assert!((covered as f64 / expected - 1.0).abs() < 0.02, "covered {covered} px, expected {expected:.0}");
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let sd = (lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64).sqrt();
    assert!(sd > 10.0, "shading barely varies: sd {sd}");
    let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(avg(&ul) > avg(&lr) + 20.0, "the light comes from the upper left: {} vs {}", avg(&ul), avg(&lr));
    // Markers: drawn red where they project (front centre, upper right), hidden behind.
    let scale = panel_h * 0.88 / (2.0 * r);
    let red = |x: f64, y: f64| {
        let p = c.pixel(x as usize, y as usize);
        p[0] > 150 && p[1] < 90 && p[2] < 90
    };
    assert!(red(cx, cy), "front marker");
    assert!(red(cx + 0.5 * r * scale, cy - 0.5 * r * scale), "upper marker");
    assert!(!red(cx + 0.5 * r * scale, cy + 0.5 * r * scale), "the back marker is hidden");
    // The target moves the sphere: at weight 1 the disc shifts 1 cm to the right.
    let mut moved = posed.clone();
    moved.default_weights = vec![1.0];
    let shifted = render::compare(
        &[(&moved, "moved".into())],
        None,
        &PreviewOptions { width: w, height: h, markers: false, labels: false, ..Default::default() },
    );
    assert_ne!(shifted.rgb, c.rgb);
}

fn golden() -> std::path::PathBuf {
    common::root().join("tests/golden/build.glb")
}

#[test]
fn preview_and_plot_commands_write_pictures_of_the_asked_size() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| assert_cmd::Command::cargo_bin("orthoblend").unwrap().arg("-q").args(args).assert();
    let out = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    let g = golden().to_string_lossy().into_owned();
    run(&["preview", &g, "-o", &out("sheet.png"), "--blendshapes", "--size", "900x1000"]).success();
    run(&["preview", &g, "-o", &out("frame.png"), "--frame", "120", "--compare", &g, "--captions", "a,b"]).success();
    run(&["plot", &g, "-o", &out("plot.png")]).success();
    run(&["plot", &g, "-o", &out("jaw.png"), "--region", "jaw", "--compare", &g]).success();
    for (name, w, h) in [
        ("sheet.png", 900, 1000),
        ("frame.png", 1024, 1024),
        ("plot.png", 1400, 44 + 190 * 10 + 40),
        ("jaw.png", 1400, 274),
    ] {
        let img = image::open(dir.path().join(name)).unwrap();
        assert_eq!((img.width(), img.height()), (w, h), "{name}");
    }
    run(&["plot", &g, "-o", &out("x.png"), "--region", "nose"]).code(2);
    run(&["preview", &g, "-o", &out("x.png"), "--size", "big"]).code(2);
    run(&["preview", &g, "-o", &out("x.png"), "--animation", "nothing"]).code(2);
}

#[test]
fn a_vertex_animation_texture_reads_back_as_the_assets_own_positions() {
    let dir = tempfile::tempdir().unwrap();
    let posed = Posed::load(&golden(), None).unwrap();
    for (offsets, max_width) in [(false, 4096), (true, 100)] {
        let out = dir.path().join(format!("vat_{offsets}.exr"));
        let opts = orthoblend::render::vat::VatOptions {
            offsets,
            normals: true,
            max_width: Some(max_width),
            ..Default::default()
        };
        let baked = orthoblend::render::vat::bake(&posed, &opts).unwrap();
        let files = orthoblend::render::vat::write(&baked, &out).unwrap();
        assert_eq!(files.len(), 3);
        let layout: orthoblend::render::vat::VatLayout =
            serde_json::from_slice(&std::fs::read(dir.path().join(format!("vat_{offsets}.json"))).unwrap()).unwrap();
        assert_eq!(layout.frames, 240);
        assert_eq!(layout.rate, 120.0);
        assert_eq!(layout.vertices, posed.vertices());
        assert_eq!(layout.width, posed.vertices().min(max_width));
        assert_eq!(layout.rows_per_frame, posed.vertices().div_ceil(layout.width));
        let (w, h, data) = orthoblend::render::vat::read_exr(&out).unwrap();
        assert_eq!((w, h), (layout.width, layout.height));
        let rest = posed.positions(&posed.default_weights);
        for f in 0..layout.frames {
            let p = posed.positions(&posed.weights_at(f as f64 / layout.rate));
            for v in 0..layout.vertices {
                let (x, y) = (v % w, f * layout.rows_per_frame + v / w);
                let texel = &data[(y * w + x) * 3..(y * w + x) * 3 + 3];
                let want: Vec<f32> =
                    (0..3).map(|k| if offsets { p[v * 3 + k] - rest[v * 3 + k] } else { p[v * 3 + k] }).collect();
                assert_eq!(texel, &want[..], "frame {f} vertex {v}");
            }
        }
        let (_, _, normals) =
            orthoblend::render::vat::read_exr(&dir.path().join(format!("vat_{offsets}_normals.exr"))).unwrap();
        let n = &normals[..3];
        assert!(((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-5);
    }
}

#[test]
fn build_writes_the_contact_sheet_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let sheet = dir.path().join("sheet.png");
    common::build_sample(&dir.path().join("face.glb"), &["--preview", sheet.to_str().unwrap()]);
    let img = image::open(&sheet).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1536, 1920));
    // Tinted skin (moved by a blendshape) is in the picture.
    let tinted = img.pixels().filter(|p| p[0] > 150 && (p[0] as i32 - p[1] as i32) > 60).count();
    assert!(tinted > 2000, "{tinted} tinted pixels");
}

#[test]
fn the_plot_legend_is_never_cut_at_the_edge() {
    let dir = tempfile::tempdir().unwrap();
    let (mut json, bin) = common::glb_parts(&std::fs::read(golden()).unwrap());
    // The longest region names a layout might use, and the sample's own (right_eyebrow_3 was cut).
    let long = |n: &str| n.replace("right_eyebrow", "right_eyebrow_outer_corner_and_brow_ridge");
    for mesh in json["meshes"].as_array_mut().unwrap() {
        for name in mesh["extras"]["targetNames"].as_array_mut().unwrap() {
            *name = long(name.as_str().unwrap()).into();
        }
    }
    let renamed = dir.path().join("long.glb");
    std::fs::write(&renamed, common::glb(&json, &bin)).unwrap();
    let run =
        |args: &[&std::ffi::OsStr]| assert_cmd::Command::cargo_bin("orthoblend").unwrap().arg("-q").args(args).assert();
    for (asset, region) in [(golden(), "right_eyebrow"), (renamed.clone(), "right_eyebrow_outer_corner_and_brow_ridge")]
    {
        let png = dir.path().join("plot.png");
        run(&[
            "plot".as_ref(),
            asset.as_os_str(),
            "-o".as_ref(),
            png.as_os_str(),
            "--region".as_ref(),
            region.as_ref(),
            "--compare".as_ref(),
            asset.as_os_str(),
        ])
        .success();
        let img = image::open(&png).unwrap().to_rgb8();
        let background = *img.get_pixel(img.width() - 1, 0);
        // The legend is drawn (ink right of the panel) and ends before the last 8 columns.
        let inked = |x: u32| (0..img.height()).any(|y| *img.get_pixel(x, y) != background);
        assert!((img.width() - 8..img.width()).all(|x| !inked(x)), "{region}: the legend reaches the edge");
        assert!((img.width() - 60..img.width() - 8).any(inked), "{region}: no legend");
    }
    // A width that cannot hold the legend is refused, not cut.
    let png = dir.path().join("narrow.png");
    run(&["plot".as_ref(), renamed.as_os_str(), "-o".as_ref(), png.as_os_str(), "--size".as_ref(), "500x300".as_ref()])
        .code(2);
}
