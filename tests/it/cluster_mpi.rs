//! The studies over the ranks of an MPI job (feature `mpi`; Open MPI's `mpirun`, oversubscribed on
//! a small machine): the bytes of the one-machine run for any number of ranks, a rank killed or
//! frozen mid-study named with what it ran, and `--resume` completing the study to the same bytes.

use crate::cluster::{lines, same_study};
use crate::common::{rths, stderr};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// `rths args` under `mpirun -np ranks`, not yet waited for.
fn mpirun(ranks: usize, args: &[String]) -> Child {
    Command::new("mpirun")
        .args(["--oversubscribe", "-np", &ranks.to_string()])
        .arg(env!("CARGO_BIN_EXE_rths"))
        .args(args)
        .current_dir(crate::common::root())
        // Open MPI refuses root unless told; CI runs as root.
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mpirun runs (Open MPI: apt install openmpi-bin libopenmpi-dev)")
}

/// `rths args` under `mpirun -np ranks`, to its end.
fn mpi(ranks: usize, args: &[String]) -> Output {
    mpirun(ranks, args).wait_with_output().unwrap()
}

/// The arguments, as owned strings, with `--out out` last.
fn args(list: &[&str], out: &Path) -> Vec<String> {
    let mut a: Vec<String> = list.iter().map(|s| s.to_string()).collect();
    a.extend(["--out".to_string(), out.display().to_string()]);
    a
}

/// The process of rank `rank` of a job whose ranks' command lines hold `marker`.
fn rank_pid(marker: &str, rank: usize) -> u32 {
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        for e in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let cmd = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
            let env = std::fs::read(e.path().join("environ")).unwrap_or_default();
            let has = |hay: &[u8], needle: &str| {
                hay.split(|&b| b == 0)
                    .any(|w| String::from_utf8_lossy(w).contains(needle))
            };
            if has(&cmd, marker)
                && !has(&cmd, "mpirun")
                && has(&env, &format!("OMPI_COMM_WORLD_RANK={rank}"))
            {
                return pid;
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("no rank {rank} of a job on {marker}");
}

/// Waits until `path` has at least `n` lines, or panics after two minutes.
fn wait_for_lines(path: &Path, n: usize) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while lines(path) < n {
        assert!(
            Instant::now() < deadline,
            "{} never reached {n} lines",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

const MONTECARLO: [&str; 11] = [
    "montecarlo",
    "--n",
    "100",
    "--levels",
    "30",
    "--duration",
    "4",
    "--seed",
    "1",
    "--jobs",
    "1",
];

#[test]
fn montecarlo_over_2_and_3_ranks_and_after_a_killed_rank_writes_the_bytes_of_one_machine() {
    let dir = tempfile::tempdir().unwrap();
    let one = dir.path().join("threads");
    let mut threads = MONTECARLO.to_vec();
    threads[10] = "2";
    let o = rths(
        &args(&threads, &one)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        lines(&one.join("runs.csv")),
        1 + 300,
        "100 samples × 3 compensators"
    );
    for ranks in [1, 2, 3] {
        let out = dir.path().join(format!("ranks{ranks}"));
        let o = mpi(ranks, &args(&MONTECARLO, &out));
        let log = stderr(&o);
        assert!(o.status.success(), "{log}");
        // Progress across the ranks, on rank 0 only.
        assert_eq!(log.matches("progress: 0/300 runs").count(), 1, "{log}");
        assert!(log.contains("progress: 300/300 runs"), "{log}");
        if ranks > 1 {
            let md = std::fs::read_to_string(out.join("table.md")).unwrap();
            assert!(
                md.contains(&format!("on {ranks} ranks × 1 thread(s)")),
                "{md}"
            );
        }
        same_study(&one, &out);
    }

    // Rank 2 killed mid-study: the study ends naming it and its run, the rows so far kept.
    let cut = dir.path().join("killed");
    let job = mpirun(3, &args(&MONTECARLO, &cut));
    wait_for_lines(&cut.join("runs.csv"), 1 + 30);
    let pid = rank_pid(&cut.display().to_string(), 2);
    let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
    let o = job.wait_with_output().unwrap();
    let log = stderr(&o);
    assert!(!o.status.success(), "{log}");
    let kept = lines(&cut.join("runs.csv")) - 1;
    assert!((30..300).contains(&kept), "{kept} rows kept\n{log}");
    assert!(
        log.contains(&format!("rank 2 (pid {pid} on "))
            && log.contains("had ended, while running run ")
            && log.contains(&format!("{kept} of 300 runs done"))
            && log.contains("--resume"),
        "{log}"
    );
    assert!(!cut.join("table.md").exists());

    // Resumed over two ranks: only the rest runs, and the study is the one-machine study.
    let mut resume = args(&MONTECARLO, &cut);
    resume.push("--resume".into());
    let o = mpi(2, &resume);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!("progress: 0/{} runs", 300 - kept)),
        "{}",
        stderr(&o)
    );
    same_study(&one, &cut);
}

#[test]
fn a_frozen_rank_ends_the_study_after_the_rank_timeout_naming_it_and_its_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frozen");
    let mut a = args(&MONTECARLO, &out);
    a.extend(["--rank-timeout".to_string(), "3".to_string()]);
    let job = mpirun(2, &a);
    wait_for_lines(&out.join("runs.csv"), 1 + 10);
    let pid = rank_pid(&out.display().to_string(), 1);
    let _ = Command::new("kill")
        .args(["-STOP", &pid.to_string()])
        .status();
    let started = Instant::now();
    let o = job.wait_with_output().unwrap();
    let log = stderr(&o);
    assert!(!o.status.success(), "{log}");
    assert!(started.elapsed() < Duration::from_secs(60), "{log}");
    assert!(
        log.contains(&format!("rank 1 (pid {pid} on "))
            && log.contains("sent nothing for 3 s while running run ")
            && log.contains("--resume"),
        "{log}"
    );
    let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
}

#[test]
fn tune_over_2_and_3_ranks_moves_the_swarm_of_one_machine() {
    let dir = tempfile::tempdir().unwrap();
    let tune = |jobs: &str| {
        [
            "tune",
            "--particles",
            "4",
            "--generations",
            "2",
            "--samples",
            "5",
            "--seed",
            "2",
            "--jobs",
            jobs,
        ]
        .map(String::from)
        .to_vec()
    };
    let one = dir.path().join("threads");
    let mut a = tune("2");
    a.extend(["--out".to_string(), one.display().to_string()]);
    let o = rths(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = |d: &Path| {
        [
            "checkpoint.json",
            "history.csv",
            "best.toml",
            "convergence.png",
            "convergence.svg",
        ]
        .map(|f| (f, std::fs::read(d.join(f)).unwrap()))
    };
    for ranks in [2, 3] {
        let out = dir.path().join(format!("ranks{ranks}"));
        let mut a = tune("1");
        a.extend(["--out".to_string(), out.display().to_string()]);
        let o = mpi(ranks, &a);
        assert!(o.status.success(), "{}", stderr(&o));
        let said = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(
            said.contains(&format!("on {ranks} ranks")) && said.contains("exchange a batch"),
            "{said}"
        );
        for ((f, x), (_, y)) in bytes(&one).iter().zip(bytes(&out)) {
            assert!(*x == y, "{f} differs over {ranks} ranks");
        }
    }
}

#[test]
fn benchmark_over_2_and_3_ranks_writes_the_bytes_of_one_machine() {
    let dir = tempfile::tempdir().unwrap();
    let bench = |jobs: &'static str| {
        vec![
            "benchmark",
            "--cases",
            "2,3",
            "--n",
            "3",
            "--compensators",
            "iff,ambc",
            "--duration",
            "5",
            "--jobs",
            jobs,
        ]
    };
    let one = dir.path().join("threads");
    let o = rths(
        &args(&bench("2"), &one)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(lines(&one.join("runs.csv")), 1 + 2 * 2 * 4);
    for ranks in [2, 3] {
        let out = dir.path().join(format!("ranks{ranks}"));
        let o = mpi(ranks, &args(&bench("1"), &out));
        assert!(o.status.success(), "{}", stderr(&o));
        same_study(&one, &out);
    }
}

#[test]
fn neighbourhood_over_2_ranks_draws_the_maps_of_one_machine() {
    let dir = tempfile::tempdir().unwrap();
    let maps = |jobs: &'static str| {
        vec![
            "neighbourhood",
            "--samples",
            "2",
            "--grid",
            "3",
            "--jobs",
            jobs,
        ]
    };
    let one = dir.path().join("threads");
    let o = rths(
        &args(&maps("2"), &one)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("ranks2");
    let o = mpi(2, &args(&maps("1"), &out));
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["maps.csv", "neighbourhood.png", "neighbourhood.svg"] {
        assert!(
            std::fs::read(one.join(f)).unwrap() == std::fs::read(out.join(f)).unwrap(),
            "{f} differs over 2 ranks"
        );
    }
}
