//! `rths scope` in a real browser: headless Chromium opens the page during a test through the three
//! daemons and after it, and reads what the page shows (the status element's data attributes).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod common;
use common::{config, logs, rows, rths, run_sh_command, stderr};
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
}

impl Drop for Scope {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Starts `rths scope ARGS --listen 127.0.0.1:<free port>` and waits until it answers.
fn scope(args: &[&str]) -> Scope {
    let port = free_port();
    let child = Command::new(env!("CARGO_BIN_EXE_rths"))
        .arg("scope")
        .args(args)
        .args(["--listen", &format!("127.0.0.1:{port}")])
        .current_dir(common::root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rths scope starts");
    let mut s = Scope { child, port };
    let start = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        if let Some(status) = s.child.try_wait().unwrap() {
            let mut err = String::new();
            let _ = s.child.stderr.take().unwrap().read_to_string(&mut err);
            panic!("rths scope exited with {status}: {err}");
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the scope never listened"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    s
}

/// A plain GET of `path`, the response's body.
fn get(port: u16, path: &str) -> String {
    let mut c = TcpStream::connect(("127.0.0.1", port)).unwrap();
    write!(
        c,
        "GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    c.read_to_string(&mut text).unwrap();
    text.split_once("\r\n\r\n")
        .map(|(_, b)| b.to_string())
        .unwrap_or_default()
}

/// Chromium, if installed. In CI (CI=true) its absence fails the test; elsewhere the test is skipped.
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
        .arg(format!("http://127.0.0.1:{port}/?life_ms=0"))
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
    let Some(chromium) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    let runs = dir.path().join("runs");
    std::fs::create_dir(&runs).unwrap();
    let out = runs.join("live");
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
    let first = status(&browser(&chromium, live.port, &["--dump-dom"]));
    std::thread::sleep(Duration::from_millis(1500));
    let second = status(&browser(&chromium, live.port, &["--dump-dom"]));
    for s in [&first, &second] {
        assert_eq!(s["live"], "true", "{s:?}");
        assert_eq!(s["state"], "running", "{s:?}");
        for k in ["points-recent", "points-whole", "points-sync", "hist-ring"] {
            assert!(num(s, k) > 0, "{k} empty: {s:?}");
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
    let s = status(&browser(&chromium, after.port, &["--dump-dom"]));
    assert_eq!(s["live"], "false", "{s:?}");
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
