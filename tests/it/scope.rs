//! `rths scope` in a real browser: headless Chromium opens the page during a test through the three
//! daemons and after it, and reads what the page shows (the status element's data attributes).

use crate::common;
use crate::common::{bench, config, logs, rows, rths, run_sh_command, stderr};
use std::collections::HashMap;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A running `rths scope`, killed when dropped.
struct Scope {
    child: Child,
    port: u16,
    /// What it printed to stderr after its address, line by line.
    _stderr: std::sync::mpsc::Receiver<String>,
}

impl Drop for Scope {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `rths scope ARGS --listen 127.0.0.1:0` and reads the port it got from the address it
/// prints.
fn scope(args: &[&str]) -> Scope {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rths"))
        .arg("scope")
        .args(args)
        .args(["--listen", "127.0.0.1:0"])
        .current_dir(common::root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rths scope starts");
    let (tx, rx) = std::sync::mpsc::channel();
    let err = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut seen = Vec::new();
    let port = loop {
        let Ok(line) = rx.recv_timeout(Duration::from_secs(60)) else {
            let status = child.try_wait().unwrap();
            panic!("rths scope printed no address ({status:?}): {seen:?}");
        };
        if let Some(rest) = line.strip_prefix("rths scope: http://127.0.0.1:") {
            let port: u16 = rest.split('/').next().unwrap().parse().unwrap();
            assert_ne!(port, 0, "{line}: the address bound, not the one asked for");
            break port;
        }
        seen.push(line);
    };
    Scope {
        child,
        port,
        _stderr: rx,
    }
}

/// A raw request on a new connection: the status code and the body of the response.
fn request(port: u16, raw: &[u8]) -> (u16, String) {
    let mut c = TcpStream::connect(("127.0.0.1", port)).unwrap();
    c.write_all(raw).unwrap();
    let mut text = Vec::new();
    c.read_to_end(&mut text).unwrap();
    let text = String::from_utf8_lossy(&text).into_owned();
    let code = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("not an HTTP response: {text:?}"));
    let body = text
        .split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default();
    (code, body)
}

/// A plain GET of `path`, naming the scope as a browser on this host does: the response's body.
fn get(port: u16, path: &str) -> String {
    let raw = format!("GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n");
    let (code, body) = request(port, raw.as_bytes());
    assert_eq!(code, 200, "{path}: {body}");
    body
}

fn snapshot(port: u16) -> serde_json::Value {
    serde_json::from_str(&get(port, "/snapshot.json")).unwrap()
}

/// The kernel's peak resident set of `pid` (VmHWM), bytes.
fn peak_rss(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .unwrap()
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .unwrap();
    kb * 1024
}

/// Each thread's allowed CPUs of process `pid` (Cpus_allowed_list), as the kernel says.
fn thread_cpus(pid: u32) -> Vec<String> {
    std::fs::read_dir(format!("/proc/{pid}/task"))
        .unwrap()
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("status")).ok())
        .filter_map(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
                .map(|v| v.trim().to_string())
        })
        .collect()
}

/// The attributes of each element of `dom` whose tag holds `marker`.
fn tags_with(dom: &str, marker: &str) -> Vec<HashMap<String, String>> {
    dom.match_indices(marker)
        .map(|(i, _)| {
            let start = dom[..i].rfind('<').unwrap();
            let end = i + dom[i..].find('>').unwrap();
            let tag = &dom[start..end];
            let mut out = HashMap::new();
            let mut rest = tag;
            while let Some(eq) = rest.find("=\"") {
                let name = rest[..eq].rsplit(' ').next().unwrap().to_string();
                let after = &rest[eq + 2..];
                let close = after.find('"').unwrap();
                out.insert(name, after[..close].replace("&amp;", "&"));
                rest = &after[close + 1..];
            }
            out
        })
        .collect()
}

/// The page draws targets over measurements, dashed, and the parameters as % changes; its header's
/// state is that of the daemons table (plant-sim's row, or every row of a finished run's).
fn check_page(dom: &str, s: &HashMap<String, String>) {
    for (strip, order, dashed) in [
        ("x_p,x_t", "x_p,x_t", "x_t"),
        ("f_m,f_t", "f_m,f_t", "f_t"),
        ("e_x,e_f", "e_x,e_f", "e_f"),
    ] {
        let charts = tags_with(dom, &format!("data-strip=\"{strip}\""));
        assert_eq!(charts.len(), 2, "{strip}: the last 10 s and the whole test");
        for c in &charts {
            assert_eq!(c["data-order"], order, "drawn last is on top: {c:?}");
            assert_eq!(c["data-dashed"], dashed, "{c:?}");
        }
    }
    let params = tags_with(dom, "data-strip=\"a0,a1,a2,a3\"");
    assert_eq!(params.len(), 2);
    for c in &params {
        assert!(
            c["data-title"].contains("change from the start (%)"),
            "{c:?}"
        );
        assert!(c["data-title"].contains("a1 from "), "{c:?}");
    }
    let rows: Vec<_> = tags_with(dom, "data-role=\"")
        .into_iter()
        .filter(|r| r.contains_key("data-state"))
        .collect();
    assert_eq!(rows.len(), 3, "the daemons table: {rows:?}");
    let plant = rows.iter().find(|r| r["data-role"] == "plant-sim").unwrap();
    assert_eq!(
        plant["data-state"], s["state"],
        "header against table: {rows:?} {s:?}"
    );
    if s["source"] == "summary" {
        assert!(
            rows.iter().all(|r| r["data-state"] == s["state"]),
            "{rows:?}"
        );
    }
}

/// Chromium, if installed. In CI (CI=true) its absence fails the test; elsewhere the test is
/// skipped.
fn chromium() -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .flat_map(|d| ["chromium", "chromium-browser"].map(|n| d.join(n)))
            .find(|p| p.is_file())
    });
    if found.is_none() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "chromium is missing in CI (.ci/run installs Debian's chromium package)"
        );
        eprintln!(
            "SKIPPED: chromium is not installed (apt-get install chromium); the scope's browser test did not run"
        );
    }
    found
}

/// Runs headless Chromium on the scope's page with `extra` flags (one event per SSE connection, so
/// that the browser's virtual clock, which stands still while a response is open, moves on).
fn browser(chromium: &Path, port: u16, extra: &[&str]) -> String {
    browser_at(
        chromium,
        &format!("http://127.0.0.1:{port}/?life_ms=0"),
        extra,
    )
}

/// Headless Chromium on `url` with `extra` flags: the DOM or whatever else the flags ask for.
fn browser_at(chromium: &Path, url: &str, extra: &[&str]) -> String {
    let profile = tempfile::tempdir().unwrap();
    let o = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=2500",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .args(extra)
        .arg(url)
        .output()
        .expect("chromium runs");
    assert!(o.status.success(), "chromium failed: {}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The status element's data attributes and text, as the page set them.
fn status(dom: &str) -> HashMap<String, String> {
    let at = dom
        .find("<div id=\"status\"")
        .expect("the page has its status");
    let tag_end = at + dom[at..].find('>').unwrap();
    let tag = &dom[at..tag_end];
    let mut out: HashMap<String, String> = tag
        .split(" data-")
        .skip(1)
        .filter_map(|kv| {
            let (k, v) = kv.split_once('=')?;
            Some((
                k.to_string(),
                v.trim_matches(|c| c == '"' || c == '/').to_string(),
            ))
        })
        .collect();
    let text_end = tag_end + dom[tag_end..].find('<').unwrap();
    out.insert("text".into(), dom[tag_end + 1..text_end].to_string());
    out
}

fn num(s: &HashMap<String, String>, k: &str) -> u64 {
    s[k].parse()
        .unwrap_or_else(|_| panic!("{k} = {:?} in {s:?}", s[k]))
}

fn screenshot(chromium: &Path, port: u16, path: &Path) {
    browser(
        chromium,
        port,
        &[
            &format!("--screenshot={}", path.display()),
            "--window-size=1400,2300",
            "--hide-scrollbars",
        ],
    );
    let size = std::fs::metadata(path).map_or(0, |m| m.len());
    assert!(size > 20_000, "{}: {size} bytes", path.display());
}

#[test]
fn the_browser_sees_a_running_test_then_the_finished_run() {
    let _bench = bench();
    let Some(chromium) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    let runs = dir.path().join("runs");
    std::fs::create_dir(&runs).unwrap();
    // Outside runs/: the scope finds it by the prefix's lock file, which names it.
    let out = dir.path().join("elsewhere").join("live");
    let prefix = "scope_";
    let live = scope(&["--runs", runs.to_str().unwrap(), "--ipc-prefix", prefix]);

    // Nothing runs yet: the page says so and waits.
    let idle = status(&browser(&chromium, live.port, &["--dump-dom"]));
    assert_eq!(idle["live"], "false", "{idle:?}");
    assert!(idle["text"].contains("no test running"), "{idle:?}");
    assert_eq!(idle["tick"], "");

    let mut test = run_sh_command(
        &[
            &cfg,
            "--pacing",
            "realtime",
            "--duration",
            "12",
            "--out",
            out.to_str().unwrap(),
        ],
        prefix,
    )
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let start = Instant::now();
    while rows(&out) < 8192 {
        assert!(
            test.try_wait().unwrap().is_none(),
            "the test ended early: {}",
            logs(&out)
        );
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no samples came"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let first_dom = browser(&chromium, live.port, &["--dump-dom"]);
    let first = status(&first_dom);
    std::thread::sleep(Duration::from_millis(1500));
    let second_dom = browser(&chromium, live.port, &["--dump-dom"]);
    let second = status(&second_dom);
    for (dom, s) in [(&first_dom, &first), (&second_dom, &second)] {
        assert_eq!(s["live"], "true", "{s:?}");
        assert_eq!(s["state"], "running", "{s:?}");
        assert_eq!(s["source"], "telemetry", "{s:?}");
        for k in ["points-recent", "points-whole", "points-sync", "hist-ring"] {
            assert!(num(s, k) > 0, "{k} empty: {s:?}");
        }
        check_page(dom, s);
    }
    let snap = snapshot(live.port);
    assert_eq!(snap["run"], out.to_str().unwrap(), "the run the lock names");
    // The daemons are pinned to CPU 0 (the config's [realtime] cpu): the scope keeps off it when
    // it may run elsewhere, in every thread.
    assert_eq!(snap["cpus"]["daemons"], 0, "{}", snap["cpus"]);
    let ours = thread_cpus(std::process::id());
    let threads = thread_cpus(live.child.id());
    assert!(!threads.is_empty());
    if ours[0] == "0" {
        assert!(snap["cpus"]["warning"].is_string(), "{}", snap["cpus"]);
    } else {
        let scope_cpus: Vec<u64> = snap["cpus"]["scope"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_u64().unwrap())
            .collect();
        assert!(
            !scope_cpus.is_empty() && !scope_cpus.contains(&0),
            "{scope_cpus:?}"
        );
        let expect = scope_cpus
            .iter()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(",");
        for t in &threads {
            // The kernel writes ranges ("1-3"); a list of single CPUs reads the same when short.
            assert!(
                !t.split(',').any(|r| r == "0" || r.starts_with("0-")),
                "a scope thread may still run on CPU 0: {threads:?} (expected {expect})"
            );
        }
    }
    assert!(
        num(&second, "tick") > num(&first, "tick"),
        "the tick shown did not advance: {first:?} then {second:?}"
    );
    assert!(num(&second, "points-whole") >= num(&first, "points-whole"));
    screenshot(&chromium, live.port, &out.join("scope.png"));

    let done = test.wait_with_output().unwrap();
    assert!(
        done.status.success(),
        "run.sh: {}\n{}",
        stderr(&done),
        logs(&out)
    );
    drop(live);

    // The finished run directory, afterwards: every row, the stop reason, no telemetry needed.
    let after = scope(&[out.to_str().unwrap(), "--ipc-prefix", "scope_after_"]);
    let dom = browser(&chromium, after.port, &["--dump-dom"]);
    let s = status(&dom);
    assert_eq!(s["live"], "false", "{s:?}");
    assert_eq!(s["source"], "summary", "{s:?}");
    check_page(&dom, &s);
    // An AMBC test moves its parameters: as % changes on one axis, none lies flat at 0.
    let whole = tags_with(&dom, "data-strip=\"a0,a1,a2,a3\"")
        .into_iter()
        .find(|c| c["data-title"].contains("whole test"))
        .unwrap();
    for a in ["a1", "a2", "a3"] {
        let (lo, hi) = whole[&format!("data-range_{a}")].split_once(',').unwrap();
        let spread = hi.parse::<f64>().unwrap() - lo.parse::<f64>().unwrap();
        assert!(spread > 1.0, "{a} moved {spread} % only: {whole:?}");
    }
    assert!(s["text"].contains("finished: completed"), "{s:?}");
    assert_eq!(num(&s, "tick"), rows(&out) - 1, "the last row's tick");
    assert_eq!(s["state"], "done", "{s:?}");
    // 12 s at 32 points per second for the whole test, 512 per second for the last 10 s.
    assert!(num(&s, "points-whole") > 12 * 30, "{s:?}");
    assert!(num(&s, "points-recent") > 10 * 500, "{s:?}");
    screenshot(&chromium, after.port, &out.join("scope-finished.png"));
}

#[test]
fn bad_input_is_refused_in_one_line() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk");
    std::fs::create_dir(&junk).unwrap();
    std::fs::write(junk.join("samples.csv"), "a,b\n1,2\n").unwrap();
    for (what, arg) in [
        ("missing", dir.path().join("nope")),
        ("no samples.csv", dir.path().to_path_buf()),
        ("not our samples.csv", junk),
    ] {
        let o = rths(&["scope", arg.to_str().unwrap(), "--listen", "127.0.0.1:1"]);
        assert_eq!(o.status.code(), Some(2), "{what}: {}", stderr(&o));
        let e = stderr(&o);
        assert_eq!(e.trim().lines().count(), 1, "{what}: {e}");
        assert!(e.contains(arg.to_str().unwrap()), "{what}: {e}");
    }

    // A port in use: one line naming the address, exit 2.
    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let mut child = Command::new(env!("CARGO_BIN_EXE_rths"))
        .args([
            "scope",
            "--runs",
            dir.path().to_str().unwrap(),
            "--listen",
            &addr,
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        if start.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("the scope listened on a port in use");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut e = String::new();
    child.stderr.take().unwrap().read_to_string(&mut e).unwrap();
    assert_eq!(code, Some(2), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    assert!(e.contains("cannot listen on") && e.contains(&addr), "{e}");
}

#[test]
fn with_no_test_running_the_scope_says_it_waits() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let s = scope(&[
        "--runs",
        dir.path().to_str().unwrap(),
        "--ipc-prefix",
        "scope_idle_",
    ]);
    let snapshot: serde_json::Value = serde_json::from_str(&get(s.port, "/snapshot.json")).unwrap();
    assert_eq!(snapshot["live"], false);
    assert!(
        snapshot["status"]
            .as_str()
            .unwrap()
            .contains("no test running"),
        "{snapshot}"
    );
    assert!(get(s.port, "/").contains("<div id=\"status\""));
    assert!(
        get(s.port, "/uPlot.min.js").len() > 40_000,
        "uPlot is served from the binary"
    );
}

#[test]
fn a_page_naming_another_host_is_refused() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let s = scope(&[
        "--runs",
        dir.path().to_str().unwrap(),
        "--ipc-prefix",
        "scope_hosts_",
    ]);
    let port = s.port;
    let ask = |host: &str, extra: &str| {
        request(
            port,
            format!(
                "GET /snapshot.json HTTP/1.1\r\nHost: {host}\r\n{extra}Connection: close\r\n\r\n"
            )
            .as_bytes(),
        )
    };
    // DNS rebinding: another site's name, resolved to this host, reads nothing of the test.
    for host in [
        "evil.attacker.example",
        &format!("evil.attacker.example:{port}"),
    ] {
        let (code, body) = ask(host, "");
        assert_eq!(code, 421, "{host}: {body}");
        assert!(body.contains(&format!("Host: {host}")), "says why: {body}");
        assert!(
            !body.contains("scope_hosts_") && !body.contains("\"status\""),
            "{body}"
        );
    }
    let (code, body) = request(port, b"GET / HTTP/1.1\r\nConnection: close\r\n\r\n");
    assert_eq!(code, 421, "no Host: {body}");
    let (code, body) = ask(
        &format!("127.0.0.1:{port}"),
        "Origin: http://evil.attacker.example\r\n",
    );
    assert_eq!(code, 403, "a foreign page's fetch: {body}");
    assert!(body.contains("evil.attacker.example"), "{body}");
    for host in [format!("localhost:{port}"), "localhost:9999".into()] {
        let (code, body) = ask(&host, &format!("Origin: http://{host}\r\n"));
        assert_eq!(code, 200, "{host}: {body}");
        assert!(body.contains("scope_hosts_"), "{body}");
    }

    // The same in a browser whose resolver maps the attacker's name to this host.
    let Some(chromium) = chromium() else { return };
    let dom = browser_at(
        &chromium,
        &format!("http://evil.attacker.example:{port}/"),
        &[
            "--dump-dom",
            "--host-resolver-rules=MAP evil.attacker.example 127.0.0.1",
        ],
    );
    assert!(dom.contains("the scope answers to"), "{dom}");
    assert!(!dom.contains("id=\"status\""), "the page was served: {dom}");
}

#[test]
fn requests_and_clients_are_bounded() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let s = scope(&[
        "--runs",
        dir.path().to_str().unwrap(),
        "--ipc-prefix",
        "scope_bounds_",
        "--max-clients",
        "3",
    ]);
    let port = s.port;
    let host = format!("Host: 127.0.0.1:{port}\r\n");

    // A head past 16 KiB: 431, whatever follows (here up to 100 MB that the scope never reads).
    let (code, body) = request(
        port,
        format!(
            "GET / HTTP/1.1\r\n{host}X-Big: {}\r\n\r\n",
            "a".repeat(20_000)
        )
        .as_bytes(),
    );
    assert_eq!(code, 431, "{body}");
    assert!(body.contains("16384"), "{body}");
    let mut c = TcpStream::connect(("127.0.0.1", port)).unwrap();
    let mut reader = c.try_clone().unwrap();
    let head = format!("GET / HTTP/1.1\r\n{host}X-Big: ");
    let writer = std::thread::spawn(move || {
        let chunk = vec![b'a'; 1 << 20];
        let mut sent = c.write_all(head.as_bytes()).map_or(0, |_| head.len());
        while sent < 100 << 20 && c.write_all(&chunk).is_ok() {
            sent += chunk.len();
        }
        sent
    });
    let mut text = String::new();
    let _ = reader.read_to_string(&mut text);
    assert!(text.starts_with("HTTP/1.1 431 "), "{text:?}");
    let sent = writer.join().unwrap();
    assert!(
        sent < 100 << 20,
        "the scope read the whole 100 MB head: {sent}"
    );

    // 1,000 pipelined requests on one connection: answered one by one, in order.
    let mut c = TcpStream::connect(("127.0.0.1", port)).unwrap();
    let mut reader = c.try_clone().unwrap();
    let h = host.clone();
    let writer = std::thread::spawn(move || {
        for i in 0..1000 {
            let close = if i == 999 {
                "Connection: close\r\n"
            } else {
                ""
            };
            write!(c, "GET /snapshot.json HTTP/1.1\r\n{h}{close}\r\n").unwrap();
        }
    });
    let mut all = Vec::new();
    reader.read_to_end(&mut all).unwrap();
    writer.join().unwrap();
    let text = String::from_utf8_lossy(&all);
    assert_eq!(text.matches("HTTP/1.1 200 OK\r\n").count(), 1000);

    drop(reader);
    let peak = peak_rss(s.child.id());
    assert!(peak < 64 << 20, "the scope's peak RSS: {} MB", peak >> 20);

    // A scope of its own, so that no connection above still holds a slot: three clients
    // connected (idle) fill --max-clients 3, and the fourth is refused, saying why.
    drop(s);
    let s = scope(&[
        "--runs",
        dir.path().to_str().unwrap(),
        "--ipc-prefix",
        "scope_bounds_",
        "--max-clients",
        "3",
    ]);
    let port = s.port;
    let host = format!("Host: 127.0.0.1:{port}\r\n");
    let idle: Vec<TcpStream> = (0..3)
        .map(|_| TcpStream::connect(("127.0.0.1", port)).unwrap())
        .collect();
    let ask = format!("GET /snapshot.json HTTP/1.1\r\n{host}Connection: close\r\n\r\n");
    let (code, body) = request(port, ask.as_bytes());
    assert_eq!(code, 503, "{body}");
    assert!(body.contains("--max-clients"), "{body}");
    drop(idle);
    let start = Instant::now();
    while request(port, ask.as_bytes()).0 != 200 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the slots were never freed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_long_run_is_read_in_bounded_memory() {
    let _bench = bench();
    // About 150 MB of samples.csv (some 100 s at 4096 Hz in 400-byte rows): read whole, it would
    // take twice that; the scope reads its tail and a stride of its rows.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("long");
    std::fs::create_dir(&run).unwrap();
    let n: u64 = 450_000;
    let fs = 4096.0;
    {
        let mut w =
            std::io::BufWriter::new(std::fs::File::create(run.join("samples.csv")).unwrap());
        writeln!(w, "{}", rths_results::columns::SAMPLES_HEADER).unwrap();
        for k in 0..n {
            let t = k as f64 / fs;
            let x = (t * 7.3).sin() * 12.345678901234567;
            // a1 grows by 10 % over the run: its chart shows 0 → 10 (%).
            let a1 = 2.0e-3 * (1.0 + 0.1 * k as f64 / (n - 1) as f64);
            writeln!(
                w,
                "{t},{x},{x},{x},{x},{x},{x},{x},1,{a1},3.0000000001e-7,0.0000000123456789,{x},{x},{x},{x},{x},{x},{x},0"
            )
            .unwrap();
        }
    }
    let size = std::fs::metadata(run.join("samples.csv")).unwrap().len();
    assert!(size > 140 << 20, "{size}");
    let s = scope(&[run.to_str().unwrap(), "--ipc-prefix", "scope_long_"]);
    let start = Instant::now();
    let snap = loop {
        let snap = snapshot(s.port);
        if snap["rows"] == n {
            break snap;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "{}",
            snap["rows"]
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(snap["skimmed"], true);
    assert_eq!(snap["tick"], n - 1, "the last row's tick, from its time");
    let coarse = snap["coarse"]["t"].as_array().unwrap();
    assert!(
        coarse.len() <= 8192 && coarse.len() > 1000,
        "{}",
        coarse.len()
    );
    assert_eq!(coarse[0], 0.0);
    let last_t = (n - 1) as f64 / fs;
    assert!(coarse.last().unwrap().as_f64().unwrap() > last_t - 1.0);
    let fine = snap["fine"]["t"].as_array().unwrap();
    assert!(fine[0].as_f64().unwrap() <= last_t - 9.9, "the last 10 s");
    let a1 = snap["coarse"]["cols"][8].as_array().unwrap();
    assert!(
        (a1.last().unwrap().as_f64().unwrap() - 10.0).abs() < 0.1,
        "a1 in %"
    );
    assert_eq!(snap["a_start"][1], 2.0e-3);
    let body = get(s.port, "/snapshot.json");
    assert!(
        body.len() < 4 << 20,
        "a page's first event: {} bytes",
        body.len()
    );
    let peak = peak_rss(s.child.id());
    assert!(
        peak < 64 << 20,
        "the scope's peak RSS: {} MB for {} MB",
        peak >> 20,
        size >> 20
    );
}

/// `rths simulate --config CONFIG --duration 8` into `dir/name`, served by a scope given that run
/// directory: the scope and its snapshot once it read the run whole (its summary with it).
fn served_simulation(dir: &Path, config: &str, name: &str) -> (Scope, serde_json::Value) {
    let run = dir.join(name);
    let o = rths(&[
        "simulate",
        "--config",
        config,
        "--duration",
        "8",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{config}: {}", stderr(&o));
    let s = scope(&[
        run.to_str().unwrap(),
        "--ipc-prefix",
        &format!("scope_{name}_"),
    ]);
    let start = Instant::now();
    let snap = loop {
        let snap = snapshot(s.port);
        if snap["summary"].is_object() {
            break snap;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "{snap}");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(snap["rows"], rows(&run), "{name}: every row read");
    (s, snap)
}

/// The snapshot's sync column `name` (as its `sync_columns` names them), null as NaN.
fn sync_column(snap: &serde_json::Value, name: &str) -> Vec<f64> {
    let i = snap["sync_columns"]
        .as_array()
        .unwrap()
        .iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no {name} in {}", snap["sync_columns"]));
    snap["sync"]["cols"][i]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap_or(f64::NAN))
        .collect()
}

/// The signed area the path (x, y) sweeps (the shoelace sum), and that of its bounding box.
fn swept_area(x: &[f64], y: &[f64]) -> (f64, f64) {
    let a: f64 = (1..x.len())
        .map(|i| x[i - 1] * y[i] - x[i] * y[i - 1])
        .sum::<f64>()
        / 2.0;
    let span = |v: &[f64]| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    (a, span(x) * span(y))
}

#[test]
fn the_page_shows_the_loop_of_a_hysteretic_specimen_and_none_for_a_linear_one() {
    let _bench = bench();
    let chromium = chromium();
    let dir = tempfile::tempdir().unwrap();
    const TITLE: &str = "specimen hysteresis: f_r against x_e";

    // A hysteretic specimen: f_r and x_e travel in the snapshot, finite, and sweep a loop.
    let (hy, snap) = served_simulation(dir.path(), "configs/hysteretic.toml", "hysteretic");
    assert_eq!(snap["specimen"], "hysteretic", "{}", snap["sync_columns"]);
    let (x_e, f_r) = (sync_column(&snap, "x_e"), sync_column(&snap, "f_r"));
    // 8 s at 4096 Hz, a point every 32 rows.
    assert_eq!(x_e.len(), f_r.len());
    assert!(x_e.len() > 1000, "{}", x_e.len());
    assert!(
        x_e.iter().chain(&f_r).all(|v| v.is_finite()),
        "f_r and x_e finite in every point"
    );
    assert!(
        f_r.iter().any(|&f| f > 0.1) && f_r.iter().any(|&f| f < -0.1),
        "f_r goes both ways"
    );
    let (area, bbox) = swept_area(&x_e, &f_r);
    assert!(
        area.abs() > 0.05 * bbox,
        "a loop: it sweeps {area} of a box of {bbox} (kN mm)"
    );
    if let Some(c) = &chromium {
        let dom = browser(c, hy.port, &["--dump-dom"]);
        let panel = &tags_with(&dom, "id=\"loop-box\"")[0];
        assert_eq!(panel["data-specimen"], "hysteretic", "{panel:?}");
        assert_eq!(panel["data-shown"], "true", "{panel:?}");
        assert_eq!(
            panel["data-points"],
            x_e.len().to_string(),
            "every point drawn: {panel:?}"
        );
        let (lo, hi) = panel["data-range-x"].split_once(',').unwrap();
        assert!(lo.parse::<f64>().unwrap() < 0.0 && hi.parse::<f64>().unwrap() > 0.0);
        assert!(dom.contains(TITLE), "the loop's chart is on the page");
        let none = &tags_with(&dom, "id=\"loop-none\"")[0];
        assert!(none["style"].contains("display: none"), "{none:?}");
    }
    drop(hy);

    // A linear specimen: f_r is finite but k x_e, a line: the page says there is no loop.
    let (lin, snap) = served_simulation(dir.path(), "configs/paper.toml", "linear");
    assert_eq!(snap["specimen"], "linear");
    let (x_e, f_r) = (sync_column(&snap, "x_e"), sync_column(&snap, "f_r"));
    assert!(x_e.len() > 1000 && f_r.iter().all(|f| f.is_finite()));
    let (area, bbox) = swept_area(&x_e, &f_r);
    assert!(area.abs() < 0.01 * bbox, "a line: {area} of {bbox}");
    if let Some(c) = &chromium {
        let dom = browser(c, lin.port, &["--dump-dom"]);
        let panel = &tags_with(&dom, "id=\"loop-box\"")[0];
        assert_eq!(panel["data-specimen"], "linear", "{panel:?}");
        assert_eq!(panel["data-shown"], "false", "{panel:?}");
        assert_eq!(panel["data-points"], "0", "{panel:?}");
        assert!(!dom.contains(TITLE), "no loop chart");
        let at = dom.find("id=\"loop-none\"").unwrap();
        assert!(
            dom[at..].contains(">linear specimen: no loop"),
            "{}",
            &dom[at..at + 200]
        );
    }
}
