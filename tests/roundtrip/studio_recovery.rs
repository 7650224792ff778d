//! Nothing lost when the studio stops: its recovery file follows every change while edits are
//! unsaved, a stop by signal says where they are, and a studio started again on the asset
//! offers them or (`--recover`) takes them back, saving what `orthoblend edit` writes.

use crate::studio::{cli, Studio};

use serde_json::{json, Value};
use std::path::Path;

const KEPT: &str = "face.glb.recovery.json";

fn op(s: &Studio, kind: &str, spec: &str) -> Value {
    let (status, v) = s.post("/api/op", &json!({"kind": kind, "spec": spec}));
    assert_eq!(status, 200, "{kind} {spec}: {v}");
    v
}

fn kept_ops(dir: &Path) -> Option<Vec<Value>> {
    let text = std::fs::read(dir.join(KEPT)).ok()?;
    let v: Value = serde_json::from_slice(&text).unwrap();
    Some(v["ops"].as_array().unwrap().clone())
}

/// A studio on the sample stopped by SIGINT after two edits, its folder kept.
fn stopped_with_two_edits() -> (tempfile::TempDir, Vec<String>) {
    let s = Studio::start(&[]);
    op(&s, "offset", "jaw_1=1.5@1..2~0.2");
    let v = op(&s, "key", "upper_lip_2@3.5=1.25");
    let command = v["command"].as_array().unwrap().iter().map(|x| x.as_str().unwrap().to_string()).collect();
    let (code, said, dir) = s.stop("INT");
    assert_eq!(code, Some(1), "{said}");
    (dir, command)
}

#[test]
fn the_recovery_file_follows_every_change_and_goes_once_all_is_saved() {
    let s = Studio::start(&[]);
    assert_eq!(kept_ops(s.dir.path()), None, "nothing to keep before an edit");
    let v = op(&s, "offset", "jaw_1=1@1..2");
    assert_eq!(v["recovery"]["path"], json!(std::path::absolute(s.path(KEPT)).unwrap()));
    assert_eq!(kept_ops(s.dir.path()).map(|o| o.len()), Some(1));
    s.post(
        "/api/settings",
        &json!({"propagate": true, "estimator": "projection", "locked": ["upper_lip"], "tolerance": 0.001}),
    );
    let kept: Value = serde_json::from_slice(&std::fs::read(s.path(KEPT)).unwrap()).unwrap();
    assert_eq!(kept["settings"]["locked"], json!(["upper_lip"]));
    // Undone to nothing, there is nothing to keep; redone, it is kept again.
    s.post("/api/undo", &json!({}));
    s.post("/api/undo", &json!({}));
    assert_eq!(kept_ops(s.dir.path()), None);
    s.post("/api/redo", &json!({}));
    assert_eq!(kept_ops(s.dir.path()).map(|o| o.len()), Some(1));
    let (status, v) = s.post("/api/save", &json!({"path": "saved.glb"}));
    assert_eq!(status, 200, "{v}");
    assert_eq!(kept_ops(s.dir.path()), None, "saved, nothing is unsaved");
    op(&s, "scale", "jaw_*=1.5@2..3");
    assert_eq!(kept_ops(s.dir.path()).map(|o| o.len()), Some(2), "the edits since the start apply to face.glb");
    let (code, said, dir) = s.stop("TERM");
    assert_eq!(code, Some(1), "{said}");
    assert!(dir.path().join(KEPT).is_file());
}

#[test]
fn the_recovery_file_goes_where_it_is_told() {
    let elsewhere = tempfile::tempdir().unwrap();
    let kept = elsewhere.path().join("mine.json");
    let s = Studio::start(&["--recovery-file", kept.to_str().unwrap()]);
    op(&s, "offset", "jaw_1=1@1..2");
    assert!(kept.is_file() && !s.path(KEPT).exists());
    let (code, said, _dir) = s.stop("INT");
    assert_eq!(code, Some(1));
    assert!(said.contains(&kept.display().to_string()), "{said}");
}

#[test]
fn a_recovery_file_that_cannot_be_written_is_said_to_the_page_and_at_the_stop() {
    let elsewhere = tempfile::tempdir().unwrap();
    let folder = elsewhere.path().join("folder");
    std::fs::create_dir(&folder).unwrap();
    let kept = folder.join("mine.json");
    let s = Studio::start(&["--recovery-file", kept.to_str().unwrap()]);
    // The folder becomes a file while the studio runs: no write there can succeed, root or not.
    std::fs::remove_dir(&folder).unwrap();
    std::fs::write(&folder, b"").unwrap();
    let v = op(&s, "offset", "jaw_1=1@1..2");
    let problem = v["recovery"]["problem"].as_str().unwrap_or_else(|| panic!("no problem said: {v}"));
    assert!(problem.contains("mine.json") && v["unsaved"] == true, "{problem}");
    let (code, said, _dir) = s.stop("INT");
    assert_eq!(code, Some(1));
    assert!(said.contains("could not be written") && said.contains("lost"), "{said}");
}

#[test]
fn a_stop_with_unsaved_edits_says_so_and_where_they_are() {
    let s = Studio::start(&[]);
    op(&s, "offset", "jaw_1=1@1..2");
    let kept = std::path::absolute(s.path(KEPT)).unwrap();
    let (code, said, _dir) = s.stop("INT");
    assert_eq!(code, Some(1), "a stop that leaves unsaved edits is not a success");
    assert!(said.contains("unsaved") && said.contains(&kept.display().to_string()), "{said}");
    assert!(said.contains("--recover"), "{said}");
    // With nothing unsaved, a stop is the normal end: quiet, exit 0, no file.
    let s = Studio::start(&[]);
    op(&s, "offset", "jaw_1=1@1..2");
    s.post("/api/undo", &json!({}));
    let (code, said, dir) = s.stop("TERM");
    assert_eq!((code, said.as_str()), (Some(0), ""));
    assert!(!dir.path().join(KEPT).exists());
}

#[test]
fn recover_takes_the_edits_back_and_saves_what_orthoblend_edit_writes() {
    let (dir, command) = stopped_with_two_edits();
    let s = Studio::spawn(dir, Path::new("face.glb"), &["--recover"]);
    let v = s.state();
    assert_eq!(v["command"], json!(command));
    // The page names the asset as the command line did, not by the recovery file's absolute path.
    let (_, info) = s.get("/api/info");
    let info: Value = serde_json::from_slice(&info).unwrap();
    assert_eq!(info["input"], "face.glb", "{}", info["input"]);
    assert_eq!(v["can_undo"], true, "the recovered edit is one step of undo");
    let (status, v) = s.post("/api/save", &json!({"path": "studio.glb"}));
    assert_eq!(status, 200, "{v}");
    assert!(!s.path(KEPT).exists(), "saved, the recovery file is gone");
    let mut args: Vec<String> = ["edit", "face.glb", "-o", "cli.glb"].map(String::from).to_vec();
    args.extend(command);
    let run = cli(s.dir.path(), &args);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert_eq!(std::fs::read(s.path("studio.glb")).unwrap(), std::fs::read(s.path("cli.glb")).unwrap());
}

#[test]
fn a_recovery_found_waits_for_recover_or_discard() {
    let (dir, command) = stopped_with_two_edits();
    let s = Studio::spawn(dir, Path::new("face.glb"), &[]);
    let v = s.state();
    let pending = &v["recovery"]["pending"];
    assert_eq!((pending["ops"].as_u64(), &pending["command"]), (Some(2), &json!(command)), "{v}");
    assert_eq!(v["ops"], json!([]), "the session starts on the asset");
    // Every change waits for the answer: it would overwrite the file.
    let (status, refused) = s.post("/api/op", &json!({"kind": "offset", "spec": "jaw_1=1@1..2"}));
    assert_eq!(status, 409, "{refused}");
    assert!(refused["error"].as_str().unwrap().contains("recover or discard"), "{refused}");
    assert_eq!(kept_ops(s.dir.path()).map(|o| o.len()), Some(2));
    let (status, v) = s.post("/api/recovery", &json!({"action": "discard"}));
    assert_eq!((status, &v["recovery"]["pending"]), (200, &Value::Null), "{v}");
    assert_eq!(kept_ops(s.dir.path()), None, "discarded, the file is gone");
    op(&s, "offset", "jaw_1=1@1..2");
    // Recovered from the page instead, the session is the one that stopped.
    let (dir, command) = stopped_with_two_edits();
    let s = Studio::spawn(dir, Path::new("face.glb"), &[]);
    let (status, v) = s.post("/api/recovery", &json!({"action": "recover"}));
    assert_eq!((status, &v["command"]), (200, &json!(command)), "{v}");
    assert_eq!(kept_ops(s.dir.path()).map(|o| o.len()), Some(2));
}

#[test]
fn a_recovery_that_cannot_apply_is_refused_with_what_it_held() {
    let (dir, _) = stopped_with_two_edits();
    // The asset changed since (another build over it): the operations would apply to other
    // weights.
    let other = dir.path().join("other.glb");
    let built = cli(
        dir.path(),
        &["edit".into(), "face.glb".into(), "-o".into(), "other.glb".into(), "--scale".into(), "jaw_*=2".into()],
    );
    assert!(built.status.success(), "{}", String::from_utf8_lossy(&built.stderr));
    std::fs::rename(&other, dir.path().join("face.glb")).unwrap();
    let (code, said) = run(dir.path(), &[]);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains(KEPT) && said.contains("orthoblend edit --offset"), "{said}");
    // A file that is not one.
    std::fs::write(dir.path().join(KEPT), "{").unwrap();
    let (code, said) = run(dir.path(), &[]);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains(KEPT) && said.contains("not a studio recovery file"), "{said}");
    // Nothing to recover.
    std::fs::remove_file(dir.path().join(KEPT)).unwrap();
    let (code, said) = run(dir.path(), &["--recover"]);
    assert_eq!(code, Some(2), "{said}");
    assert!(said.contains("no unsaved edits to recover"), "{said}");
}

/// `orthoblend studio face.glb EXTRA` in `dir`, expected to refuse and exit: killed after a
/// minute if it serves instead.
fn run(dir: &Path, extra: &[&str]) -> (Option<i32>, String) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_orthoblend"))
        .args(["-q", "studio", "face.glb", "--port", "0"])
        .args(extra)
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed().as_secs() > 60 {
            let _ = child.kill();
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}
