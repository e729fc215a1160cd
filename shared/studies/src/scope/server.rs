//! The scope's HTTP server: the page and its assets (compiled in, so the page needs no network) and
//! `/events`, a stream of server-sent events with what changed since the page's last event. GET only;
//! nothing served can change a test.

use super::{Cursor, Scope};
use std::io::Write;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const INDEX: &str = include_str!("../../web/scope/index.html");
const SCOPE_JS: &str = include_str!("../../web/scope/scope.js");
const SCOPE_CSS: &str = include_str!("../../web/scope/scope.css");
const UPLOT_JS: &str = include_str!("../../web/scope/vendor/uPlot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../../web/scope/vendor/uPlot.min.css");

/// Event streams served at once; more are refused (each holds a thread).
const MAX_STREAMS: usize = 16;
/// How often a stream looks for news.
const STREAM_POLL: Duration = Duration::from_millis(250);
/// A stream ends after this and the browser reconnects where it left off (Last-Event-ID), so that
/// no response lasts long and a stuck page costs one thread for a few seconds at most.
const STREAM_LIFE: Duration = Duration::from_secs(3);

/// Starts listening on `addr` and serves on threads of their own; the error is one line.
pub fn serve(
    addr: SocketAddr,
    scope: Arc<Mutex<Scope>>,
) -> Result<std::thread::JoinHandle<()>, String> {
    let server =
        tiny_http::Server::http(addr).map_err(|e| format!("cannot listen on {addr}: {e}"))?;
    let streams = Arc::new(AtomicUsize::new(0));
    std::thread::Builder::new()
        .name("scope-http".into())
        .spawn(move || {
            for request in server.incoming_requests() {
                let (scope, streams) = (scope.clone(), streams.clone());
                let _ = std::thread::Builder::new()
                    .name("scope-request".into())
                    .spawn(move || handle(request, &scope, &streams));
            }
        })
        .map_err(|e| format!("cannot start the server thread: {e}"))
}

fn respond(request: tiny_http::Request, status: u16, content_type: &str, body: &str) {
    let header =
        tiny_http::Header::from_bytes("Content-Type", content_type).expect("a valid header");
    let cache = tiny_http::Header::from_bytes("Cache-Control", "no-store").expect("a valid header");
    let _ = request.respond(
        tiny_http::Response::from_string(body)
            .with_status_code(status)
            .with_header(header)
            .with_header(cache),
    );
}

fn handle(request: tiny_http::Request, scope: &Mutex<Scope>, streams: &AtomicUsize) {
    if request.method() != &tiny_http::Method::Get {
        return respond(request, 405, "text/plain", "the scope is read-only\n");
    }
    let path = request.url().split('?').next().unwrap_or("/").to_string();
    match path.as_str() {
        "/" | "/index.html" => respond(request, 200, "text/html; charset=utf-8", INDEX),
        "/scope.js" => respond(request, 200, "text/javascript; charset=utf-8", SCOPE_JS),
        "/scope.css" => respond(request, 200, "text/css; charset=utf-8", SCOPE_CSS),
        "/uPlot.min.js" => respond(request, 200, "text/javascript; charset=utf-8", UPLOT_JS),
        "/uPlot.min.css" => respond(request, 200, "text/css; charset=utf-8", UPLOT_CSS),
        "/snapshot.json" => {
            let (v, _) = lock(scope).event(None, Instant::now());
            respond(request, 200, "application/json", &v.to_string())
        }
        "/events" => {
            if streams.fetch_add(1, Ordering::SeqCst) >= MAX_STREAMS {
                streams.fetch_sub(1, Ordering::SeqCst);
                return respond(request, 503, "text/plain", "too many pages open\n");
            }
            // `life_ms` shortens a stream (0: one event per connection), for clients that wait
            // for every response to end, such as a headless browser on a virtual clock.
            let life = request
                .url()
                .split_once("life_ms=")
                .and_then(|(_, v)| v.split('&').next()?.parse::<u64>().ok())
                .map_or(STREAM_LIFE, |ms| Duration::from_millis(ms).min(STREAM_LIFE));
            stream(request, scope, life);
            streams.fetch_sub(1, Ordering::SeqCst);
        }
        _ => respond(request, 404, "text/plain", "not found\n"),
    }
}

fn lock(scope: &Mutex<Scope>) -> std::sync::MutexGuard<'_, Scope> {
    scope.lock().unwrap_or_else(|e| e.into_inner())
}

/// Server-sent events: four updates a second, each with the points added since the page's last one.
fn stream(request: tiny_http::Request, scope: &Mutex<Scope>, life: Duration) {
    let mut cursor = request
        .headers()
        .iter()
        .find(|h| h.field.equiv("Last-Event-ID"))
        .and_then(|h| Cursor::parse(h.value.as_str()));
    // Written by hand, chunked: tiny_http's own chunked writer holds 8 KB before it sends, and the
    // response must end properly (last chunk) for the browser to reconnect on the same connection.
    let mut w = request.into_writer();
    let head = "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\n\
                Transfer-Encoding: chunked\r\n\r\n";
    let chunk = |w: &mut Box<dyn Write + Send>, body: &str| {
        write!(w, "{:x}\r\n{body}\r\n", body.len()).and_then(|_| w.flush())
    };
    if w.write_all(head.as_bytes())
        .and_then(|_| chunk(&mut w, "retry: 250\n\n"))
        .is_err()
    {
        return;
    }
    let start = Instant::now();
    loop {
        let (event, next) = lock(scope).event(cursor, Instant::now());
        let text = format!("id: {}\ndata: {event}\n\n", next.id());
        if chunk(&mut w, &text).is_err() {
            return;
        }
        cursor = Some(next);
        if start.elapsed() + STREAM_POLL > life {
            let _ = w.write_all(b"0\r\n\r\n").and_then(|_| w.flush());
            return;
        }
        std::thread::sleep(STREAM_POLL);
    }
}
