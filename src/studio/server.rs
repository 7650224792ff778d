//! The studio's HTTP side: a loopback-only server (tiny_http) whose every request must carry the
//! session's random token and come from the server's own origin, routing a small JSON API onto
//! one [`Session`]. Requests are handled one at a time, in order, so the session needs no lock.

use std::collections::HashMap;
use std::io::Read;
use std::net::{Ipv4Addr, SocketAddr};
use std::path::PathBuf;

use serde::Deserialize;
use serde_json::json;

use super::session::{OpSpec, Session, Settings};
use crate::error::{Error, Result};
use crate::mocap::Format;

const PAGE: &str = include_str!("web/index.html");
const SCRIPT: &str = include_str!("web/studio.js");
const STYLE: &str = include_str!("web/studio.css");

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
    fn json(status: u16, value: &serde_json::Value) -> Reply {
        Reply { status, content_type: "application/json", body: value.to_string().into_bytes() }
    }

    fn error(status: u16, message: impl std::fmt::Display) -> Reply {
        Reply::json(status, &json!({ "error": message.to_string() }))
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
        match req.query.get("token") {
            Some(t) if same(t, &self.token) => None,
            Some(_) => Some(Reply::error(403, "wrong token: open the address orthoblend studio printed")),
            None => Some(Reply::error(403, "no token: open the address orthoblend studio printed")),
        }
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

/// Every path the server answers, with its method.
const ROUTES: [(&str, &str); 15] = [
    ("/", "GET"),
    ("/studio.js", "GET"),
    ("/studio.css", "GET"),
    ("/api/info", "GET"),
    ("/api/mesh", "GET"),
    ("/api/weights", "GET"),
    ("/api/original", "GET"),
    ("/api/keys", "GET"),
    ("/api/state", "GET"),
    ("/api/op", "POST"),
    ("/api/settings", "POST"),
    ("/api/undo", "POST"),
    ("/api/redo", "POST"),
    ("/api/save", "POST"),
    ("/api/export", "POST"),
];

/// Answers one request that passed the [`Guard`].
pub fn handle(session: &mut Session, guard: &Guard, req: &Request) -> Reply {
    match ROUTES.iter().find(|r| r.0 == req.path) {
        None => return Reply::error(404, format!("no such page: {}", crate::error::quote(&req.path))),
        Some(r) if r.1 != req.method => {
            return Reply::error(405, format!("{} is not allowed on {}", crate::error::quote(&req.method), req.path))
        }
        Some(_) => {}
    }
    match req.path.as_str() {
        "/" => Reply {
            status: 200,
            content_type: "text/html; charset=utf-8",
            body: PAGE.replace("{{TOKEN}}", &guard.token).into_bytes(),
        },
        "/studio.js" => {
            Reply { status: 200, content_type: "text/javascript; charset=utf-8", body: SCRIPT.as_bytes().to_vec() }
        }
        "/studio.css" => {
            Reply { status: 200, content_type: "text/css; charset=utf-8", body: STYLE.as_bytes().to_vec() }
        }
        "/api/info" => {
            let mut v = match serde_json::to_value(session.info()) {
                Ok(v) => v,
                Err(e) => return Reply::error(500, e),
            };
            v["mesh_layout"] = json!(session.mesh_layout());
            Reply::json(200, &v)
        }
        "/api/mesh" => Reply::bytes(session.mesh()),
        "/api/weights" => Reply::bytes(session.weights().iter().flat_map(|x| x.to_le_bytes()).collect()),
        "/api/original" => Reply::bytes(session.original().iter().flat_map(|x| x.to_le_bytes()).collect()),
        "/api/keys" => {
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
        "/api/state" => state(session),
        "/api/op" => {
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
        "/api/settings" => {
            let s: Settings = match body(req) {
                Ok(s) => s,
                Err(e) => return e,
            };
            match session.set(s) {
                Ok(()) => state(session),
                Err(e) => Reply::error(400, e),
            }
        }
        "/api/undo" | "/api/redo" => {
            let r = if req.path == "/api/undo" { session.undo() } else { session.redo() };
            match r {
                Ok(_) => state(session),
                Err(e) => Reply::error(400, e),
            }
        }
        "/api/save" | "/api/export" => {
            let r: SaveRequest = match body(req) {
                Ok(r) => r,
                Err(e) => return e,
            };
            if r.path.as_os_str().is_empty() {
                return Reply::error(400, "give a file name to write");
            }
            if r.path.exists() && !r.overwrite && !r.in_place {
                return Reply::error(409, format!("{} exists: confirm to replace it", r.path.display()));
            }
            if req.path == "/api/save" {
                match session.save(&r.path, r.in_place) {
                    Ok(()) => Reply::json(200, &json!({ "path": r.path, "command": session.command() })),
                    Err(e) => Reply::error(400, e),
                }
            } else {
                let format = match r.format.as_deref().map(str::parse::<Format>).transpose() {
                    Ok(f) => f,
                    Err(e) => return Reply::error(400, e),
                };
                match session.export(&r.path, format) {
                    Ok((frames, markers)) => {
                        Reply::json(200, &json!({ "path": r.path, "frames": frames, "markers": markers }))
                    }
                    Err(e) => Reply::error(400, e),
                }
            }
        }
        _ => Reply::error(404, format!("no such page: {}", crate::error::quote(&req.path))),
    }
}

/// The studio's server, bound to 127.0.0.1.
pub struct Server {
    http: tiny_http::Server,
    guard: Guard,
}

impl Server {
    /// Binds 127.0.0.1:`port` (0: any free port) with a fresh token.
    pub fn bind(port: u16) -> Result<Server> {
        let http = tiny_http::Server::http(SocketAddr::from((Ipv4Addr::LOCALHOST, port)))
            .map_err(|e| Error::Invalid(format!("cannot listen on 127.0.0.1:{port}: {e}")))?;
        let port = http.server_addr().to_ip().map(|a| a.port()).unwrap_or(port);
        Ok(Server { http, guard: Guard { port, token: token()? } })
    }

    /// The address to open, with the token.
    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/?token={}", self.guard.port, self.guard.token)
    }

    /// Serves `session` until the process ends; `log` hears of each refused or failed request.
    pub fn run(&self, session: &mut Session, log: &mut dyn FnMut(&str)) {
        for mut raw in self.http.incoming_requests() {
            let mut req = Request::target(raw.method().as_str(), raw.url());
            for h in raw.headers() {
                req.headers.insert(h.field.as_str().as_str().to_ascii_lowercase(), h.value.as_str().to_string());
            }
            let reply = match self.guard.refuse(&req) {
                Some(r) => r,
                None => {
                    let mut body = Vec::new();
                    let read = raw.as_reader().take(MAX_BODY as u64 + 1).read_to_end(&mut body);
                    if read.is_err() {
                        Reply::error(400, "the request body could not be read")
                    } else if body.len() > MAX_BODY {
                        Reply::error(413, format!("the request body is over {MAX_BODY} bytes"))
                    } else {
                        req.body = body;
                        handle(session, &self.guard, &req)
                    }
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
            // Whole bodies with a Content-Length, never chunked: every reply is in memory anyway.
            let mut response = tiny_http::Response::from_data(reply.body)
                .with_status_code(reply.status)
                .with_chunked_threshold(usize::MAX);
            let mut headers = vec![
                ("Content-Type", reply.content_type),
                ("Cache-Control", "no-store"),
                ("X-Content-Type-Options", "nosniff"),
                ("Referrer-Policy", "no-referrer"),
                ("X-Frame-Options", "DENY"),
                ("Cross-Origin-Resource-Policy", "same-origin"),
            ];
            if reply.content_type.starts_with("text/html") {
                headers.push((
                    "Content-Security-Policy",
                    "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; img-src 'self' data:; \
                     frame-ancestors 'none'; base-uri 'none'; form-action 'none'",
                ));
            }
            for (k, v) in headers {
                if let Ok(h) = tiny_http::Header::from_bytes(k.as_bytes(), v.as_bytes()) {
                    response.add_header(h);
                }
            }
            // A client that went away is no reason to stop serving.
            let _ = raw.respond(response);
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
