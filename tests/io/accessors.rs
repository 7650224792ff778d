//! Our accessor reader on every encoding the round trip meets: normalized and plain integers
//! (`KHR_mesh_quantization`, quantized animation), sparse accessors with and without a base
//! bufferView, strided views.

use crate::common;

use orthoblend::gltf::Source;

struct Builder {
    bin: Vec<u8>,
    views: Vec<serde_json::Value>,
    accessors: Vec<serde_json::Value>,
}

impl Builder {
    fn view(&mut self, bytes: &[u8], stride: Option<usize>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = serde_json::json!({ "buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len() });
        if let Some(s) = stride {
            v["byteStride"] = s.into();
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    fn accessor(&mut self, a: serde_json::Value) -> usize {
        self.accessors.push(a);
        self.accessors.len() - 1
    }
}

#[test]
fn every_encoding_decodes_as_the_specification_says() {
    let mut b = Builder { bin: Vec::new(), views: Vec::new(), accessors: Vec::new() };
    let i8s = b.view(&[(-127i8) as u8, 0, 64, 127, (-128i8) as u8], None);
    let u8s = b.view(&[0, 51, 255], None);
    let i16s: Vec<u8> = [-32767i16, 16384, 32767].iter().flat_map(|x| x.to_le_bytes()).collect();
    let i16s = b.view(&i16s, None);
    let u16s: Vec<u8> = [0u16, 65535, 300].iter().flat_map(|x| x.to_le_bytes()).collect();
    let u16s = b.view(&u16s, None);
    let idx = b.view(&[1u8, 3], None);
    let vals: Vec<u8> = [2.5f32, -1.0].iter().flat_map(|x| x.to_le_bytes()).collect();
    let vals = b.view(&vals, None);
    let base: Vec<u8> = [1f32, 2.0, 3.0, 4.0].iter().flat_map(|x| x.to_le_bytes()).collect();
    let base = b.view(&base, None);
    let idx16 = b.view(&0u16.to_le_bytes(), None);
    let nine = b.view(&9f32.to_le_bytes(), None);
    // Two VEC3 elements in a 16-byte stride (4 bytes of padding each).
    let strided: Vec<u8> = [1f32, 2.0, 3.0, -7.0, 4.0, 5.0, 6.0, -7.0].iter().flat_map(|x| x.to_le_bytes()).collect();
    let strided = b.view(&strided, Some(16));
    let a = [
        b.accessor(serde_json::json!({ "bufferView": i8s, "componentType": 5120, "normalized": true, "count": 5, "type": "SCALAR" })),
        b.accessor(serde_json::json!({ "bufferView": u8s, "componentType": 5121, "normalized": true, "count": 3, "type": "SCALAR" })),
        b.accessor(serde_json::json!({ "bufferView": i16s, "componentType": 5122, "normalized": true, "count": 3, "type": "SCALAR" })),
        b.accessor(serde_json::json!({ "bufferView": u16s, "componentType": 5123, "normalized": true, "count": 3, "type": "SCALAR" })),
        b.accessor(serde_json::json!({ "bufferView": u16s, "componentType": 5123, "count": 3, "type": "SCALAR" })),
        b.accessor(serde_json::json!({ "componentType": 5126, "count": 4, "type": "SCALAR",
            "sparse": { "count": 2, "indices": { "bufferView": idx, "componentType": 5121 }, "values": { "bufferView": vals } } })),
        b.accessor(serde_json::json!({ "bufferView": base, "componentType": 5126, "count": 4, "type": "SCALAR",
            "sparse": { "count": 1, "indices": { "bufferView": idx16, "componentType": 5123 }, "values": { "bufferView": nine } } })),
        b.accessor(serde_json::json!({ "bufferView": strided, "componentType": 5126, "count": 2, "type": "VEC3" })),
    ];
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.bin"), &b.bin).unwrap();
    let doc = serde_json::json!({
        "asset": { "version": "2.0" },
        "extensionsUsed": ["KHR_mesh_quantization"],
        "extensionsRequired": ["KHR_mesh_quantization"],
        "bufferViews": b.views,
        "accessors": b.accessors,
        "buffers": [{ "uri": "a.bin", "byteLength": b.bin.len() }],
    });
    let path = dir.path().join("a.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let src = Source::open(&path).unwrap();
    let read = |i: usize| src.read(&src.doc.accessors().nth(i).unwrap()).unwrap();
    assert_eq!(read(a[0]), vec![-1.0, 0.0, 64.0 / 127.0, 1.0, -1.0]);
    assert_eq!(read(a[1]), vec![0.0, 0.2, 1.0]);
    assert_eq!(read(a[2]), vec![-1.0, 16384.0 / 32767.0, 1.0]);
    assert_eq!(read(a[3]), vec![0.0, 1.0, 300.0 / 65535.0]);
    assert_eq!(read(a[4]), vec![0.0, 65535.0, 300.0]);
    assert_eq!(read(a[5]), vec![0.0, 2.5, 0.0, -1.0]);
    assert_eq!(read(a[6]), vec![9.0, 2.0, 3.0, 4.0]);
    assert_eq!(read(a[7]), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
}

#[test]
fn an_accessor_past_its_view_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.bin"), [0u8; 8]).unwrap();
    let doc = serde_json::json!({
        "asset": { "version": "2.0" },
        "bufferViews": [{ "buffer": 0, "byteLength": 8 }],
        "accessors": [{ "bufferView": 0, "componentType": 5126, "count": 3, "type": "SCALAR" }],
        "buffers": [{ "uri": "a.bin", "byteLength": 8 }],
    });
    let path = dir.path().join("a.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    // Refused when the file is opened, before any command reads (or writes back) the accessor.
    let err = Source::open(&path).err().unwrap();
    assert!(err.to_string().contains("accessors[0]: 3 elements that need 12 bytes of buffer view 0"), "{err}");
    assert_eq!(err.kind(), orthoblend::ErrorKind::Inconsistent);
}

#[test]
fn indices_out_of_range_are_refused_before_anything_walks_them() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.bin"), [0u8; 8]).unwrap();
    let doc = serde_json::json!({
        "asset": { "version": "2.0" },
        "nodes": [{ "mesh": 0 }],
        "meshes": [{ "primitives": [{ "attributes": { "POSITION": 7 } }] }],
        "animations": [{ "channels": [{ "sampler": 0, "target": { "node": 0, "path": "weights" } }],
                         "samplers": [{ "input": 0, "output": 9 }] }],
        "bufferViews": [{ "buffer": 0, "byteLength": 8 }],
        "accessors": [{ "bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR" }],
        "buffers": [{ "uri": "a.bin", "byteLength": 8 }],
    });
    let path = dir.path().join("a.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let err = Source::open(&path).err().expect("refused");
    // Both indices are named, at their JSON paths, with the size of the array they point into.
    let places: Vec<String> = err.problems().iter().map(|p| p.at.place()).collect();
    assert_eq!(places, ["meshes[0].primitives[0].attributes.POSITION", "animations[0].samplers[0].output"], "{err}");
    assert!(err.to_string().contains("7, expected an index below 1"), "{err}");
    for cmd in ["reconstruct", "vat"] {
        assert_cmd::Command::cargo_bin("orthoblend")
            .unwrap()
            .arg(cmd)
            .arg(&path)
            .arg("-o")
            .arg(dir.path().join("out.trc"))
            .assert()
            .code(2);
    }
    assert_cmd::Command::cargo_bin("orthoblend").unwrap().arg("diff").arg(&path).arg(&path).assert().code(2);
}

#[test]
fn channels_of_properties_an_extension_animates_are_ignored_with_a_note() {
    // KHR_animation_pointer animates `"path": "pointer"`; any other name is legal under some
    // extension too. Every command reads such an asset, ignoring the channel; inspect says so.
    let dir = tempfile::tempdir().unwrap();
    let gltf = dir.path().join("face.gltf");
    let bin = || assert_cmd::Command::cargo_bin("orthoblend").unwrap();
    common::build_sample_command(&gltf).assert().success();
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&gltf).unwrap()).unwrap();
    let pointer = serde_json::json!({ "sampler": 0, "target": { "node": 0, "path": "pointer",
        "extensions": { "KHR_animation_pointer": { "pointer": "/nodes/0/translation" } } } });
    for (name, path) in [("pointer", "pointer"), ("empty", ""), ("long", &"x".repeat(10_000)[..])] {
        let mut channel = pointer.clone();
        channel["target"]["path"] = path.into();
        let mut d = doc.clone();
        d["animations"][0]["channels"].as_array_mut().unwrap().push(channel);
        let file = dir.path().join(format!("{name}.gltf"));
        std::fs::write(&file, serde_json::to_vec(&d).unwrap()).unwrap();
        let out = bin().arg("inspect").arg(&file).assert().success();
        let text = String::from_utf8_lossy(&out.get_output().stdout).to_string();
        assert!(text.contains("1 channel(s) animate a property other than"), "{name}: {text}");
        let o = |ext: &str| dir.path().join(format!("{name}_out.{ext}"));
        let rec = bin().arg("reconstruct").arg(&file).arg("-o").arg(o("c3d")).assert().success();
        let said = String::from_utf8_lossy(&rec.get_output().stderr).to_string();
        assert!(said.contains("1 channel(s) animate a property other than"), "{name}: {said}");
        let pre = bin().arg("preview").arg(&file).arg("-o").arg(o("png")).assert().success();
        let said = String::from_utf8_lossy(&pre.get_output().stderr).to_string();
        assert!(said.contains("1 channel(s) animate a property other than"), "{name}: preview says {said}");
        bin()
            .args(["-q", "edit"])
            .arg(&file)
            .arg("-o")
            .arg(o("gltf"))
            .args(["--offset", "jaw_1=0.5@0..1"])
            .assert()
            .success();
        bin().args(["-q", "vat"]).arg(&file).arg("-o").arg(o("exr")).assert().success();
        bin().args(["-q", "diff"]).arg(&file).arg(&file).assert().code(0);
        // diff compares the channel itself: present on one side only is a difference.
        let d = bin().args(["diff"]).arg(&file).arg(&gltf).assert().code(1);
        let said = String::from_utf8_lossy(&d.get_output().stdout).to_string();
        assert!(said.contains("other channel") && said.contains("only in A"), "{name}: {said}");
        // The edit keeps the channel it could not read: only the weights it changed differ.
        let edited: serde_json::Value = serde_json::from_slice(&std::fs::read(o("gltf")).unwrap()).unwrap();
        let channels = edited["animations"][0]["channels"].as_array().unwrap();
        assert_eq!(channels.last().unwrap()["target"]["path"], path, "{name}");
    }
}

#[test]
fn non_finite_floats_are_refused_by_every_command() {
    // A buffer overwritten with 0xff keeps its structure but holds NaN: once, `diff` searched
    // for nearest vertices among NaN positions without end.
    let dir = tempfile::tempdir().unwrap();
    let gltf = dir.path().join("face.gltf");
    common::build_sample_command(&gltf).assert().success();
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&gltf).unwrap()).unwrap();
    let bin_path = dir.path().join("face.bin");
    let clean = std::fs::read(&bin_path).unwrap();
    let float_ranges: Vec<(usize, usize)> = doc["accessors"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|a| a["componentType"] == 5126 && a["bufferView"].is_u64())
        .map(|a| {
            let v = &doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
            let start = (v["byteOffset"].as_u64().unwrap_or(0) + a["byteOffset"].as_u64().unwrap_or(0)) as usize;
            let width = match a["type"].as_str().unwrap() {
                "SCALAR" => 1,
                "VEC2" => 2,
                "VEC3" => 3,
                _ => 4,
            };
            (start, start + 4 * width * a["count"].as_u64().unwrap() as usize)
        })
        .collect();
    for (name, fill) in [("nan", [0xffu8; 4]), ("infinity", f32::INFINITY.to_le_bytes())] {
        let mut bytes = clean.clone();
        for &(a, b) in &float_ranges {
            bytes[a..b].chunks_exact_mut(4).for_each(|c| c.copy_from_slice(&fill));
        }
        std::fs::write(&bin_path, &bytes).unwrap();
        let run = |args: &[&str]| {
            let out = assert_cmd::Command::cargo_bin("orthoblend").unwrap().current_dir(dir.path()).args(args).output();
            let out = out.unwrap();
            let err = String::from_utf8_lossy(&out.stderr).into_owned();
            assert_eq!(out.status.code(), Some(2), "{name} {args:?}: {err}");
            assert!(err.contains("face.gltf") && err.contains("must be finite"), "{name} {args:?}: {err}");
        };
        run(&["diff", "face.gltf", "face.gltf"]);
        run(&["reconstruct", "face.gltf", "-o", "out.c3d"]);
        run(&["vat", "face.gltf", "-o", "out.exr"]);
        run(&["preview", "face.gltf", "-o", "out.png"]);
        run(&["plot", "face.gltf", "-o", "out.png"]);
        run(&["edit", "face.gltf", "-o", "out.glb", "--set", "jaw_1=1"]);
    }
}
