//! Faults of the results rather than of the ring: a disk that fills up, a run directory that holds
//! an earlier run, and summaries that must say one thing about how a test ended. The daemons run
//! with this build's binaries, free pacing and no real-time settings.

use crate::common;
use crate::common::{
    ROLES, bench, bin_dir, config, json, logs, rows, rths, run_sh, spawn_all, spawn_all_with,
    stderr,
};
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// Samples the controller's ring holds (4 s at 4096 Hz): a stop later than that would have lost some.
const RING_SAMPLES: u64 = 1 << 14;

/// `program args…` under a file-size limit of `kib` KiB, with SIGXFSZ ignored, so that a write
/// past the limit is cut short and the next one fails with EFBIG (a disk that fills mid-row).
fn limited(program: &Path, kib: u64) -> Command {
    let mut c = Command::new("bash");
    c.args([
        "-c",
        &format!("trap '' XFSZ; ulimit -f {kib}; exec \"$0\" \"$@\""),
        program.to_str().unwrap(),
    ]);
    c
}

/// Waits for every child up to `limit` and returns their exit codes; kills them if they hang.
fn wait_all(children: &mut [Child], limit: Duration) -> Vec<Option<i32>> {
    let start = Instant::now();
    children
        .iter_mut()
        .enumerate()
        .map(|(i, child)| {
            loop {
                if let Some(status) = child.try_wait().unwrap() {
                    break status.code();
                }
                if start.elapsed() > limit {
                    let _ = child.kill();
                    panic!("{} did not stop within {limit:?}", ROLES[i]);
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        })
        .collect()
}

/// Every line of samples.csv has all its columns and the file ends on a newline.
fn ends_on_a_whole_row(path: &Path) -> bool {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut lines = text.lines();
    let header = lines.next().map_or(0, |h| h.split(',').count());
    header > 0 && text.ends_with('\n') && lines.all(|l| l.split(',').count() == header)
}

/// A run of `seconds` of the paper's test (bounded, so that a failure of the code under test ends).
fn short_config(dir: &Path, seconds: f64) -> String {
    config(dir, true, |c| c.test.duration_s = Some(seconds))
}

#[test]
fn a_full_disk_stops_the_test_at_once_names_the_cause_and_writes_an_incomplete_summary() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), 30.0);
    let out = dir.path().join("full");
    std::fs::create_dir_all(&out).unwrap();
    // Every write to /dev/full fails with ENOSPC, as on a full disk.
    std::os::unix::fs::symlink("/dev/full", out.join("samples.csv")).unwrap();
    let started = Instant::now();
    let mut children = spawn_all(&cfg, &out, "h1_full_", &[]);
    let codes = wait_all(&mut children, Duration::from_secs(120));
    let took = started.elapsed();
    let log = logs(&out);
    assert_eq!(codes, [Some(1), Some(0), Some(0)], "{log}");
    let controller = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(
        controller.contains("results could not be written")
            && controller.contains("No space left on device"),
        "{controller}"
    );
    let s = json(&out.join("summary.json"));
    assert_eq!(s["complete"], false, "{s}");
    assert_eq!(s["stop_reason"], "write-failed", "{s}");
    assert_eq!(s["test_state"], "latched", "{s}");
    let reason = s["incomplete_reason"].as_str().unwrap();
    assert!(reason.contains("No space left on device"), "{reason}");
    // The first flush fails (20 ms in): the loop stopped long before the ring could overflow, and
    // the rig ramped to its hold.
    let hold = &s["safe_hold"];
    let from = hold["from_tick"].as_u64().unwrap();
    eprintln!(
        "full disk: stopped at tick {from} of {}, hold after {} s, all three ended {took:?} after start",
        30 * 4096,
        hold["seconds"]
    );
    assert!(from < RING_SAMPLES, "stopped at tick {from}");
    assert_eq!(hold["ramp_ticks"], 1024, "{s}");
    assert!(hold["seconds"].as_f64().unwrap() < 1.0, "{hold}");
}

#[test]
fn a_write_that_fails_part_way_leaves_samples_ending_on_a_whole_row() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), 30.0);
    let out = dir.path().join("fsize");
    // 200 KiB: about a thousand rows, the limit falling inside one.
    let mut children = spawn_all_with(&cfg, &out, "h1_fsize_", &[], |role, program| {
        if role == "controller" {
            limited(program, 200)
        } else {
            Command::new(program)
        }
    });
    let codes = wait_all(&mut children, Duration::from_secs(120));
    let log = logs(&out);
    assert_eq!(codes, [Some(1), Some(0), Some(0)], "{log}");
    assert!(log.contains("File too large"), "{log}");
    let samples = out.join("samples.csv");
    let kept = rows(&out);
    let len = std::fs::metadata(&samples).unwrap().len();
    eprintln!("file-size limit: {kept} whole rows kept, {len} bytes of 204800");
    assert!(kept > 500, "{kept} rows");
    assert!(len < 200 * 1024, "cut back from the limit: {len} bytes");
    assert!(ends_on_a_whole_row(&samples), "a torn last row");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["complete"], false, "{s}");
    assert!(
        s["incomplete_reason"]
            .as_str()
            .unwrap()
            .contains(&format!("{kept} whole rows kept")),
        "{s}"
    );
    // The file reads back: a summary can be rebuilt from it.
    let o = rths(&[
        "recover",
        out.to_str().unwrap(),
        "--config",
        &cfg,
        "--reason",
        "disk full",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        json(&out.join("summary.json"))["ticks"].as_u64(),
        Some(kept)
    );
}

#[test]
fn a_parquet_file_cut_short_by_a_full_disk_keeps_its_whole_row_groups_and_reads_back() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // 30 s: a whole row group of 65,536 rows (16 s) and a second, shorter one.
    let cfg = short_config(dir.path(), 30.0);
    let whole = dir.path().join("whole");
    let o = rths(
        &["simulate", "--config", &cfg, "--format", "parquet", "--out"]
            .into_iter()
            .chain([whole.to_str().unwrap()])
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let size = std::fs::metadata(whole.join("samples.parquet"))
        .unwrap()
        .len();
    // A limit inside the second row group: the first is whole on disk, the second is not.
    let kib = size * 3 / 4 / 1024;
    let read = |p: &Path| {
        let mut n = 0u64;
        rths_results::parquet::for_each_row(p, |_, _| n += 1).map(|()| n)
    };

    // Offline.
    let part = dir.path().join("part");
    let o = limited(&bin_dir().join("rths"), kib)
        .args(["simulate", "--config", &cfg, "--format", "parquet", "--out"])
        .arg(&part)
        .current_dir(common::root())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("File too large"), "{}", stderr(&o));
    assert_eq!(read(&part.join("samples.parquet")), Ok(65_536));

    // Through the daemons: the test stops, the summary says how many rows the file kept.
    let out = dir.path().join("fsize");
    let mut children = spawn_all_with(
        &cfg,
        &out,
        "h11_pqfsize_",
        &["--format", "parquet"],
        |role, program| {
            if role == "controller" {
                limited(program, kib)
            } else {
                Command::new(program)
            }
        },
    );
    let codes = wait_all(&mut children, Duration::from_secs(120));
    let log = logs(&out);
    assert_eq!(codes, [Some(1), Some(0), Some(0)], "{log}");
    assert!(log.contains("File too large"), "{log}");
    let path = out.join("samples.parquet");
    assert!(std::fs::metadata(&path).unwrap().len() < kib * 1024);
    assert_eq!(read(&path), Ok(65_536));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["complete"], false, "{s}");
    assert!(
        s["incomplete_reason"]
            .as_str()
            .unwrap()
            .contains("65536 whole rows kept"),
        "{s}"
    );
    // The file reads back: a summary can be rebuilt from it.
    let o = rths(&[
        "recover",
        out.to_str().unwrap(),
        "--config",
        &cfg,
        "--reason",
        "disk full",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        json(&out.join("summary.json"))["ticks"].as_u64(),
        Some(65_536)
    );
}

#[test]
fn rths_simulate_fails_on_a_full_disk_and_leaves_whole_rows() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), 4.0);
    let full = dir.path().join("full");
    std::fs::create_dir_all(&full).unwrap();
    std::os::unix::fs::symlink("/dev/full", full.join("samples.csv")).unwrap();
    let o = rths(&[
        "simulate",
        "--config",
        &cfg,
        "--out",
        full.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("No space left on device"),
        "{}",
        stderr(&o)
    );

    let part = dir.path().join("part");
    let o = limited(&bin_dir().join("rths"), 200)
        .args([
            "simulate",
            "--config",
            &cfg,
            "--out",
            part.to_str().unwrap(),
        ])
        .current_dir(common::root())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("File too large"), "{}", stderr(&o));
    assert!(
        ends_on_a_whole_row(&part.join("samples.csv")),
        "a torn last row"
    );
    assert!(rows(&part) > 500);
}

#[test]
fn an_earlier_run_is_refused_unless_replace_is_given_and_replace_leaves_nothing_old() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), 1.0);
    let out = dir.path().join("run");
    let out_s = out.to_str().unwrap();
    let first = rths(&["simulate", "--config", &cfg, "--out", out_s]);
    assert!(first.status.success(), "{}", stderr(&first));
    let before = std::fs::read(out.join("summary.json")).unwrap();

    // rths simulate, run.sh and the controller each refuse it, with a line naming what it holds.
    let again = rths(&["simulate", "--config", &cfg, "--out", out_s]);
    assert_eq!(again.status.code(), Some(2), "{}", stderr(&again));
    let said =
        format!("{out_s} holds summary.json from an earlier run; pass --replace to overwrite");
    assert!(stderr(&again).contains(&said), "{}", stderr(&again));
    let run = run_sh(&[&cfg, "--pacing", "free", "--out", out_s], "h1_refuse_");
    assert_eq!(run.status.code(), Some(2), "{}", stderr(&run));
    assert!(stderr(&run).contains(&said), "{}", stderr(&run));
    assert!(
        !out.join("controller.log").exists(),
        "refused before any daemon started"
    );
    let controller = Command::new(bin_dir().join("rths-controller"))
        .args([
            "--config",
            &cfg,
            "--ipc-prefix",
            "h1_refuse_",
            "--out",
            out_s,
        ])
        .output()
        .unwrap();
    assert_eq!(controller.status.code(), Some(2), "{}", stderr(&controller));
    assert!(
        stderr(&controller).contains(&said),
        "{}",
        stderr(&controller)
    );
    assert_eq!(
        std::fs::read(out.join("summary.json")).unwrap(),
        before,
        "the earlier run is untouched"
    );

    // With --replace the earlier run's files go first: a stale report does not survive.
    std::fs::write(out.join("old-stage.json"), "{}").unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let run = run_sh(
        &[&cfg, "--pacing", "free", "--out", out_s, "--replace"],
        "h1_replace_",
    );
    assert!(run.status.success(), "{}\n{}", stderr(&run), logs(&out));
    assert!(
        !out.join("old-stage.json").exists(),
        "a stale report was left"
    );
    assert!(out.join("notes.txt").exists(), "only run files are removed");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["complete"], true, "{s}");
    assert!(
        s.get("ring_us").is_some(),
        "the daemons' summary, not the offline one: {s}"
    );
    let again = rths(&["simulate", "--config", &cfg, "--out", out_s, "--replace"]);
    assert!(again.status.success(), "{}", stderr(&again));
    assert!(
        !out.join("controller.log").exists(),
        "the daemons' files are gone"
    );
}

/// The summary's status, completeness and final state agree (one outcome says all three).
fn agrees(s: &serde_json::Value) {
    let status = s["status"].as_str().unwrap();
    assert_eq!(s["complete"] == true, status == "completed", "{s}");
    let done = matches!(status, "completed" | "interrupted")
        || (status == "incomplete" && s["stop_reason"] == "completed");
    let state = if done { "done" } else { "latched" };
    assert_eq!(s["test_state"], state, "{s}");
}

#[test]
fn a_summary_says_one_thing_about_how_the_test_ended() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), 12.0);
    let planned = 12 * 4096 + 1;

    // A stop signal to plant-sim: a ramp-out, interrupted.
    let out = dir.path().join("term");
    let mut children = spawn_all(&cfg, &out, "h1_term_", &[]);
    common::wait_for_ticks(&out, 6_000);
    common::send_signal(children[2].id(), 15);
    let codes = wait_all(&mut children, Duration::from_secs(60));
    assert_eq!(codes, [Some(0), Some(0), Some(0)], "{}", logs(&out));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["status"], "interrupted", "{s}");
    assert_eq!(s["exit_code"], 130, "{s}");
    assert_eq!(s["ticks_planned"], planned, "{s}");
    agrees(&s);

    // plant-sim killed: the others stop, the summary blames it and says the test latched.
    let out = dir.path().join("kill-plant");
    let mut children = spawn_all(&cfg, &out, "h1_kplant_", &[]);
    common::wait_for_ticks(&out, 6_000);
    common::send_signal(children[2].id(), 9);
    let codes = wait_all(&mut children, Duration::from_secs(60));
    assert_eq!(codes, [Some(4), Some(4), None], "{}", logs(&out));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["status"], "peer-failed", "{s}");
    assert_eq!(s["culprit"], "plant-sim", "{s}");
    assert_eq!(s["exit_code"], 4, "{s}");
    agrees(&s);

    // The controller killed: the summary is rebuilt from the config as run (12 s, not the
    // record's 41 s) and says how many ticks it holds.
    let out = dir.path().join("kill-controller");
    let mut children = spawn_all(&cfg, &out, "h1_kctl_", &[]);
    common::wait_for_ticks(&out, 6_000);
    common::send_signal(children[0].id(), 9);
    let codes = wait_all(&mut children, Duration::from_secs(60));
    assert_eq!(codes, [None, Some(4), Some(4)], "{}", logs(&out));
    let o = rths(&[
        "recover",
        out.to_str().unwrap(),
        "--reason",
        "controller died",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = json(&out.join("summary.json"));
    let kept = rows(&out);
    assert_eq!(s["ticks"].as_u64(), Some(kept), "{s}");
    assert_eq!(s["ticks_planned"], planned, "{s}");
    let reason = s["incomplete_reason"].as_str().unwrap();
    assert!(
        reason.contains(&format!("{kept} of {planned} ticks recorded")),
        "{reason}"
    );
    assert_eq!(s["status"], "incomplete", "{s}");
    agrees(&s);
    // Nobody told recover how the controller ended: it says so, and makes up no code or culprit.
    assert!(s["exit_code"].is_null() && s["culprit"].is_null(), "{s}");
    let r = &s["recovery"];
    assert_eq!(r["controller_end"], "unknown", "{s}");
    // The rows kept against what plant-sim applied: the rest died with the controller's memory.
    let commanded = json(&out.join("plant-sim.json"))["clock"]["commanded_ticks"]
        .as_u64()
        .unwrap();
    assert_eq!(r["rows_kept"].as_u64(), Some(kept), "{s}");
    assert_eq!(r["rig_commanded_ticks"].as_u64(), Some(commanded), "{s}");
    assert_eq!(r["rows_lost"].as_u64(), Some(commanded - kept), "{s}");
    assert!(commanded >= kept, "{commanded} commanded, {kept} rows");
    let said = rths(&["summary", out.to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&said.stdout).contains(&format!("{kept} of {planned} ticks")),
        "{}",
        String::from_utf8_lossy(&said.stdout)
    );
}

#[test]
fn recover_refuses_a_completed_run_and_never_drops_what_its_summary_said() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), 1.0);
    let out = dir.path().join("done");
    let o = common::run_sh_command(
        &[&cfg, "--pacing", "free", "--out", out.to_str().unwrap()],
        "h1_rec_",
    )
    .env("RTHS_GIT_COMMIT", "")
    .output()
    .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let before = json(&out.join("summary.json"));
    assert_eq!(before["complete"], true, "{before}");
    agrees(&before);
    let dir_s = out.to_str().unwrap();
    let o = rths(&["recover", dir_s, "--reason", "by mistake"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(json(&out.join("summary.json")), before, "untouched");

    let o = rths(&["recover", dir_s, "--reason", "rebuilt", "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let after = json(&out.join("summary.json"));
    for key in before.as_object().unwrap().keys() {
        assert!(
            !after[key].is_null() || before[key].is_null(),
            "{key} dropped: {after}"
        );
    }
    assert!(before["snr_db"].is_number(), "{before}");
    assert_eq!(after["snr_db"], before["snr_db"]);
    assert_eq!(after["git_commit"], before["git_commit"]);
    agrees(&after);
}

#[test]
fn recover_cuts_a_torn_last_row_says_how_many_bytes_and_rebuilds_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short_config(dir.path(), 1.0);
    let out = dir.path().join("torn");
    let o = rths(&["simulate", "--config", &cfg, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let samples = out.join("samples.csv");
    let whole = std::fs::read(&samples).unwrap();
    let rows_whole = rows(&out);
    // The last row written part-way, as by a controller killed mid-write: 37 bytes short.
    let torn = &whole[..whole.len() - 37];
    std::fs::write(&samples, torn).unwrap();
    std::fs::remove_file(out.join("summary.json")).unwrap();
    let o = rths(&[
        "recover",
        out.to_str().unwrap(),
        "--config",
        &cfg,
        "--reason",
        "torn",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let last_row = whole[..whole.len() - 1]
        .iter()
        .rposition(|&b| b == b'\n')
        .unwrap()
        + 1;
    let dropped = torn.len() - last_row;
    assert!(
        err.contains(&format!("{dropped} bytes cut"))
            && err.contains(&format!("{} whole rows", rows_whole - 1)),
        "{err}"
    );
    // The file now ends on its last whole row, and the summary is over exactly those rows.
    assert_eq!(std::fs::read(&samples).unwrap(), whole[..last_row]);
    let s = json(&out.join("summary.json"));
    assert_eq!(s["ticks"].as_u64(), Some(rows_whole - 1), "{s}");
    assert_eq!(
        s["recovery"]["torn_bytes_dropped"].as_u64(),
        Some(dropped as u64)
    );
    assert!(
        s["incomplete_reason"]
            .as_str()
            .unwrap()
            .contains(&format!("torn last row of {dropped} bytes cut")),
        "{s}"
    );
    // A second recovery finds nothing torn.
    let o = rths(&[
        "recover",
        out.to_str().unwrap(),
        "--config",
        &cfg,
        "--reason",
        "again",
    ]);
    assert!(
        o.status.success() && !stderr(&o).contains("torn"),
        "{}",
        stderr(&o)
    );
}
