//! The studio's HTTP/1.1 over std's sockets: one request per connection, answered with
//! `Connection: close`. Each connection is read on a thread of its own (a browser opens several
//! at once, and one that is slow or idle must not hold up the others); the requests go in
//! arrival order to the one thread that owns the session.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

use super::server::{Reply, Request, MAX_BODY};

/// Largest request head (request line and headers) read, in bytes.
const MAX_HEAD: usize = 64 << 10;
/// Most headers a request may have.
const MAX_HEADERS: usize = 100;
/// A body larger than [`MAX_BODY`] but at most this is read and dropped before the refusal, so
/// that the client, still sending, reads the answer rather than a reset connection.
const MAX_DRAINED: u64 = 8 * MAX_BODY as u64;
/// Connections served at once; past that a new one is closed unanswered.
pub const MAX_CONNECTIONS: usize = 64;
/// How long a connection may take to send its request.
const READ_TIMEOUT: Duration = Duration::from_secs(30);

/// What a connection's thread hands to the session's thread.
pub enum Event {
    /// A whole request, and where its reply goes.
    Request(Request, mpsc::Sender<Reply>),
    /// A request refused before it was whole (not HTTP, too large), with the reply it got.
    Refused(Reply),
    /// Stop serving (a signal): the server returns after the requests before it.
    Stop,
}

/// Reads one request from `stream`, passes it on through `events`, writes the reply that comes
/// back and closes the connection. `open` counts the connections being served.
pub fn serve(stream: TcpStream, events: mpsc::Sender<Event>, open: Arc<AtomicUsize>, headers: &[(&str, &str)]) {
    let _ = stream.set_read_timeout(Some(READ_TIMEOUT));
    let _ = stream.set_write_timeout(Some(READ_TIMEOUT));
    let reply = match read_request(&stream) {
        Ok(None) => None,
        Ok(Some(req)) => {
            let (tx, rx) = mpsc::channel();
            match events.send(Event::Request(req, tx)) {
                Ok(()) => rx.recv().ok(),
                Err(_) => None,
            }
        }
        Err(reply) => {
            let _ = events.send(Event::Refused(reply.clone()));
            Some(reply)
        }
    };
    if let Some(reply) = reply {
        let mut out = &stream;
        let _ = out.write_all(&response(&reply, headers)).and_then(|()| out.flush());
    }
    let _ = stream.shutdown(Shutdown::Both);
    open.fetch_sub(1, Ordering::AcqRel);
}

/// The bytes of a reply: status line, headers (`Content-Length`, `Connection: close` and
/// `headers`), body.
fn response(reply: &Reply, headers: &[(&str, &str)]) -> Vec<u8> {
    let mut head = format!(
        "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nConnection: close\r\n",
        reply.status,
        reason(reply.status),
        reply.content_type,
        reply.body.len()
    );
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    if reply.content_type.starts_with("text/html") {
        head.push_str(
            "Content-Security-Policy: default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; \
             img-src 'self' data:; frame-ancestors 'none'; base-uri 'none'; form-action 'none'\r\n",
        );
    }
    head.push_str("\r\n");
    let mut bytes = head.into_bytes();
    bytes.extend_from_slice(&reply.body);
    bytes
}

/// The reason phrase of the statuses the studio answers with.
fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        409 => "Conflict",
        411 => "Length Required",
        413 => "Content Too Large",
        415 => "Unsupported Media Type",
        431 => "Request Header Fields Too Large",
        _ if status >= 500 => "Internal Server Error",
        _ => "Error",
    }
}

/// One request read whole from `stream` as the studio's server reads it (public for its fuzz
/// target): `None` when the client closed or went quiet before sending one, a reply when what
/// it sent is refused (not HTTP/1, a head or a body past its limit, a body without a length).
pub fn read_request<R: Read>(stream: R) -> std::result::Result<Option<Request>, Reply> {
    let mut reader = BufReader::new(stream);
    let mut head_left = MAX_HEAD as u64;
    // A line of the head, within what is left of its bytes.
    let mut read_line = |reader: &mut BufReader<R>, line: &mut Vec<u8>| {
        let n = reader.take(head_left).read_until(b'\n', line)?;
        head_left -= n as u64;
        Ok::<usize, std::io::Error>(n)
    };
    let mut line = Vec::new();
    match read_line(&mut reader, &mut line) {
        Ok(0) | Err(_) => return Ok(None),
        Ok(_) => {}
    }
    let request_line = String::from_utf8_lossy(&line).trim_end().to_string();
    let mut parts = request_line.split(' ');
    let (Some(method), Some(target), Some(version), None) = (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(Reply::error(400, "not an HTTP request"));
    };
    let token = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphabetic());
    if !token(method) || !target.starts_with('/') || !version.starts_with("HTTP/1.") {
        return Err(Reply::error(400, "not an HTTP/1 request"));
    }
    let mut req = Request::target(method, target);
    // Header lines, counted as sent (a name repeated is one entry in the map).
    let mut headers = 0;
    loop {
        line.clear();
        match read_line(&mut reader, &mut line) {
            Ok(0) | Err(_) if line.is_empty() => return Ok(None),
            Ok(_) if line.ends_with(b"\n") => {}
            _ => return Err(Reply::error(431, format!("the request head is over {MAX_HEAD} bytes"))),
        }
        let text = String::from_utf8_lossy(&line);
        let text = text.trim_end();
        if text.is_empty() {
            break;
        }
        let Some((name, value)) = text.split_once(':') else {
            return Err(Reply::error(400, "a header line has no colon"));
        };
        headers += 1;
        if headers > MAX_HEADERS {
            return Err(Reply::error(431, format!("the request has over {MAX_HEADERS} headers")));
        }
        req.headers.insert(name.trim().to_ascii_lowercase(), value.trim().to_string());
    }
    if req.headers.contains_key("transfer-encoding") {
        return Err(Reply::error(411, "send the body with a Content-Length"));
    }
    let length = match req.headers.get("content-length").map(|v| v.parse::<u64>()) {
        None => 0,
        Some(Ok(n)) => n,
        Some(Err(_)) => return Err(Reply::error(400, "the Content-Length is not a number")),
    };
    if length > MAX_BODY as u64 {
        // Read what the client is sending, so that it gets the answer.
        if length <= MAX_DRAINED {
            let _ = std::io::copy(&mut (&mut reader).take(length), &mut std::io::sink());
        }
        return Err(Reply::error(413, format!("the request body is over {MAX_BODY} bytes")));
    }
    let mut bytes = Vec::with_capacity(length as usize);
    match (&mut reader).take(length).read_to_end(&mut bytes) {
        Ok(n) if n as u64 == length => {}
        _ => return Ok(None),
    }
    req.body = bytes;
    Ok(Some(req))
}
