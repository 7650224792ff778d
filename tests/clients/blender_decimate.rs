//! Our key reduction against Blender's: the sample's dense curves imported into Blender and
//! reduced by the Graph Editor's Decimate (error mode), against `build --interpolation
//! catmull-rom --tolerance 0.3mm` on the same curves, compared at the same worst marker error
//! (docs/performance.md has the figures).

use crate::common;

use std::collections::BTreeSet;
use std::process::Command;

use orthoblend::asset::Asset;
use orthoblend::build::{build, BuildOptions, Interpolation, Tolerance};

const TOLERANCE_MM: f64 = 0.3;

/// The largest distance (mm) over every marker and frame between the markers that `curves`
/// (sigmas, frames x blendshapes) and the dense asset's weights put out.
fn worst_marker_mm(dense: &Asset, curves: &[Vec<f64>]) -> f64 {
    let model = &dense.model.model;
    let w = dense.sigma_weights(0);
    let mut worst = 0.0f64;
    for (f, reduced) in curves.iter().enumerate() {
        let full: Vec<f64> = w.frame(f).iter().map(|&v| v as f64).collect();
        let (a, b) = (model.shape(reduced), model.shape(&full));
        for (p, q) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
            worst = worst.max(((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt());
        }
    }
    worst
}

/// Per curve, the largest deviation of `curves` (sigmas) from the dense asset's weights.
fn deviation(dense: &Asset, curves: &[Vec<f64>]) -> Vec<f64> {
    let w = dense.sigma_weights(0);
    let mut dev = vec![0.0f64; dense.names.len()];
    for (f, c) in curves.iter().enumerate() {
        for (t, (a, b)) in c.iter().zip(w.frame(f)).enumerate() {
            dev[t] = dev[t].max((a - *b as f64).abs());
        }
    }
    dev
}

/// Our reduction of each curve alone, to the deviation Blender's reduction of it reached.
fn ours_per_curve(dense: &Asset, deviations: &[f64]) -> Vec<usize> {
    let w = dense.sigma_weights(0);
    let n = dense.names.len();
    let times: Vec<f64> = (0..w.frames).map(|f| f as f64 / dense.clips[0].rate).collect();
    (0..n)
        .map(|t| {
            let y: Vec<f64> = (0..w.frames).map(|f| w.values[f * n + t] as f64).collect();
            orthoblend::model::CatmullRom::fit(&times, &y, 1, deviations[t].max(1e-9)).unwrap().keys()
        })
        .collect()
}

/// What one reduction kept: keys per curve, the key times every curve shares in one glTF sampler,
/// and the worst marker error.
#[derive(Debug)]
struct Kept {
    per_curve: Vec<usize>,
    shared: usize,
    worst_mm: f64,
    /// Per curve, its largest deviation from the dense curve (sigmas).
    deviation: Vec<f64>,
}

impl Kept {
    fn mean(&self) -> f64 {
        self.per_curve.iter().sum::<usize>() as f64 / self.per_curve.len() as f64
    }
}

/// Blender's Decimate on the dense asset for each scale `s` of the per-curve margins
/// `s * 0.3 mm / (the curve's largest marker displacement per stored unit)`.
fn blender_decimate(bl: &std::path::Path, dense: &Asset, glb: &std::path::Path, scales: &[f64]) -> Vec<Kept> {
    let model = &dense.model.model;
    let ranges = dense.model.unit_ranges.clone().unwrap();
    let shapes = model.blendshapes();
    let d = model.dims();
    // Per blendshape, the largest marker displacement (mm; the capture is in mm) per sigma.
    let peak: Vec<f64> = (0..dense.names.len())
        .map(|t| {
            shapes[t * d..(t + 1) * d]
                .chunks_exact(3)
                .map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt())
                .fold(0.0, f64::max)
        })
        .collect();
    let trials: Vec<serde_json::Value> = scales
        .iter()
        .map(|s| {
            let m: serde_json::Map<String, serde_json::Value> = dense
                .names
                .iter()
                .enumerate()
                .map(|(t, name)| (name.clone(), (s * TOLERANCE_MM / (peak[t] * 2.0 * ranges[t])).into()))
                .collect();
            serde_json::Value::Object(m)
        })
        .collect();
    let frames = dense.clips[0].weights.frames;
    let spec = serde_json::json!({ "rate": dense.clips[0].rate, "frames": frames, "trials": trials });
    let margins = glb.with_extension("json");
    std::fs::write(&margins, spec.to_string()).unwrap();
    common::progress(&format!(
        "Blender's Decimate on {} at {} margins (about 25 s)",
        glb.file_name().unwrap_or_default().to_string_lossy(),
        scales.len()
    ));
    let out = Command::new(bl)
        .args(["-b", "--factory-startup", "--python"])
        .arg(common::root().join("tests/clients/blender_decimate.py"))
        .arg("--")
        .arg(glb)
        .arg(&margins)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().find_map(|l| l.strip_prefix("orthoblend-decimate "));
    assert!(out.status.success() && line.is_some(), "blender: {stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(line.unwrap()).unwrap();
    report["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|trial| {
            let mut curves = vec![vec![0.0; dense.names.len()]; frames];
            let mut times = BTreeSet::new();
            let mut per_curve = Vec::new();
            for (t, name) in dense.names.iter().enumerate() {
                let c = &trial[name];
                per_curve.push(c["keys"].as_u64().unwrap() as usize);
                for f in c["frames"].as_array().unwrap() {
                    times.insert((f.as_f64().unwrap() * 1000.0).round() as i64);
                }
                for (f, v) in c["values"].as_array().unwrap().iter().enumerate() {
                    curves[f][t] = (v.as_f64().unwrap() - 0.5) * 2.0 * ranges[t];
                }
            }
            Kept {
                per_curve,
                shared: times.len(),
                worst_mm: worst_marker_mm(dense, &curves),
                deviation: deviation(dense, &curves),
            }
        })
        .collect()
}

/// Ours at 0.3 mm on the same curves.
fn ours(s: &orthoblend::sample::Sample, mesh: &orthoblend::mesh::Mesh, smooth: bool, dense: &Asset) -> Kept {
    let opts = BuildOptions {
        interpolation: Interpolation::CatmullRom(Tolerance::Millimetres(TOLERANCE_MM)),
        smooth,
        ..Default::default()
    };
    let asset = build(s.take.clone(), mesh, &s.layout, &opts).unwrap().asset;
    let curve = asset.clips[0].curve.as_ref().unwrap();
    let ranges = asset.model.unit_ranges.as_ref().unwrap();
    let mut at = vec![0.0; asset.names.len()];
    let curves: Vec<Vec<f64>> = (0..asset.clips[0].weights.frames)
        .map(|f| {
            curve.eval(f as f64 / asset.clips[0].rate, &mut at);
            at.iter().zip(ranges).map(|(u, r)| (u - 0.5) * 2.0 * r).collect()
        })
        .collect();
    Kept {
        per_curve: vec![curve.keys(); asset.names.len()],
        shared: curve.keys(),
        worst_mm: worst_marker_mm(dense, &curves),
        deviation: deviation(dense, &curves),
    }
}

#[test]
fn fewer_keys_than_blenders_decimate_at_the_same_worst_error() {
    let Some(bl) = common::blender() else { return };
    let s = orthoblend::sample::generate(1).unwrap();
    let mesh = orthoblend::mesh::obj::read(&common::root().join("samples/face.obj")).unwrap().mesh;
    let dir = tempfile::tempdir().unwrap();
    let scales = [0.25, 0.35, 0.5, 0.7, 1.0, 1.4];
    for smooth in [false, true] {
        let dense =
            build(s.take.clone(), &mesh, &s.layout, &BuildOptions { smooth, ..Default::default() }).unwrap().asset;
        let glb = dir.path().join(format!("dense_{smooth}.glb"));
        orthoblend::gltf::write(&dense, &glb).unwrap();
        let us = ours(&s, &mesh, smooth, &dense);
        let theirs = blender_decimate(&bl, &dense, &glb, &scales);
        println!("smooth {smooth}: ours {} keys (worst {:.3} mm)", us.shared, us.worst_mm);
        for (scale, k) in scales.iter().zip(&theirs) {
            println!(
                "  Blender at margin scale {scale}: {:.1} keys per curve, {} key times in all, worst {:.3} mm",
                k.mean(),
                k.shared,
                k.worst_mm
            );
        }
        assert!(us.worst_mm <= TOLERANCE_MM + 1e-6);
        // The algorithms alone: each curve by itself, ours to the deviation Blender's reached.
        for (scale, k) in scales.iter().zip(&theirs) {
            let per_curve = ours_per_curve(&dense, &k.deviation);
            let (a, b) = (per_curve.iter().sum::<usize>(), k.per_curve.iter().sum::<usize>());
            println!("  curve by curve at Blender's deviations (scale {scale}): ours {a} keys, Blender {b}");
            // On smooth curves our placement beats Decimate's; on raw ones its refitted handles
            // win (docs/performance.md).
            if smooth {
                assert!(a < b, "curve by curve at scale {scale}: ours {a}, Blender {b}");
            }
        }
        // Blender's best at no larger a worst error than ours.
        let best = theirs.iter().filter(|k| k.worst_mm <= us.worst_mm).min_by_key(|k| k.shared);
        if let Some(best) = best {
            assert!(us.shared < best.shared, "ours {us:?}, Blender {best:?}");
        }
    }
}
