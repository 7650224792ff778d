//! Replays the committed fuzz corpus (`fuzz/regressions/<target>/`: minimised inputs that once
//! crashed or hung a parser, and the cases a mutation probe found) through the fuzz targets, and the
//! seeds `make fuzz` starts from that need no download: the sample files.

use crate::fuzz_targets;

use std::path::Path;

fn replay(target: &str, f: fn(&[u8]), file: &Path) {
    let bytes = std::fs::read(file).unwrap();
    let r = std::panic::catch_unwind(|| f(&bytes));
    assert!(r.is_ok(), "fuzz target {target} panicked on {}", file.display());
}

#[test]
fn every_committed_input_runs_through_its_target() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/regressions");
    let mut replayed = 0;
    for &(name, f) in fuzz_targets::TARGETS {
        let dir = root.join(name);
        if !dir.is_dir() {
            continue;
        }
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_file() {
                replay(name, f, &p);
                replayed += 1;
            }
        }
    }
    assert!(replayed > 0);
}

#[test]
fn the_sample_files_run_through_their_targets() {
    let s = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples");
    for (target, file) in [("c3d", "take.c3d"), ("trc", "take.trc"), ("obj", "face.obj"), ("layout", "layout.toml")] {
        let f = fuzz_targets::TARGETS.iter().find(|t| t.0 == target).unwrap().1;
        replay(target, f, &s.join(file));
    }
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/build.glb");
    for target in ["glb", "asset"] {
        replay(target, fuzz_targets::TARGETS.iter().find(|t| t.0 == target).unwrap().1, &golden);
    }
}

#[test]
fn the_mesh_and_edit_targets_reach_a_whole_build_and_edit_from_their_seeds() {
    // A seed that stopped early would leave the fuzzer outside the deformation it is for: every
    // flag byte (binding or registration, attached teeth, a neutral, biharmonic or falloff)
    // builds the small mesh, and the asset built on it edits and writes back.
    let obj = fuzz_targets::tiny_mesh_obj();
    for flags in 0u8..16 {
        let mut data = vec![flags];
        data.extend_from_slice(obj.as_bytes());
        let built = fuzz_targets::build_mesh_result(&data).expect("the tiny mesh and layout read");
        let built = built.unwrap_or_else(|e| panic!("flags {flags}: {e}"));
        assert!(built.asset.names.len() >= 2, "flags {flags}: {} targets", built.asset.names.len());
    }
    let asset = fuzz_targets::tiny_asset();
    assert!(asset.len() < 65536, "the edit seed is {} bytes", asset.len());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.glb");
    std::fs::write(&path, &asset).unwrap();
    let imported = orthoblend::gltf::import(&path, None).unwrap();
    let op = orthoblend::roundtrip::edit::Op::parse("set", "jaw_1=1.5@0.2..0.8").unwrap();
    let (track, _) = orthoblend::roundtrip::edit::edit(&imported, &[op], None).unwrap();
    assert_ne!(track.values, imported.weights.values);
}

#[test]
fn the_fuzz_crate_lock_file_covers_the_library_dependencies() {
    // `make fuzz` builds fuzz/ with --locked: a dependency added to the library must be in that
    // lock file too (`cargo metadata --manifest-path fuzz/Cargo.toml` adds it).
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let read = |p: &str| -> toml::Table { std::fs::read_to_string(root.join(p)).unwrap().parse().unwrap() };
    let manifest = read("Cargo.toml");
    let mut wanted: Vec<String> = manifest["dependencies"].as_table().unwrap().keys().cloned().collect();
    for t in manifest.get("target").and_then(|t| t.as_table()).into_iter().flat_map(|t| t.values()) {
        if let Some(deps) = t.get("dependencies").and_then(|d| d.as_table()) {
            wanted.extend(deps.keys().cloned());
        }
    }
    let lock = read("fuzz/Cargo.lock");
    let ours = lock["package"].as_array().unwrap().iter().find(|p| p["name"].as_str() == Some("orthoblend")).unwrap();
    let locked: Vec<&str> = ours
        .get("dependencies")
        .and_then(|d| d.as_array())
        .into_iter()
        .flatten()
        .filter_map(|d| d.as_str()?.split(' ').next())
        .collect();
    let missing: Vec<&String> = wanted.iter().filter(|w| !locked.contains(&w.as_str())).collect();
    assert!(
        missing.is_empty(),
        "fuzz/Cargo.lock lacks {missing:?}: run cargo metadata --manifest-path fuzz/Cargo.toml"
    );
}

#[test]
fn the_asset_seed_reaches_the_model_and_the_http_reader_reads_requests_in_pieces() {
    // The asset targets start from the small asset whole: it passes every check, so mutations of
    // it reach the model in its extras, not only the glTF around it.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.glb");
    std::fs::write(&path, fuzz_targets::tiny_asset()).unwrap();
    let report = orthoblend::gltf::check(&path);
    assert!(report.ok, "{report:?}");
    assert!(orthoblend::gltf::Source::open(&path).unwrap().model().is_ok());
    fuzz_targets::asset(&std::fs::read(&path).unwrap());
    // A request read in pieces of one byte is the request read whole; past each limit it is
    // refused with its status, and a body cut short is no request.
    struct Pieces<'a>(&'a [u8], usize);
    impl std::io::Read for Pieces<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = self.1.min(buf.len()).min(self.0.len());
            buf[..n].copy_from_slice(&self.0[..n]);
            self.0 = &self.0[n..];
            Ok(n)
        }
    }
    let read = |bytes: &[u8], piece: usize| orthoblend::studio::read_request(Pieces(bytes, piece));
    let post = b"POST /api/edit?token=t%20x HTTP/1.1\r\nContent-Length: 5\r\nX-A:  b \r\n\r\nhello";
    for piece in [1, 7, 4096] {
        let req = read(post, piece).unwrap().unwrap();
        assert_eq!((req.method.as_str(), req.path.as_str(), req.body.as_slice()), ("POST", "/api/edit", &b"hello"[..]));
        assert_eq!((req.query["token"].as_str(), req.headers["x-a"].as_str()), ("t x", "b"));
    }
    let status = |bytes: &[u8]| read(bytes, 3).err().map(|r| r.status);
    let long_head = [&b"GET / HTTP/1.1\r\nX: "[..], &vec![b'a'; 70_000], b"\r\n\r\n"].concat();
    assert_eq!(status(&long_head), Some(431));
    let many = format!("GET / HTTP/1.1\r\n{}\r\n", "A: b\r\n".repeat(101));
    assert_eq!(status(many.as_bytes()), Some(431));
    assert_eq!(status(b"POST / HTTP/1.1\r\nContent-Length: 2000000\r\n\r\nab"), Some(413));
    assert_eq!(status(b"POST / HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n"), Some(411));
    assert_eq!(status(b"GET /\r\n\r\n"), Some(400));
    assert!(matches!(read(b"POST / HTTP/1.1\r\nContent-Length: 9\r\n\r\nabc", 2), Ok(None)));
}
