//! `rths scope`: a live scope in the browser, a process outside the real-time ring.
//!
//! It reads what the daemons already publish (their telemetry over iceoryx2, about ten messages a
//! second each) and the `samples.csv` the controller's writer already writes, and serves a read-only
//! page on 127.0.0.1 (by default): strip charts, the synchronisation subspace plots, the specimen's
//! hysteresis loop (f_r against x_e, for a hysteretic specimen), each daemon's state and latency
//! histograms, the test's state and its stop reason. The page has no controls; a slow, absent or
//! killed scope changes nothing in the test.
//!
//! - [`source`]: the telemetry and the run directory followed as it grows.
//! - [`server`]: the HTTP server, the page and its server-sent events.
//! - [`cpu`]: keeping the scope off the daemons' CPU.

pub mod cpu;
pub mod server;
pub mod source;

use crate::StudiesError;
use rths_model::safety::TestState;
use rths_runtime::buckets::{BUCKETS, Buckets};
use rths_runtime::ipc::{IpcError, Receiver, Role, TELEMETRY, TelemetryMsg, node};
use serde_json::{Value, json};
use source::{CHANNELS, Daemons, Run, Series, check_run_dir, locked_run, newest_run};
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};

/// What the scope watches and where it listens.
#[derive(Debug, Clone)]
pub struct ScopeArgs {
    /// A run directory to show (finished or growing); none: follow the prefix's next test.
    pub run: Option<PathBuf>,
    /// Where run.sh puts run directories, for finding the running test's.
    pub runs: PathBuf,
    /// Prefix of the test's iceoryx2 resources.
    pub ipc_prefix: String,
    /// Address to listen on, host:port.
    pub listen: String,
    /// Connections served at once (more get 503).
    pub max_clients: usize,
    /// Other names the scope answers as (the `Host` of a request), `name` or `name:port`.
    pub allow_hosts: Vec<String>,
}

/// Why the scope could not start: bad input (exit 2, [`ScopeError::is_input`]) or iceoryx2 (exit
/// 1).
#[derive(Debug, thiserror::Error)]
pub enum ScopeError {
    /// The `--listen` address is not host:port.
    #[error("--listen {listen}: not an address host:port ({source})")]
    Address {
        /// The address as given.
        listen: String,
        /// Why it does not parse.
        #[source]
        source: std::net::AddrParseError,
    },
    /// The run directory is not one to follow, or the server could not listen or start.
    #[error(transparent)]
    Input(#[from] StudiesError),
    /// iceoryx2 refused.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

impl ScopeError {
    /// Whether this is bad input (the arguments, the run directory, the address) rather than the
    /// system refusing.
    pub fn is_input(&self) -> bool {
        !matches!(self, ScopeError::Ipc(_))
    }
}

/// How often the scope reads its sources.
const POLL: Duration = Duration::from_millis(100);
/// A samples.csv changed this recently belongs to the test that is running.
const FRESH: Duration = Duration::from_secs(5);
/// Seconds of the last-seconds charts.
const RECENT_S: f64 = 10.0;

/// Everything the page shows, shared between the reader and the server's threads.
#[derive(Debug)]
pub struct Scope {
    /// The iceoryx2 prefix, named on the page.
    pub prefix: String,
    /// Whether the run directory was given (then it is never swapped for another).
    pub fixed: bool,
    /// The run directory followed, if any.
    pub run: Option<Run>,
    /// Bumped whenever another run directory is followed, so that pages start afresh.
    pub generation: u64,
    /// The daemons' telemetry.
    pub daemons: Daemons,
    /// A problem reading the run directory, shown on the page.
    pub error: Option<String>,
    /// The CPUs the scope started with, and what it did about the daemons' CPU.
    pub cpus: Cpus,
}

/// The scope's CPUs: those it started with, and those it runs on now, off the daemons' CPU.
#[derive(Debug, Clone, Default)]
pub struct Cpus {
    /// The CPUs the scope may run on at its start.
    pub start: BTreeSet<usize>,
    /// The daemons' CPU as the followed run's config.toml names it.
    pub daemons: Option<usize>,
    /// The CPUs it runs on now (the start's, less the daemons').
    pub now: BTreeSet<usize>,
    /// Why it could not keep off the daemons' CPU.
    pub warning: Option<String>,
}

impl Cpus {
    /// Keeps the scope's threads off `daemons_cpu` (none: back to the CPUs it started with).
    fn follow(&mut self, daemons_cpu: Option<usize>) {
        if daemons_cpu == self.daemons && !self.now.is_empty() {
            return;
        }
        self.daemons = daemons_cpu;
        self.warning = None;
        match cpu::avoid(&self.start, daemons_cpu) {
            cpu::Avoid::Nothing => {
                if self.now != self.start {
                    cpu::restrict(&self.start);
                }
                self.now = self.start.clone();
            }
            cpu::Avoid::Done(now) => self.now = now,
            cpu::Avoid::Cannot(why) => {
                eprintln!("warning: {why}");
                self.warning = Some(why);
                self.now = cpu::allowed();
            }
        }
    }
}

/// The CPU the daemons of a run are pinned to, from its config.toml (`[realtime] cpu`).
fn daemons_cpu(run: &std::path::Path) -> Option<usize> {
    rths_model::config::Config::load(&run.join("config.toml"))
        .ok()?
        .realtime
        .cpu
}

/// Where a page is in the streams: generation, fine, coarse and sync points it has.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Cursor {
    /// The generation the page's points belong to.
    pub generation: u64,
    /// Points of the last-seconds charts it has.
    pub fine: usize,
    /// Points of the whole-test charts it has.
    pub coarse: usize,
    /// Points of the subspace plots it has.
    pub sync: usize,
}

impl Cursor {
    /// Reads an SSE `Last-Event-ID` ("generation.fine.coarse.sync").
    pub fn parse(s: &str) -> Option<Self> {
        let v: Vec<usize> = s
            .split('.')
            .map(|x| x.parse().ok())
            .collect::<Option<_>>()?;
        match v[..] {
            [g, fine, coarse, sync] => Some(Cursor {
                generation: g as u64,
                fine,
                coarse,
                sync,
            }),
            _ => None,
        }
    }

    /// The SSE event id of this cursor.
    pub fn id(&self) -> String {
        format!(
            "{}.{}.{}.{}",
            self.generation, self.fine, self.coarse, self.sync
        )
    }
}

/// The points of `s` from index `from` of its stream (points dropped from its front are gone).
fn slice(s: &Series, from: usize) -> Value {
    let from = from.saturating_sub(s.base).min(s.len());
    json!({
        "t": &s.t[from..],
        "cols": s.cols.iter().map(|c| &c[from..]).collect::<Vec<_>>(),
    })
}

fn role_entry(role: Role, latest: &Option<(TelemetryMsg, Instant)>, now: Instant) -> Value {
    let Some((m, at)) = latest else {
        return json!({ "name": role.name(), "seen": false });
    };
    let mut v = json!({
        "name": role.name(),
        "seen": true,
        "state": TestState::from_code(m.state).name(),
        "tick": m.tick,
        "ticks_total": m.ticks_total,
        "age_s": now.duration_since(*at).as_secs_f64(),
        "compute_us": m.compute_us,
    });
    if role == Role::PlantSim {
        v["late_ticks"] = json!(m.late_ticks);
        v["skipped_ticks"] = json!(m.skipped_ticks);
        v["max_consecutive_misses"] = json!(m.max_consecutive_misses);
        v["wake_us"] = json!(m.wake_us);
        v["ring_us"] = json!(m.ring_us);
    }
    if role == Role::Controller {
        v["running_pct"] = json!(m.running_pct.map(|x| x.is_finite().then_some(x)));
    }
    v
}

impl Scope {
    /// Whether the page should show telemetry: not for a finished run given on the command line
    /// (whatever runs on the prefix now is another test).
    fn telemetry_applies(&self) -> bool {
        !(self.fixed && self.run.as_ref().is_some_and(|r| r.summary.is_some()))
    }

    /// One update for a page at `cursor` (none: a new page), and the cursor after it.
    pub fn event(&self, cursor: Option<Cursor>, now: Instant) -> (Value, Cursor) {
        let fresh = cursor.is_none_or(|c| c.generation != self.generation);
        let c = cursor.filter(|_| !fresh).unwrap_or_default();
        let use_telemetry = self.telemetry_applies();
        let live = use_telemetry && self.daemons.live(now);
        let plant = self.daemons.plant().filter(|_| use_telemetry).copied();
        let mut out = json!({
            "generation": self.generation,
            "reset": fresh,
            "prefix": self.prefix,
            "live": live,
            "channels": CHANNELS,
        });
        let summary = self.run.as_ref().and_then(|r| r.summary.as_ref());
        // One source for the header's state and the daemons table: the telemetry while the
        // daemons speak, or when they fell silent with no summary to say how the test ended;
        // else the summary.
        let from_telemetry = use_telemetry
            && (live || summary.is_none())
            && self.daemons.latest.iter().any(Option::is_some);
        out["source"] = match (from_telemetry, summary) {
            (true, _) => json!("telemetry"),
            (false, Some(_)) => json!("summary"),
            (false, None) => Value::Null,
        };
        let status = match (&self.run, live, summary) {
            (_, true, _) => "test running".to_string(),
            (Some(_), false, Some(s)) => format!(
                "finished: {}",
                s["stop_reason"]
                    .as_str()
                    .or(s["status"].as_str())
                    .unwrap_or("?")
            ),
            (Some(_), false, None) if self.fixed => "no test writing to this run directory".into(),
            (Some(_), false, None) => "the test has stopped (its daemons fell silent)".into(),
            (None, _, _) => format!("no test running on prefix {}; waiting for one", self.prefix),
        };
        out["status"] = json!(status);
        out["error"] = json!(self.error);
        let mut next = Cursor {
            generation: self.generation,
            ..c
        };
        if let Some(run) = &self.run {
            // A new page gets the last seconds of the fine points (an even index: pairs stay whole).
            let fine_from = if fresh {
                let cut = run.last_t - RECENT_S;
                run.fine.base + (run.fine.t.partition_point(|&t| t < cut) & !1)
            } else {
                c.fine
            };
            out["run"] = json!(run.dir.display().to_string());
            out["a_start"] = json!(run.a_start);
            out["skimmed"] = json!(run.skimmed);
            out["rows"] = json!(run.rows);
            out["last_t"] = json!(run.last_t);
            out["fine"] = slice(&run.fine, fine_from);
            out["coarse"] = slice(&run.coarse, c.coarse);
            out["sync"] = slice(&run.sync, c.sync);
            out["sync_columns"] = json!(source::SYNC_COLUMNS);
            out["specimen"] = json!(run.specimen.name());
            next.fine = run.fine.end();
            next.coarse = run.coarse.end();
            next.sync = run.sync.end();
            if let Some(s) = summary {
                out["summary"] = json!({
                    "stop_reason": s["stop_reason"],
                    "status": s["status"],
                    "test_state": s["test_state"],
                    "complete": s["complete"],
                    "incomplete_reason": s["incomplete_reason"],
                    "errors": s["errors"],
                    "trip": s["trip"],
                    "ticks": s["ticks"],
                    "fs_hz": s["fs_hz"],
                    "late_ticks": s["late_ticks"],
                    "skipped_ticks": s["skipped_ticks"],
                    "max_consecutive_misses": s["max_consecutive_misses"],
                    "ring_us": s["ring_us"],
                    "wake_us": s["wake_us"],
                    "compute_us": s["compute_us"],
                    "j2_pct": s["j2_pct"],
                    "a2_pct": s["a2_pct"],
                    "compensator": s["compensator"],
                    "test": s["test"],
                });
            }
        }
        // The tick shown: the clock's while it runs, else the last row read.
        let tick = match (plant, &self.run) {
            (Some(p), _) if live => Some(p.tick),
            (_, Some(r)) if r.rows > 0 => Some(r.rows - 1),
            (Some(p), None) => Some(p.tick),
            _ => None,
        };
        out["tick"] = json!(tick);
        // The clock's state (plant-sim's row of the table), else the first daemon heard.
        let state = if from_telemetry {
            [
                Role::PlantSim,
                Role::Controller,
                Role::NumericalSubstructure,
            ]
            .iter()
            .find_map(|&r| self.daemons.latest[r as usize])
            .map(|(m, _)| TestState::from_code(m.state).name())
        } else {
            summary.and_then(|s| s["test_state"].as_str())
        };
        out["state"] = json!(state);
        out["cpus"] = json!({
            "scope": self.cpus.now,
            "daemons": self.cpus.daemons,
            "warning": self.cpus.warning,
        });
        if from_telemetry {
            out["daemons"] = Value::Array(
                Role::ALL
                    .iter()
                    .map(|&r| role_entry(r, &self.daemons.latest[r as usize], now))
                    .collect(),
            );
            out["misses"] = json!(self.daemons.misses);
            let hist = |f: fn(&TelemetryMsg) -> &Buckets, r: Role| {
                self.daemons.latest[r as usize]
                    .as_ref()
                    .map(|(m, _)| f(m).counts.to_vec())
            };
            out["hist"] = json!({
                "edges_us": (0..=BUCKETS).map(|i| Buckets::lower_edge_ns(i) / 1e3).collect::<Vec<_>>(),
                "ring": hist(|m| &m.ring_hist, Role::PlantSim),
                "wake": hist(|m| &m.wake_hist, Role::PlantSim),
                "compute": Role::ALL.iter().map(|&r| (r.name().to_string(), json!(hist(|m| &m.compute_hist, r)))).collect::<serde_json::Map<_, _>>(),
            });
            if let Some(p) = plant {
                out["fs_hz"] = json!(p.fs_hz);
                out["ticks_total"] = json!(p.ticks_total);
            }
        }
        (out, next)
    }

    /// Reads the sources once: the telemetry that came (`msgs`) and what the run directory grew by.
    pub fn poll(&mut self, msgs: &[TelemetryMsg], runs: &std::path::Path, now: Instant) {
        for m in msgs {
            self.daemons.update(*m, now);
        }
        if !self.fixed && self.daemons.live(now) {
            let since = SystemTime::now() - FRESH;
            // The run the prefix's lock names (wherever --out put it), else the newest under runs/.
            if let Some(dir) = locked_run(&self.prefix, since).or_else(|| newest_run(runs, since))
                && self.run.as_ref().is_none_or(|r| r.dir != dir)
            {
                self.cpus.follow(daemons_cpu(&dir));
                self.run = Some(Run::new(dir));
                self.generation += 1;
                self.error = None;
            }
        }
        if let Some(run) = self.run.as_mut() {
            match run.poll() {
                Ok(_) => {}
                Err(e) => self.error = Some(e.to_string()),
            }
            if run.take_reshaped() {
                // The whole-test points were thinned: pages take them afresh.
                self.generation += 1;
            }
        }
    }
}

/// Runs the scope until killed: checks the arguments, listens, then reads its sources ten times a
/// second.
pub fn run(args: &ScopeArgs) -> Result<(), ScopeError> {
    if let Some(dir) = &args.run {
        check_run_dir(dir)?;
    }
    let addr: std::net::SocketAddr = args.listen.parse().map_err(|source| ScopeError::Address {
        listen: args.listen.clone(),
        source,
    })?;
    // Before any thread starts, so that all inherit it: the scope yields to everything else.
    if !cpu::lower_priority() {
        eprintln!("warning: the scope could not lower its priority (nice)");
    }
    let mut cpus = Cpus {
        start: cpu::allowed(),
        ..Cpus::default()
    };
    cpus.now = cpus.start.clone();
    let scope = Arc::new(Mutex::new(Scope {
        prefix: args.ipc_prefix.clone(),
        fixed: args.run.is_some(),
        run: args.run.clone().map(Run::new),
        generation: 1,
        daemons: Daemons::default(),
        error: None,
        cpus,
    }));
    let options = server::Options {
        max_clients: args.max_clients,
        allow_hosts: args.allow_hosts.clone(),
    };
    let server = server::serve(addr, scope.clone(), options)?;
    let addr = server.addr;
    let node = node("scope", &args.ipc_prefix)?;
    let rx: Receiver<TelemetryMsg> = Receiver::open(&node, TELEMETRY)?;
    if !addr.ip().is_loopback() {
        eprintln!(
            "warning: the scope listens on {addr}, reachable from other hosts; it is read-only but \
             shows the test to anyone who can connect (a browser must name it as {addr}, or as a \
             name given with --allow-host)"
        );
    }
    // The address bound, with the port the system chose for port 0.
    eprintln!("rths scope: http://{addr}/ (Ctrl-C to quit)");
    if let Some(dir) = &args.run {
        let c = daemons_cpu(dir);
        lock(&scope).cpus.follow(c);
    }
    let mut msgs = Vec::with_capacity(64);
    loop {
        msgs.clear();
        while let Ok(Some(m)) = rx.try_recv() {
            msgs.push(m);
        }
        let now = Instant::now();
        lock(&scope).poll(&msgs, &args.runs, now);
        std::thread::sleep(POLL);
    }
}

fn lock(scope: &Mutex<Scope>) -> std::sync::MutexGuard<'_, Scope> {
    scope.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursors_round_trip_and_reject_junk() {
        let c = Cursor {
            generation: 3,
            fine: 10,
            coarse: 2,
            sync: 7,
        };
        assert_eq!(Cursor::parse(&c.id()), Some(c));
        assert_eq!(Cursor::parse("1.2.3"), None);
        assert_eq!(Cursor::parse("a.b.c.d"), None);
    }

    #[test]
    fn with_nothing_running_the_page_says_it_waits() {
        let s = Scope {
            prefix: "bench_".into(),
            fixed: false,
            run: None,
            generation: 1,
            daemons: Daemons::default(),
            error: None,
            cpus: Cpus::default(),
        };
        let (v, _) = s.event(None, Instant::now());
        assert_eq!(v["live"], false);
        assert!(v["status"].as_str().unwrap().contains("no test running"));
        assert!(v["tick"].is_null());
    }

    /// A test that ended with its summary while plant-sim's last message still said "running":
    /// the header and the daemons table both tell the summary, and both the telemetry while the
    /// daemons speak.
    #[test]
    fn the_header_and_the_table_tell_one_source() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("samples.csv"),
            format!("{}\n", rths_results::columns::SAMPLES_HEADER),
        )
        .unwrap();
        std::fs::write(
            dir.path().join("summary.json"),
            r#"{"stop_reason":"stopped","test_state":"done","ticks":158261}"#,
        )
        .unwrap();
        let mut run = Run::new(dir.path().to_path_buf());
        run.poll().unwrap();
        let t0 = Instant::now();
        let mut s = Scope {
            prefix: "bench_".into(),
            fixed: false,
            run: Some(run),
            generation: 1,
            daemons: Daemons::default(),
            error: None,
            cpus: Cpus::default(),
        };
        s.daemons.update(
            TelemetryMsg {
                role: Role::PlantSim as u32,
                state: TestState::Running as u32,
                tick: 158_260,
                ticks_total: 168_674,
                fs_hz: 4096.0,
                ..TelemetryMsg::default()
            },
            t0,
        );
        let (live, _) = s.event(None, t0 + Duration::from_millis(100));
        assert_eq!(live["source"], "telemetry");
        assert_eq!(live["state"], "running");
        assert_eq!(
            live["daemons"][0]["state"], "running",
            "{}",
            live["daemons"]
        );
        let (after, _) = s.event(None, t0 + Duration::from_secs(5));
        assert!(after["status"].as_str().unwrap().starts_with("finished"));
        assert_eq!(after["source"], "summary");
        assert_eq!(after["state"], "done");
        assert!(
            after["daemons"].is_null(),
            "no stale telemetry beside the summary"
        );
    }
}
