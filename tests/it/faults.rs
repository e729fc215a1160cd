//! The fault-injection suite: one scripted scenario per fault, each asserting who stopped, how fast,
//! the exit codes, and what the run directory holds. The daemons run with this build's binaries,
//! free pacing, no real-time settings (so that the machine running the tests stays usable).

use crate::common::{
    ROLES, bench, config, json, logs, rows, run_sh, run_sh_command, send_signal, spawn_all, stderr,
    wait_for_ticks, wait_within,
};
use rths_model::config::{Config, FaultStage};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Every line of samples.csv has all its columns (nothing half-written).
fn samples_are_whole(out: &Path) -> bool {
    let text = std::fs::read_to_string(out.join("samples.csv")).unwrap_or_default();
    let mut lines = text.lines();
    let header = lines.next().map_or(0, |h| h.split(',').count());
    header > 0 && lines.all(|l| l.split(',').count() == header)
}

#[test]
fn kill_9_of_each_daemon_at_three_ticks_is_seen_dead_by_its_peers_long_before_any_timeout() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // A 30 s input timeout: a peer found within a second was found by iceoryx2, not by the timeout.
    let cfg = config(dir.path(), true, |c| c.realtime.input_timeout_s = 30.0);
    // The kill ticks, three a daemon (early, middle, late in the record), drawn once from a seeded
    // generator and fixed here so that a failure replays.
    for (role, tick) in [
        ("controller", 1_531u64),
        ("controller", 9_137),
        ("controller", 30_870),
        ("numerical-substructure", 4_402),
        ("numerical-substructure", 21_602),
        ("numerical-substructure", 38_115),
        ("plant-sim", 2_760),
        ("plant-sim", 14_455),
        ("plant-sim", 27_391),
    ] {
        let out = dir.path().join(format!("kill-{role}-{tick}"));
        let mut children = spawn_all(&cfg, &out, &format!("k9{}{tick}_", &role[..3]), &[]);
        wait_for_ticks(&out, tick);
        let victim = ROLES.iter().position(|r| *r == role).unwrap();
        send_signal(children[victim].id(), 9);
        let killed = Instant::now();
        for (i, child) in children.iter_mut().enumerate() {
            let (code, _) = wait_within(child, Duration::from_secs(10), ROLES[i]);
            let stopped_after = killed.elapsed();
            if i == victim {
                assert_eq!(code, None, "{role} died by the signal");
                continue;
            }
            let log = std::fs::read_to_string(out.join(format!("{}.log", ROLES[i]))).unwrap();
            eprintln!(
                "{role} killed near tick {tick}: {} stopped after {stopped_after:?}",
                ROLES[i]
            );
            assert_eq!(
                code,
                Some(4),
                "{} after {role} was killed:\n{log}",
                ROLES[i]
            );
            assert!(
                stopped_after < Duration::from_secs(2),
                "{} took {stopped_after:?} to stop",
                ROLES[i]
            );
            assert!(
                log.contains(role) && (log.contains("died") || log.contains("peer")),
                "{} does not name {role}:\n{log}",
                ROLES[i]
            );
        }
        // At least one survivor saw the process gone (not a silence, not only a stop that came round).
        let said_died = ROLES.iter().filter(|r| **r != role).any(|r| {
            let log = std::fs::read_to_string(out.join(format!("{r}.log"))).unwrap();
            assert!(!log.contains('\u{1b}'), "escape codes in {r}.log: {log}");
            log.contains(&format!("{role} died"))
        });
        assert!(said_died, "nobody says {role} died:\n{}", logs(&out));
        assert!(samples_are_whole(&out), "{role}: a half-written row");
        if role != "controller" {
            // The controller survived: it wrote the summary, marked incomplete.
            let s = json(&out.join("summary.json"));
            assert_eq!(s["complete"], false, "{s}");
            // Latched whoever died, plant-sim too (it wrote no report): the outcome says it.
            assert_eq!(s["test_state"], "latched", "{role}");
            assert_eq!(s["status"], "peer-failed", "{role}");
            assert!(
                rows(&out) >= tick - 2,
                "{role}: samples up to the kill are kept"
            );
        }
    }
}

#[test]
fn kill_9_under_run_sh_is_named_and_the_summary_is_rebuilt() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    for role in ROLES {
        let out = dir.path().join(format!("run-{role}"));
        let prefix = format!("rk{}_", &role[..3]);
        let mut run = run_sh_command(
            &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
            &prefix,
        )
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
        wait_for_ticks(&out, 12_000);
        let killed = Command::new("pkill")
            .args(["-9", "-f", &format!("rths-{role} .*--ipc-prefix {prefix}")])
            .status()
            .unwrap();
        assert!(killed.success(), "pkill {role}");
        let (code, _) = wait_within(&mut run, Duration::from_secs(20), "run.sh");
        let mut err = String::new();
        std::io::Read::read_to_string(&mut run.stderr.take().unwrap(), &mut err).unwrap();
        assert_eq!(code, Some(137), "{role}: {err}");
        assert!(
            err.contains(&format!("{role} failed first (exit 137)")),
            "{err}"
        );
        let s = json(&out.join("summary.json"));
        assert_eq!(s["complete"], false, "{role}: {s}");
        assert!(rows(&out) >= 12_000 && samples_are_whole(&out), "{role}");
        if role == "controller" {
            assert_eq!(s["recovered"], true, "rebuilt by run.sh: {s}");
            assert_eq!(s["ticks"].as_u64(), Some(rows(&out)));
            // What run.sh saw, not a code of recover's own.
            assert_eq!(s["exit_code"], 137, "{s}");
            assert_eq!(s["culprit"], "controller", "{s}");
            let r = &s["recovery"];
            assert_eq!(r["controller_end"], "killed by signal 9 (exit 137)", "{s}");
            let commanded = r["rig_commanded_ticks"].as_u64().unwrap();
            assert_eq!(r["rows_lost"].as_u64(), Some(commanded - rows(&out)), "{s}");
            assert_eq!(
                json(&out.join("plant-sim.json"))["clock"]["commanded_ticks"].as_u64(),
                Some(commanded)
            );
        }
    }
    // A new run right after the crashes needs no clean-up.
    let out = dir.path().join("after");
    let o = run_sh(
        &[
            &cfg,
            "--pacing",
            "free",
            "--duration",
            "2",
            "--out",
            out.to_str().unwrap(),
        ],
        "rkcon_",
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn sigterm_to_run_sh_ramps_out_and_keeps_the_data() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    let out = dir.path().join("term");
    let mut run = run_sh_command(
        &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
        "term_",
    )
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    wait_for_ticks(&out, 8_000);
    send_signal(run.id(), 15);
    let (code, took) = wait_within(&mut run, Duration::from_secs(20), "run.sh");
    assert_eq!(code, Some(130), "{}", logs(&out));
    assert!(took < Duration::from_secs(5), "{took:?}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "interrupted");
    assert_eq!(
        s["test_state"], "done",
        "a stop request is a ramp-out, not a fault"
    );
    assert_eq!(s["complete"], false);
    assert_eq!(s["safe_hold"]["ramp_ticks"], 1024, "0.25 s at 4096 Hz");
    assert_eq!(s["ticks"].as_u64(), Some(rows(&out)));
    assert!(samples_are_whole(&out));
}

#[test]
fn each_envelope_limit_and_a_nan_measurement_latch_ramp_and_exit_6() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    type Edit = fn(&mut Config);
    let cases: [(&str, Edit, &str); 6] = [
        (
            "stroke",
            |c| c.rig.envelope.stroke_mm = 1.0,
            "piston stroke",
        ),
        (
            "velocity",
            |c| c.rig.envelope.velocity_mm_per_s = 50.0,
            "piston velocity",
        ),
        ("force", |c| c.rig.envelope.force_kn = 0.5, "actuator force"),
        (
            "command",
            |c| c.rig.envelope.command_mm = 10.0,
            "command range",
        ),
        (
            "specimen",
            |c| c.rig.envelope.specimen_mm = 0.05,
            "specimen displacement",
        ),
        (
            "nan",
            |c| {
                c.faults.stage = FaultStage::PlantSim;
                c.faults.nan_at_tick = Some(7000);
            },
            "non-finite signal (NaN) at tick 7000",
        ),
    ];
    for (name, edit, limit) in cases {
        let sub = dir.path().join(name);
        std::fs::create_dir_all(&sub).unwrap();
        let cfg = config(&sub, true, edit);
        let out = sub.join("run");
        let o = run_sh(
            &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
            &format!("env{name}_"),
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(6), "{name}: {err}\n{}", logs(&out));
        assert!(
            err.contains("plant-sim failed first (exit 6)"),
            "{name}: {err}"
        );
        assert!(err.contains(limit), "{name}: {err}");
        let s = json(&out.join("summary.json"));
        assert_eq!(s["stop_reason"], "envelope-trip", "{name}");
        assert_eq!(s["test_state"], "latched", "{name}");
        assert_eq!(s["complete"], false, "{name}");
        // Every tick before the one that tripped is kept (for a refused command, its tick too: the
        // controller logged the command it sent); the trip's tick is where the ramp began.
        let hold = &s["safe_hold"];
        let kept = rows(&out) - u64::from(name == "command");
        assert_eq!(hold["from_tick"].as_u64(), Some(kept), "{name}: {s}");
        assert_eq!(hold["ramp_ticks"], 1024, "{name}");
        assert!(samples_are_whole(&out), "{name}");
        if name == "nan" {
            assert_eq!(rows(&out), 7000);
        }
    }
}

#[test]
fn a_diverging_ambc_trips_the_health_check_with_exit_7() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |c| {
        c.compensator.ambc.log10_gamma = [7.0, 7.0, 5.0, 3.0];
    });
    let out = dir.path().join("run");
    let o = run_sh(
        &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
        "health_",
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(7), "{err}\n{}", logs(&out));
    assert!(err.contains("controller failed first (exit 7)"), "{err}");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["stop_reason"], "health-trip");
    assert_eq!(s["test_state"], "latched");
    let trip = s["errors"]["controller"].as_str().unwrap();
    let tick: u64 = trip.rsplit(' ').next().unwrap().parse().unwrap();
    assert_eq!(rows(&out), tick, "{trip}");
    assert_eq!(s["safe_hold"]["from_tick"].as_u64(), Some(tick));
}

#[test]
fn a_stalled_stage_is_named_after_its_timeout() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |c| {
        c.realtime.input_timeout_s = 0.5;
        c.faults.stage = FaultStage::NumericalSubstructure;
        c.faults.stall_at_tick = Some(6000);
        c.faults.stall_s = 3.0;
    });
    let out = dir.path().join("run");
    let start = Instant::now();
    let o = run_sh(
        &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
        "stall_",
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(4), "{err}\n{}", logs(&out));
    assert!(
        err.contains("numerical-substructure failed")
            || err.contains("numerical-substructure is silent"),
        "{err}"
    );
    assert!(start.elapsed() < Duration::from_secs(30));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["complete"], false);
    assert_eq!(s["test_state"], "latched");
    assert_eq!(rows(&out), 6000, "every tick before the stall is kept");
}

#[test]
fn sigterm_to_any_one_daemon_stops_all_three_cleanly() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    for (victim, role) in ROLES.iter().enumerate() {
        let out = dir.path().join(format!("term-{role}"));
        let mut children = spawn_all(&cfg, &out, &format!("t1{}_", &role[..3]), &[]);
        wait_for_ticks(&out, 6_000);
        send_signal(children[victim].id(), 15);
        for (i, child) in children.iter_mut().enumerate() {
            let (code, took) = wait_within(child, Duration::from_secs(10), ROLES[i]);
            assert_eq!(
                code,
                Some(0),
                "{} after SIGTERM to {role}:\n{}",
                ROLES[i],
                logs(&out)
            );
            assert!(took < Duration::from_secs(3), "{}: {took:?}", ROLES[i]);
        }
        let s = json(&out.join("summary.json"));
        assert_eq!(s["stop_reason"], "interrupted", "{role}");
        assert_eq!(s["test_state"], "done", "{role}: a ramp-out");
        assert_eq!(s["complete"], false);
        assert_eq!(s["ticks"].as_u64(), Some(rows(&out)), "{role}");
        assert!(samples_are_whole(&out));
    }
}
