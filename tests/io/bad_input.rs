//! Bad input of every kind gives a clear error and never a panic: truncated, mutated and
//! corrupted real files, wrong magic, huge counts, NaN, duplicate labels, empty files, a folder.

use crate::common;

use orthoblend::mocap::{self, ReadOptions};
use orthoblend::sample::Rng;
use std::path::{Path, PathBuf};

/// Writes `take` as C3D, TRC and CSV beside `dir`: each either writes or refuses in one line that
/// names the file it would have written.
fn write_each_format(dir: &Path, take: &mocap::Take) -> usize {
    let mut refused = 0;
    for ext in ["c3d", "trc", "csv"] {
        let out = dir.join(format!("written.{ext}"));
        let result = std::panic::catch_unwind(|| mocap::write(&out, take, None));
        match result {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let msg = e.to_string();
                assert!(msg.contains(&format!("written.{ext}")), "a refusal to write names no file: {msg}");
                assert!(!msg.chars().any(char::is_control), "error carries control characters: {msg:?}");
                refused += 1;
            }
            Err(_) => panic!("the {ext} writer panicked on a take read from a mutated file"),
        }
    }
    refused
}

/// Reads `bytes` as `name` (the extension picks the format); panics only if the reader did.
fn read_bytes(dir: &Path, name: &str, bytes: &[u8]) -> Result<mocap::Loaded, String> {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let result = std::panic::catch_unwind(|| mocap::read(&path, &ReadOptions::default()));
    match result {
        Ok(Ok(loaded)) => {
            loaded.take.check().unwrap_or_else(|e| panic!("{name}: reader returned an inconsistent take: {e}"));
            Ok(loaded)
        }
        Ok(Err(e)) => {
            let msg = e.to_string();
            assert!(msg.contains(name), "error does not name the file: {msg}");
            // One line, no raw bytes of the file, a bounded length.
            assert!(!msg.chars().any(char::is_control), "error carries control characters: {msg:?}");
            assert!(msg.len() < 400 + path.as_os_str().len(), "error of {} bytes: {msg}", msg.len());
            Err(msg)
        }
        Err(_) => panic!("reader panicked on a mutation of {name}"),
    }
}

fn real_c3d_files() -> Vec<PathBuf> {
    let Some(dir) = common::shared("data/c3d/c3d-org") else { return Vec::new() };
    [
        "sample_01/Eb015pi.c3d",
        "sample_01/Eb015vr.c3d",
        "sample_01/Eb015sr.c3d",
        "sample_02/sgi_int.c3d",
        "sample_13/Dance.c3d",
        "sample_28/type1.C3D",
    ]
    .iter()
    .map(|f| dir.join(f))
    .collect()
}

fn mutate(rng: &mut Rng, bytes: &[u8], focus: usize) -> Vec<u8> {
    let mut b = bytes.to_vec();
    match rng.below(4) {
        0 => b.truncate(rng.below(b.len())),
        1 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(focus.min(b.len()));
                b[i] = rng.next_u64() as u8;
            }
        }
        2 => {
            // A 16-bit field set to an extreme value, where headers and parameter entries live.
            let i = rng.below(focus.min(b.len()) - 1);
            let v = [0u16, 1, 0x7fff, 0x8000, 0xffff][rng.below(5)];
            b[i..i + 2].copy_from_slice(&v.to_le_bytes());
        }
        _ => {
            let i = rng.below(b.len());
            b.splice(i..i, (0..rng.below(64)).map(|_| rng.next_u64() as u8));
        }
    }
    b
}

#[test]
fn mutated_real_c3d_files_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Rng::new(7);
    let mut files = real_c3d_files();
    let sample = common::root().join("samples/take.c3d");
    files.push(sample);
    let (mut refused, mut read) = (0, 0);
    for path in files {
        let bytes = std::fs::read(&path).unwrap();
        // The header and parameter section are where a mutation changes the interpretation.
        let focus = 512 * 12;
        for _ in 0..300 {
            match read_bytes(dir.path(), "mutant.c3d", &mutate(&mut rng, &bytes, focus)) {
                Ok(loaded) => {
                    // What was read is written back too (a mutated label or count may be one
                    // a format cannot hold), on a sample of the mutants to keep the test short.
                    if read % 10 == 0 {
                        write_each_format(dir.path(), &loaded.take);
                    }
                    read += 1;
                }
                Err(_) => refused += 1,
            }
        }
    }
    assert!(refused > 0 && read > 0, "{refused} refused, {read} read");
}

#[test]
fn truncated_c3d_is_refused_or_read_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(common::root().join("samples/take.c3d")).unwrap();
    let whole = read_bytes(dir.path(), "whole.c3d", &bytes).unwrap().take.frames;
    for cut in [0, 1, 2, 100, 511, 512, 513, 1024, 2000, 5000, bytes.len() / 2, bytes.len() - 1] {
        match read_bytes(dir.path(), "cut.c3d", &bytes[..cut]) {
            Err(e) => assert!(e.contains("byte") || e.contains("bytes"), "{e}"),
            Ok(l) => {
                assert!(l.take.frames < whole, "cut at {cut} still reads {} frames", l.take.frames);
                assert!(l.warnings.iter().any(|w| w.contains("truncated")), "cut at {cut}: {:?}", l.warnings);
            }
        }
    }
}

#[test]
fn huge_counts_are_checked_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(common::root().join("samples/take.c3d")).unwrap();
    bytes.truncate(512 * 20);
    // 65,535 points and frames claimed in the header of a 10 kB file.
    bytes[2..4].copy_from_slice(&0xffffu16.to_le_bytes());
    bytes[8..10].copy_from_slice(&0xffffu16.to_le_bytes());
    // Only what the file holds is allocated and read, and the reader says it is short.
    let l = read_bytes(dir.path(), "huge.c3d", &bytes).unwrap();
    assert_eq!(l.take.markers(), 94, "POINT:USED wins over the header");
    assert!(l.take.frames * 94 * 16 <= bytes.len());
    assert!(l.warnings.iter().any(|w| w.contains("65535 frames") && w.contains("truncated")), "{:?}", l.warnings);
    // No whole frame at all is an error.
    bytes.truncate(512 * 4 + 100);
    let e = read_bytes(dir.path(), "huge.c3d", &bytes).unwrap_err();
    assert!(e.contains("no whole frame"), "{e}");
}

#[test]
fn wrong_magic_empty_files_and_folders_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let e = read_bytes(dir.path(), "empty.c3d", b"").unwrap_err();
    assert!(e.contains("0 bytes"), "{e}");
    let e = read_bytes(dir.path(), "gif.c3d", &b"GIF89a-not-mocap".repeat(100)).unwrap_err();
    assert!(e.contains("not a C3D file"), "{e}");
    for name in ["empty.trc", "empty.csv"] {
        let e = read_bytes(dir.path(), name, b"").unwrap_err();
        assert!(e.contains("empty"), "{e}");
    }
    let folder = dir.path().join("folder.c3d");
    std::fs::create_dir(&folder).unwrap();
    let e = mocap::read(&folder, &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("directory"), "{e}");
    let e = mocap::read(&dir.path().join("missing.trc"), &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("missing.trc"), "{e}");
    let e = mocap::read(&dir.path().join("take.xyz"), &ReadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("--format"), "{e}");
}

const TRC: &str = "PathFileType\t4\t(X/Y/Z)\tt.trc\n\
DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n\
100\t100\t2\t2\tmm\t100\t1\t2\n\
Frame#\tTime\tA\t\t\tB\t\t\n\
\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\
1\t0\t1\t2\t3\t4\t5\t6\n\
2\t0.01\t1\t2\t3\t\t\t\n";

#[test]
fn text_formats_report_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let good = read_bytes(dir.path(), "good.trc", TRC.as_bytes()).unwrap().take;
    assert_eq!((good.frames, good.gap_count()), (2, 1));
    let e = read_bytes(dir.path(), "bad.trc", TRC.replace("\t5\t", "\tfive\t").as_bytes()).unwrap_err();
    assert!(e.contains("line 6") && e.contains("'five'"), "{e}");
    let e = read_bytes(dir.path(), "rate.trc", TRC.replace("100\t100\t2", "-5\t100\t2").as_bytes()).unwrap_err();
    assert!(e.contains("line 3"), "{e}");
    let e = read_bytes(dir.path(), "magic.trc", TRC.replace("PathFileType", "Hello").as_bytes()).unwrap_err();
    assert!(e.contains("line 1") && e.contains("PathFileType"), "{e}");
    let e = read_bytes(dir.path(), "extra.trc", format!("{TRC}3\t0.02\t1\t2\t3\t4\t5\t6\t7\n").as_bytes()).unwrap_err();
    assert!(e.contains("line 8"), "{e}");
    // NaN cells are gaps, not numbers.
    let nan = read_bytes(dir.path(), "nan.trc", TRC.replace("\t1\t2\t3\t4", "\tNaN\t2\t3\t4").as_bytes()).unwrap();
    assert_eq!(nan.take.gap_count(), 2);
    // Duplicate labels read, with a warning; a layout that uses them is refused (layout tests).
    let dup = read_bytes(dir.path(), "dup.trc", TRC.replace("\tB\t", "\tA\t").as_bytes()).unwrap();
    assert!(dup.warnings.iter().any(|w| w.contains("more than once")), "{:?}", dup.warnings);
    assert!(dup.take.marker("A").is_err());

    let csv = "frame,time,A_x,A_y,A_z\n1,0,1,2,3\n2,0.01,1,2,\n";
    assert_eq!(read_bytes(dir.path(), "good.csv", csv.as_bytes()).unwrap().take.gap_count(), 1);
    let e = read_bytes(dir.path(), "cols.csv", csv.replace("A_z", "B_z").as_bytes()).unwrap_err();
    assert!(e.contains("line 1") && e.contains("A_z"), "{e}");
    let e = read_bytes(dir.path(), "time.csv", csv.replace("2,0.01", "2,0").as_bytes()).unwrap_err();
    assert!(e.contains("time"), "{e}");
    let e = read_bytes(dir.path(), "junk.csv", b"\x01\x02garbage\n").unwrap_err();
    assert!(e.contains("line 1"), "{e}");
}

#[test]
fn mutated_text_files_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Rng::new(11);
    let csv = "frame,time,A_x,A_y,A_z,B_x,B_y,B_z\n1,0,1,2,3,4,5,6\n2,0.01,1,2,3,4,5,6\n3,0.02,,,,4,5,6\n";
    let mut unwritable = 0;
    for (name, text) in [("m.trc", TRC), ("m.csv", csv)] {
        let (mut read, mut refused) = (0, 0);
        for _ in 0..500 {
            let b = mutate(&mut rng, text.as_bytes(), text.len());
            match read_bytes(dir.path(), name, &b) {
                Ok(loaded) => {
                    unwritable += write_each_format(dir.path(), &loaded.take);
                    read += 1;
                }
                Err(_) => refused += 1,
            }
        }
        // A reader that refused every mutation (or took every one) would not be reading.
        assert!(read >= 25 && refused >= 25, "{name}: {read} read, {refused} refused of 500");
    }
    // Mutated labels that C3D (ASCII) or TRC (no tabs) cannot hold were refused by name.
    assert!(unwritable > 0, "no take read from a mutant was refused by a writer");
}

/// The way back refuses what it cannot do, by name, with exit code 2 (never a panic).
#[test]
fn edit_reconstruct_and_diff_refuse_bad_requests_clearly() {
    let golden = common::root().join("tests/golden/build.glb");
    let g = golden.to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.glb");
    let o = out.to_str().unwrap();
    let trc = dir.path().join("out.trc");
    let t = trc.to_str().unwrap();
    for (args, says) in [
        (vec!["edit", g, "-o", o], "nothing to do"),
        (vec!["edit", g, "-o", o, "--set", "nose_*=1"], "no blendshape matches 'nose_*'"),
        (vec!["edit", g, "-o", o, "--set", "jaw_1=high"], "is not a number"),
        (vec!["edit", g, "-o", o, "--set", "jaw_1=1@5..6"], "no key lies in the time range"),
        (vec!["edit", g, "-o", o, "--key", "jaw_9@0.5=1"], "no blendshape 'jaw_9'"),
        (vec!["edit", g, "-o", o, "--set", "jaw_1=1", "--propagate", "--constrain", "nose"], "no region 'nose'"),
        (vec!["reconstruct", g, "-o", t, "--propagate"], "--propagate needs --reference"),
        (vec!["reconstruct", g, "-o", t, "--animation", "walk"], "no animation named 'walk'"),
        (vec!["reconstruct", g, "-o", t, "--rate=-5"], "not positive"),
        (vec!["diff", g, g, "--tolerance=-1"], "not a non-negative number"),
        (vec!["vat", g, "-o", o, "--rate", "0"], "not positive"),
    ] {
        let run = assert_cmd::Command::cargo_bin("orthoblend").unwrap().args(&args).assert().code(2);
        let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
        assert!(err.contains(says), "{args:?}: {err}");
    }
    // A file that is not glTF, and a glTF that is not an orthoblend asset.
    let junk = dir.path().join("junk.glb");
    std::fs::write(&junk, b"glTF\x02\0\0\0garbage").unwrap();
    let run = assert_cmd::Command::cargo_bin("orthoblend")
        .unwrap()
        .args(["reconstruct", junk.to_str().unwrap(), "-o", t])
        .assert()
        .code(2);
    assert!(String::from_utf8_lossy(&run.get_output().stderr).contains("junk.glb"));
    if let Some(cube) = common::shared("data/gltf/AnimatedMorphCube/glTF/AnimatedMorphCube.gltf") {
        let run = assert_cmd::Command::cargo_bin("orthoblend")
            .unwrap()
            .args(["reconstruct", cube.to_str().unwrap(), "-o", t])
            .assert()
            .code(2);
        assert!(String::from_utf8_lossy(&run.get_output().stderr).contains("--model"));
    }
}

#[test]
fn sizes_from_options_and_file_fields_are_refused_before_allocating() {
    // A rate or a frame count can ask for terabytes: the command says how much, and exits 2
    // instead of aborting in the allocator.
    let golden = common::root().join("tests/golden/build.glb");
    let dir = tempfile::tempdir().unwrap();
    let (mut json, bin) = common::glb_parts(&std::fs::read(&golden).unwrap());
    json["extras"]["orthoblend"]["model"]["rate"] = 1e12.into();
    let fast = dir.path().join("fast.glb");
    std::fs::write(&fast, common::glb(&json, &bin)).unwrap();
    json["extras"]["orthoblend"]["model"]["rate"] = 120.0.into();
    json["extras"]["orthoblend"]["frames"] = 1_000_000_000_000_000u64.into();
    let long = dir.path().join("long.glb");
    std::fs::write(&long, common::glb(&json, &bin)).unwrap();
    let (g, f, l) = (golden.to_str().unwrap(), fast.to_str().unwrap(), long.to_str().unwrap());
    let out = |ext: &str| dir.path().join(format!("out.{ext}")).to_str().unwrap().to_string();
    let (exr, c3d) = (out("exr"), out("c3d"));
    for args in [
        vec!["vat", g, "-o", &exr, "--rate", "1e12"],
        vec!["vat", f, "-o", &exr],
        vec!["reconstruct", g, "-o", &c3d, "--rate", "1e12"],
        vec!["reconstruct", l, "-o", &c3d],
    ] {
        let run = assert_cmd::Command::cargo_bin("orthoblend").unwrap().args(&args).assert().code(2);
        let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
        assert!(err.contains("frames would need") && err.contains("B"), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    }
    assert!(std::fs::read_dir(dir.path()).unwrap().all(|e| !e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with("out")));
}

/// Every integer of a real asset's glTF JSON, one at a time, pushed out of range or zeroed:
/// the readers of the way back (import, diff, pose) give errors, never panics.
#[test]
fn mutated_gltf_indices_and_counts_never_panic() {
    let (json, bin) = common::glb_parts(&std::fs::read(common::root().join("tests/golden/build.glb")).unwrap());
    // Pointers to every integer outside extras (the model is data, not structure).
    fn ints(v: &serde_json::Value, at: String, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m.iter().filter(|(k, _)| *k != "extras") {
                    ints(x, format!("{at}/{k}"), out);
                }
            }
            serde_json::Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    ints(x, format!("{at}/{i}"), out);
                }
            }
            serde_json::Value::Number(n) if n.is_u64() => out.push(at),
            _ => {}
        }
    }
    let mut pointers = Vec::new();
    ints(&json, String::new(), &mut pointers);
    assert!(pointers.len() > 100, "{}", pointers.len());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.glb");
    let mut rng = Rng::new(7);
    for k in 0..400 {
        let at = &pointers[rng.below(pointers.len())];
        let mut j = json.clone();
        let old = j.pointer(at).and_then(|v| v.as_u64()).unwrap();
        *j.pointer_mut(at).unwrap() = serde_json::json!([old + 1, 1u64 << 31, 0, old.saturating_sub(1)][k % 4]);
        std::fs::write(&path, common::glb(&j, &bin)).unwrap();
        let outcome = std::panic::catch_unwind(|| {
            let _ = orthoblend::gltf::import(&path, None)
                .map(|i| orthoblend::roundtrip::reconstruct::reconstruct(&i, None));
            let _ = orthoblend::gltf::Posed::load(&path, None);
            let _ = orthoblend::roundtrip::diff::diff(&path, &path, 0.0);
            let _ = orthoblend::gltf::inspect(&path);
        });
        assert!(outcome.is_ok(), "a reader panicked with {at} = {}", j.pointer(at).unwrap());
    }
}

#[test]
fn refusals_about_the_data_name_the_files() {
    // "the mesh has no faces" came without a file name; every such refusal now says which
    // files the step was working on.
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("points.obj");
    std::fs::write(&mesh, "v 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
    let out = dir.path().join("face.glb");
    let samples = common::root().join("samples");
    let run = common::build_command(&samples.join("take.c3d"), &mesh, &out).assert().code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
    assert!(err.contains("points.obj") && err.contains("face.glb"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    let golden = common::root().join("tests/golden/build.glb");
    let run = assert_cmd::Command::cargo_bin("orthoblend")
        .unwrap()
        .arg("edit")
        .arg(&golden)
        .arg("-o")
        .arg(&out)
        .args(["--set", "nose_*=1"])
        .assert()
        .code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
    assert!(err.contains("build.glb") && err.contains("no blendshape matches"), "{err}");
}

#[test]
fn huge_counts_in_trc_and_gltf_are_checked_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    // TRC: a header claiming 4e9 frames of 2e9 markers over one row: the row is what is read.
    let trc = "PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t\
               OrigDataStartFrame\tOrigNumFrames\n120\t120\t4000000000\t2000000000\tmm\t120\t1\t4000000000\n\
               Frame#\tTime\tA\t\t\n\t\tX1\tY1\tZ1\n1\t0\t1\t2\t3\n";
    let l = read_bytes(dir.path(), "huge.trc", trc.as_bytes()).unwrap();
    assert_eq!((l.take.frames, l.take.markers()), (1, 1));
    // glTF: accessors claiming 4e9 elements, without a view, over a 16-byte view, and as a
    // sparse count: each is refused when the file is opened, before anything is allocated.
    std::fs::write(dir.path().join("h.bin"), [0u8; 16]).unwrap();
    let claims = [
        serde_json::json!({ "componentType": 5126, "count": 4_000_000_000u64, "type": "VEC3" }),
        serde_json::json!({ "bufferView": 0, "componentType": 5126, "count": 4_000_000_000u64, "type": "VEC3" }),
        serde_json::json!({ "componentType": 5126, "count": 1000, "type": "VEC3",
          "sparse": { "count": 4_000_000_000u64, "indices": { "bufferView": 0, "componentType": 5125 },
                      "values": { "bufferView": 0 } } }),
    ];
    for (i, claim) in claims.into_iter().enumerate() {
        let fine = serde_json::json!({ "bufferView": 0, "componentType": 5126, "count": 1, "type": "VEC3" });
        let doc = serde_json::json!({
            "asset": { "version": "2.0" },
            "buffers": [{ "uri": "h.bin", "byteLength": 16 }],
            "bufferViews": [{ "buffer": 0, "byteLength": 16 }],
            "accessors": [fine, claim],
        });
        let path = dir.path().join(format!("h{i}.gltf"));
        std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
        let e = orthoblend::gltf::Source::open(&path).err().unwrap().to_string();
        assert!(e.contains(&format!("h{i}.gltf")) && e.contains("accessors[1]"), "{e}");
    }
}

/// `orthoblend ARGS` with its address space limited to `limit_mb`: a command that tried to take
/// more would abort instead of passing.
fn limited(limit_mb: u64, args: &[std::ffi::OsString]) -> assert_cmd::assert::Assert {
    let bin = assert_cmd::cargo::cargo_bin("orthoblend");
    let mut c = assert_cmd::Command::new("sh");
    c.arg("-c").arg(format!("ulimit -v {}; exec \"$0\" \"$@\"", limit_mb * 1024)).arg(bin).args(args);
    c.assert()
}

fn os(args: &[&Path]) -> Vec<std::ffi::OsString> {
    args.iter().map(|a| a.as_os_str().to_owned()).collect()
}

/// The sample face with `extra` faces appended (OBJ text, 1-based indices).
fn sample_face_with(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let mut text = std::fs::read_to_string(common::root().join("samples/face.obj")).unwrap();
    text.push('\n');
    text.push_str(extra);
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    std::fs::copy(common::root().join("samples/face.mtl"), dir.join("face.mtl")).unwrap();
    p
}

#[test]
fn a_vertex_on_a_hundred_thousand_triangles_is_refused_before_the_deformation_allocates() {
    // A fan of 100,000 triangles around one vertex, or one face of 100,000 corners, once took
    // 13 GB in the biharmonic system (A = Lᵀ M⁻¹ L fills in quadratically around the vertex) and
    // the registration's grid: refused now in a fraction of a second, within 1.5 GB of address
    // space, naming the vertex and its triangles; the falloff deformation builds the same mesh.
    let dir = tempfile::tempdir().unwrap();
    let n = 15966;
    let mut rng = Rng::new(23);
    let fan: String = (0..100_000).map(|_| format!("f 5000 {} {}\n", 1 + rng.below(n), 1 + rng.below(n))).collect();
    let corners: Vec<String> = (0..100_000).map(|_| (1 + rng.below(n)).to_string()).collect();
    let fan = sample_face_with(dir.path(), "fan.obj", &fan);
    let ngon = sample_face_with(dir.path(), "ngon.obj", &format!("f {}\n", corners.join(" ")));
    // Eight landmarks: the other markers are placed by registration over the same triangles.
    let layout = std::fs::read_to_string(common::root().join("samples/layout.toml")).unwrap();
    let (head, bind) = layout.split_once("[bind]\n").unwrap();
    let mut few = format!("{head}[bind]\n");
    for (i, line) in bind.lines().enumerate() {
        if !line.contains(" = ") || line.starts_with('[') || i % 11 == 0 {
            few.push_str(line);
            few.push('\n');
        }
    }
    let few_path = dir.path().join("few.toml");
    std::fs::write(&few_path, few).unwrap();
    let take = common::root().join("samples/take.c3d");
    let out = dir.path().join("out.glb");
    for (mesh, layout) in [(&fan, common::root().join("samples/layout.toml")), (&ngon, few_path.clone())] {
        let all = os(&[
            "-q".as_ref(),
            "build".as_ref(),
            "--mocap".as_ref(),
            take.as_ref(),
            "--mesh".as_ref(),
            mesh.as_ref(),
            "--layout".as_ref(),
            layout.as_ref(),
            "-o".as_ref(),
            out.as_ref(),
        ]);
        let run = limited(1536, &all).code(2);
        let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
        let name = mesh.file_name().unwrap().to_str().unwrap();
        assert!(err.contains(name) && err.contains("vertex ") && err.contains("triangles"), "{err}");
        assert!(err.contains("--deform fpd"), "the error says what builds it: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
        assert!(!out.exists());
        let mut fpd = all.clone();
        fpd.extend(["--deform".into(), "fpd".into()]);
        limited(1536, &fpd).success();
        assert!(out.exists());
        std::fs::remove_file(&out).unwrap();
    }
}

#[test]
fn a_glb_of_a_hundred_thousand_views_is_read_and_edited_within_a_small_multiple_of_its_size() {
    // The golden asset's buffer views repeated a thousand times (160,000 views over its 240 kB of
    // data): the edit once wrote every repeat out again and took 250 times the file. Now each
    // byte of the source is carried once; and a count of 2^32 - 1 on an accessor nothing reads
    // is refused at once, naming it, rather than written out again.
    let dir = tempfile::tempdir().unwrap();
    let (mut json, bin) = common::glb_parts(&std::fs::read(common::root().join("tests/golden/build.glb")).unwrap());
    let views = json["bufferViews"].as_array().unwrap().clone();
    json["bufferViews"] = serde_json::Value::Array(views.iter().cycle().take(views.len() * 1000).cloned().collect());
    let many = dir.path().join("many.glb");
    std::fs::write(&many, common::glb(&json, &bin)).unwrap();
    json["accessors"][3]["count"] = 4_294_967_295u64.into();
    let huge = dir.path().join("huge.glb");
    std::fs::write(&huge, common::glb(&json, &bin)).unwrap();
    let out = dir.path().join("out.glb");
    let edit = |input: &Path| {
        os(&["-q".as_ref(), "edit".as_ref(), input, "-o".as_ref(), &out, "--set".as_ref(), "jaw_1=1@0.2..0.5".as_ref()])
    };
    limited(1024, &edit(&many)).success();
    // The binary chunk holds the source's bytes once (the views nothing refers to too: they are
    // the file's own) and the new weights and model, which are smaller than the source: it once
    // held every repeat, a thousand times the source.
    let (_, bin_out) = common::glb_parts(&std::fs::read(&out).unwrap());
    assert!(bin_out.len() <= 2 * bin.len(), "{} bytes of data in, {} out", bin.len(), bin_out.len());
    let run = limited(1024, &edit(&huge)).code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
    assert!(err.contains("huge.glb: accessors[3]: 4294967295 elements that need"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    // A JSON of millions of empty objects (a hundred times its size once parsed) is refused.
    let nodes = dir.path().join("nodes.gltf");
    let empty = vec!["{}"; 1_100_000].join(",");
    std::fs::write(&nodes, format!("{{\"asset\":{{\"version\":\"2.0\"}},\"nodes\":[{empty}]}}")).unwrap();
    let run = limited(1024, &os(&["-q".as_ref(), "inspect".as_ref(), &nodes])).code(2);
    let err = String::from_utf8_lossy(&run.get_output().stderr).into_owned();
    assert!(err.contains("nodes.gltf") && err.contains("objects and arrays"), "{err}");
}

#[test]
fn a_closed_stderr_is_not_a_crash() {
    // A pipeline that closes stderr early (`2>&-` through a wrapper, a log reader that quit):
    // the error or warning is lost, the exit code stays the command's own, never a panic's 101.
    let root = common::root();
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.c3d");
    let take = root.join("samples/take.c3d");
    let out = dir.path().join("take.trc");
    let runs: [(Vec<&std::ffi::OsStr>, i32); 3] = [
        (vec!["inspect".as_ref(), missing.as_os_str()], 2),
        (vec!["convert".as_ref(), take.as_os_str(), "--no-such-flag".as_ref()], 2),
        (vec!["convert".as_ref(), take.as_os_str(), out.as_os_str()], 0),
    ];
    for (args, code) in runs {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let status = std::process::Command::new(assert_cmd::cargo::cargo_bin("orthoblend"))
            .args(&args)
            .stdout(std::process::Stdio::null())
            .stderr(writer)
            .status()
            .unwrap();
        assert_eq!(status.code(), Some(code), "{args:?}");
    }
    assert!(out.exists());
}
