//! Assets changed as a hand or a tool might change them, through every command that reads one:
//! an inconsistent model, a mutation corpus, a JSON of many objects. Each command answers with
//! success or a one-line refusal (exit 2), never a panic, a signal or memory out of proportion.

use crate::common;

#[test]
fn every_command_refuses_an_inconsistent_model_naming_its_place() {
    // The model travels in the asset's JSON, where a tool or a hand can change one size and not
    // the others: propagation once indexed past a region's basis (a fuzz finding), and `inspect`
    // once summarised such a model and panicked. The file is checked when it is read, whichever
    // command reads it: each refuses it (exit 2) on one line that names the JSON path.
    let root = common::root();
    let (json, bin) = common::glb_parts(&std::fs::read(root.join("tests/golden/build.glb")).unwrap());
    let dir = tempfile::tempdir().unwrap();
    let changes: [(&str, serde_json::Value, &str); 9] = [
        ("/extras/orthoblend/model/offsets/1", 31.into(), "model.regions[0].mean: 30 values, expected 31"),
        (
            "/extras/orthoblend/model/regions/4/mean",
            serde_json::json!([]),
            "model.regions[4].mean: 0 values, expected 15 (5 markers x 3)",
        ),
        ("/extras/orthoblend/model/regions/4/mean/15", 0.5.into(), "model.regions[4].mean: 16 values, expected 15"),
        (
            "/extras/orthoblend/model/regions/0/regions",
            serde_json::json!([1]),
            "model.regions[0].regions: [1], expected [0]",
        ),
        ("/extras/orthoblend/model/regions/0/sigmas", serde_json::json!([1.0, 2.0]), "model.regions[0].basis"),
        ("/extras/orthoblend/model/regions/0/basis/f64/1", 89.into(), "model.regions[0].basis: 89 values"),
        (
            "/extras/orthoblend/model/nodes/0/children/0",
            serde_json::json!({ "Node": 0 }),
            "model.nodes[0].children[0]: node 0",
        ),
        ("/extras/orthoblend/model/nodes/0/space/regions", serde_json::json!([0, 1, 2, 3]), "model.nodes[0].space"),
        ("/extras/orthoblend/unit_ranges", serde_json::json!([1.0]), "unit_ranges: 1 ranges, expected"),
    ];
    let golden = root.join("tests/golden/build.glb");
    let rig = root.join("samples/rig.glb");
    for (i, (pointer, value, place)) in changes.into_iter().enumerate() {
        let mut j = json.clone();
        match j.pointer_mut(pointer) {
            Some(at) => *at = value,
            // One past the end: the array grows by a value.
            None => {
                let (array, _) = pointer.rsplit_once('/').unwrap();
                j.pointer_mut(array).and_then(|a| a.as_array_mut()).unwrap_or_else(|| panic!("{pointer}")).push(value)
            }
        }
        let p = dir.path().join(format!("m{i}.glb"));
        std::fs::write(&p, common::glb(&j, &bin)).unwrap();
        let e = orthoblend::gltf::import(&p, None).err().unwrap_or_else(|| panic!("{pointer}: imported"));
        assert_eq!(e.kind(), orthoblend::ErrorKind::Inconsistent, "{pointer}: {e}");
        let out = |name: &str| dir.path().join(format!("{i}-{name}")).into_os_string();
        let p = p.as_os_str().to_owned();
        let take = root.join("samples/take.c3d").into_os_string();
        let s = |x: &str| std::ffi::OsString::from(x);
        let commands: Vec<Vec<std::ffi::OsString>> = vec![
            vec![s("inspect"), p.clone()],
            vec![s("diff"), golden.clone().into(), p.clone()],
            vec![s("diff"), p.clone(), golden.clone().into()],
            vec![s("preview"), p.clone(), s("-o"), out("p.png")],
            vec![s("plot"), p.clone(), s("-o"), out("p.svg")],
            vec![s("vat"), p.clone(), s("-o"), out("vat")],
            vec![s("reconstruct"), p.clone(), s("-o"), out("r.c3d")],
            vec![s("reconstruct"), golden.clone().into(), s("--model"), p.clone(), s("-o"), out("r.c3d")],
            vec![s("edit"), p.clone(), s("-o"), out("e.glb"), s("--set"), s("jaw_1=1@0..0.1")],
            vec![s("studio"), p.clone(), s("--port"), s("0")],
            vec![s("build"), s("--mocap"), take.clone(), s("--model"), p.clone(), s("-o"), out("b.glb")],
            vec![
                s("build"),
                s("--mocap"),
                take.clone(),
                s("--rig"),
                rig.clone().into(),
                s("--model"),
                p.clone(),
                s("-o"),
                out("g.glb"),
            ],
        ];
        for args in commands {
            let run = quiet(&args);
            assert_eq!(run.status.code(), Some(2), "{args:?}");
            let err = String::from_utf8_lossy(&run.stderr).into_owned();
            let line = format!("m{i}.glb: extras.orthoblend.{place}");
            assert!(err.contains(&line) && err.trim_end().lines().count() == 1, "{args:?}: {err}");
        }
        // `inspect --check` lists every problem, with its place and what was expected.
        let run = assert_cmd::Command::cargo_bin("orthoblend")
            .unwrap()
            .args(["inspect", "--check", "--json"])
            .arg(&p)
            .assert()
            .code(2);
        let report: serde_json::Value = serde_json::from_slice(&run.get_output().stdout).unwrap();
        assert_eq!(report["kind"], "inconsistent", "{report}");
        let problems = report["problems"].as_array().unwrap();
        assert!(problems.iter().all(|q| q["at"].as_str().unwrap().starts_with("extras.orthoblend.")), "{report}");
        let line = |q: &serde_json::Value| {
            let expected = q["expected"].as_str().map(|e| format!(", expected {e}")).unwrap_or_default();
            format!("{}: {}{expected}", q["at"].as_str().unwrap(), q["found"].as_str().unwrap())
        };
        assert!(problems.iter().any(|q| line(q).contains(&format!("extras.orthoblend.{place}"))), "{report}");
    }
}

/// Runs `orthoblend ARGS` and gives its exit code, its stderr and its peak resident memory (MB).
/// Through a small Python parent: a child's peak, as the kernel keeps it, starts from its
/// parent's at the spawn, and the test process holds other tests' data.
fn peak_memory(args: &[std::ffi::OsString]) -> (i32, String, f64) {
    let script = "import resource, subprocess, sys\n\
                  code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode\n\
                  print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr)\n\
                  sys.exit(code)";
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(assert_cmd::cargo::cargo_bin("orthoblend"))
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let (text, kb) = stderr.trim_end().rsplit_once('\n').unwrap_or(("", stderr.trim()));
    (out.status.code().unwrap_or(-1), text.to_string(), kb.trim().parse::<f64>().unwrap() / 1024.0)
}

#[test]
fn a_model_value_of_the_wrong_type_or_a_missing_field_is_named_by_its_path() {
    let (json, bin) = common::glb_parts(&std::fs::read(common::root().join("tests/golden/build.glb")).unwrap());
    let dir = tempfile::tempdir().unwrap();
    let mut typed = json.clone();
    typed["extras"]["orthoblend"]["model"]["regions"][3]["frames"] = "x".into();
    let mut missing = json;
    missing["extras"]["orthoblend"]["model"]["nodes"][1].as_object_mut().unwrap().remove("children");
    let cases = [
        (typed, "extras.orthoblend.model.regions[3].frames: not an orthoblend model: invalid type: string \"x\""),
        (missing, "extras.orthoblend.model.nodes[1]: not an orthoblend model: missing field `children`"),
    ];
    for (i, (j, message)) in cases.into_iter().enumerate() {
        let p = dir.path().join(format!("t{i}.glb"));
        std::fs::write(&p, common::glb(&j, &bin)).unwrap();
        let e = orthoblend::gltf::Source::open(&p).err().unwrap();
        assert_eq!(e.kind(), orthoblend::ErrorKind::Format, "{e}");
        assert!(e.to_string().contains(message), "{e}");
    }
}

#[test]
fn a_gltf_of_two_hundred_thousand_accessors_is_read_within_five_times_its_size() {
    // The golden asset's accessors repeated 2,000 times: 46 MB of JSON, 812,000 objects. As a
    // JSON value it took 23 times its size in `edit` and `diff`; the typed document alone takes
    // under four times. Every command reads it within five times its size, or refuses it before
    // the value that a rewrite needs is parsed.
    let (mut json, bin) = common::glb_parts(&std::fs::read(common::root().join("tests/golden/build.glb")).unwrap());
    let accessors = json["accessors"].as_array().unwrap().clone();
    json["accessors"] =
        serde_json::Value::Array(accessors.iter().cycle().take(accessors.len() * 2000).cloned().collect());
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("accessors.glb");
    std::fs::write(&input, common::glb(&json, &bin)).unwrap();
    let size = std::fs::metadata(&input).unwrap().len() as f64 / (1 << 20) as f64;
    let out = |n: &str| dir.path().join(n).into_os_string();
    drop((json, accessors));
    let i = input.clone().into_os_string();
    let s = |x: &str| std::ffi::OsString::from(x);
    let take = common::root().join("samples/take.c3d").into_os_string();
    let commands: Vec<(Vec<std::ffi::OsString>, i32, f64)> = vec![
        (vec![s("inspect"), i.clone()], 0, 1.0),
        (vec![s("inspect"), s("--check"), i.clone()], 0, 1.0),
        (vec![s("diff"), i.clone(), i.clone()], 0, 2.0),
        (vec![s("preview"), i.clone(), s("-o"), out("p.png"), s("--size"), s("64x64")], 0, 1.0),
        (vec![s("plot"), i.clone(), s("-o"), out("p.png")], 0, 1.0),
        (vec![s("vat"), i.clone(), s("-o"), out("vat")], 0, 1.0),
        (vec![s("reconstruct"), i.clone(), s("-o"), out("r.c3d")], 0, 1.0),
        (vec![s("edit"), i.clone(), s("-o"), out("e.glb"), s("--set"), s("jaw_1=1@0..0.1")], 2, 1.0),
        (vec![s("studio"), i.clone(), s("--port"), s("0")], 2, 1.0),
        (vec![s("build"), s("--mocap"), take, s("--model"), i.clone(), s("-o"), out("b.glb")], 2, 1.0),
    ];
    for (mut args, code, files) in commands {
        args.insert(0, s("-q"));
        let (got, err, mb) = peak_memory(&args);
        assert_eq!(got, code, "{args:?}: {err}");
        if code == 2 {
            assert!(
                err.contains("accessors.glb: the glTF JSON holds 812461 objects") && err.contains("rewriting"),
                "{err}"
            );
        }
        assert!(mb <= 5.0 * files * size, "{args:?}: {mb:.0} MB for {:.0} MB", files * size);
    }
}

/// `orthoblend -q ARGS`, killed after a minute (a hang is a failure like any other).
fn quiet(args: &[std::ffi::OsString]) -> std::process::Output {
    assert_cmd::Command::cargo_bin("orthoblend")
        .unwrap()
        .arg("-q")
        .args(args)
        .timeout(std::time::Duration::from_secs(60))
        .output()
        .unwrap()
}

/// Every JSON pointer of `v`, arrays past their first eight elements left out.
fn pointers(v: &serde_json::Value, at: String, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Object(o) => {
            for (k, x) in o {
                pointers(x, format!("{at}/{}", k.replace('~', "~0").replace('/', "~1")), out);
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate().take(8) {
                pointers(x, format!("{at}/{i}"), out);
            }
        }
        _ => {}
    }
    out.push(at);
}

/// Mutant `seed` of an asset's JSON and binary chunk: one JSON value replaced, removed or
/// repeated (the model in the extras as likely as the glTF around it), and for one mutant in
/// four, bytes of the binary chunk changed.
fn mutant(json: &serde_json::Value, bin: &[u8], seed: u64) -> (serde_json::Value, Vec<u8>, String) {
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut json, mut bin) = (json.clone(), bin.to_vec());
    let mut all = Vec::new();
    let from = if next() % 2 == 0 { "/extras/orthoblend" } else { "" };
    pointers(json.pointer(from).unwrap_or(&json), from.to_string(), &mut all);
    all.retain(|p| !p.is_empty());
    let at = all[(next() % all.len() as u64) as usize].clone();
    let kind = next() % 12;
    let values = [serde_json::json!(0), (-1).into(), 4_294_967_295u64.into(), 1e300.into(), "x".into()];
    let (parent, key) = at.rsplit_once('/').unwrap();
    match kind {
        0..=4 => *json.pointer_mut(&at).unwrap() = values[kind as usize].clone(),
        5 => *json.pointer_mut(&at).unwrap() = serde_json::Value::Null,
        6 => *json.pointer_mut(&at).unwrap() = serde_json::json!([]),
        7 => *json.pointer_mut(&at).unwrap() = serde_json::json!({}),
        8 => match json.pointer_mut(parent).unwrap() {
            serde_json::Value::Object(o) => drop(o.remove(&key.replace("~1", "/").replace("~0", "~"))),
            serde_json::Value::Array(a) => drop(a.remove(key.parse::<usize>().unwrap())),
            _ => {}
        },
        9 => {
            let v = json.pointer(&at).unwrap().clone();
            if let Some(a) = json.pointer_mut(parent).and_then(|p| p.as_array_mut()) {
                a.push(v);
            }
        }
        _ => {
            let v = json.pointer_mut(&at).unwrap();
            if let Some(x) = v.as_f64() {
                *v = if kind == 10 { (x + 1.0).into() } else { (-x).into() };
            }
        }
    }
    if next() % 4 == 0 && !bin.is_empty() {
        for _ in 0..8 {
            let i = (next() % bin.len() as u64) as usize;
            bin[i] ^= (next() % 255 + 1) as u8;
        }
    }
    (json, bin, format!("{at} (change {kind})"))
}

#[test]
fn a_corpus_of_mutated_assets_is_read_by_every_command_without_a_crash() {
    // A mutation probe as a new user would meet one (extras edited by hand, a tool that rewrote
    // them badly), kept as a test: each mutant of the small asset through every command that
    // reads an asset. Success or a refusal (exit 2; `diff` also says "different", exit 1), never
    // a panic (101), a signal or a hang.
    // The small asset (two regions) and the golden one (ten regions under a hierarchy).
    let dir = tempfile::tempdir().unwrap();
    let tiny = dir.path().join("tiny.glb");
    std::fs::write(&tiny, crate::fuzz_targets::tiny_asset()).unwrap();
    let golden = common::root().join("tests/golden/build.glb");
    let mut mutants: Vec<(std::path::PathBuf, std::path::PathBuf, String)> = Vec::new();
    for (k, original) in [tiny, golden].into_iter().enumerate() {
        let (json, bin) = common::glb_parts(&std::fs::read(&original).unwrap());
        for seed in 0..40 {
            let (j, b, what) = mutant(&json, &bin, seed);
            let p = dir.path().join(format!("mutant-{k}-{seed}.glb"));
            std::fs::write(&p, common::glb(&j, &b)).unwrap();
            mutants.push((original.clone(), p, what));
        }
    }
    let refused = std::sync::atomic::AtomicUsize::new(0);
    let run = |original: &std::path::Path, p: &std::path::Path, what: &str| {
        let out = |n: &str| dir.path().join(format!("{}-{n}", p.file_stem().unwrap().to_string_lossy()));
        let commands: Vec<(Vec<std::ffi::OsString>, &[i32])> = vec![
            (vec!["inspect".into(), p.into()], &[0, 2]),
            (vec!["inspect".into(), "--check".into(), p.into()], &[0, 2]),
            (vec!["diff".into(), original.into(), p.into()], &[0, 1, 2]),
            (
                vec!["preview".into(), p.into(), "-o".into(), out("p.png").into(), "--size".into(), "48x48".into()],
                &[0, 2],
            ),
            (vec!["plot".into(), p.into(), "-o".into(), out("plot.png").into()], &[0, 2]),
            (vec!["vat".into(), p.into(), "-o".into(), out("vat").into()], &[0, 2]),
            (vec!["reconstruct".into(), p.into(), "-o".into(), out("r.trc").into()], &[0, 2]),
            (
                vec![
                    "edit".into(),
                    p.into(),
                    "-o".into(),
                    out("e.glb").into(),
                    "--set".into(),
                    "jaw_1=1@0..0.5".into(),
                ],
                &[0, 2],
            ),
        ];
        for (args, codes) in commands {
            let result = quiet(&args);
            let code = result.status.code();
            let err = String::from_utf8_lossy(&result.stderr);
            assert!(code.is_some_and(|c| codes.contains(&c)), "{what}: {args:?} gave {code:?}: {err}");
            // `inspect --check` lists its problems on stdout; a refusal is one line on stderr.
            if code == Some(2) && args[1] != "--check" {
                refused.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                assert_eq!(err.trim_end().lines().count(), 1, "{what}: {args:?}: {err}");
            }
        }
    };
    std::thread::scope(|s| {
        for half in mutants.chunks(mutants.len().div_ceil(2)) {
            s.spawn(|| half.iter().for_each(|(original, p, what)| run(original, p, what)));
        }
    });
    // The mutants reach both answers: a corpus that every command refused, or that none did,
    // would test nothing.
    let (refused, runs) = (refused.into_inner(), mutants.len() * 7);
    assert!(refused > runs / 10 && refused < runs * 9 / 10, "{refused} refusals in {runs} runs");
}

#[test]
fn inspect_check_reads_every_value_key_time_and_triangle() {
    // What a command checks only when it reads that part, `inspect --check` finds for the whole
    // file: a NaN in an accessor, key times that go back, a triangle past its vertices.
    let dir = tempfile::tempdir().unwrap();
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let mut bin = f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    bin.extend([0u16, 1, 5, 0].iter().flat_map(|x| x.to_le_bytes()));
    bin.extend(f32s(&[0.0, 1.0, 0.5]));
    bin.extend(f32s(&[0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, 1.0, 0.0, 0.0]));
    std::fs::write(dir.path().join("a.bin"), &bin).unwrap();
    let view =
        |offset: usize, length: usize| serde_json::json!({ "buffer": 0, "byteOffset": offset, "byteLength": length });
    let doc = serde_json::json!({
        "asset": { "version": "2.0" },
        "scene": 0, "scenes": [{ "nodes": [0] }],
        "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "indices": 1 }] }],
        "animations": [{ "channels": [{ "sampler": 0, "target": { "node": 0, "path": "translation" } }],
                         "samplers": [{ "input": 2, "output": 3 }] }],
        "buffers": [{ "uri": "a.bin", "byteLength": bin.len() }],
        "bufferViews": [view(0, 36), view(36, 8), view(44, 12), view(56, 36)],
        "accessors": [
            { "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0] },
            { "bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR" },
            { "bufferView": 2, "componentType": 5126, "count": 3, "type": "SCALAR", "min": [0], "max": [1] },
            { "bufferView": 3, "componentType": 5126, "count": 3, "type": "VEC3" },
        ],
    });
    let path = dir.path().join("a.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let report = orthoblend::gltf::check(&path);
    let lines: Vec<String> = report.problems.iter().map(|p| p.to_string()).collect();
    assert_eq!(lines.len(), 3, "{lines:?}");
    assert!(
        lines[0].starts_with("meshes[0].primitives[0].indices: vertex 5, expected below the primitive's 3"),
        "{lines:?}"
    );
    assert!(lines[1].starts_with("animations[0].samplers[0].input: key 2 at 0.5 s after 1 s"), "{lines:?}");
    assert!(lines[2].starts_with("accessors[3]") && lines[2].contains("NaN"), "{lines:?}");
}
