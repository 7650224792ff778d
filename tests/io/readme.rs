//! The README's command blocks run as written: its `orthoblend` lines in a temporary folder with
//! a copy of `samples/` (so an example can never rot, nor write into the repository), its `make`
//! lines as targets that exist (`make -n`).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common;

/// The bodies of the README's ```sh blocks.
fn shell_blocks(readme: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut lines = readme.lines();
    while let Some(line) = lines.next() {
        if line.trim_end() == "```sh" {
            let body: Vec<&str> = lines.by_ref().take_while(|l| l.trim_end() != "```").collect();
            blocks.push(body.join("\n"));
        }
    }
    blocks
}

/// The first word of each command line of a block (comments and continuations skipped).
fn programs(block: &str) -> Vec<&str> {
    block
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .filter_map(|l| l.split_whitespace().next())
        .collect()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    }
}

/// Every file under `dir`, relative to it.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

#[test]
fn every_command_block_of_the_readme_runs_as_written() {
    let root = common::root();
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let blocks = shell_blocks(&readme);
    assert!(blocks.len() >= 2, "the README's command blocks were not found");
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_orthoblend"));
    let path = std::env::join_paths(
        std::iter::once(bin.parent().unwrap().to_path_buf())
            .chain(std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default())),
    )
    .unwrap();
    let mut ran = 0;
    for block in &blocks {
        let words = programs(block);
        if words.iter().all(|w| *w == "make") {
            // `make test` cannot run inside itself: each target must exist and parse.
            for line in block.lines().filter(|l| l.trim_start().starts_with("make ")) {
                let target = line.split_whitespace().nth(1).unwrap();
                let out = Command::new("make").args(["-n", "-C"]).arg(&root).arg(target).output().unwrap();
                assert!(out.status.success(), "make -n {target}: {}", String::from_utf8_lossy(&out.stderr));
            }
            continue;
        }
        let dir = tempfile::tempdir().unwrap();
        copy_dir(&root.join("samples"), &dir.path().join("samples"));
        let before = files(dir.path());
        let out = Command::new("bash")
            .args(["-euo", "pipefail", "-c"])
            .arg(block)
            .current_dir(dir.path())
            .env("PATH", &path)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "this README block failed:\n{block}\n--- stderr:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        // What the examples write goes into out/, and nothing in samples/ changed.
        for f in files(dir.path()).iter().filter(|f| !before.contains(f)) {
            assert!(f.starts_with("out"), "a README example wrote {} outside out/", f.display());
        }
        for f in &before {
            let (a, b) = (std::fs::read(dir.path().join(f)).unwrap(), std::fs::read(root.join(f)).unwrap());
            assert!(a == b, "a README example changed {}", f.display());
        }
        ran += words.len();
    }
    assert!(ran >= 8, "only {ran} README commands ran");
}
