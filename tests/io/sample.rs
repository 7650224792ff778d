//! The embedded sample: deterministic, what `make demo` and the tests need of it, and faithful to
//! its ground truth.

use crate::common;

use nalgebra::{DMatrix, Matrix3, SymmetricEigen, Vector3};
use orthoblend::layout::Layout;
use orthoblend::mocap::{self, stabilize, Take};
use orthoblend::sample::{self, Truth};

fn committed() -> std::path::PathBuf {
    common::root().join("samples")
}

#[test]
fn committed_sample_is_what_the_generator_writes() {
    let dir = tempfile::tempdir().unwrap();
    let s = sample::generate(1).unwrap();
    let files = sample::write(&s, dir.path()).unwrap();
    let mut total = 0;
    for f in files {
        let name = f.file_name().unwrap();
        let ours = std::fs::read(&f).unwrap();
        let theirs = std::fs::read(committed().join(name)).unwrap();
        assert!(ours == theirs, "samples/{} differs from `orthoblend sample` (regenerate it)", name.to_string_lossy());
        total += ours.len();
    }
    // 8.0 MB of face, character, take and truth, and 0.6 MB of rig.
    assert!(total < 9 << 20, "the sample is {total} bytes");
}

#[test]
fn sample_has_what_the_issue_asks() {
    let s = sample::generate(1).unwrap();
    assert!(s.mesh.vertices() >= 10_000);
    assert_eq!(s.take.markers(), 94);
    assert_eq!((s.take.frames, s.take.rate), (1200, 120.0));
    assert_eq!(s.layout.regions.len(), 10);
    assert_eq!(s.layout.modelled_markers().len(), 90);
    assert_eq!(s.layout.stabilize.len(), 4);
    assert_eq!(s.layout.bind.len(), 94, "every marker is bound");
    assert!(s.layout.bind.values().all(|&v| v < s.mesh.vertices()));
    assert!(s.take.gap_count() > 100);
    // The head markers are rigid: no facial action and not the jaw moves their vertices.
    for label in &s.layout.stabilize {
        let v = s.layout.bind[label] as u32;
        assert!(s.truth.actions.iter().all(|a| !a.vertices.contains(&v)), "{label} moves with the face");
        assert!(!s.truth.jaw_vertices.contains(&v), "{label} moves with the jaw");
    }
    let layout = Layout::read(&committed().join("layout.toml")).unwrap();
    layout.resolve(&s.take).unwrap();
    assert_eq!(layout.nodes.iter().map(|n| n.name.as_str()).collect::<Vec<_>>(), ["upper_face", "lower_face", "face"]);
}

#[test]
fn take_matches_the_ground_truth_to_the_noise() {
    let truth = Truth::read(&committed().join(sample::TRUTH_FILE)).unwrap();
    let take = mocap::read(&committed().join("take.c3d"), &Default::default()).unwrap().take;
    let (mut sq, mut n, mut worst) = (0.0f64, 0usize, 0.0f64);
    for f in 0..take.frames {
        let expect = truth.markers_in_capture(f);
        for m in 0..take.markers() {
            if take.is_valid(f, m) {
                let p = take.position(f, m);
                for a in 0..3 {
                    let d = (p[a] - expect[m * 3 + a]) as f64;
                    sq += d * d;
                    worst = worst.max(d.abs());
                    n += 1;
                }
            }
        }
    }
    let rms = (sq / n as f64).sqrt();
    assert!((0.1..0.2).contains(&rms), "marker noise {rms} mm");
    assert!(worst < 1.0, "{worst}");
}

/// Aligns `a` onto `b` (both `n x 3`) rigidly and returns the RMS residual.
fn aligned_rms(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    let ca = a.iter().sum::<Vector3<f64>>() / a.len() as f64;
    let cb = b.iter().sum::<Vector3<f64>>() / b.len() as f64;
    let h: Matrix3<f64> = a.iter().zip(b).map(|(p, q)| (p - ca) * (q - cb).transpose()).sum();
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut r = vt.transpose() * u.transpose();
    if r.determinant() < 0.0 {
        let mut v = vt.transpose();
        let k = (0..3).min_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j])).unwrap();
        v.column_mut(k).neg_mut();
        r = v * u.transpose();
    }
    let sq: f64 = a.iter().zip(b).map(|(p, q)| (r * (p - ca) - (q - cb)).norm_squared()).sum();
    (sq / a.len() as f64).sqrt()
}

#[test]
fn stabilization_recovers_the_facial_motion_without_the_head_motion() {
    let truth = Truth::read(&committed().join(sample::TRUTH_FILE)).unwrap();
    let layout = Layout::read(&committed().join("layout.toml")).unwrap();
    let mut take = mocap::read(&committed().join("take.c3d"), &Default::default()).unwrap().take;
    let markers = layout.resolve(&take).unwrap().stabilize;
    let motion = stabilize::stabilize(&mut take, &markers).unwrap();
    assert_eq!(motion.interpolated_frames(), 12, "frames 600..612 see only two head markers");
    // The truth without head motion, in the capture frame, is one rigid transform away from the
    // stabilized take, whatever the reference pose is.
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for f in (0..take.frames).step_by(7) {
        let verts = truth.frame(f);
        for m in 0..take.markers() {
            if take.is_valid(f, m) {
                let v = truth.markers[m] as usize;
                let p = [0, 1, 2].map(|i| verts[v * 3 + i] as f64);
                b.push(Vector3::from(sample_to_capture(&truth, p)));
                a.push(Vector3::from(take.position(f, m).map(f64::from)));
            }
        }
    }
    let rms = aligned_rms(&a, &b);
    // The budget: 0.15 mm noise per coordinate (0.26 mm in 3D) plus the rotation jitter that
    // four noisy head markers leave at the chin, 15-20 cm away from them (about 0.35 mm).
    assert!(rms < 0.55, "stabilized take is {rms} mm from the truth");
    let raw = mocap::read(&committed().join("take.c3d"), &Default::default()).unwrap().take;
    let mut c = Vec::new();
    for f in (0..raw.frames).step_by(7) {
        for m in 0..raw.markers() {
            if raw.is_valid(f, m) {
                c.push(Vector3::from(raw.position(f, m).map(f64::from)));
            }
        }
    }
    let unstabilized = aligned_rms(&c, &b);
    assert!(unstabilized > 20.0 * rms, "head motion {unstabilized} mm vs residual {rms} mm");
}

fn sample_to_capture(truth: &Truth, p: [f64; 3]) -> [f64; 3] {
    let s = &truth.mesh_to_mocap;
    std::array::from_fn(|i| s.scale * (0..3).map(|j| s.rotation[i][j] * p[j]).sum::<f64>() + s.translation[i])
}

/// Variance left after the first `k` principal components of a region's stabilized markers.
fn residual_variance(take: &Take, markers: &[usize], k: usize) -> (f64, f64) {
    let rows: Vec<Vec<f64>> = (0..take.frames)
        .filter(|&f| markers.iter().all(|&m| take.is_valid(f, m)))
        .map(|f| markers.iter().flat_map(|&m| take.position(f, m).map(f64::from)).collect())
        .collect();
    let d = markers.len() * 3;
    let mean: Vec<f64> = (0..d).map(|j| rows.iter().map(|r| r[j]).sum::<f64>() / rows.len() as f64).collect();
    let x = DMatrix::from_fn(rows.len(), d, |i, j| rows[i][j] - mean[j]);
    let cov = x.transpose() * &x / rows.len() as f64;
    let mut ev: Vec<f64> = SymmetricEigen::new(cov).eigenvalues.iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    (ev[k..].iter().sum(), ev.iter().sum())
}

#[test]
fn three_components_do_not_capture_the_jaw_exactly() {
    let layout = Layout::read(&committed().join("layout.toml")).unwrap();
    let mut take = mocap::read(&committed().join("take.c3d"), &Default::default()).unwrap().take;
    let resolved = layout.resolve(&take).unwrap();
    stabilize::stabilize(&mut take, &resolved.stabilize).unwrap();
    let jaw = layout.regions.iter().position(|r| r.name == "jaw").unwrap();
    let (rest, total) = residual_variance(&take, &resolved.regions[jaw], 3);
    let noise = 0.15f64.powi(2) * (resolved.regions[jaw].len() * 3 - 3) as f64;
    // More is left than the noise explains (the jaw rotates and slides), yet three components
    // explain nearly all of it.
    assert!(rest > 1.5 * noise, "residual {rest} vs noise {noise}");
    assert!(rest < 0.01 * total, "residual {rest} of {total}");
}

#[test]
fn a_take_of_weights_plays_on_a_rig_as_a_capture_and_its_truth() {
    let (Some(take), Some(rig)) = (
        common::shared("data/performances/live-link-face/facial.csv"),
        common::shared("data/rigs/ict-facekit-arkit.glb"),
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let layout = common::root().join("docs/ict-layout.toml");
    let run = |extra: &[&str]| {
        let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
        c.arg("sample").arg("--from-weights").arg(&take).arg("--rig").arg(&rig).arg("--layout").arg(&layout);
        c.arg("--out").arg(dir.path()).args(extra);
        c.assert()
    };
    let out = run(&["-q"]).success();
    let listed = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    assert!(listed.contains("facial.c3d") && listed.contains("facial-weights.csv"), "{listed}");
    let capture = mocap::read(&dir.path().join("facial.c3d"), &Default::default()).unwrap().take;
    assert_eq!((capture.frames, capture.rate, capture.markers()), (1914, 30.0, 94));
    let truth = std::fs::read_to_string(dir.path().join("facial-weights.csv")).unwrap();
    let header: Vec<&str> = truth.lines().next().unwrap().split(',').collect();
    assert_eq!((header.len(), header[2]), (2 + 53, "browDown_L"), "frame, time and the rig's 53 shapes");
    assert_eq!(truth.lines().count(), 1 + 1914);
    // The same seed gives the same capture; another seed other noise and gaps.
    let first = std::fs::read(dir.path().join("facial.c3d")).unwrap();
    run(&["-q"]).success();
    assert_eq!(std::fs::read(dir.path().join("facial.c3d")).unwrap(), first);
    run(&["-q", "--seed", "2"]).success();
    assert_ne!(std::fs::read(dir.path().join("facial.c3d")).unwrap(), first);
    // Without the rig it is a usage error; a layout marker bound past the rig's vertices names it.
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.args(["sample", "--from-weights"]).arg(&take).arg("--out").arg(dir.path());
    c.assert().code(2);
    let bad = dir.path().join("bad.toml");
    let text = std::fs::read_to_string(&layout).unwrap();
    std::fs::write(&bad, text.replacen("FH1 = 340\n", "FH1 = 99999\n", 1)).unwrap();
    let mut c = assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    c.arg("sample").arg("--from-weights").arg(&take).arg("--rig").arg(&rig).arg("--layout").arg(&bad);
    let err = c.arg("--out").arg(dir.path().join("never")).assert().code(2);
    let message = String::from_utf8_lossy(&err.get_output().stderr).into_owned();
    assert!(message.contains("99999"), "{message}");
    assert!(!dir.path().join("never").join("facial.c3d").exists());
}
