//! Writes the seeds of the fuzz targets that start from our own small inputs (`fuzz/run` calls
//! it): a small mesh for `build_mesh`, under each of its flag bytes, a small asset built on it
//! for the glTF targets, and requests for `http`. Usage: `fuzz_seeds CORPUS_DIR` (one folder per target is made in it).

#[path = "../tests/fuzz_targets/mod.rs"]
mod targets;

use std::path::PathBuf;

fn main() -> std::io::Result<()> {
    let corpus = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "target/fuzz/corpus".into()));
    let mesh = corpus.join("build_mesh");
    std::fs::create_dir_all(&mesh)?;
    let obj = targets::tiny_mesh_obj();
    for flags in 0u8..16 {
        let mut bytes = vec![flags];
        bytes.extend_from_slice(obj.as_bytes());
        std::fs::write(mesh.join(format!("seed-tiny-{flags}")), bytes)?;
    }
    // The small asset whole (the golden asset is cut at -max_len, before its model): as a GLB
    // for the targets that read one, and as a .gltf with its buffer in a data URI.
    let asset = targets::tiny_asset();
    for t in ["edit", "glb", "asset"] {
        std::fs::create_dir_all(corpus.join(t))?;
        std::fs::write(corpus.join(t).join("seed-tiny.glb"), &asset)?;
    }
    std::fs::create_dir_all(corpus.join("gltf_json"))?;
    std::fs::write(corpus.join("gltf_json").join("seed-tiny.gltf"), embedded(&asset))?;
    let http = corpus.join("http");
    std::fs::create_dir_all(&http)?;
    let requests: [&[u8]; 4] = [
        b"\x03\x00\x05\x40GET /api/info?token=abc HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: */*\r\n\r\n",
        b"\x00POST /api/edit HTTP/1.1\r\nContent-Type: application/json\r\nContent-Length: 27\r\n\r\n{\"set\":\"jaw_1=1@0..0.1\"}",
        b"\x01\x00POST /api/save HTTP/1.1\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\n",
        b"\x02\x10\x02PUT /x HTTP/1.0\r\nContent-Length: 2000000\r\n\r\nab",
    ];
    for (i, r) in requests.iter().enumerate() {
        std::fs::write(http.join(format!("seed-{i}")), r)?;
    }
    Ok(())
}

/// A GLB as a .gltf whose buffer is a base64 data URI.
fn embedded(glb: &[u8]) -> Vec<u8> {
    let word = |o: usize| u32::from_le_bytes([glb[o], glb[o + 1], glb[o + 2], glb[o + 3]]) as usize;
    let json_len = word(12);
    let mut json: serde_json::Value = serde_json::from_slice(&glb[20..20 + json_len]).unwrap_or_default();
    let bin = glb.get(20 + json_len + 8..).unwrap_or_default();
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut text = String::from("data:application/octet-stream;base64,");
    for c in bin.chunks(3) {
        let n = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            let pad = k > c.len();
            text.push(if pad { '=' } else { ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char });
        }
    }
    json["buffers"][0]["uri"] = text.into();
    serde_json::to_vec(&json).unwrap_or_default()
}
