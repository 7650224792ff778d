//! The same input gives the same asset byte for byte on any thread count: every parallel
//! reduction combines fixed chunks in index order.

mod common;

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
