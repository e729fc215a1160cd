//! The scope's HTTP server: the page and its assets (compiled in, so the page needs no network) and
//! `/events`, a stream of server-sent events with what changed since the page's last event. GET only;
//! nothing served can change a test.
//!
//! A small HTTP/1.1 server on `std::net`, written here rather than taken from a crate so that every
//! bound is ours: a request's head is read into one buffer of [`HEADER_LIMIT`] bytes (431 past it),
//! a connection's pipelined requests are answered one at a time and read only as they are answered
//! (the rest waits in the kernel's socket buffer), at most `max_clients` connections are served at
//! once (503 past it), and a request that names another host than the scope's (DNS rebinding) is
//! refused (421, or 403 for a foreign Origin).

use super::{Cursor, Scope};
use crate::StudiesError;
use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const INDEX: &str = include_str!("../../web/scope/index.html");
const SCOPE_JS: &str = include_str!("../../web/scope/scope.js");
const SCOPE_CSS: &str = include_str!("../../web/scope/scope.css");
const UPLOT_JS: &str = include_str!("../../web/scope/vendor/uPlot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../../web/scope/vendor/uPlot.min.css");

/// A request's head (request line and headers) larger than this is refused with 431.
pub const HEADER_LIMIT: usize = 16 * 1024;
/// Connections served at once by default (`--max-clients`); more are refused with 503.
pub const DEFAULT_MAX_CLIENTS: usize = 16;
/// How often a stream looks for news.
const STREAM_POLL: Duration = Duration::from_millis(250);
/// A stream ends after this and the browser reconnects where it left off (Last-Event-ID), so that
/// no response lasts long and a stuck page holds its connection for a few seconds at most.
const STREAM_LIFE: Duration = Duration::from_secs(3);
/// A connection with no request for this long is closed (its slot freed).
const IDLE: Duration = Duration::from_secs(5);
/// A client that reads nothing of a response for this long is dropped.
const WRITE_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a refused connection is given to send its request before the refusal (so that the
/// close does not reset the connection before the client reads why).
const REFUSE_READ: Duration = Duration::from_millis(100);

/// How the server bounds itself and whom it answers.
#[derive(Debug, Clone)]
pub struct Options {
    /// Connections served at once; more get 503.
    pub max_clients: usize,
    /// Host names (or addresses) the scope also answers as, beside loopback and the listening
    /// address: `name` (the bound port) or `name:port`.
    pub allow_hosts: Vec<String>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            max_clients: DEFAULT_MAX_CLIENTS,
            allow_hosts: Vec::new(),
        }
    }
}

/// The listening server.
#[derive(Debug)]
pub struct Server {
    /// The address bound (with the port the system chose for port 0).
    pub addr: SocketAddr,
    /// The accepting thread.
    pub thread: std::thread::JoinHandle<()>,
}

/// The `Host` values the scope answers to: loopback names on any port (an SSH tunnel may map the
/// port), the listening address with its port, and each allowed host with the bound port or its own.
#[derive(Debug, Clone)]
pub struct Hosts {
    port: u16,
    exact: Vec<String>,
    names: Vec<String>,
}

impl Hosts {
    /// The hosts of a server bound to `addr` that also answers as `allow`.
    pub fn new(addr: SocketAddr, allow: &[String]) -> Self {
        let mut exact = vec![match addr {
            SocketAddr::V4(a) => format!("{}:{}", a.ip(), a.port()),
            SocketAddr::V6(a) => format!("[{}]:{}", a.ip(), a.port()),
        }];
        let mut names: Vec<String> = ["localhost", "127.0.0.1", "[::1]"].map(String::from).into();
        for h in allow {
            let h = h.to_ascii_lowercase();
            if split_port(&h).1.is_some() {
                exact.push(h);
            } else {
                names.push(h);
            }
        }
        Hosts {
            port: addr.port(),
            exact,
            names,
        }
    }

    /// Whether a request's `Host` value names this scope.
    pub fn allows(&self, host: &str) -> bool {
        let host = host.trim().to_ascii_lowercase();
        if self.exact.contains(&host) {
            return true;
        }
        let (name, port) = split_port(&host);
        let loopback = ["localhost", "127.0.0.1", "[::1]"].contains(&name);
        let port_ok = match port {
            Some(p) => loopback || p == self.port,
            None => loopback || self.port == 80,
        };
        port_ok && self.names.iter().any(|n| n == name)
    }

    /// Whether a request's `Origin` (a page's scheme://host[:port]) is this scope's.
    pub fn allows_origin(&self, origin: &str) -> bool {
        origin
            .strip_prefix("http://")
            .is_some_and(|h| self.allows(h.trim_end_matches('/')))
    }

    /// The hosts in words, for a refusal.
    fn describe(&self) -> String {
        format!(
            "localhost, 127.0.0.1 or [::1] (any port), {}{}",
            self.exact.join(", "),
            self.names[3..]
                .iter()
                .map(|n| format!(", {n}:{}", self.port))
                .collect::<String>()
        )
    }
}

/// `host:port` into its name and port (none when absent or not a number).
fn split_port(h: &str) -> (&str, Option<u16>) {
    // An IPv6 literal is bracketed: its colons are not the port's.
    let after = h.rfind(']').map_or(0, |i| i + 1);
    match h[after..].rfind(':') {
        Some(i) => (&h[..after + i], h[after + i + 1..].parse().ok()),
        None => (h, None),
    }
}

/// Starts listening on `addr` and serves on threads of their own; the error is one line.
pub fn serve(
    addr: SocketAddr,
    scope: Arc<Mutex<Scope>>,
    options: Options,
) -> Result<Server, StudiesError> {
    let listen = |source| StudiesError::Listen { addr, source };
    let listener = TcpListener::bind(addr).map_err(listen)?;
    let bound = listener.local_addr().map_err(listen)?;
    let shared = Arc::new(Shared {
        scope,
        hosts: Hosts::new(bound, &options.allow_hosts),
        clients: AtomicUsize::new(0),
        max_clients: options.max_clients.max(1),
    });
    let thread = std::thread::Builder::new()
        .name("scope-http".into())
        .spawn(move || accept(&listener, &shared))
        .map_err(StudiesError::ServerThread)?;
    Ok(Server {
        addr: bound,
        thread,
    })
}

struct Shared {
    scope: Arc<Mutex<Scope>>,
    hosts: Hosts,
    clients: AtomicUsize,
    max_clients: usize,
}

/// Frees a client's slot however its thread ends.
struct Slot<'a>(&'a AtomicUsize);

impl Drop for Slot<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

fn accept(listener: &TcpListener, shared: &Arc<Shared>) {
    for conn in listener.incoming() {
        let Ok(stream) = conn else {
            // Out of file descriptors, say: wait instead of spinning.
            std::thread::sleep(Duration::from_millis(10));
            continue;
        };
        if shared.clients.fetch_add(1, Ordering::SeqCst) >= shared.max_clients {
            shared.clients.fetch_sub(1, Ordering::SeqCst);
            refuse(
                stream,
                &format!(
                    "the scope serves {} connections at once (--max-clients) and has that many: \
                     close a page, or try again\n",
                    shared.max_clients
                ),
            );
            continue;
        }
        let shared2 = shared.clone();
        let spawned = std::thread::Builder::new()
            .name("scope-client".into())
            .spawn(move || {
                let _slot = Slot(&shared2.clients);
                connection(stream, &shared2);
            });
        if spawned.is_err() {
            shared.clients.fetch_sub(1, Ordering::SeqCst);
        }
    }
}

/// 503 on the accepting thread, after a short read of the request (bounded in time and bytes).
fn refuse(mut stream: TcpStream, why: &str) {
    let _ = stream.set_read_timeout(Some(REFUSE_READ));
    let _ = stream.set_write_timeout(Some(REFUSE_READ));
    let mut scratch = [0u8; 2048];
    let _ = stream.read(&mut scratch);
    let _ = respond(&mut stream, 503, "text/plain", why.as_bytes(), false);
    let _ = stream.shutdown(Shutdown::Write);
    let _ = stream.read(&mut scratch);
}

/// A request's head, parsed.
#[derive(Debug)]
struct Request<'a> {
    method: &'a str,
    target: &'a str,
    version: &'a str,
    headers: Vec<(&'a str, &'a str)>,
}

impl Request<'_> {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(name))
            .map(|(_, v)| *v)
    }
}

fn parse(head: &[u8]) -> Option<Request<'_>> {
    let text = std::str::from_utf8(head).ok()?;
    let mut lines = text.split("\r\n");
    let mut first = lines.next()?.split(' ');
    let (method, target, version) = (first.next()?, first.next()?, first.next()?);
    if first.next().is_some() || !version.starts_with("HTTP/1.") {
        return None;
    }
    let mut headers = Vec::new();
    for l in lines.filter(|l| !l.is_empty()) {
        let (n, v) = l.split_once(':')?;
        headers.push((n.trim(), v.trim()));
    }
    Some(Request {
        method,
        target,
        version,
        headers,
    })
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Serves one connection: its requests one at a time, each head read into one bounded buffer.
fn connection(mut stream: TcpStream, shared: &Shared) {
    let _ = stream.set_read_timeout(Some(IDLE));
    let _ = stream.set_write_timeout(Some(WRITE_TIMEOUT));
    let _ = stream.set_nodelay(true);
    let mut buf = vec![0u8; HEADER_LIMIT];
    let mut have = 0;
    loop {
        let end = loop {
            if let Some(e) = find(&buf[..have], b"\r\n\r\n") {
                break e + 4;
            }
            if have == buf.len() {
                let why = format!("a request's head is limited to {HEADER_LIMIT} bytes\n");
                let _ = respond(&mut stream, 431, "text/plain", why.as_bytes(), false);
                linger_close(&mut stream);
                return;
            }
            match stream.read(&mut buf[have..]) {
                Ok(0) | Err(_) => return,
                Ok(n) => have += n,
            }
        };
        let keep = match parse(&buf[..end]) {
            Some(request) => handle(&mut stream, &request, shared),
            None => {
                let _ = respond(&mut stream, 400, "text/plain", b"bad request\n", false);
                false
            }
        };
        if !keep {
            linger_close(&mut stream);
            return;
        }
        // The next pipelined request, if its start came with this one.
        buf.copy_within(end..have, 0);
        have -= end;
    }
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        421 => "Misdirected Request",
        431 => "Request Header Fields Too Large",
        503 => "Service Unavailable",
        _ => "Error",
    }
}

fn respond(
    stream: &mut TcpStream,
    status: u16,
    content_type: &str,
    body: &[u8],
    keep: bool,
) -> std::io::Result<()> {
    let head = format!(
        "HTTP/1.1 {status} {}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: {}\r\n\r\n",
        reason(status),
        body.len(),
        if keep { "keep-alive" } else { "close" }
    );
    stream.write_all(head.as_bytes())?;
    stream.write_all(body)?;
    stream.flush()
}

/// Closes after a refusal: stops writing, then reads (and drops) what the client still sends, for
/// a moment and up to a bound, so that the close does not reset the connection before the client
/// has read why.
fn linger_close(stream: &mut TcpStream) {
    let _ = stream.shutdown(Shutdown::Write);
    let _ = stream.set_read_timeout(Some(REFUSE_READ));
    let mut scratch = [0u8; 4096];
    let mut left: usize = 256 * 1024;
    while left > 0 {
        match stream.read(&mut scratch) {
            Ok(0) | Err(_) => break,
            Ok(n) => left = left.saturating_sub(n),
        }
    }
}

/// Answers one request; returns whether the connection stays open for the next.
fn handle(stream: &mut TcpStream, request: &Request, shared: &Shared) -> bool {
    let close = request
        .header("Connection")
        .is_some_and(|c| c.eq_ignore_ascii_case("close"))
        || request.version == "HTTP/1.0";
    let keep = !close;
    let text = "text/plain; charset=utf-8";
    // A page of another site, its name rebound to this address, names its own host: refused, so
    // that it cannot read the test.
    match request.header("Host") {
        Some(h) if shared.hosts.allows(h) => {}
        other => {
            let why = format!(
                "the scope answers to {} only, and this request named Host: {} (another site's \
                 page, its name rebound to this address, would read the test); rths scope \
                 --allow-host NAME adds a name\n",
                shared.hosts.describe(),
                other.unwrap_or("(none)")
            );
            let _ = respond(stream, 421, text, why.as_bytes(), false);
            return false;
        }
    }
    if let Some(o) = request.header("Origin")
        && !shared.hosts.allows_origin(o)
    {
        let why = format!("the scope serves its own page only, not one from {o}\n");
        let _ = respond(stream, 403, text, why.as_bytes(), false);
        return false;
    }
    if request.method != "GET" {
        // The body, if any, is not read: the connection closes.
        let _ = respond(stream, 405, text, b"the scope is read-only\n", false);
        return false;
    }
    if request.header("Transfer-Encoding").is_some()
        || request
            .header("Content-Length")
            .is_some_and(|l| l.trim() != "0")
    {
        let _ = respond(stream, 400, text, b"a GET has no body\n", false);
        return false;
    }
    let path = request.target.split('?').next().unwrap_or("/");
    let asset = match path {
        "/" | "/index.html" => Some(("text/html; charset=utf-8", INDEX)),
        "/scope.js" => Some(("text/javascript; charset=utf-8", SCOPE_JS)),
        "/scope.css" => Some(("text/css; charset=utf-8", SCOPE_CSS)),
        "/uPlot.min.js" => Some(("text/javascript; charset=utf-8", UPLOT_JS)),
        "/uPlot.min.css" => Some(("text/css; charset=utf-8", UPLOT_CSS)),
        _ => None,
    };
    if let Some((ct, body)) = asset {
        return respond_ok(stream, ct, body.as_bytes(), keep);
    }
    match path {
        "/snapshot.json" => {
            // Bounded: the scope holds bounded points whatever the test's length.
            let body = lock(&shared.scope)
                .event(None, Instant::now())
                .0
                .to_string();
            respond_ok(stream, "application/json", body.as_bytes(), keep)
        }
        "/events" => {
            // `life_ms` shortens a stream (0: one event per connection), for clients that wait
            // for every response to end, such as a headless browser on a virtual clock.
            let life = request
                .target
                .split_once("life_ms=")
                .and_then(|(_, v)| v.split('&').next()?.parse::<u64>().ok())
                .map_or(STREAM_LIFE, |ms| Duration::from_millis(ms).min(STREAM_LIFE));
            let cursor = request.header("Last-Event-ID").and_then(Cursor::parse);
            stream_events(stream, &shared.scope, cursor, life) && keep
        }
        _ => {
            let _ = respond(stream, 404, text, b"not found\n", keep);
            keep
        }
    }
}

fn respond_ok(stream: &mut TcpStream, content_type: &str, body: &[u8], keep: bool) -> bool {
    respond(stream, 200, content_type, body, keep).is_ok() && keep
}

fn lock(scope: &Mutex<Scope>) -> std::sync::MutexGuard<'_, Scope> {
    scope.lock().unwrap_or_else(|e| e.into_inner())
}

/// Server-sent events: four updates a second, each with the points added since the page's last one,
/// chunked so that the response ends properly (last chunk) and the browser reconnects on the same
/// connection. Returns whether the connection is still good.
fn stream_events(
    w: &mut TcpStream,
    scope: &Mutex<Scope>,
    mut cursor: Option<Cursor>,
    life: Duration,
) -> bool {
    let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\n\
                Transfer-Encoding: chunked\r\n\r\n";
    let chunk = |w: &mut TcpStream, body: &str| {
        write!(w, "{:x}\r\n{body}\r\n", body.len()).and_then(|_| w.flush())
    };
    if w.write_all(head.as_bytes())
        .and_then(|_| chunk(w, "retry: 250\n\n"))
        .is_err()
    {
        return false;
    }
    let start = Instant::now();
    loop {
        let (event, next) = lock(scope).event(cursor, Instant::now());
        let text = format!("id: {}\ndata: {event}\n\n", next.id());
        if chunk(w, &text).is_err() {
            return false;
        }
        cursor = Some(next);
        if start.elapsed() + STREAM_POLL > life {
            return w.write_all(b"0\r\n\r\n").and_then(|_| w.flush()).is_ok();
        }
        std::thread::sleep(STREAM_POLL);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn only_the_scopes_own_hosts_are_answered() {
        let h = Hosts::new("127.0.0.1:8080".parse().unwrap(), &["rt-host".into()]);
        for ok in [
            "127.0.0.1:8080",
            "localhost:8080",
            "LOCALHOST:9000", // an SSH tunnel's other local port
            "[::1]:8080",
            "localhost",
            "rt-host:8080",
        ] {
            assert!(h.allows(ok), "{ok}");
        }
        for bad in [
            "evil.attacker.example",
            "evil.attacker.example:8080",
            "rt-host:9000",
            "rt-host",
            "127.0.0.2:8080",
            "",
        ] {
            assert!(!h.allows(bad), "{bad}");
        }
        assert!(h.allows_origin("http://localhost:8080"));
        assert!(!h.allows_origin("http://evil.attacker.example:8080"));
        assert!(!h.allows_origin("null"));
        let any = Hosts::new("0.0.0.0:80".parse().unwrap(), &["10.0.0.5:80".into()]);
        assert!(any.allows("10.0.0.5:80") && any.allows("0.0.0.0:80"));
        assert!(!any.allows("10.0.0.5") && !any.allows("evil.example"));
    }

    #[test]
    fn a_request_head_is_parsed_or_refused() {
        let r =
            parse(b"GET /events?life_ms=0 HTTP/1.1\r\nHost: x\r\nLast-Event-ID: 1.2.3.4\r\n\r\n")
                .unwrap();
        assert_eq!((r.method, r.target), ("GET", "/events?life_ms=0"));
        assert_eq!(r.header("last-event-id"), Some("1.2.3.4"));
        assert!(parse(b"GET / SPDY/3\r\n\r\n").is_none());
        assert!(parse(b"GET /\r\n\r\n").is_none());
        assert!(parse(b"GET / HTTP/1.1\r\nno colon\r\n\r\n").is_none());
    }
}
