//! `orthoblend studio` over real HTTP: the server listens on loopback only, refuses requests
//! without its token or from another host or origin, answers bad requests with a 4xx and keeps
//! serving, writes only where it is told, and saves exactly what `orthoblend edit` writes.

use crate::common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;

/// The sample asset, built once for every test here.
fn sample() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        common::build_sample(&dir.join("face.glb"), &[]);
        dir.join("face.glb")
    })
}

/// A running studio on a copy of the sample in its own folder; what it says on stderr goes to
/// a file outside it.
pub(crate) struct Studio {
    child: Child,
    port: u16,
    token: String,
    pub(crate) dir: tempfile::TempDir,
    said: tempfile::NamedTempFile,
}

impl Studio {
    /// A studio on a copy of the sample, as `face.glb` in a folder of its own.
    pub(crate) fn start(extra: &[&str]) -> Studio {
        let dir = tempfile::tempdir().unwrap();
        std::fs::copy(sample(), dir.path().join("face.glb")).unwrap();
        Studio::spawn(dir, Path::new("face.glb"), extra)
    }

    /// A studio on `asset`, in a fresh folder.
    fn start_on(asset: &Path, extra: &[&str]) -> Studio {
        Studio::spawn(tempfile::tempdir().unwrap(), asset, extra)
    }

    /// A studio on `asset` in `dir`, started with `extra` arguments.
    pub(crate) fn spawn(dir: tempfile::TempDir, asset: &Path, extra: &[&str]) -> Studio {
        let said = tempfile::NamedTempFile::new().unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_orthoblend"))
            .args(["-q", "studio"])
            .arg(asset)
            .args(["--port", "0"])
            .args(extra)
            .current_dir(dir.path())
            .stdout(Stdio::piped())
            .stderr(said.reopen().unwrap())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        assert!(!line.is_empty(), "the studio did not start: {}", std::fs::read_to_string(said.path()).unwrap());
        let url = line.trim().to_string();
        let rest = url.strip_prefix("http://127.0.0.1:").unwrap_or_else(|| panic!("not a loopback address: {url}"));
        let (port, token) = rest.split_once("/?token=").unwrap();
        Studio { child, port: port.parse().unwrap(), token: token.to_string(), dir, said }
    }

    pub(crate) fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Sends raw request bytes and returns (status, body).
    fn raw(&self, request: &[u8]) -> (u16, Vec<u8>) {
        let mut s = TcpStream::connect(("127.0.0.1", self.port)).unwrap();
        s.write_all(request).unwrap();
        let mut reply = Vec::new();
        s.read_to_end(&mut reply).unwrap();
        let head_end = reply.windows(4).position(|w| w == b"\r\n\r\n").unwrap_or(reply.len());
        let head = String::from_utf8_lossy(&reply[..head_end]).to_string();
        let status = head.split_whitespace().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
        (status, reply[(head_end + 4).min(reply.len())..].to_vec())
    }

    /// A request with the given target and extra headers; Host is the server's unless given.
    fn request(&self, method: &str, target: &str, headers: &[(&str, &str)], body: &[u8]) -> (u16, Vec<u8>) {
        let mut r = format!("{method} {target} HTTP/1.1\r\nConnection: close\r\nContent-Length: {}\r\n", body.len());
        if !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("host")) {
            r.push_str(&format!("Host: 127.0.0.1:{}\r\n", self.port));
        }
        for (k, v) in headers {
            r.push_str(&format!("{k}: {v}\r\n"));
        }
        r.push_str("\r\n");
        let mut bytes = r.into_bytes();
        bytes.extend_from_slice(body);
        self.raw(&bytes)
    }

    pub(crate) fn get(&self, path: &str) -> (u16, Vec<u8>) {
        self.request("GET", &format!("{path}?token={}", self.token), &[], b"")
    }

    pub(crate) fn post(&self, path: &str, json: &serde_json::Value) -> (u16, serde_json::Value) {
        let (status, body) = self.request(
            "POST",
            &format!("{path}?token={}", self.token),
            &[("Content-Type", "application/json")],
            json.to_string().as_bytes(),
        );
        (status, serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null))
    }

    fn alive(&self) -> bool {
        self.get("/api/state").0 == 200
    }

    /// The session's state.
    pub(crate) fn state(&self) -> serde_json::Value {
        let (status, body) = self.get("/api/state");
        assert_eq!(status, 200);
        serde_json::from_slice(&body).unwrap()
    }

    /// Sends `signal` (`INT`, `TERM`) and waits for the exit: its code and what it said on
    /// stderr. The folder is kept.
    pub(crate) fn stop(mut self, signal: &str) -> (Option<i32>, String, tempfile::TempDir) {
        let pid = self.child.id().to_string();
        assert!(Command::new("kill").args([&format!("-{signal}"), &pid]).status().unwrap().success());
        let code = self.child.wait().unwrap().code();
        let said = std::fs::read_to_string(self.said.path()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        (code, said, std::mem::replace(&mut self.dir, dir))
    }
}

impl Drop for Studio {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

#[test]
fn the_server_listens_on_loopback_only() {
    let s = Studio::start(&[]);
    assert!(s.alive());
    // Bound to 127.0.0.1 itself, not to every address: another loopback address is refused.
    #[cfg(target_os = "linux")]
    {
        assert!(TcpStream::connect(("127.0.0.2", s.port)).is_err(), "the server answers on 127.0.0.2");
        let tcp = std::fs::read_to_string("/proc/net/tcp").unwrap();
        let local = format!("0100007F:{:04X}", s.port);
        assert!(tcp.lines().any(|l| l.split_whitespace().nth(1) == Some(local.as_str())), "no socket on {local}");
    }
    assert_eq!(s.token.len(), 32, "a 128-bit token");
    assert_ne!(Studio::start(&[]).token, s.token, "every server has its own token");
}

#[test]
fn every_request_needs_the_token() {
    let s = Studio::start(&[]);
    for target in ["/", "/studio.js", "/api/state", "/api/mesh", "/api/weights"] {
        assert_eq!(s.request("GET", target, &[], b"").0, 403, "{target} without a token");
        let wrong = format!("{target}?token={}", "0".repeat(32));
        assert_eq!(s.request("GET", &wrong, &[], b"").0, 403, "{target} with a wrong token");
        assert_eq!(s.get(target).0, 200, "{target} with the token");
    }
    let (status, _) =
        s.request("POST", "/api/op", &[("Content-Type", "application/json")], br#"{"kind":"set","spec":"jaw_1=2"}"#);
    assert_eq!(status, 403);
    assert_eq!(s.post("/api/undo", &serde_json::json!({})).1["can_undo"], false, "the refused edit did nothing");
    let (_, page) = s.get("/");
    assert!(String::from_utf8_lossy(&page).contains(&s.token), "the page carries the token for its requests");
    // A browser following a stale link gets a page saying what to do, the API still JSON.
    let html = [("Accept", "text/html,application/xhtml+xml")];
    let (status, body) = s.request("GET", &format!("/?token={}", "0".repeat(32)), &html, b"");
    let body = String::from_utf8_lossy(&body).into_owned();
    assert!(status == 403 && body.starts_with("<!doctype html>") && body.contains("wrong token"), "{body}");
    assert!(body.contains("orthoblend studio</code> printed") && !body.contains(&s.token), "{body}");
    let (status, body) = s.request("GET", "/api/state", &html, b"");
    let error: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert!(status == 403 && error["error"].as_str().unwrap().starts_with("no token"), "{error}");
}

#[test]
fn idle_connections_do_not_hold_up_the_page() {
    // A browser opens several connections at once and keeps some idle (preconnects, keep-alive):
    // a request on a new connection is still answered while they stay open.
    let s = Studio::start(&[]);
    let idle: Vec<TcpStream> = (0..12).map(|_| TcpStream::connect(("127.0.0.1", s.port)).unwrap()).collect();
    let mut half = TcpStream::connect(("127.0.0.1", s.port)).unwrap();
    half.write_all(b"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\n").unwrap();
    for path in ["/", "/studio.js", "/api/state", "/api/info"] {
        assert_eq!(s.get(path).0, 200, "{path} with {} idle connections open", idle.len());
    }
    drop((idle, half));
    assert!(s.alive());
}

#[test]
fn other_hosts_and_origins_are_refused() {
    let s = Studio::start(&[]);
    let t = format!("/api/state?token={}", s.token);
    let port = s.port;
    // DNS rebinding: a page of another name resolving to 127.0.0.1 sends its own Host.
    let evil = format!("attacker.example:{port}");
    assert_eq!(s.request("GET", &t, &[("Host", &evil)], b"").0, 403);
    assert_eq!(s.request("GET", &t, &[("Host", "127.0.0.1:1")], b"").0, 403);
    assert_eq!(s.request("GET", &t, &[("Host", &format!("localhost:{port}"))], b"").0, 200);
    assert_eq!(s.request("GET", &t, &[("Origin", "http://attacker.example")], b"").0, 403);
    assert_eq!(s.request("GET", &t, &[("Origin", "null")], b"").0, 403);
    assert_eq!(s.request("GET", &t, &[("Origin", &format!("http://127.0.0.1:{port}"))], b"").0, 200);
    assert_eq!(s.request("GET", &t, &[("Sec-Fetch-Site", "cross-site")], b"").0, 403);
    // A request with no Host at all (HTTP/1.0).
    let (status, _) = s.raw(format!("GET {t} HTTP/1.0\r\n\r\n").as_bytes());
    assert!((400..500).contains(&status), "{status}");
    assert!(s.alive());
}

#[test]
fn bad_requests_get_a_4xx_with_a_message_and_the_server_goes_on() {
    let s = Studio::start(&[]);
    let t = |p: &str| format!("{p}?token={}", s.token);
    let json = [("Content-Type", "application/json")];
    // (method, target, headers, body, expected status)
    type Case<'a> = (&'a str, String, Vec<(&'a str, &'a str)>, Vec<u8>, u16);
    let cases: Vec<Case> = vec![
        ("POST", t("/api/op"), json.to_vec(), b"{not json".to_vec(), 400),
        ("POST", t("/api/op"), vec![("Content-Type", "text/plain")], br#"{"kind":"set","spec":"x=1"}"#.to_vec(), 415),
        ("POST", t("/api/op"), json.to_vec(), br#"{"kind":"rm -rf","spec":"x"}"#.to_vec(), 400),
        ("POST", t("/api/op"), json.to_vec(), br#"{"kind":"set","spec":"nobody_1=1"}"#.to_vec(), 400),
        ("POST", t("/api/op"), json.to_vec(), br#"{"kind":"set","spec":"jaw_1=NaN"}"#.to_vec(), 400),
        ("POST", t("/api/op"), json.to_vec(), br#"{"kind":"set","spec":"jaw_1=1@99..100"}"#.to_vec(), 400),
        ("POST", t("/api/op"), json.to_vec(), br#"{"kind":"delete","spec":"jaw_1@0.0001"}"#.to_vec(), 400),
        ("POST", t("/api/op"), json.to_vec(), br#"{"kind":"set","spec":"jaw_1=1","extra":1}"#.to_vec(), 400),
        ("POST", t("/api/op"), json.to_vec(), br#"{"kind":"set","spec":"jaw_1=1","frame":1200}"#.to_vec(), 400),
        (
            "POST",
            t("/api/settings"),
            json.to_vec(),
            br#"{"propagate":true,"estimator":"guess","locked":[],"tolerance":0.001}"#.to_vec(),
            400,
        ),
        (
            "POST",
            t("/api/settings"),
            json.to_vec(),
            br#"{"propagate":true,"estimator":"projection","locked":["elbow"],"tolerance":0.001}"#.to_vec(),
            400,
        ),
        ("POST", t("/api/op"), json.to_vec(), vec![b' '; 2 << 20], 413),
        ("GET", t("/api/keys") + "&names=nobody_1", vec![], vec![], 400),
        ("GET", t("/../../etc/passwd"), vec![], vec![], 404),
        ("GET", t("/api/op"), vec![], vec![], 405),
        ("DELETE", t("/api/state"), vec![], vec![], 405),
        ("POST", t("/api/save"), json.to_vec(), br#"{"path":""}"#.to_vec(), 400),
        ("POST", t("/api/export"), json.to_vec(), br#"{"path":"take.xyz"}"#.to_vec(), 400),
    ];
    for (method, target, headers, body, want) in cases {
        let (status, reply) = s.request(method, &target, &headers, &body);
        assert_eq!(status, want, "{method} {target}: {}", String::from_utf8_lossy(&reply));
        let v: serde_json::Value = serde_json::from_slice(&reply).unwrap();
        assert!(v["error"].as_str().is_some_and(|m| !m.is_empty() && !m.contains('\n')), "{v}");
    }
    // Not HTTP at all, then a connection closed half way.
    s.raw(b"\x00\xff garbage\r\n\r\n");
    let mut half = TcpStream::connect(("127.0.0.1", s.port)).unwrap();
    half.write_all(b"POST /api/op HTTP/1.1\r\nContent-Length: 100\r\n").unwrap();
    drop(half);
    assert!(s.alive(), "the server survived");
    assert_eq!(
        s.post("/api/undo", &serde_json::json!({})).1["can_undo"],
        false,
        "no refused request changed the session"
    );
}

#[test]
fn the_server_writes_only_where_it_is_told() {
    let s = Studio::start(&[]);
    let input = std::fs::read(s.path("face.glb")).unwrap();
    let (status, _) = s.post("/api/op", &serde_json::json!({"kind": "offset", "spec": "jaw_1=1@1..2"}));
    assert_eq!(status, 200);
    // Over the input: refused, even when confirmed, unless in place is asked for.
    let (status, v) = s.post("/api/save", &serde_json::json!({"path": "face.glb", "overwrite": true}));
    assert_eq!(status, 400, "{v}");
    assert!(v["error"].as_str().unwrap().contains("input"), "{v}");
    assert_eq!(std::fs::read(s.path("face.glb")).unwrap(), input);
    // Over another file: confirm first.
    std::fs::write(s.path("other.glb"), b"mine").unwrap();
    let (status, _) = s.post("/api/save", &serde_json::json!({"path": "other.glb"}));
    assert_eq!(status, 409);
    assert_eq!(std::fs::read(s.path("other.glb")).unwrap(), b"mine");
    // The unsaved edit is kept beside the asset; nothing else is written.
    assert_eq!(files(s.dir.path()), ["face.glb", "face.glb.recovery.json", "other.glb"], "no temporaries left");
    let (status, v) = s.post("/api/save", &serde_json::json!({"path": "edited.glb"}));
    assert_eq!(status, 200, "{v}");
    let (status, v) = s.post("/api/export", &serde_json::json!({"path": "edited.trc"}));
    assert_eq!(status, 200, "{v}");
    assert_eq!(files(s.dir.path()), ["edited.glb", "edited.trc", "face.glb", "other.glb"]);
    // In place, when asked: the input is replaced atomically.
    let (status, v) = s.post("/api/save", &serde_json::json!({"path": "face.glb", "in_place": true}));
    assert_eq!(status, 200, "{v}");
    assert_eq!(std::fs::read(s.path("face.glb")).unwrap(), std::fs::read(s.path("edited.glb")).unwrap());
    assert_eq!(files(s.dir.path()), ["edited.glb", "edited.trc", "face.glb", "other.glb"]);
}

#[test]
fn an_undo_back_to_what_was_saved_is_saved() {
    // Undone to the asset as opened, or to the edit last saved, the session has nothing unsaved:
    // no recovery file is kept, and the page may close.
    let s = Studio::start(&[]);
    let unsaved = || {
        let (status, body) = s.get("/api/state");
        assert_eq!(status, 200);
        serde_json::from_slice::<serde_json::Value>(&body).unwrap()["unsaved"].as_bool().unwrap()
    };
    let recovery = || s.path("face.glb.recovery.json").exists();
    let post = |path: &str, body: serde_json::Value| {
        let (status, v) = s.post(path, &body);
        assert_eq!(status, 200, "{path}: {v}");
    };
    post("/api/op", serde_json::json!({"kind": "offset", "spec": "jaw_1=1@1..2"}));
    assert!(unsaved() && recovery());
    post("/api/undo", serde_json::json!({}));
    assert!(!unsaved() && !recovery(), "undone to the asset as opened");
    post("/api/redo", serde_json::json!({}));
    post("/api/save", serde_json::json!({"path": "edited.glb"}));
    assert!(!unsaved() && !recovery());
    post("/api/op", serde_json::json!({"kind": "scale", "spec": "jaw_2=2@0..1"}));
    assert!(unsaved() && recovery());
    post("/api/undo", serde_json::json!({}));
    assert!(!unsaved() && !recovery(), "undone to the edit saved");
    post("/api/undo", serde_json::json!({}));
    assert!(unsaved() && recovery(), "undone past the save: the saved file has an edit this has not");
}

pub(crate) fn cli(dir: &Path, args: &[String]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_orthoblend")).arg("-q").args(args).current_dir(dir).output().unwrap()
}

#[test]
fn a_studio_session_saves_what_orthoblend_edit_writes() {
    let s = Studio::start(&[]);
    let op = |kind: &str, spec: &str, gesture: Option<u64>| {
        let (status, v) = s.post("/api/op", &serde_json::json!({"kind": kind, "spec": spec, "gesture": gesture}));
        assert_eq!(status, 200, "{kind} {spec}: {v}");
        v
    };
    // A slider drag is one gesture: its steps replace each other.
    for v in [0.5, 1.0, 1.75] {
        op("set", &format!("jaw_1={v}@2..2.5"), Some(7));
    }
    op("key", "upper_lip_2@3.5=1.25", Some(8));
    op("scale", "left_cheek_*=1.5@4..", None);
    let (_, v) = s.post(
        "/api/settings",
        &serde_json::json!({"propagate": true, "estimator": "projection", "locked": ["upper_lip"], "tolerance": 0.001}),
    );
    assert_eq!(v["ops"].as_array().unwrap().len(), 3, "{v}");
    // Undo the settings and the scale, redo the settings' step only after the scale: a redo
    // goes back to the same states.
    let (_, v) = s.post("/api/undo", &serde_json::json!({}));
    assert_eq!(v["settings"]["propagate"], false);
    let (_, v) = s.post("/api/undo", &serde_json::json!({}));
    assert_eq!(v["ops"].as_array().unwrap().len(), 2);
    s.post("/api/redo", &serde_json::json!({}));
    let (_, v) = s.post("/api/redo", &serde_json::json!({}));
    assert_eq!(v["can_redo"], false);
    op("delete", "jaw_1@2.5", None);
    let (_, v) = s.post(
        "/api/settings",
        &serde_json::json!({"propagate": true, "estimator": "conditional", "shrinkage": 0.3, "locked": ["upper_lip", "jaw"], "tolerance": 0.001}),
    );
    let command: Vec<String> =
        v["command"].as_array().unwrap().iter().map(|x| x.as_str().unwrap().to_string()).collect();
    assert_eq!(
        command,
        [
            "--set",
            "jaw_1=1.75@2..2.5",
            "--key",
            "upper_lip_2@3.5=1.25",
            "--scale",
            "left_cheek_*=1.5@4..",
            "--delete",
            "jaw_1@2.5",
            "--propagate",
            "--constrain",
            "upper_lip,jaw",
            "--estimator",
            "conditional",
            "--shrinkage",
            "0.3"
        ]
    );
    let (status, v) = s.post("/api/save", &serde_json::json!({"path": "studio.glb"}));
    assert_eq!(status, 200, "{v}");
    let (status, v) = s.post("/api/export", &serde_json::json!({"path": "studio.c3d"}));
    assert_eq!(status, 200, "{v}");
    let mut args: Vec<String> = ["edit", "face.glb", "-o", "cli.glb"].map(String::from).to_vec();
    args.extend(command);
    let run = cli(s.dir.path(), &args);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert_eq!(
        std::fs::read(s.path("studio.glb")).unwrap(),
        std::fs::read(s.path("cli.glb")).unwrap(),
        "the studio's save and orthoblend edit differ"
    );
    let diff = cli(s.dir.path(), &["diff".into(), "studio.glb".into(), "cli.glb".into()]);
    assert!(diff.status.success(), "{}", String::from_utf8_lossy(&diff.stdout));
    // The edit changed the asset, and the export is reconstruct's take of it.
    assert!(!cli(s.dir.path(), &["diff".into(), "face.glb".into(), "cli.glb".into()]).status.success());
    let run = cli(s.dir.path(), &["reconstruct".into(), "cli.glb".into(), "-o".into(), "cli.c3d".into()]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    // One computation: the export is the weights as the saved file keeps them, so the two files
    // are the same to the byte (they once differed in 336 values, by up to 0.0002 mm).
    let same = std::fs::read(s.path("studio.c3d")).unwrap() == std::fs::read(s.path("cli.c3d")).unwrap();
    assert!(same, "the studio's export and reconstruct of the saved asset differ");
}

#[test]
fn the_page_and_its_data_are_served_whole() {
    let s = Studio::start(&[]);
    let (status, body) = s.get("/api/info");
    assert_eq!(status, 200);
    let info: serde_json::Value = serde_json::from_slice(&body).unwrap();
    let words: u64 = info["mesh_layout"].as_array().unwrap().iter().map(|p| p[1].as_u64().unwrap()).sum();
    let (_, mesh) = s.get("/api/mesh");
    assert_eq!(mesh.len() as u64, words * 4, "the mesh arrays match their layout");
    let frames = info["frames"].as_u64().unwrap();
    let width = info["names"].as_array().unwrap().len() as u64;
    assert_eq!(frames, 1200);
    assert_eq!(s.get("/api/weights").1.len() as u64, frames * width * 4);
    assert_eq!(s.get("/api/original").1, s.get("/api/weights").1, "no edit yet");
    let regions = info["regions"].as_array().unwrap();
    assert_eq!(regions.len(), 10);
    assert!(regions.iter().all(|r| !r["markers"].as_array().unwrap().is_empty()));
    // Every region can be picked on the face: some vertex belongs to each.
    let v = info["vertices"].as_u64().unwrap() as usize;
    let layout = info["mesh_layout"].as_array().unwrap();
    let mut at = 0usize;
    for p in layout {
        let n = p[1].as_u64().unwrap() as usize;
        if p[0] == "vertex_regions" {
            let regs: Vec<i32> =
                mesh[at * 4..(at + n) * 4].chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap())).collect();
            assert_eq!(regs.len(), v);
            for r in 0..regions.len() as i32 {
                assert!(regs.contains(&r), "no vertex picks region {}", regions[r as usize]["name"]);
            }
        }
        at += n;
    }
    let (_, page) = s.get("/");
    let page = String::from_utf8(page).unwrap();
    assert!(page.contains("/studio.js?token=") && page.contains("<canvas id=\"viewport\""));
    // The page's script modules, followed from the entry through every import as a browser
    // would: each is served, and each import carries the session's token.
    let mut seen = vec!["studio.js".to_string()];
    let mut at = 0;
    while at < seen.len() {
        let (status, text) = s.get(&format!("/{}", seen[at]));
        assert_eq!(status, 200, "{} is not served", seen[at]);
        let text = String::from_utf8(text).unwrap();
        assert!(!text.contains("{{TOKEN}}"), "{} keeps its token placeholder", seen[at]);
        for line in text.lines().filter(|l| l.starts_with("import ")) {
            let spec = line.split('\'').nth(1).unwrap_or("");
            let (file, query) = spec.trim_start_matches("./").split_once('?').unwrap_or((spec, ""));
            assert_eq!(query, format!("token={}", s.token), "{}: {line}", seen[at]);
            if !seen.iter().any(|f| f == file) {
                seen.push(file.to_string());
            }
        }
        at += 1;
    }
    assert!(seen.len() >= 8, "the page's modules: {seen:?}");
}

#[test]
fn the_reference_gives_the_captured_values() {
    let s = Studio::start(&[]);
    // An edited asset, opened with the original as its reference.
    let run = cli(s.dir.path(), &["edit", "face.glb", "-o", "edited.glb", "--offset", "jaw_1=2"].map(String::from));
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let edited = Studio::start_on(&s.path("edited.glb"), &["--reference", s.path("face.glb").to_str().unwrap()]);
    let (a, b) = (edited.get("/api/original").1, s.get("/api/weights").1);
    assert_eq!(a, b, "the captured values are the reference's");
    assert_ne!(edited.get("/api/weights").1, b, "the weights are the edited asset's");
    let (_, info) = edited.get("/api/info");
    let info: serde_json::Value = serde_json::from_slice(&info).unwrap();
    assert!(info["reference"].as_str().unwrap().ends_with("face.glb"));
    // The reference is an input too: never written over.
    let (status, v) = edited.post("/api/save", &serde_json::json!({"path": s.path("face.glb"), "overwrite": true}));
    assert_eq!(status, 400, "{v}");
}

#[test]
fn catmull_rom_keys_are_inserted_moved_and_deleted_as_orthoblend_edit_does() {
    let dir = tempfile::tempdir().unwrap();
    let face = dir.path().join("keys.glb");
    common::build_sample(&face, &["--interpolation", "catmull-rom", "--tolerance", "1"]);
    let s = Studio::start_on(&face, &[]);
    let keys = |s: &Studio| -> serde_json::Value {
        let (status, body) = s.request("GET", &format!("/api/keys?token={}&names=jaw_1,jaw_2", s.token), &[], b"");
        assert_eq!(status, 200);
        serde_json::from_slice(&body).unwrap()
    };
    let before = keys(&s);
    assert_eq!(before["interpolation"], "CUBICSPLINE");
    let times: Vec<f64> = before["times"].as_array().unwrap().iter().map(|t| t.as_f64().unwrap()).collect();
    assert!(times.len() < 1200, "a key-reduced track: {} keys", times.len());
    // A time between two keys: inserting there adds a key; moving and deleting act on it.
    let mid = (times[3] + times[4]) / 2.0;
    let ops = [
        ("key", format!("jaw_1@{mid}=1.5")),
        ("key", format!("jaw_2@{}=-1", times[5])),
        ("delete", format!("jaw_2@{}", times[6])),
    ];
    for (kind, spec) in &ops {
        let (status, v) = s.post("/api/op", &serde_json::json!({"kind": kind, "spec": spec}));
        assert_eq!(status, 200, "{kind} {spec}: {v}");
    }
    let after = keys(&s);
    assert_eq!(after["times"].as_array().unwrap().len(), times.len() + 1, "one key inserted");
    let (status, _) = s.post("/api/save", &serde_json::json!({"path": dir.path().join("studio.glb")}));
    assert_eq!(status, 200);
    let mut args: Vec<String> = vec!["edit".into(), "keys.glb".into(), "-o".into(), "cli.glb".into()];
    for (kind, spec) in &ops {
        args.push(format!("--{kind}"));
        args.push(spec.clone());
    }
    let run = cli(dir.path(), &args);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert_eq!(
        std::fs::read(dir.path().join("studio.glb")).unwrap(),
        std::fs::read(dir.path().join("cli.glb")).unwrap()
    );
}

#[test]
fn an_asset_a_tool_stripped_of_its_model_opens_with_the_original_as_model() {
    let dir = tempfile::tempdir().unwrap();
    let (mut json, bin) = common::glb_parts(&std::fs::read(sample()).unwrap());
    json.as_object_mut().unwrap().remove("extras");
    std::fs::write(dir.path().join("stripped.glb"), common::glb(&json, &bin)).unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_orthoblend"))
        .args(["studio", "stripped.glb", "--port", "0"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("stripped.glb") && stderr.contains("--model"), "{stderr}");
    let s = Studio::start_on(&dir.path().join("stripped.glb"), &["--model", sample().to_str().unwrap()]);
    assert_eq!(s.get("/api/weights").1, Studio::start(&[]).get("/api/weights").1);
    let (status, v) = s.post("/api/save", &serde_json::json!({"path": sample(), "overwrite": true}));
    assert_eq!(status, 400, "the model's file is an input too: {v}");
}

#[test]
fn each_clip_of_a_session_is_edited_in_turn_and_the_saves_keep_every_edit() {
    let dir = tempfile::tempdir().unwrap();
    let lib = common::two_clip_sample(dir.path());
    let s = Studio::start_on(&lib, &[]);
    let info = |s: &Studio| -> serde_json::Value { serde_json::from_slice(&s.get("/api/info").1).unwrap() };
    let i = info(&s);
    assert_eq!(
        (i["animation"].as_str(), i["animations"].clone()),
        (Some("smile"), serde_json::json!(["smile", "talk"]))
    );
    let op = |spec: &str| assert_eq!(s.post("/api/op", &serde_json::json!({"kind": "offset", "spec": spec})).0, 200);
    op("jaw_1=1@0.5..1");
    // A session edits one clip: another is refused until the edits are saved.
    let (status, v) = s.post("/api/clip", &serde_json::json!({"name": "talk"}));
    assert!(status == 409 && v["error"].as_str().unwrap().contains("not saved"), "{status} {v}");
    let first = dir.path().join("first.glb");
    assert_eq!(s.post("/api/save", &serde_json::json!({"path": first})).0, 200);
    let (status, v) = s.post("/api/clip", &serde_json::json!({"name": "talk"}));
    assert_eq!(status, 200, "{v}");
    // The next clip comes from the file saved, its captured values from the original.
    let i = info(&s);
    assert_eq!(i["animation"], "talk");
    assert_eq!((i["input"].as_str(), i["reference"].as_str()), (first.to_str(), lib.to_str()));
    assert_eq!(i["frames"], 600);
    op("jaw_1=-1@0.5..1");
    let both = dir.path().join("both.glb");
    assert_eq!(s.post("/api/save", &serde_json::json!({"path": both})).0, 200);
    assert_eq!(s.post("/api/clip", &serde_json::json!({"name": "nothing"})).0, 400);

    // What orthoblend edit writes, one clip after the other.
    let edit = |input: &str, clip: &str, spec: &str, out: &str| {
        let args = ["edit", input, "--animation", clip, "--offset", spec, "-o", out].map(String::from);
        let run = cli(dir.path(), &args);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    };
    edit("lib.glb", "smile", "jaw_1=1@0.5..1", "cli_first.glb");
    edit("cli_first.glb", "talk", "jaw_1=-1@0.5..1", "cli_both.glb");
    assert_eq!(std::fs::read(&both).unwrap(), std::fs::read(dir.path().join("cli_both.glb")).unwrap());
}
