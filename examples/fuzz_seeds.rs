//! Writes the seeds of the fuzz targets that start from our own small inputs (`fuzz/run` calls
//! it): a small mesh for `build_mesh`, under each of its flag bytes, and a small asset built on it
//! for `edit`. Usage: `fuzz_seeds CORPUS_DIR` (one folder per target is made in it).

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
    let edit = corpus.join("edit");
    std::fs::create_dir_all(&edit)?;
    std::fs::write(edit.join("seed-tiny.glb"), targets::tiny_asset())?;
    Ok(())
}
