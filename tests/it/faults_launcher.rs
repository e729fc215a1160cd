//! Faults around the test: the launcher, the iceoryx2 prefix, the start-up, the culprit.
//! Each scenario runs this build's binaries with free pacing and no real-time settings, on its own
//! iceoryx2 prefix.

use crate::common;
use crate::common::{
    bench, bin_dir, config, json, logs, rths, run_sh, run_sh_command, send_signal, stderr,
    wait_for_ticks, wait_within,
};
use rths_model::config::FaultStage;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// A child's stderr, read to the end.
fn child_stderr(child: &mut Child) -> String {
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    err
}

#[test]
fn run_sh_ends_every_time_the_three_daemons_fail_together_at_start_up() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // A one-row record: every daemon refuses it within milliseconds of the others.
    let record = dir.path().join("one-row.csv");
    std::fs::write(&record, "0.0,0.0\n").unwrap();
    let cfg = config(dir.path(), true, |c| {
        c.ground_motion.record = record.clone()
    });
    let mut slowest = Duration::ZERO;
    for i in 0..30 {
        let out = dir.path().join(format!("run{i}"));
        let mut run = run_sh_command(
            &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
            "h2_spin_",
        )
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
        // A spinning run.sh never ends by itself; 30 s is far beyond a start-up on a loaded machine.
        let (code, took) = wait_within(&mut run, Duration::from_secs(30), "run.sh");
        let err = child_stderr(&mut run);
        assert_eq!(code, Some(2), "repeat {i}: {err}\n{}", logs(&out));
        assert!(err.contains("failed first (exit 2)"), "repeat {i}: {err}");
        assert!(
            err.contains("needs at least 2 samples"),
            "repeat {i}: {err}"
        );
        slowest = slowest.max(took);
    }
    eprintln!("slowest of 30 start-up failures: {slowest:?}");
}

/// The pids of the daemons of the prefix `prefix`, found by their command lines.
fn daemon_pids(prefix: &str) -> Vec<u32> {
    let o = std::process::Command::new("pgrep")
        .args(["-f", &format!("rths-[a-z-]+ .*--ipc-prefix {prefix}$")])
        .output()
        .unwrap();
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| l.trim().parse().unwrap())
        .collect()
}

/// Whether process `pid` still runs (a zombie waiting for its reaper has ended).
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .map(|(_, rest)| rest.trim_start().to_string())
        })
        .is_some_and(|rest| !rest.starts_with('Z') && !rest.starts_with('X'))
}

#[test]
fn kill_9_of_run_sh_stops_all_three_daemons_with_a_ramp_out_and_an_incomplete_summary() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    let out = dir.path().join("orphan");
    let prefix = "h2_orphan_";
    let mut run = run_sh_command(
        &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
        prefix,
    )
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    wait_for_ticks(&out, 10_000);
    let pids = daemon_pids(prefix);
    assert_eq!(pids.len(), 3, "the three daemons of {prefix}: {pids:?}");
    send_signal(run.id(), 9);
    let killed = Instant::now();
    let _ = run.wait();
    while pids.iter().any(|p| alive(*p)) {
        assert!(
            killed.elapsed() < Duration::from_secs(20),
            "daemons still running 20 s after run.sh died: {:?}\n{}",
            pids.iter().filter(|p| alive(**p)).collect::<Vec<_>>(),
            logs(&out)
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    eprintln!(
        "all three daemons ended {:?} after kill -9 of run.sh",
        killed.elapsed()
    );
    let s = json(&out.join("summary.json"));
    assert_eq!(s["complete"], false, "{s}");
    assert_eq!(s["stop_reason"], "interrupted", "{s}");
    assert_eq!(s["test_state"], "done", "a ramp-out, not a fault: {s}");
    assert_eq!(s["safe_hold"]["ramp_ticks"], 1024, "{s}");
    assert!(s["ticks"].as_u64().unwrap() >= 10_000, "{s}");
    for role in ["plant-sim", "numerical-substructure", "controller"] {
        let e = s["errors"][role].as_str().unwrap_or_default();
        assert!(e.contains("launcher") && e.contains("died"), "{role}: {s}");
    }
}

#[test]
fn a_second_bench_on_a_prefix_in_use_is_refused_and_the_first_completes_byte_identical() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // A 3 s stall at tick 12,500 keeps the first test running while the second is tried, however
    // fast the machine (the samples do not depend on time under free pacing).
    let cfg = config(dir.path(), true, |c| {
        c.realtime.input_timeout_s = 10.0;
        c.faults.stage = FaultStage::NumericalSubstructure;
        c.faults.stall_at_tick = Some(12_500);
        c.faults.stall_s = 3.0;
    });
    let prefix = "h2_twice_";
    let first_out = dir.path().join("first");
    let mut first = run_sh_command(
        &[
            &cfg,
            "--pacing",
            "free",
            "--out",
            first_out.to_str().unwrap(),
        ],
        prefix,
    )
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    wait_for_ticks(&first_out, 12_153);
    let holder = format!("in use by the test in {}", first_out.display());

    let second_out = dir.path().join("second");
    let o = run_sh(
        &[
            &cfg,
            "--pacing",
            "free",
            "--out",
            second_out.to_str().unwrap(),
        ],
        prefix,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(&holder), "{}", stderr(&o));
    assert!(
        !second_out.join("samples.csv").exists(),
        "nothing of the second ran"
    );

    let o = rths(&["clean", "--ipc-prefix", prefix]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&holder),
        "clean refuses: {}",
        stderr(&o)
    );

    for role in ["controller", "numerical-substructure", "plant-sim"] {
        let o = std::process::Command::new(bin_dir().join(format!("rths-{role}")))
            .args(["--config", &cfg, "--ipc-prefix", prefix, "--pacing", "free"])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{role}: {}", stderr(&o));
        assert!(stderr(&o).contains(&holder), "{role}: {}", stderr(&o));
    }
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first test was still running while the others were refused"
    );
    let (code, _) = wait_within(&mut first, Duration::from_secs(120), "the first run.sh");
    let err = child_stderr(&mut first);
    assert_eq!(code, Some(0), "{err}\n{}", logs(&first_out));

    let alone = dir.path().join("alone");
    let o = run_sh(
        &[&cfg, "--pacing", "free", "--out", alone.to_str().unwrap()],
        "h2_alone_",
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (a, b) = (
        std::fs::read(first_out.join("samples.csv")).unwrap(),
        std::fs::read(alone.join("samples.csv")).unwrap(),
    );
    assert!(
        a == b,
        "the first test's samples differ from an undisturbed run's"
    );
    assert_eq!(json(&first_out.join("summary.json"))["complete"], true);
}

#[test]
fn a_daemon_stopped_for_5_s_is_named_the_culprit_by_run_sh_and_the_summary() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |c| c.realtime.input_timeout_s = 1.0);
    for (i, victim) in [
        "controller",
        "controller",
        "numerical-substructure",
        "plant-sim",
    ]
    .into_iter()
    .enumerate()
    {
        let out = dir.path().join(format!("stop-{i}-{victim}"));
        let prefix = format!("h2_sigstop{i}_");
        let mut run = run_sh_command(
            &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
            &prefix,
        )
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
        wait_for_ticks(&out, 8_000);
        let pid = daemon_pids(&prefix)
            .into_iter()
            .find(|p| {
                std::fs::read_to_string(format!("/proc/{p}/cmdline"))
                    .is_ok_and(|c| c.contains(&format!("rths-{victim}\0")))
            })
            .unwrap();
        send_signal(pid, libc_sig::SIGSTOP);
        // The scenario of the report: the stage frozen well past the 1 s input timeout.
        std::thread::sleep(Duration::from_secs(5));
        send_signal(pid, libc_sig::SIGCONT);
        let (code, _) = wait_within(&mut run, Duration::from_secs(60), "run.sh");
        let err = child_stderr(&mut run);
        assert_eq!(code, Some(4), "{victim}: {err}\n{}", logs(&out));
        assert!(
            err.contains(&format!("run.sh: {victim} failed first (exit 4)")),
            "{victim}: {err}\n{}",
            logs(&out)
        );
        let s = json(&out.join("summary.json"));
        assert_eq!(s["complete"], false, "{s}");
        eprintln!(
            "{victim} stopped 5 s: {} rows kept, safe hold {}",
            common::rows(&out),
            s["safe_hold"]
        );
        let errors = s["errors"].as_object().unwrap();
        assert!(!errors.is_empty(), "{s}");
        for (role, e) in errors {
            let e = e.as_str().unwrap();
            assert!(e.contains(victim), "{victim}: {role} blames another: {e}");
            for other in ["controller", "numerical-substructure", "plant-sim"] {
                if other != victim {
                    assert!(
                        !e.contains(&format!("{other} failed"))
                            && !e.contains(&format!("{other} is silent")),
                        "{victim}: {role} blames {other}: {e}"
                    );
                }
            }
        }
    }
}

/// The signal numbers of Linux the tests send.
mod libc_sig {
    pub const SIGSTOP: i32 = 19;
    pub const SIGCONT: i32 = 18;
}

/// The shared-memory files of the iceoryx2 prefix `prefix` in /dev/shm.
fn shm_files(prefix: &str) -> Vec<std::path::PathBuf> {
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| {
            e.file_name()
                .to_str()
                .and_then(|n| n.strip_prefix(prefix))
                .is_some_and(|r| r.bytes().take(20).all(|b| b.is_ascii_hexdigit()))
        })
        .map(|e| e.path())
        .collect()
}

#[test]
fn a_shared_memory_file_of_the_prefix_another_user_owns_is_named_with_the_fix() {
    use std::os::unix::fs::PermissionsExt;
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    let prefix = "h2_foreign_";
    let short = |name: &str| {
        let out = dir.path().join(name);
        let args = ["--pacing", "free", "--duration", "0.5", "--out"];
        let mut a: Vec<&str> = vec![&cfg];
        a.extend(args);
        a.push(out.to_str().unwrap());
        run_sh(&a, prefix)
    };
    let o = short("first");
    assert!(o.status.success(), "{}", stderr(&o));
    // iceoryx2's nodes, services and sockets are in a directory only this user can enter.
    let root = rths_runtime::ipc::root_dir();
    let mode = std::fs::metadata(&root).unwrap().permissions().mode();
    assert_eq!(mode & 0o077, 0, "{}: mode {mode:o}", root.display());
    // iceoryx2's node counter of the prefix, left behind by every run.
    let files = shm_files(prefix);
    let mgmt = files
        .iter()
        .find(|p| p.to_str().unwrap().ends_with(".global_mgmt"))
        .unwrap_or_else(|| panic!("no global_mgmt among {files:?}"))
        .clone();
    let as_root = effective_uid() == 0;
    if as_root {
        // Root can make the file another user's, as that user could have created it first.
        let ok = std::process::Command::new("chown")
            .args(["65534", mgmt.to_str().unwrap()])
            .status()
            .unwrap();
        assert!(ok.success());
    } else {
        std::fs::set_permissions(&mgmt, std::fs::Permissions::from_mode(0o000)).unwrap();
    }
    let expected = if as_root {
        "belongs to"
    } else {
        "cannot be opened for reading and writing"
    };
    let o = short("blocked");
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(mgmt.to_str().unwrap()) && err.contains(expected),
        "{err}"
    );
    let o = std::process::Command::new(bin_dir().join("rths-plant-sim"))
        .args(["--config", &cfg, "--ipc-prefix", prefix, "--pacing", "free"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(expected), "{}", stderr(&o));

    let o = rths(&["clean", "--ipc-prefix", prefix]);
    if as_root {
        assert_eq!(
            o.status.code(),
            Some(2),
            "another user's file stays: {}",
            stderr(&o)
        );
        assert!(
            stderr(&o).contains(&format!("rm {}", mgmt.display())),
            "{}",
            stderr(&o)
        );
        std::fs::remove_file(&mgmt).unwrap(); // the fix the message gives
    } else {
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = short("after");
    assert!(o.status.success(), "{}", stderr(&o));
    let o = rths(&["clean", "--ipc-prefix", prefix]);
    assert!(o.status.success(), "{}", stderr(&o));
    let left = shm_files(prefix);
    assert!(
        !left
            .iter()
            .any(|p| p.to_str().unwrap().ends_with(".global_mgmt")),
        "rths clean leaves the node counter: {left:?}"
    );
}

/// The effective uid of this test process.
fn effective_uid() -> u32 {
    let o = std::process::Command::new("id").arg("-u").output().unwrap();
    String::from_utf8_lossy(&o.stdout).trim().parse().unwrap()
}

#[test]
fn a_killed_rig_server_is_blamed_on_plant_sim_by_every_daemon_and_by_run_sh() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |_| {});
    let port = common::free_udp_port();
    let mut server = std::process::Command::new(bin_dir().join("rths"))
        .args(["rig-server", "--config", &cfg])
        .args(["--listen", &format!("127.0.0.1:{port}")])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let udp_dir = dir.path().join("udp-config");
    std::fs::create_dir_all(&udp_dir).unwrap();
    let udp_cfg = config(&udp_dir, true, |c| {
        c.rig.kind = rths_model::config::RigKind::Udp;
        c.rig.udp.target = format!("127.0.0.1:{port}");
        c.rig.udp.arm_timeout_ms = 5000.0;
    });
    let out = dir.path().join("udp");
    let mut run = run_sh_command(
        &[&udp_cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
        "h2_rigkill_",
    )
    .stdout(Stdio::null())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    wait_for_ticks(&out, 6_000);
    server.kill().unwrap();
    let _ = server.wait();
    let (code, _) = wait_within(&mut run, Duration::from_secs(60), "run.sh");
    let err = child_stderr(&mut run);
    assert_eq!(code, Some(4), "{err}\n{}", logs(&out));
    assert!(
        err.contains("run.sh: plant-sim failed first (exit 4)"),
        "{err}"
    );
    for role in ["numerical-substructure", "controller"] {
        let log = std::fs::read_to_string(out.join(format!("{role}.log"))).unwrap();
        assert!(
            log.contains(&format!("{role}: culprit: plant-sim")),
            "{role} names plant-sim: {log}"
        );
    }
}

#[test]
fn daemons_started_by_hand_hold_their_prefix_against_run_sh_and_a_second_daemon() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // A stall keeps the test running while the others are tried.
    let cfg = config(dir.path(), true, |c| {
        c.realtime.input_timeout_s = 10.0;
        c.faults.stage = FaultStage::NumericalSubstructure;
        c.faults.stall_at_tick = Some(5_000);
        c.faults.stall_s = 3.0;
    });
    let prefix = "h2_byhand_";
    let out = dir.path().join("byhand");
    std::fs::create_dir_all(&out).unwrap();
    let mut children: Vec<Child> = ["controller", "numerical-substructure", "plant-sim"]
        .iter()
        .map(|role| {
            let log = std::fs::File::create(out.join(format!("{role}.log"))).unwrap();
            std::process::Command::new(bin_dir().join(format!("rths-{role}")))
                .args(["--config", &cfg, "--ipc-prefix", prefix, "--pacing", "free"])
                .args(["--out", out.to_str().unwrap()])
                .stdout(Stdio::null())
                .stderr(Stdio::from(log))
                .spawn()
                .unwrap()
        })
        .collect();
    wait_for_ticks(&out, 4_000);
    let other = dir.path().join("other");
    let o = run_sh(
        &[&cfg, "--pacing", "free", "--out", other.to_str().unwrap()],
        prefix,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("in use by running daemons"),
        "{}",
        stderr(&o)
    );
    let o = std::process::Command::new(bin_dir().join("rths-controller"))
        .args(["--config", &cfg, "--ipc-prefix", prefix, "--pacing", "free"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("a running controller"),
        "{}",
        stderr(&o)
    );
    for (child, role) in
        children
            .iter_mut()
            .zip(["controller", "numerical-substructure", "plant-sim"])
    {
        let (code, _) = wait_within(child, Duration::from_secs(120), role);
        assert_eq!(code, Some(0), "{role}:\n{}", logs(&out));
    }
    assert_eq!(json(&out.join("summary.json"))["complete"], true);
}
