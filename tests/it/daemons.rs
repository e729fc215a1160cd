//! The three daemons over iceoryx2, driven through `scripts/run.sh` with the binaries of this
//! build.

use crate::common;
use crate::common::{
    bench, bin_dir, config, json, logs, root, rths, run_sh, run_sh_command, send_signal, stderr,
    wait_for_ticks, wait_within, write_config,
};
use rths_model::config::{Config, FaultStage, RigKind};
use std::process::Command;

/// Asserts that the three-process run in `out` wrote the same samples as the offline run in
/// `offline` (at least `min_bytes` of them), and returns both summaries.
fn same_samples(
    out: &std::path::Path,
    offline: &std::path::Path,
    min_bytes: usize,
    kind: &str,
) -> (serde_json::Value, serde_json::Value) {
    let (a, b) = (
        std::fs::read(out.join("samples.csv")).unwrap(),
        std::fs::read(offline.join("samples.csv")).unwrap(),
    );
    assert!(a.len() > min_bytes, "{kind}: samples.csv too short");
    assert!(
        a == b,
        "{kind}: three-process samples differ from rths simulate"
    );
    (
        json(&out.join("summary.json")),
        json(&offline.join("summary.json")),
    )
}

#[test]
fn three_processes_reproduce_the_offline_samples_byte_for_byte() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    for kind in ["none", "iff", "ambc"] {
        let out = dir.path().join(format!("rt-{kind}"));
        let o = run_sh(
            &[
                &cfg,
                "--compensator",
                kind,
                "--pacing",
                "free",
                "--duration",
                "6",
                "--seed",
                "11",
                "--out",
                out.to_str().unwrap(),
            ],
            &format!("eq{kind}_"),
        );
        assert!(
            o.status.success(),
            "{kind}: run.sh failed: {}\n{}",
            String::from_utf8_lossy(&o.stderr),
            logs(&out)
        );
        let offline = dir.path().join(format!("off-{kind}"));
        let s = rths(&[
            "simulate",
            "--config",
            &cfg,
            "--compensator",
            kind,
            "--duration",
            "6",
            "--seed",
            "11",
            "--out",
            offline.to_str().unwrap(),
        ]);
        assert!(s.status.success(), "{}", stderr(&s));
        let (rt, off) = same_samples(&out, &offline, 24_000 * 13, kind);
        for key in ["ticks", "j2_pct", "a2_pct", "tau_d_ms", "snr_db", "j4_pct"] {
            assert_eq!(rt[key], off[key], "{kind}: {key}");
        }
        assert_eq!(rt["stop_reason"], "completed");
        // The warnings the same through the daemons as offline, and run.sh's console gives the
        // realizability verdict and every warning.
        assert_eq!(rt["warnings"], off["warnings"], "{kind}");
        let console = String::from_utf8_lossy(&o.stdout);
        assert!(console.contains("  realizable: "), "{kind}: {console}");
        for w in rt["warnings"].as_array().into_iter().flatten() {
            let w = w.as_str().unwrap();
            assert!(
                console.contains(&format!("WARNING: {w}")),
                "{kind}: {w}: {console}"
            );
        }
        // A force-based summary has no J1-J9.
        assert!(rt.get("benchmark").is_none() && off.get("benchmark").is_none());
    }
}

#[test]
fn a_displacement_based_test_through_three_processes_reproduces_the_offline_samples() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let mut c = Config::load(&root().join("configs/benchmark-case1.toml")).unwrap();
    let r = &mut c.realtime;
    r.priorities = [0, 0, 0];
    r.lock_memory = false;
    r.hold_dma_latency = false;
    let cfg = write_config(dir.path(), "case1.toml", &c);
    for kind in ["iff", "ambc"] {
        let out = dir.path().join(format!("rt-{kind}"));
        let args = [
            &cfg,
            "--compensator",
            kind,
            "--duration",
            "7",
            "--seed",
            "3",
        ];
        let o = run_sh(
            &[
                &args[..],
                &["--pacing", "free", "--out", out.to_str().unwrap()],
            ]
            .concat(),
            &format!("disp{kind}_"),
        );
        assert!(
            o.status.success(),
            "{kind}: run.sh failed: {}\n{}",
            String::from_utf8_lossy(&o.stderr),
            logs(&out)
        );
        let offline = dir.path().join(format!("off-{kind}"));
        let s = rths(
            &[
                &["simulate", "--config"],
                &args[..],
                &["--out", offline.to_str().unwrap()],
            ]
            .concat(),
        );
        assert!(s.status.success(), "{}", stderr(&s));
        let (rt, off) = same_samples(&out, &offline, 28_000 * 13, kind);
        // J1-J9 in both summaries, the same; the target moved (El Centro starts at 5 s).
        assert!(
            rt["benchmark"]["j4_floor1_nrms_pct"].as_f64().unwrap() > 0.0,
            "{rt}"
        );
        assert_eq!(rt["benchmark"], off["benchmark"], "{kind}");
        // run.sh's console gives J1-J9 too.
        let console = String::from_utf8_lossy(&o.stdout);
        assert!(
            console.contains("benchmark (Silva et al. 2020): J1 "),
            "{kind}: {console}"
        );
        assert_eq!(rt["j2_pct"], off["j2_pct"], "{kind}");
    }
}

/// `configs/{name}` without the real-time priorities, the memory lock and the DMA latency hold,
/// written into `dir` (as [`config`] does for the paper's case).
fn without_rt(dir: &std::path::Path, name: &str) -> String {
    let mut c = Config::load(&root().join("configs").join(name)).unwrap();
    let r = &mut c.realtime;
    r.priorities = [0, 0, 0];
    r.lock_memory = false;
    r.hold_dma_latency = false;
    write_config(dir, name, &c)
}

/// The largest |value| of the column `column` of the samples.csv in `out`.
fn peak_of_column(out: &std::path::Path, column: &str) -> f64 {
    let text = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == column).unwrap();
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse::<f64>().unwrap().abs())
        .fold(0.0, f64::max)
}

/// Runs `cfg` with `kind` through run.sh (free pacing) and through `rths simulate`, 8 s, seed 11,
/// asserts that the two wrote the same samples byte for byte and the same criteria, and returns
/// the three-process run's directory.
fn through_daemons_and_offline(
    dir: &std::path::Path,
    cfg: &str,
    kind: &str,
    prefix: &str,
) -> std::path::PathBuf {
    let args = [
        cfg,
        "--compensator",
        kind,
        "--duration",
        "8",
        "--seed",
        "11",
    ];
    let out = dir.join(format!("rt-{prefix}{kind}"));
    let o = run_sh(
        &[
            &args[..],
            &["--pacing", "free", "--out", out.to_str().unwrap()],
        ]
        .concat(),
        &format!("{prefix}{kind}_"),
    );
    assert!(
        o.status.success(),
        "{kind}: run.sh failed: {}\n{}",
        String::from_utf8_lossy(&o.stderr),
        logs(&out)
    );
    let offline = dir.join(format!("off-{prefix}{kind}"));
    let s = rths(
        &[
            &["simulate", "--config"],
            &args[..],
            &["--out", offline.to_str().unwrap()],
        ]
        .concat(),
    );
    assert!(s.status.success(), "{}", stderr(&s));
    let (rt, off) = same_samples(&out, &offline, 32_000 * 13, kind);
    for key in [
        "ticks",
        "j2_pct",
        "a2_pct",
        "j4_pct",
        "specimen_energy_kn_mm",
        "specimen_energy_ref_kn_mm",
        "peak_ductility",
        "peak_ductility_ref",
    ] {
        assert_eq!(rt[key], off[key], "{kind}: {key}");
    }
    assert_eq!(rt["stop_reason"], "completed", "{kind}");
    out
}

#[test]
fn a_yielding_specimen_through_three_processes_reproduces_the_offline_samples() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // The specimen's Bouc-Wen law: yield at (A/(β+γ))^(1/n) = 0.08 mm.
    let cfg = without_rt(dir.path(), "hysteretic.toml");
    for kind in ["none", "iff", "ambc"] {
        let out = through_daemons_and_offline(dir.path(), &cfg, kind, "hy");
        // The specimen yields within the 8 s, so that the samples compared are those of a
        // hysteretic test: x_e goes well beyond the yield displacement D_y = 0.08 mm while z, which
        // a Bouc-Wen law keeps below D_y, saturates at it (NaN, and so failing, for a linear one).
        let (x_e, z) = (peak_of_column(&out, "x_e_mm"), peak_of_column(&out, "z_mm"));
        assert!(x_e > 2.0 * 0.08, "{kind}: peak |x_e| {x_e} mm, no yielding");
        assert!(
            z > 0.99 * 0.08 && z <= 0.08,
            "{kind}: peak |z| {z} mm, not a yielded Bouc-Wen specimen"
        );
        let s = json(&out.join("summary.json"));
        assert!(s["peak_ductility"].as_f64().unwrap() > 1.0, "{kind}: {s}");
        assert!(
            s["specimen_energy_kn_mm"].as_f64().unwrap() > 0.0,
            "{kind}: {s}"
        );
    }
    // Story 2 yielding in the numerical substructure and the reference (yield drift 1.2 mm).
    let cfg = without_rt(dir.path(), "hysteretic-story.toml");
    let out = through_daemons_and_offline(dir.path(), &cfg, "iff", "hs");
    let text = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (x1, x2) = (col("x_e_mm"), col("x2_mm"));
    let drift = lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[x2] - v[x1]).abs()
        })
        .fold(0.0, f64::max);
    assert!(
        drift > 1.2,
        "peak story-2 drift {drift} mm, the story did not yield"
    );
}

#[test]
fn three_processes_write_the_offline_parquet_file_byte_for_byte() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // The format from the config's [output] section through the daemons, from --format offline.
    let cfg = config(dir.path(), true, |c| {
        c.output.format = rths_model::config::SampleFormat::Parquet;
    });
    let out = dir.path().join("rt");
    // 20 s: a whole row group of 16 s and a short last one.
    let args = ["--pacing", "free", "--duration", "20", "--seed", "5"];
    let o = run_sh(
        &[
            &[cfg.as_str()],
            &args[..],
            &["--out", out.to_str().unwrap()],
        ]
        .concat(),
        "h11_pq_",
    );
    assert!(
        o.status.success(),
        "run.sh failed: {}\n{}",
        String::from_utf8_lossy(&o.stderr),
        logs(&out)
    );
    assert!(!out.join("samples.csv").exists());
    let offline = dir.path().join("off");
    let plain = common::write_config(dir.path(), "plain", &common::paper());
    let s = rths(&[
        "simulate",
        "--config",
        &plain,
        "--format",
        "parquet",
        "--duration",
        "20",
        "--seed",
        "5",
        "--out",
        offline.to_str().unwrap(),
    ]);
    assert!(s.status.success(), "{}", stderr(&s));
    let (a, b) = (
        std::fs::read(out.join("samples.parquet")).unwrap(),
        std::fs::read(offline.join("samples.parquet")).unwrap(),
    );
    assert!(
        a.len() > 1 << 20,
        "samples.parquet too short: {} bytes",
        a.len()
    );
    assert!(
        a == b,
        "three-process samples.parquet differs from rths simulate's"
    );
    let (rt, off) = (
        json(&out.join("summary.json")),
        json(&offline.join("summary.json")),
    );
    assert_eq!(rt["complete"], true, "{rt}");
    for key in ["ticks", "j2_pct", "a2_pct", "tau_d_ms", "snr_db", "j4_pct"] {
        assert_eq!(rt[key], off[key], "{key}");
    }
    // The tools that read a run back read it too.
    let o = rths(&[
        "recover",
        out.to_str().unwrap(),
        "--reason",
        "test",
        "--force",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(json(&out.join("summary.json"))["ticks"], rt["ticks"]);
}

#[test]
fn realtime_timing_report_is_complete_and_consistent() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rt");
    let cfg = config(dir.path(), false, |_| {});
    let o = run_sh(
        &[
            &cfg,
            "--pacing",
            "realtime",
            "--duration",
            "3",
            "--out",
            out.to_str().unwrap(),
        ],
        "rtime_",
    );
    assert!(
        o.status.success(),
        "run.sh failed: {}\n{}",
        String::from_utf8_lossy(&o.stderr),
        logs(&out)
    );
    let s = json(&out.join("summary.json"));
    let ticks = s["ticks"].as_u64().unwrap();
    assert_eq!(
        ticks, 12_289,
        "3 s at 4096 Hz, every tick executed under wait"
    );
    let (expected, skipped) = (
        s["expected_ticks"].as_u64().unwrap(),
        s["skipped_ticks"].as_u64().unwrap(),
    );
    assert_eq!(
        ticks + skipped,
        expected,
        "executed + skipped = expected tick slots"
    );
    assert!(s["late_ticks"].as_u64().unwrap() <= ticks);
    assert!(s["max_consecutive_misses"].as_u64().unwrap() <= s["late_ticks"].as_u64().unwrap());
    let ordered = |v: &serde_json::Value, what: &str| {
        let q = |k: &str| {
            v[k].as_f64()
                .unwrap_or_else(|| panic!("{what}.{k} missing"))
        };
        assert!(
            q("p50") > 0.0
                && q("p50") <= q("p99")
                && q("p99") <= q("p999")
                && q("p999") <= q("max"),
            "{what}: {v}"
        );
        assert_eq!(
            v["count"].as_u64().unwrap(),
            ticks,
            "{what} counts every tick"
        );
    };
    ordered(&s["ring_us"], "ring_us");
    ordered(&s["wake_us"], "wake_us");
    ordered(&s["round_trip_us"], "round_trip_us");
    for role in ["plant-sim", "numerical-substructure", "controller"] {
        ordered(&s["compute_us"][role], role);
    }
    // Realtime pacing takes about the test's duration of wall time (and never much less).
    let wall = json(&out.join("plant-sim.json"))["clock"]["wall_time_s"]
        .as_f64()
        .unwrap();
    assert!(wall >= 2.99, "3 s of test took {wall} s of wall time");
    for key in ["git_commit", "kernel", "realtime"] {
        assert!(!s[key].is_null(), "{key} missing");
    }
}

#[test]
fn steady_state_ticks_allocate_nothing_beyond_iceoryx2_free_or_in_real_time() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    // Real-time pacing waits for every input (the path where a peer's death is looked for), free
    // pacing hardly ever does: both must allocate nothing of their own.
    for pacing in ["free", "realtime"] {
        let out = dir.path().join(format!("alloc-{pacing}"));
        let o = run_sh(
            &[
                &cfg,
                "--pacing",
                pacing,
                "--duration",
                "3",
                "--out",
                out.to_str().unwrap(),
            ],
            "alloc_",
        );
        assert!(
            o.status.success(),
            "{pacing}: {}\n{}",
            String::from_utf8_lossy(&o.stderr),
            logs(&out)
        );
        // The summary once: the daemons' own words go to their logs.
        let printed = String::from_utf8_lossy(&o.stdout);
        assert_eq!(printed.matches(" ticks, J2 ").count(), 1, "{printed}");
        for role in ["plant-sim", "numerical-substructure", "controller"] {
            let r = json(&out.join(format!("{role}.json")));
            let (total, ipc) = (
                r["loop_allocations"].as_u64().unwrap(),
                r["loop_allocations_iceoryx2"].as_u64().unwrap(),
            );
            let steady_ticks = r["ticks"].as_u64().unwrap() - 1024;
            // iceoryx2 0.10 allocates once per send (its loan); everything else in the loop is
            // preallocated.
            assert_eq!(
                total - ipc,
                0,
                "{pacing}, {role}: {} allocations of our own in {steady_ticks} steady-state ticks",
                total - ipc
            );
            assert!(
                ipc >= steady_ticks,
                "{pacing}, {role}: the counter saw {ipc} iceoryx2 allocations in {steady_ticks} ticks"
            );
        }
    }
}

#[test]
fn a_missing_daemon_is_named_and_the_run_fails() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |c| c.realtime.start_timeout_s = 1.0);
    // plant-sim alone: nobody subscribes to its measurements.
    let o = Command::new(bin_dir().join("rths-plant-sim"))
        .args(["--config", &cfg, "--ipc-prefix", "lonely_"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("numerical-substructure is not running"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn daemons_started_with_different_configs_refuse_to_run() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |c| c.realtime.start_timeout_s = 2.0);
    let spawn = |bin: &str, seed: &str| {
        Command::new(bin_dir().join(bin))
            .args([
                "--config",
                &cfg,
                "--ipc-prefix",
                "mismatch_",
                "--seed",
                seed,
                "--duration",
                "1",
                "--pacing",
                "free",
            ])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let c = spawn("rths-controller", "1");
    let n = spawn("rths-numerical-substructure", "1");
    let p = spawn("rths-plant-sim", "2").wait_with_output().unwrap();
    let n = n.wait_with_output().unwrap();
    let c = c.wait_with_output().unwrap();
    assert_eq!(
        n.status.code(),
        Some(2),
        "numerical-substructure: {}",
        stderr(&n)
    );
    assert!(stderr(&n).contains("different config"), "{}", stderr(&n));
    assert_ne!(p.status.code(), Some(0), "plant-sim: {}", stderr(&p));
    assert_ne!(c.status.code(), Some(0), "controller: {}", stderr(&c));
}

#[test]
fn ctrl_c_stops_all_three_and_keeps_the_results_so_far() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sigint");
    let cfg = config(dir.path(), false, |_| {});
    let child = run_sh_command(&[&cfg, "--out", out.to_str().unwrap()], "sigint_")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Let the ring run for a while (well past the 1000 ticks asserted below), then interrupt run.sh
    // as a terminal's Ctrl-C would.
    wait_for_ticks(&out, 4096);
    send_signal(child.id(), 2);
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        logs(&out)
    );
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "interrupted");
    let ticks = s["ticks"].as_u64().unwrap();
    assert!(ticks > 1000 && ticks < 168_674, "{ticks}");
    let rows = std::fs::read_to_string(out.join("samples.csv"))
        .unwrap()
        .lines()
        .count() as u64
        - 1;
    assert_eq!(rows, ticks, "every executed tick is in samples.csv");
}

/// Makes the controller sleep `sleep_us` every 1000 ticks (600 µs: over two periods).
fn slow_controller(c: &mut Config, sleep_us: u64) {
    c.faults.stage = FaultStage::Controller;
    c.faults.every_ticks = 1000;
    c.faults.sleep_us = sleep_us;
}

#[test]
fn under_wait_late_commands_are_counted_and_the_samples_stay_exact() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("wait");
    let cfg = config(dir.path(), false, |c| slow_controller(c, 600));
    let o = run_sh(
        &[
            &cfg,
            "--overrun",
            "wait",
            "--duration",
            "3",
            "--compensator",
            "iff",
            "--out",
            out.to_str().unwrap(),
        ],
        "wait_",
    );
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        logs(&out)
    );
    let s = json(&out.join("summary.json"));
    assert!(
        s["late_ticks"].as_u64().unwrap() >= 12,
        "12 injected overruns: {}",
        s["late_ticks"]
    );
    assert!(
        s["skipped_ticks"].as_u64().unwrap() >= 12,
        "each costs at least a slot: {}",
        s["skipped_ticks"]
    );
    let offline = dir.path().join("off");
    let r = rths(&[
        "simulate",
        "--config",
        &cfg,
        "--duration",
        "3",
        "--compensator",
        "iff",
        "--out",
        offline.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let (rt, off) = (
        std::fs::read_to_string(out.join("samples.csv")).unwrap(),
        std::fs::read_to_string(offline.join("samples.csv")).unwrap(),
    );
    assert!(
        without_late(&rt) == without_late(&off),
        "wait keeps the numerics exact whatever the timing"
    );
    let late = late_codes(&out);
    assert!(
        late_codes(&offline).iter().all(|&c| c == 0),
        "offline, never late"
    );
    assert_marks_the_late_ticks(&late, &s, 1);
    assert!(
        late.iter().all(|&c| c <= 1),
        "wait never holds a command: {:?}",
        late.iter().filter(|&&c| c > 1).count()
    );
}

/// Every row but its last column (the late code), the rest byte for byte.
fn without_late(csv: &str) -> Vec<String> {
    csv.lines()
        .map(|l| {
            let mut cols: Vec<&str> = l.split(',').collect();
            cols.remove(LATE);
            cols.join(",")
        })
        .collect()
}

/// The column of the late code in samples.csv (the specimen's f_r and z follow it).
const LATE: usize = 19;

/// The late code of each row of a run's samples.csv.
fn late_codes(out: &std::path::Path) -> Vec<u8> {
    let csv = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next().unwrap().split(',').nth(LATE), Some("late"));
    lines
        .map(|l| l.split(',').nth(LATE).unwrap().parse().unwrap())
        .collect()
}

/// The late column marks, one row later (the row whose measurement followed the late command),
/// every command that plant-sim counted late, and the injected overruns (ticks 999, 1999, ...)
/// with `code`.
fn assert_marks_the_late_ticks(late: &[u8], summary: &serde_json::Value, code: u8) {
    let marked = late.iter().filter(|&&c| c != 0).count() as u64;
    let counted = summary["late_ticks"].as_u64().unwrap();
    // The last tick's lateness has no next measurement to ride on.
    assert!(
        marked == counted || marked + 1 == counted,
        "{marked} rows marked, {counted} ticks counted late"
    );
    assert_eq!(late[0], 0, "no tick before the first");
    for k in (1000..late.len()).step_by(1000) {
        assert_eq!(
            late[k],
            code,
            "row {k}: the command of tick {} overran",
            k - 1
        );
    }
}

#[test]
fn under_hold_the_test_goes_on_and_under_abort_it_stops() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let hold = dir.path().join("hold");
    let cfg = config(dir.path(), false, |c| slow_controller(c, 600));
    let o = run_sh(
        &[
            &cfg,
            "--overrun",
            "hold",
            "--duration",
            "3",
            "--out",
            hold.to_str().unwrap(),
        ],
        "hold_",
    );
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        logs(&hold)
    );
    let s = json(&hold.join("summary.json"));
    assert_eq!(s["ticks"], 12_289);
    assert!(
        s["late_ticks"].as_u64().unwrap() >= 12,
        "{}",
        s["late_ticks"]
    );
    let late = late_codes(&hold);
    assert_eq!(late.len(), 12_289);
    assert_marks_the_late_ticks(&late, &s, 2);

    let abort = dir.path().join("abort");
    // 2 ms asleep: several periods, so at least two consecutive misses whatever the phase.
    let cfg = config(dir.path(), false, |c| {
        slow_controller(c, 2000);
        c.realtime.abort_after_misses = 2;
    });
    let o = run_sh(
        &[
            &cfg,
            "--overrun",
            "abort",
            "--duration",
            "3",
            "--out",
            abort.to_str().unwrap(),
        ],
        "abort_",
    );
    assert_eq!(
        o.status.code(),
        Some(5),
        "{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        logs(&abort)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("plant-sim failed first") && err.contains("consecutive late commands"),
        "{err}"
    );
    let s = json(&abort.join("summary.json"));
    assert_eq!(s["stop_reason"], "overrun");
    assert!(
        s["ticks"].as_u64().unwrap() < 2000,
        "stopped at the first double miss, tick 999-1000: {}",
        s["ticks"]
    );
}

#[test]
fn a_peer_that_goes_silent_mid_test_is_named() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("silent");
    // The substructure stalls for 3 s at tick 5000; the others' input timeout is 1 s.
    let cfg = config(dir.path(), false, |c| {
        c.realtime.input_timeout_s = 1.0;
        c.faults.stage = FaultStage::NumericalSubstructure;
        c.faults.stall_at_tick = Some(5000);
        c.faults.stall_s = 3.0;
    });
    let o = run_sh(
        &[&cfg, "--duration", "3", "--out", out.to_str().unwrap()],
        "silent_",
    );
    assert_eq!(
        o.status.code(),
        Some(4),
        "{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        logs(&out)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    // The controller finds it silent and stops the ring blaming it; whoever exits first names it.
    assert!(
        err.contains("numerical-substructure is silent")
            || err.contains("numerical-substructure failed"),
        "{err}"
    );
}

#[test]
fn the_monitor_shows_a_running_test_and_then_the_last_run() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    let out = runs.join("watched");
    let cfg = config(dir.path(), false, |_| {});
    let monitor = |prefix: &str| {
        let o = rths(&[
            "monitor",
            "--once",
            "--ipc-prefix",
            prefix,
            "--runs",
            runs.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8(o.stdout).unwrap()
    };
    assert!(
        monitor("watch_").contains("no test running"),
        "before the run"
    );
    let mut child = run_sh_command(
        &[&cfg, "--duration", "8", "--out", out.to_str().unwrap()],
        "watch_",
    )
    .stdout(std::process::Stdio::null())
    .spawn()
    .unwrap();
    // The screen of a running test shows all three daemons; look until it does, while the test runs.
    let needles = ["plant-sim", "running", "test time", "wake-up", "ring", "J2"];
    let whole =
        |screen: &str| needles.iter().all(|n| screen.contains(n)) && !screen.contains("not seen");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let mut during = monitor("watch_");
    while !whole(&during)
        && child.try_wait().unwrap().is_none()
        && std::time::Instant::now() < deadline
    {
        std::thread::sleep(std::time::Duration::from_millis(100));
        during = monitor("watch_");
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success());
    assert!(
        whole(&during),
        "not every daemon on the screen during the run:\n{during}"
    );
    let after = monitor("watch_");
    assert!(
        after.contains("no test running") && after.contains("watched") && after.contains("J2"),
        "after the run:\n{after}"
    );
    // A run whose --out is not under --runs is found by its prefix's lock: the launcher named it.
    let elsewhere = rths(&[
        "monitor",
        "--once",
        "--ipc-prefix",
        "watch_",
        "--runs",
        dir.path().join("no-runs-here").to_str().unwrap(),
    ]);
    let elsewhere = String::from_utf8(elsewhere.stdout).unwrap();
    assert!(elsewhere.contains("watched"), "{elsewhere}");
}

#[test]
fn a_run_right_after_a_crash_needs_no_clean_up() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    let crashed = dir.path().join("crashed");
    let child = run_sh_command(&[&cfg, "--out", crashed.to_str().unwrap()], "crash_")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Once the ring runs, kill -9 every daemon of this prefix: nothing of theirs is cleaned up on the
    // way out.
    wait_for_ticks(&crashed, 4096);
    let killed = Command::new("pkill")
        .args(["-9", "-f", "--", "--ipc-prefix crash_"])
        .status()
        .unwrap();
    assert!(killed.success(), "no daemon to kill");
    let _ = child.wait_with_output();
    // pkill matched run.sh too: it can be gone while a killed daemon is still being torn down by
    // the kernel, holding the prefix's lock a moment longer. The crash is over once none holds it.
    let start = std::time::Instant::now();
    while rths_runtime::prefix_lock::holder("crash_").is_some() {
        assert!(
            start.elapsed().as_secs() < 30,
            "the killed test holds its lock"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let again = dir.path().join("again");
    let o = run_sh(
        &[
            &cfg,
            "--pacing",
            "free",
            "--duration",
            "2",
            "--out",
            again.to_str().unwrap(),
        ],
        "crash_",
    );
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        logs(&again)
    );
    assert_eq!(
        json(&again.join("summary.json"))["stop_reason"],
        "completed"
    );
    // What the dead daemons left was cleaned, and said so; after that clean run, nothing is.
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        err.contains("dead daemon"),
        "a run that died is told: {err}"
    );
    let third = dir.path().join("third");
    let o = run_sh(
        &[
            &cfg,
            "--pacing",
            "free",
            "--duration",
            "0.5",
            "--out",
            third.to_str().unwrap(),
        ],
        "crash_",
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains("removed"),
        "a clean run left nothing to warn about: {}",
        stderr(&o)
    );
}

#[test]
fn a_second_test_on_a_cpu_a_running_test_holds_is_refused() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // A long stall keeps the first test running (and holding CPU 0, paper.toml's) while the others
    // are tried, however fast the machine.
    let cfg = config(dir.path(), true, |c| {
        c.realtime.input_timeout_s = 20.0;
        c.faults.stage = FaultStage::NumericalSubstructure;
        c.faults.stall_at_tick = Some(12_500);
        c.faults.stall_s = 8.0;
    });
    assert_eq!(
        Config::load(std::path::Path::new(&cfg))
            .unwrap()
            .realtime
            .cpu,
        Some(0)
    );
    let first_out = dir.path().join("first");
    let mut first = run_sh_command(
        &[
            &cfg,
            "--pacing",
            "free",
            "--out",
            first_out.to_str().unwrap(),
        ],
        "cpu_first_",
    )
    .stdout(std::process::Stdio::null())
    .stderr(std::process::Stdio::piped())
    .spawn()
    .unwrap();
    wait_for_ticks(&first_out, 12_153);

    // Another test (its own prefix), the same CPU: refused before anything starts, naming the test
    // that holds the CPU and the way on.
    let second_out = dir.path().join("second");
    let o = run_sh(
        &[
            &cfg,
            "--duration",
            "0.5",
            "--out",
            second_out.to_str().unwrap(),
        ],
        "cpu_second_",
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!(
            "CPU 0 is held by the test in {}",
            first_out.display()
        )) && err.contains("ipc prefix cpu_first_")
            && err.contains("--cpu"),
        "{err}"
    );
    assert!(
        !second_out.join("samples.csv").exists(),
        "nothing of it ran"
    );
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first test was still running when the second was refused"
    );
    // On another CPU it runs, pinned there.
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cpus > 1 {
        let third = dir.path().join("third");
        let o = run_sh(
            &[
                &cfg,
                "--pacing",
                "free",
                "--duration",
                "0.5",
                "--cpu",
                "1",
                "--out",
                third.to_str().unwrap(),
            ],
            "cpu_third_",
        );
        assert!(o.status.success(), "{}\n{}", stderr(&o), logs(&third));
        let as_run = Config::load(&third.join("config.toml")).unwrap();
        assert_eq!(as_run.realtime.cpu, Some(1));
    }
    let (code, _) = wait_within(
        &mut first,
        std::time::Duration::from_secs(180),
        "the first run.sh",
    );
    assert_eq!(code, Some(0), "{}", logs(&first_out));
}

/// A directory of the daemons' binaries in which numerical-substructure is the shell `script`
/// (`REAL` in it: the real binary), for start-ups the real one does not stage on demand.
fn bin_dir_with_substructure(dir: &std::path::Path, script: &str) -> std::path::PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for name in ["rths", "rths-controller", "rths-plant-sim"] {
        std::os::unix::fs::symlink(bin_dir().join(name), bin.join(name)).unwrap();
    }
    let real = bin_dir().join("rths-numerical-substructure");
    let path = bin.join("rths-numerical-substructure");
    let text = format!(
        "#!/bin/sh\n{}",
        script.replace("REAL", real.to_str().unwrap())
    );
    std::fs::write(&path, text).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    bin
}

#[test]
fn run_sh_tells_a_daemon_still_preparing_from_a_dead_one() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |c| c.realtime.start_timeout_s = 1.0);
    // Still preparing: alive, logging its progress, not yet on the ring when the clock gives up.
    // (The sleep keeps none of run.sh's locks or the log open.)
    let preparing = bin_dir_with_substructure(
        &dir.path().join("preparing"),
        "echo 'numerical-substructure: building the model: 40 % of the modes'\n\
         sleep 20 </dev/null >/dev/null 2>&1 8>&- 9>&- &\nwait $!\nexec REAL \"$@\"\n",
    );
    let out = dir.path().join("slow");
    let o = run_sh_command(
        &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
        "prep_",
    )
    .env("RTHS_BIN_DIR", &preparing)
    .output()
    .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(4), "{err}\n{}", logs(&out));
    assert!(
        err.contains("numerical-substructure was not dead but still preparing")
            && err.contains(
                "it last logged: numerical-substructure: building the model: 40 % of the modes"
            )
            && err.contains("start_timeout_s"),
        "{err}"
    );
    assert!(
        !err.contains("numerical-substructure is not running: it ended"),
        "{err}"
    );

    // Dead: it ended before joining the ring; its last lines are shown.
    let dead = bin_dir_with_substructure(
        &dir.path().join("dead"),
        "echo 'numerical-substructure: read the model, leaving'\nexit 0\n",
    );
    let out = dir.path().join("dead-run");
    let o = run_sh_command(
        &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
        "prep_",
    )
    .env("RTHS_BIN_DIR", &dead)
    .output()
    .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(4), "{err}\n{}", logs(&out));
    assert!(
        err.contains("numerical-substructure is not running: it ended at start-up (exit 0)")
            && err.contains("  numerical-substructure: read the model, leaving"),
        "{err}"
    );
    assert!(!err.contains("still preparing"), "{err}");
}

#[test]
fn a_start_refused_before_the_first_tick_leaves_its_run_dir_reusable() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // The daemons refuse a record that is not there, after the prediction passed: their logs are
    // left in the run directory, and no test ran.
    let gone = dir.path().join("gone.csv");
    let cfg = config(dir.path(), true, |c| c.ground_motion.record = gone.clone());
    let out = dir.path().join("run");
    let args = [
        cfg.as_str(),
        "--pacing",
        "free",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = run_sh(&args, "refused_");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(out.join("controller.log").exists(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`ground_motion.record`"),
        "{}",
        stderr(&o)
    );
    // Again with the same --out: not refused as an earlier run, it fails as the first did.
    let o = run_sh(&args, "refused_");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains("from an earlier run"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("gone.csv"), "{}", stderr(&o));
    // A directory where a test ran is still refused.
    std::fs::write(out.join("summary.json"), "{}").unwrap();
    let o = run_sh(&args, "refused_");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("holds summary.json from an earlier run"),
        "{}",
        stderr(&o)
    );
    // A bad value: clap's whole error on the console, with the valid values and the tip.
    let other = dir.path().join("other");
    let o = run_sh(
        &["--compensator", "pid", "--out", other.to_str().unwrap()],
        "refused_",
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    for words in ["'pid'", "[possible values: none, iff, ambc]", "--help"] {
        assert!(stderr(&o).contains(words), "{words}: {}", stderr(&o));
    }
}

/// Points the config file `cfg` at a UDP target on loopback `port`.
fn with_udp_rig(cfg: &str, port: u16, arm_timeout_ms: f64) {
    let mut c = Config::load(std::path::Path::new(cfg)).unwrap();
    c.rig.kind = RigKind::Udp;
    c.rig.udp.target = format!("127.0.0.1:{port}");
    c.rig.udp.arm_timeout_ms = arm_timeout_ms;
    std::fs::write(cfg, c.to_toml()).unwrap();
}

#[test]
fn the_virtual_rig_behind_udp_gives_the_virtual_rigs_samples() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    let port = common::free_udp_port();
    // The stand-in external target: the same config's virtual rig, served over loopback.
    let mut server = Command::new(env!("CARGO_BIN_EXE_rths"))
        .args(["rig-server", "--config", &cfg, "--once"])
        .args(["--listen", &format!("127.0.0.1:{port}")])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let udp_cfg = dir.path().join("udp.toml");
    std::fs::copy(&cfg, &udp_cfg).unwrap();
    let udp_cfg = udp_cfg.to_str().unwrap().to_string();
    with_udp_rig(&udp_cfg, port, 5000.0);
    let out = dir.path().join("udp");
    let args = [&udp_cfg, "--pacing", "free", "--duration", "4"];
    let o = run_sh(
        &[&args[..], &["--out", out.to_str().unwrap()]].concat(),
        "udp_",
    );
    if !o.status.success() {
        let _ = server.kill(); // it would wait for a disarm that never comes
    }
    let served = server.wait_with_output().unwrap();
    assert!(
        o.status.success(),
        "run.sh failed: {}\n{}\nserver: {}",
        String::from_utf8_lossy(&o.stderr),
        logs(&out),
        String::from_utf8_lossy(&served.stderr)
    );
    let rows = std::fs::read_to_string(out.join("samples.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    let served = String::from_utf8_lossy(&served.stderr).into_owned();
    // Every tick, then the ramp to a safe hold (0.25 s at 4096 Hz) before the disarm.
    let steps = rows + 1024;
    assert!(
        served.contains(&format!("1 test(s), {steps} steps, 0 datagrams refused")),
        "{rows} samples; {served}"
    );
    let offline = dir.path().join("offline");
    let s = rths(&[
        "simulate",
        "--config",
        &cfg,
        "--duration",
        "4",
        "--out",
        offline.to_str().unwrap(),
    ]);
    assert!(s.status.success(), "{}", stderr(&s));
    let (a, b) = (
        std::fs::read_to_string(out.join("samples.csv")).unwrap(),
        std::fs::read_to_string(offline.join("samples.csv")).unwrap(),
    );
    // The wire carries what a real rig's sensors read, not the specimen's restoring force: f_r and
    // z (the last two columns) are NaN through it; every other column is the virtual rig's.
    let sensed = |csv: &str| -> String {
        csv.lines()
            .map(|l| l.rsplitn(3, ',').nth(2).unwrap().to_owned() + "\n")
            .collect()
    };
    for row in a.lines().skip(1) {
        assert!(row.ends_with(",NaN,NaN"), "{row}");
    }
    let (a, b) = (sensed(&a), sensed(&b));
    let first = a.lines().zip(b.lines()).position(|(x, y)| x != y);
    assert!(
        a == b,
        "samples through the UDP rig differ from the virtual rig's from row {first:?}: {:?}",
        first.map(|i| (a.lines().nth(i), b.lines().nth(i)))
    );
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["rig"], "udp");
    assert!(summary["rig_round_trip_us"]["p50"].as_f64().unwrap() > 0.0);
    let offline_summary = json(&offline.join("summary.json"));
    assert_eq!(summary["j4_pct"], offline_summary["j4_pct"]);
}

#[test]
fn the_ideal_rig_runs_through_the_daemons_and_an_absent_udp_target_is_named() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    let out = dir.path().join("ideal");
    let o = run_sh(
        &[
            &cfg,
            "--rig",
            "ideal",
            "--pacing",
            "free",
            "--duration",
            "4",
            "--out",
            out.to_str().unwrap(),
        ],
        "ideal_",
    );
    assert!(o.status.success(), "{}\n{}", stderr(&o), logs(&out));
    let offline = dir.path().join("offline");
    let s = rths(&[
        "simulate",
        "--config",
        &cfg,
        "--rig",
        "ideal",
        "--duration",
        "4",
        "--out",
        offline.to_str().unwrap(),
    ]);
    assert!(s.status.success(), "{}", stderr(&s));
    assert!(
        std::fs::read(out.join("samples.csv")).unwrap()
            == std::fs::read(offline.join("samples.csv")).unwrap()
    );
    assert_eq!(json(&out.join("summary.json"))["rig"], "ideal");

    // Nobody at the target's address: plant-sim stops at arming and names the rig.
    let port = common::free_udp_port();
    with_udp_rig(&cfg, port, 300.0);
    let out = dir.path().join("absent");
    let o = run_sh(
        &[
            &cfg,
            "--pacing",
            "free",
            "--duration",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        "absent_",
    );
    assert!(!o.status.success());
    let text = stderr(&o) + &logs(&out);
    assert!(text.contains("rig udp failed to arm"), "{text}");
}

#[test]
fn run_sh_passes_record_scale_and_no_noise_on_to_the_daemons() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    // The same record under another name, so that the summary shows which one was run.
    let record = dir.path().join("another.csv");
    std::fs::copy(common::root().join("data/elcentro_1940_ns.csv"), &record).unwrap();
    let out = dir.path().join("flags");
    let o = run_sh(
        &[
            &cfg,
            "--pacing",
            "free",
            "--duration",
            "6",
            "--record",
            record.to_str().unwrap(),
            "--scale",
            "0.5",
            "--no-noise",
            "--out",
            out.to_str().unwrap(),
        ],
        "flags_",
    );
    assert!(o.status.success(), "{}\n{}", stderr(&o), logs(&out));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["noise"], false, "{s}");
    assert_eq!(s["pga_fraction"], 0.5, "{s}");
    assert!(
        s["record"].as_str().unwrap().ends_with("another.csv"),
        "{s}"
    );
}
