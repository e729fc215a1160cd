//! `rths monitor`: a terminal view of a running test from the daemons' telemetry, and of the last
//! finished run when none is running.

use crate::StudiesError;
use rths_model::safety::TestState;
use rths_results::summary::Summary;
use rths_runtime::ipc::{IpcError, Receiver, Role, TELEMETRY, TelemetryMsg, node};
use rths_runtime::run_dir::RealtimeSummary;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The latest telemetry of each daemon and when it came.
#[derive(Debug, Default, Clone)]
pub struct View {
    latest: [Option<(TelemetryMsg, Instant)>; 3],
}

/// Telemetry older than this means the daemon is gone.
const STALE: Duration = Duration::from_secs(2);

fn state_name(code: u32) -> &'static str {
    TestState::from_code(code).name()
}

impl View {
    /// Takes one telemetry message.
    pub fn update(&mut self, m: TelemetryMsg, at: Instant) {
        if let Some(slot) = self.latest.get_mut(m.role as usize) {
            *slot = Some((m, at));
        }
    }

    /// Whether any daemon spoke recently.
    pub fn live(&self, now: Instant) -> bool {
        self.latest
            .iter()
            .flatten()
            .any(|(_, t)| now.duration_since(*t) < STALE)
    }

    /// The screen: the test's progress, misses, latency percentiles, compute times, running J2/A2.
    pub fn render(&self, now: Instant) -> String {
        let mut s = String::new();
        let plant = self.latest[Role::PlantSim as usize].map(|(m, _)| m);
        let controller = self.latest[Role::Controller as usize].map(|(m, _)| m);
        for role in Role::ALL {
            let line = match self.latest[role as usize] {
                Some((m, t)) => {
                    let age = now.duration_since(t).as_secs_f64();
                    let stale = if age > STALE.as_secs_f64() {
                        format!(" (silent for {age:.0} s)")
                    } else {
                        String::new()
                    };
                    format!(
                        "{:<24} {:<9} tick {:>7}   compute last {:>7.2} µs  max {:>8.2} µs{stale}",
                        role.name(),
                        state_name(m.state),
                        m.tick,
                        m.compute_us[0],
                        m.compute_us[1]
                    )
                }
                None => format!("{:<24} not seen", role.name()),
            };
            let _ = writeln!(s, "{line}");
        }
        if let Some(p) = plant {
            let total = p.ticks_total.max(1);
            let _ = writeln!(
                s,
                "\ntest time {:>8.3} s of {:.3} s  ({:.1} %)",
                p.tick as f64 / p.fs_hz,
                p.ticks_total as f64 / p.fs_hz,
                100.0 * p.tick as f64 / total as f64
            );
            let _ = writeln!(
                s,
                "misses    late {}  skipped {}  longest run {}",
                p.late_ticks, p.skipped_ticks, p.max_consecutive_misses
            );
            let row = |name: &str, v: [f64; 4]| {
                format!(
                    "{name:<9} p50 {:>8.2}  p99 {:>8.2}  p99.9 {:>8.2}  max {:>9.2} µs",
                    v[0], v[1], v[2], v[3]
                )
            };
            let _ = writeln!(s, "{}", row("wake-up", p.wake_us));
            let _ = writeln!(s, "{}", row("ring", p.ring_us));
        }
        if let Some(c) = controller {
            let [j2, a2] = c.running_pct;
            let line = if j2.is_finite() && a2.is_finite() {
                format!("running   J2 {j2:.3} %  A2 {a2:.3} %")
            } else {
                "running   J2 -  A2 - (the target has not moved yet)".to_string()
            };
            let _ = writeln!(s, "{line}");
        }
        s
    }
}

/// The newest run directory under `runs` that has a summary.
pub fn latest_run(runs: &Path) -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(runs)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.join("summary.json").is_file())
        .collect();
    dirs.sort_by_key(|p| {
        std::fs::metadata(p.join("summary.json"))
            .and_then(|m| m.modified())
            .ok()
    });
    dirs.pop()
}

/// The last run of the iceoryx2 prefix `prefix`: the newer of the one its launcher last named
/// (wherever its `--out` put it) and the newest under `runs`.
pub fn last_run(prefix: &str, runs: &Path) -> Option<PathBuf> {
    let summary_time = |d: &Path| {
        std::fs::metadata(d.join("summary.json"))
            .and_then(|m| m.modified())
            .ok()
    };
    let named = rths_runtime::prefix_lock::last_run(prefix).filter(|d| summary_time(d).is_some());
    match (named, latest_run(runs)) {
        (Some(a), Some(b)) => Some(if summary_time(&a) >= summary_time(&b) {
            a
        } else {
            b
        }),
        (a, b) => a.or(b),
    }
}

/// A run directory's summary in a few lines, or why there is none: a summary of the three daemons
/// (with the clock's timing and the test's outcome) or of `rths simulate`, read as typed, so that a
/// renamed field is a compile error here rather than a dash on the screen.
pub fn describe_run(dir: &Path) -> Result<String, StudiesError> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|source| StudiesError::Read {
        path: path.clone(),
        source,
    })?;
    let realtime = serde_json::from_str::<RealtimeSummary>(&text);
    let run = match &realtime {
        Ok(r) => r.run.clone(),
        Err(_) => serde_json::from_str::<Summary>(&text)
            .map_err(|source| StudiesError::NotSummary { path, source })?,
    };
    let f = |x: f64| {
        if x.is_finite() {
            format!("{x:.3}")
        } else {
            "-".to_string()
        }
    };
    let m = &run.metrics;
    let ending = match &realtime {
        Ok(r) => r.stop_reason.name(),
        Err(_) => run.status.into(),
    };
    let planned = realtime
        .as_ref()
        .ok()
        .and_then(|r| r.ticks_planned)
        .map_or(String::new(), |n| format!(" of {n}"));
    let mut s = format!(
        "{}\n  {} ({}), {ending}: {}{planned} ticks, J2 {} %, A2 {} %, tau_d {} ms, SNR {} dB, J4 {} %\n",
        dir.display(),
        run.test,
        run.compensator.name(),
        run.ticks,
        f(m.j2_pct),
        f(m.a2_pct),
        f(m.tau_d_ms),
        f(m.snr_db),
        f(m.j4_pct),
    );
    if let Some(b) = &run.benchmark {
        let v = b.values();
        let _ = writeln!(
            s,
            "  benchmark (Silva et al. 2020): J1 {} ms, J2-J9 {} %",
            f(v[0]),
            v[1..].iter().map(|&x| f(x)).collect::<Vec<_>>().join(" / ")
        );
    }
    let r = &run.realizability;
    let _ = writeln!(
        s,
        "  realizable: {} ({}); x_c peak {} mm against ±{} mm, {} clipped ticks, chatter {} mm rms",
        if r.realizable { "yes" } else { "NO" },
        r.reason,
        f(r.peak_x_c_mm),
        f(r.converter_range_mm),
        r.clipped_ticks,
        f(r.chatter_rms_mm),
    );
    for w in &run.warnings {
        let _ = writeln!(s, "  WARNING: {w}");
    }
    if run.pga_applied_mm_s2.is_finite() {
        let _ = writeln!(
            s,
            "  ground motion: peak {:.4} g ({:.1} mm/s²) applied, {} × the record's",
            run.pga_applied_g, run.pga_applied_mm_s2, run.pga_fraction
        );
    }
    let Ok(r) = realtime else {
        if let Some(t) = &run.trip {
            let _ = writeln!(s, "  tripped: {t}");
        }
        return Ok(s);
    };
    if let Some(c) = &r.clock {
        let _ = writeln!(
            s,
            "  late {} / skipped {} / longest run {}; ring p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1} µs; wake-up p99 {:.1} µs",
            c.late_ticks,
            c.skipped_ticks,
            c.max_consecutive_misses,
            c.ring_us.p50,
            c.ring_us.p99,
            c.ring_us.p999,
            c.ring_us.max,
            c.wake_us.p99,
        );
    }
    if let Some(c) = r
        .clock
        .as_ref()
        .filter(|c| c.rig_lost_readings.unwrap_or(0) > 0)
    {
        let _ = writeln!(
            s,
            "  rig readings lost and held: {} (longest run {})",
            c.rig_lost_readings.unwrap_or(0),
            c.rig_longest_lost_run.unwrap_or(0)
        );
    }
    if let Some(state) = r.test_state {
        let _ = writeln!(s, "  test state: {}", state.name());
    }
    if let Some(h) = r.safe_hold.as_ref().filter(|h| !h.complete) {
        let _ = writeln!(
            s,
            "  SAFE HOLD INCOMPLETE: the ramp ran {} of {} ticks; check the rig",
            h.ramp_ticks, h.planned_ticks
        );
    }
    if let Some(rec) = &r.recovery {
        let _ = writeln!(
            s,
            "  recovered: {} rows kept{}{}; the controller: {}",
            rec.rows_kept,
            match (rec.rig_commanded_ticks, rec.rows_lost) {
                (Some(m), Some(lost)) =>
                    format!(", the rig applied {m} commanded ticks ({lost} without a row)"),
                _ => String::new(),
            },
            if rec.torn_bytes_dropped > 0 {
                format!(", a torn row of {} bytes cut", rec.torn_bytes_dropped)
            } else {
                String::new()
            },
            rec.controller_end
        );
    }
    if !r.complete {
        let _ = writeln!(
            s,
            "  INCOMPLETE: {}",
            r.incomplete_reason.as_deref().unwrap_or("?")
        );
    }
    for (role, e) in &r.errors {
        let _ = writeln!(s, "  {}: {e}", role.name());
    }
    if let Some(t) = &r.run.trip {
        let _ = writeln!(s, "  tripped: {t}");
    }
    Ok(s)
}

/// Shows the telemetry of the iceoryx2 prefix `prefix` until interrupted (or once, with `once`).
pub fn run(prefix: &str, runs: &Path, once: bool, interval: Duration) -> Result<(), IpcError> {
    let node = node("monitor", prefix)?;
    let rx: Receiver<TelemetryMsg> = Receiver::open(&node, TELEMETRY)?;
    let mut view = View::default();
    let started = Instant::now();
    loop {
        let now = Instant::now();
        while let Some(m) = rx.try_recv()? {
            view.update(m, now);
        }
        let mut screen = String::new();
        if view.live(now) {
            screen += &view.render(now);
        } else {
            screen += "no test running";
            if view.latest.iter().flatten().any(|(m, _)| {
                matches!(
                    TestState::from_code(m.state),
                    TestState::Done | TestState::Latched
                )
            }) {
                screen += " (the last one has stopped)";
            }
            screen += "\n\n";
            if let Some(dir) = last_run(prefix, runs) {
                screen += "last run: ";
                screen += &describe_run(&dir).unwrap_or_else(|e| format!("{e}\n"));
            }
        }
        if once {
            // Give a running test one telemetry period to show itself.
            if !view.live(now) && started.elapsed() < Duration::from_millis(300) {
                std::thread::sleep(Duration::from_millis(50));
                continue;
            }
            crate::stdout::write(format_args!("{screen}"));
            return Ok(());
        }
        // Home the cursor and clear the screen, then redraw.
        crate::stdout::write(format_args!(
            "\x1b[H\x1b[2Jrths monitor: {prefix}, Ctrl-C to quit\n\n{screen}"
        ));
        crate::stdout::flush();
        // Nobody is watching any more (`rths monitor | head`): stop.
        if crate::stdout::closed() {
            return Ok(());
        }
        std::thread::sleep(interval);
    }
}
