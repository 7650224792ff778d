//! The studio's HTTP side: a loopback-only server whose every request must carry the
//! session's random token and come from the server's own origin, routing a small JSON API onto
//! one [`Session`]. Requests are handled one at a time, in order, so the session needs no lock.

use std::collections::HashMap;
use std::net::{Ipv4Addr, SocketAddr, TcpListener};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};

use serde::Deserialize;
use serde_json::json;

use super::http::{self, Event};
use super::session::{OpSpec, Session, Settings};
use crate::error::{Error, Result};
use crate::mocap::Format;

const HTML: &str = "text/html; charset=utf-8";
const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";

/// Largest request body accepted (bytes).
pub const MAX_BODY: usize = 1 << 20;

/// A request as [`handle`] sees it.
#[derive(Debug, Clone, Default)]
pub struct Request {
    /// `GET`, `POST`, ...
    pub method: String,
    /// The path, without the query.
    pub path: String,
    /// Query parameters (percent-decoded).
    pub query: HashMap<String, String>,
    /// Headers, names lowercased.
    pub headers: HashMap<String, String>,
    /// The body.
    pub body: Vec<u8>,
}

impl Request {
    /// Parses a request target (`/api/state?token=...`) into path and query.
    pub fn target(method: &str, url: &str) -> Request {
        let (path, query) = url.split_once('?').unwrap_or((url, ""));
        let query = query
            .split('&')
            .filter(|p| !p.is_empty())
            .map(|p| {
                let (k, v) = p.split_once('=').unwrap_or((p, ""));
                // Form encoding: `+` is a space, `%2B` a plus.
                let decode = |s: &str| crate::gltf::percent_decode(&s.replace('+', " "));
                (decode(k), decode(v))
            })
            .collect();
        Request { method: method.to_string(), path: path.to_string(), query, ..Default::default() }
    }
}

/// A reply.
#[derive(Debug, Clone)]
pub struct Reply {
    /// HTTP status.
    pub status: u16,
    /// Content type.
    pub content_type: &'static str,
    /// The body.
    pub body: Vec<u8>,
}

impl Reply {
    pub(super) fn json(status: u16, value: &serde_json::Value) -> Reply {
        Reply { status, content_type: "application/json", body: value.to_string().into_bytes() }
    }

    pub(super) fn error(status: u16, message: impl std::fmt::Display) -> Reply {
        Reply::json(status, &json!({ "error": message.to_string() }))
    }

    /// A refusal as a small page of its own, for a browser that opened a link: `message` (our
    /// own text, never the request's) and what to do.
    fn page(status: u16, message: &str) -> Reply {
        let body = format!(
            "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>orthoblend studio: {message}</title></head>\n\
             <body style=\"font:15px/1.5 system-ui,sans-serif;margin:3em;background:#1e2126;color:#d8dce2\">\n\
             <h1 style=\"font-size:20px\">This link does not open this studio: {message}</h1>\n\
             <p>Open the address <code>orthoblend studio</code> printed when it started; it ends in \
             <code>/?token=</code> and a number. A studio started again has a new one.</p>\n</body></html>\n"
        );
        Reply { status, content_type: HTML, body: body.into_bytes() }
    }

    fn bytes(body: Vec<u8>) -> Reply {
        Reply { status: 200, content_type: "application/octet-stream", body }
    }
}

/// A fresh random token (128 bits from the operating system, hex).
pub fn token() -> Result<String> {
    let mut b = [0u8; 16];
    getrandom::fill(&mut b).map_err(|e| Error::Invalid(format!("no random numbers from the system: {e}")))?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// Whether two strings are equal, in time that does not depend on where they differ.
fn same(a: &str, b: &str) -> bool {
    a.len() == b.len() && a.bytes().zip(b.bytes()).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

/// Who may talk to the server: its port and token.
#[derive(Debug, Clone)]
pub struct Guard {
    /// The port the server listens on (127.0.0.1).
    pub port: u16,
    /// The token every request carries as `?token=`.
    pub token: String,
}

impl Guard {
    /// Why `req` is refused, if it is: a Host or Origin other than the server's own (DNS
    /// rebinding, other sites), a cross-site fetch, or a missing or wrong token.
    pub fn refuse(&self, req: &Request) -> Option<Reply> {
        let hosts = [format!("127.0.0.1:{}", self.port), format!("localhost:{}", self.port)];
        match req.headers.get("host") {
            Some(h) if hosts.iter().any(|x| x.eq_ignore_ascii_case(h)) => {}
            Some(h) => return Some(Reply::error(403, format!("host '{}' is not this server", crate::error::quote(h)))),
            None => return Some(Reply::error(400, "the request has no Host header")),
        }
        if let Some(o) = req.headers.get("origin") {
            if !hosts.iter().any(|h| o.eq_ignore_ascii_case(&format!("http://{h}"))) {
                return Some(Reply::error(403, format!("origin '{}' is not this server", crate::error::quote(o))));
            }
        }
        if req.headers.get("sec-fetch-site").is_some_and(|s| s == "cross-site") {
            return Some(Reply::error(403, "cross-site requests are refused"));
        }
        let problem = match req.query.get("token") {
            Some(t) if same(t, &self.token) => return None,
            Some(_) => "wrong token",
            None => "no token",
        };
        // A browser opening the page gets a page that says what to do; the API gets JSON.
        let page = req.method == "GET" && !req.path.starts_with("/api/");
        let html = req.headers.get("accept").is_some_and(|a| a.contains("text/html"));
        Some(if page && html {
            Reply::page(403, problem)
        } else {
            Reply::error(403, format!("{problem}: open the address orthoblend studio printed"))
        })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OpRequest {
    kind: String,
    spec: String,
    #[serde(default)]
    gesture: Option<u64>,
    /// The frame the page shows: its edited weights come back with the answer.
    #[serde(default)]
    frame: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SaveRequest {
    path: PathBuf,
    #[serde(default)]
    overwrite: bool,
    #[serde(default)]
    in_place: bool,
    #[serde(default)]
    format: Option<String>,
}

fn body<T: serde::de::DeserializeOwned>(req: &Request) -> std::result::Result<T, Reply> {
    let ct = req.headers.get("content-type").map(String::as_str).unwrap_or("");
    if !ct.split(';').next().is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json")) {
        return Err(Reply::error(415, "the body must be application/json"));
    }
    serde_json::from_slice(&req.body).map_err(|e| Reply::error(400, format!("bad request body: {e}")))
}

fn state(session: &Session) -> Reply {
    match serde_json::to_value(session.view()) {
        Ok(v) => Reply::json(200, &v),
        Err(e) => Reply::error(500, e),
    }
}

/// What a route answers with.
enum Answer {
    /// A file of the page (content type, text), `{{TOKEN}}` replaced by the session's token so
    /// that its links and module imports carry it.
    File(&'static str, &'static str),
    /// A call on the session.
    Api(fn(&mut Session, &Request) -> Reply),
    /// A call that changes the session: refused (409) while a recovery found at the start waits
    /// for an answer, since the change would overwrite its file.
    Change(fn(&mut Session, &Request) -> Reply),
}

/// One path the server answers, with its method.
struct Route {
    path: &'static str,
    method: &'static str,
    answer: Answer,
}

/// A file of the page, served at `/NAME`.
macro_rules! page_file {
    ($name:literal, $type:expr) => {
        Route {
            path: concat!("/", $name),
            method: "GET",
            answer: Answer::File($type, include_str!(concat!("web/", $name))),
        }
    };
}

/// Every path the server answers: the page, its style and script modules, and the API.
const ROUTES: &[Route] = &[
    Route { path: "/", method: "GET", answer: Answer::File(HTML, include_str!("web/index.html")) },
    page_file!("studio.css", CSS),
    page_file!("studio.js", JS),
    page_file!("api.js", JS),
    page_file!("state.js", JS),
    page_file!("edits.js", JS),
    page_file!("panels.js", JS),
    page_file!("matrix.js", JS),
    page_file!("view.js", JS),
    page_file!("picking.js", JS),
    page_file!("curves.js", JS),
    page_file!("transport.js", JS),
    page_file!("connection.js", JS),
    Route { path: "/api/info", method: "GET", answer: Answer::Api(info) },
    Route { path: "/api/mesh", method: "GET", answer: Answer::Api(|s, _| Reply::bytes(s.mesh())) },
    Route { path: "/api/weights", method: "GET", answer: Answer::Api(|s, _| Reply::bytes(words(&s.weights()))) },
    Route { path: "/api/original", method: "GET", answer: Answer::Api(|s, _| Reply::bytes(words(s.original()))) },
    Route { path: "/api/keys", method: "GET", answer: Answer::Api(keys) },
    Route { path: "/api/state", method: "GET", answer: Answer::Api(|s, _| state(s)) },
    Route { path: "/api/op", method: "POST", answer: Answer::Change(op) },
    Route { path: "/api/settings", method: "POST", answer: Answer::Change(settings) },
    Route { path: "/api/undo", method: "POST", answer: Answer::Change(|s, _| step(s, Session::undo)) },
    Route { path: "/api/redo", method: "POST", answer: Answer::Change(|s, _| step(s, Session::redo)) },
    Route { path: "/api/save", method: "POST", answer: Answer::Api(save) },
    Route { path: "/api/export", method: "POST", answer: Answer::Api(export) },
    Route { path: "/api/clip", method: "POST", answer: Answer::Change(clip) },
    Route { path: "/api/ping", method: "GET", answer: Answer::Api(ping) },
    Route { path: "/api/recovery", method: "POST", answer: Answer::Api(recovery) },
];

/// Answers one request that passed the [`Guard`].
pub fn handle(session: &mut Session, guard: &Guard, req: &Request) -> Reply {
    let Some(route) = ROUTES.iter().find(|r| r.path == req.path) else {
        return Reply::error(404, format!("no such page: {}", crate::error::quote(&req.path)));
    };
    if route.method != req.method {
        return Reply::error(405, format!("{} is not allowed on {}", crate::error::quote(&req.method), req.path));
    }
    match route.answer {
        Answer::File(content_type, text) => {
            Reply { status: 200, content_type, body: text.replace("{{TOKEN}}", &guard.token).into_bytes() }
        }
        Answer::Api(call) => call(session, req),
        Answer::Change(call) => match session.no_pending() {
            Ok(()) => call(session, req),
            Err(e) => Reply::error(409, e),
        },
    }
}

/// Little-endian f32 words.
fn words(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// `GET /api/info`: the session's description and the layout of `/api/mesh`.
fn info(session: &mut Session, _: &Request) -> Reply {
    let mut v = match serde_json::to_value(session.info()) {
        Ok(v) => v,
        Err(e) => return Reply::error(500, e),
    };
    v["mesh_layout"] = json!(session.mesh_layout());
    Reply::json(200, &v)
}

/// `GET /api/keys?names=a,b`: the keys of the named curves.
fn keys(session: &mut Session, req: &Request) -> Reply {
    let names: Vec<String> = req
        .query
        .get("names")
        .map(|n| n.split(',').filter(|s| !s.is_empty()).map(String::from).collect())
        .unwrap_or_default();
    match session.keys(&names) {
        Ok(k) => Reply::json(200, &json!(k)),
        Err(e) => Reply::error(400, e),
    }
}

/// `POST /api/op`: adds an operation; with `frame`, that frame's weights come back too.
fn op(session: &mut Session, req: &Request) -> Reply {
    let r: OpRequest = match body(req) {
        Ok(r) => r,
        Err(e) => return e,
    };
    if let Some(f) = r.frame.filter(|&f| f >= session.frames()) {
        return Reply::error(400, format!("frame {f} is past the take's {} frames", session.frames()));
    }
    if let Err(e) = session.apply(&OpSpec { kind: r.kind, spec: r.spec }, r.gesture) {
        return Reply::error(400, e);
    }
    match (serde_json::to_value(session.view()), r.frame) {
        (Ok(mut v), Some(f)) => {
            v["frame_weights"] = json!(session.weights_at(f));
            Reply::json(200, &v)
        }
        (Ok(v), None) => Reply::json(200, &v),
        (Err(e), _) => Reply::error(500, e),
    }
}

/// `POST /api/settings`: the propagation settings.
fn settings(session: &mut Session, req: &Request) -> Reply {
    let s: Settings = match body(req) {
        Ok(s) => s,
        Err(e) => return e,
    };
    match session.set(s) {
        Ok(()) => state(session),
        Err(e) => Reply::error(400, e),
    }
}

/// `POST /api/undo` and `/api/redo`: one step.
fn step<T>(session: &mut Session, step: fn(&mut Session) -> Result<T>) -> Reply {
    match step(session) {
        Ok(_) => state(session),
        Err(e) => Reply::error(400, e),
    }
}

/// The body of a save or export, refused when it names no file or one that exists unconfirmed.
fn destination(req: &Request) -> std::result::Result<SaveRequest, Reply> {
    let r: SaveRequest = body(req)?;
    if r.path.as_os_str().is_empty() {
        return Err(Reply::error(400, "give a file name to write"));
    }
    if r.path.exists() && !r.overwrite && !r.in_place {
        return Err(Reply::error(409, format!("{} exists: confirm to replace it", r.path.display())));
    }
    Ok(r)
}

/// `POST /api/save`: writes the edited asset.
fn save(session: &mut Session, req: &Request) -> Reply {
    let r = match destination(req) {
        Ok(r) => r,
        Err(e) => return e,
    };
    match session.save(&r.path, r.in_place) {
        Ok(()) => Reply::json(200, &json!({ "path": r.path, "command": session.command() })),
        Err(e) => Reply::error(400, e),
    }
}

/// `POST /api/clip`: opens another clip of the asset (409 while the edits are unsaved).
fn clip(session: &mut Session, req: &Request) -> Reply {
    #[derive(serde::Deserialize)]
    struct Clip {
        name: String,
    }
    let c: Clip = match body(req) {
        Ok(c) => c,
        Err(e) => return e,
    };
    let status = if session.unsaved() { 409 } else { 400 };
    match session.switch(&c.name) {
        Ok(()) => Reply::json(200, &json!({ "animation": c.name, "input": session.input() })),
        Err(e) => Reply::error(status, e),
    }
}

/// `GET /api/ping`: the session's version, for a page that checks the server is there.
fn ping(session: &mut Session, _: &Request) -> Reply {
    Reply::json(200, &json!({ "version": session.view().version, "unsaved": session.unsaved() }))
}

/// `POST /api/recovery`: `{"action": "recover"}` takes back the unsaved edit found at the start,
/// `"discard"` deletes it.
fn recovery(session: &mut Session, req: &Request) -> Reply {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Action {
        action: String,
    }
    let a: Action = match body(req) {
        Ok(a) => a,
        Err(e) => return e,
    };
    let done = match a.action.as_str() {
        "recover" => session.recover(),
        "discard" => session.discard(),
        other => {
            return Reply::error(400, format!("unknown action '{}' (recover or discard)", crate::error::quote(other)))
        }
    };
    match done {
        Ok(()) => state(session),
        Err(e) => Reply::error(400, e),
    }
}

/// `POST /api/export`: writes the edited take as mocap.
fn export(session: &mut Session, req: &Request) -> Reply {
    let r = match destination(req) {
        Ok(r) => r,
        Err(e) => return e,
    };
    let format = match r.format.as_deref().map(str::parse::<Format>).transpose() {
        Ok(f) => f,
        Err(e) => return Reply::error(400, e),
    };
    match session.export(&r.path, format) {
        Ok((frames, markers)) => Reply::json(200, &json!({ "path": r.path, "frames": frames, "markers": markers })),
        Err(e) => Reply::error(400, e),
    }
}

/// Headers on every answer: nothing is cached, sniffed, framed, or sent on as a referrer.
const HEADERS: [(&str, &str); 5] = [
    ("Cache-Control", "no-store"),
    ("X-Content-Type-Options", "nosniff"),
    ("Referrer-Policy", "no-referrer"),
    ("X-Frame-Options", "DENY"),
    ("Cross-Origin-Resource-Policy", "same-origin"),
];

/// The studio's server, bound to 127.0.0.1.
pub struct Server {
    listener: TcpListener,
    guard: Guard,
    events: mpsc::Sender<Event>,
    incoming: mpsc::Receiver<Event>,
}

/// Ends [`Server::run`] from another thread (a signal's handler), after the requests that came
/// before.
#[derive(Clone)]
pub struct Stopper(mpsc::Sender<Event>);

impl Stopper {
    /// Asks the server to stop.
    pub fn stop(&self) {
        // A server already gone has nothing to stop.
        let _ = self.0.send(Event::Stop);
    }
}

impl Server {
    /// Binds 127.0.0.1:`port` (0: any free port) with a fresh token.
    pub fn bind(port: u16) -> Result<Server> {
        let listener = TcpListener::bind(SocketAddr::from((Ipv4Addr::LOCALHOST, port)))
            .map_err(|e| Error::Invalid(format!("cannot listen on 127.0.0.1:{port}: {e}")))?;
        let port = listener.local_addr().map(|a| a.port()).unwrap_or(port);
        let (events, incoming) = mpsc::channel();
        Ok(Server { listener, guard: Guard { port, token: token()? }, events, incoming })
    }

    /// What stops [`Server::run`].
    pub fn stopper(&self) -> Stopper {
        Stopper(self.events.clone())
    }

    /// The address to open, with the token.
    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/?token={}", self.guard.port, self.guard.token)
    }

    /// Serves `session` until its [`Stopper`] stops it; `log` hears of each refused or failed
    /// request. Connections are read on threads of their own; their requests are answered here,
    /// one at a time, in the order they arrive, so the session needs no lock.
    pub fn run(&self, session: &mut Session, log: &mut dyn FnMut(&str)) -> Result<()> {
        let listener = self.listener.try_clone().map_err(|e| Error::Invalid(format!("cannot serve: {e}")))?;
        let events = self.events.clone();
        std::thread::spawn(move || accept(listener, events));
        for event in self.incoming.iter() {
            let (req, reply, to) = match event {
                Event::Stop => return Ok(()),
                Event::Refused(reply) => (Request::default(), reply, None),
                Event::Request(req, to) => {
                    let reply = self.guard.refuse(&req).unwrap_or_else(|| handle(session, &self.guard, &req));
                    (req, reply, Some(to))
                }
            };
            if reply.status >= 400 {
                log(&format!(
                    "{} {}: {}",
                    reply.status,
                    crate::error::quote(&req.path),
                    String::from_utf8_lossy(&reply.body)
                ));
            }
            // A client that went away is no reason to stop serving.
            if let Some(to) = to {
                let _ = to.send(reply);
            }
        }
        Ok(())
    }
}

/// Accepts connections and reads each on a thread of its own, at most
/// [`http::MAX_CONNECTIONS`] at once.
fn accept(listener: TcpListener, events: mpsc::Sender<Event>) {
    let open = Arc::new(AtomicUsize::new(0));
    for stream in listener.incoming().flatten() {
        if open.fetch_add(1, Ordering::AcqRel) >= http::MAX_CONNECTIONS {
            open.fetch_sub(1, Ordering::AcqRel);
            continue;
        }
        let (events, open) = (events.clone(), open.clone());
        let spawned = std::thread::Builder::new()
            .name("studio connection".into())
            .spawn(move || http::serve(stream, events, open, &HEADERS));
        if spawned.is_err() {
            // The thread's closure, counter included, is gone with the error.
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_strings_decode_as_forms_do() {
        let r = Request::target("GET", "/api/keys?token=ab12&names=jaw_1%2Cjaw_2&x=a+b%2Bc&empty");
        assert_eq!(r.path, "/api/keys");
        assert_eq!(r.query["token"], "ab12");
        assert_eq!(r.query["names"], "jaw_1,jaw_2");
        assert_eq!(r.query["x"], "a b+c");
        assert_eq!(r.query["empty"], "");
    }
}
