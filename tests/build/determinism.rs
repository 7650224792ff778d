//! The same input gives the same asset byte for byte on any thread count: every parallel
//! reduction combines fixed chunks in index order.

use crate::common;

#[test]
fn the_asset_is_the_same_bytes_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    for extra in [&[][..], &["--interpolation", "catmull-rom", "--tolerance", "0.3mm", "--smooth"][..]] {
        let mut assets = Vec::new();
        for threads in ["1", "2", "3", "8"] {
            let out = dir.path().join(format!("face_{threads}.glb"));
            common::build_sample_command(&out).env("RAYON_NUM_THREADS", threads).args(extra).assert().success();
            assets.push((threads, std::fs::read(&out).unwrap()));
        }
        for (threads, bytes) in &assets[1..] {
            assert!(bytes == &assets[0].1, "{extra:?}: {threads} threads wrote other bytes than 1 thread");
        }
    }
}

#[test]
fn a_long_take_with_gaps_that_do_not_repeat_builds_and_analyzes_the_same_every_time() {
    // 60,000 frames (8 minutes) of the benchmark generator: independent occlusions, dropouts
    // and patches, so partial fits of many patterns, on 1 and 2 threads (`--threads` and the
    // environment) and twice in a row.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bin = || assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    bin().args(["-q", "sample", "--frames", "60000", "--seed", "3", "-o"]).arg(d).assert().success();
    let mut assets = Vec::new();
    let mut reports = Vec::new();
    for (run, threads) in [(1, "1"), (2, "2"), (3, "2")] {
        let out = d.join(format!("face_{run}.glb"));
        let mut c = bin();
        c.args(["-q", "--threads", threads, "build", "--mocap"]).arg(d.join("take.c3d"));
        c.arg("--mesh").arg(d.join("face.obj")).arg("--layout").arg(d.join("layout.toml")).arg("-o").arg(&out);
        c.assert().success();
        assets.push(std::fs::read(&out).unwrap());
        let analyze = bin()
            .env("RAYON_NUM_THREADS", threads)
            .args(["-q", "analyze", "--json", "--mocap"])
            .arg(d.join("take.c3d"))
            .arg("--layout")
            .arg(d.join("layout.toml"))
            .assert()
            .success();
        reports.push(analyze.get_output().stdout.clone());
    }
    let report: serde_json::Value = serde_json::from_slice(&reports[0]).unwrap();
    assert!(report["partial_fits"].as_u64().unwrap() > 5_000, "{}", report["partial_fits"]);
    assert!(assets[1] == assets[0], "2 threads wrote other bytes than 1 thread");
    assert!(assets[2] == assets[1], "the same build twice wrote other bytes");
    assert!(reports.iter().all(|r| r == &reports[0]), "analyze reported other numbers");
}
