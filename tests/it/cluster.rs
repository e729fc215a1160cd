//! A study on one machine that stops part-way keeps what it finished, and `--resume` completes it
//! to the bytes of an uninterrupted run (the MPI side is in `cluster_mpi`).

use crate::common::{rths, stderr};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The Monte Carlo arguments of these tests, writing to `out`.
fn montecarlo(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "montecarlo",
        "--n",
        "30",
        "--levels",
        "30",
        "--duration",
        "6",
        "--seed",
        "3",
        "--jobs",
        "2",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.push(out.display().to_string());
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

/// table.json without what says how and how fast the study ran.
pub fn table_json(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("table.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let o = v.as_object_mut().unwrap();
    assert!(o.remove("wall_time_s").is_some() && o.remove("jobs").is_some());
    v
}

/// table.md without its last line (how many runs ran, how fast, on what).
pub fn table_md(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("table.md")).unwrap();
    let (body, last) = text.trim_end().rsplit_once('\n').unwrap();
    assert!(last.contains(" runs in "), "{last}");
    body.to_string()
}

/// Every file of a study's directory but table.json and table.md, byte for byte, by name.
pub fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            !matches!(
                p.file_name().unwrap().to_str(),
                Some("table.json" | "table.md")
            )
        })
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    out.sort();
    out
}

/// Asserts that two study directories hold the same results.
pub fn same_study(a: &Path, b: &Path) {
    let (fa, fb) = (files(a), files(b));
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(
        names(&fa),
        names(&fb),
        "{} and {}",
        a.display(),
        b.display()
    );
    for ((name, x), (_, y)) in fa.iter().zip(&fb) {
        assert!(
            x == y,
            "{name} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
    assert_eq!(table_json(a), table_json(b));
    assert_eq!(table_md(a), table_md(b));
}

/// Lines of a file (0 when it is not there yet).
pub fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

#[test]
fn a_study_stopped_by_a_signal_keeps_its_runs_and_resume_finishes_it_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let o = rths(
        &montecarlo(&whole, &[])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(lines(&whole.join("runs.csv")), 1 + 90);

    let cut = dir.path().join("cut");
    let child = Command::new(env!("CARGO_BIN_EXE_rths"))
        .args(montecarlo(&cut, &[]))
        .current_dir(crate::common::root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while lines(&cut.join("runs.csv")) < 1 + 10 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let o = child.wait_with_output().unwrap();
    let log = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{log}");
    let kept = lines(&cut.join("runs.csv")) - 1;
    assert!(
        log.contains("stopped by a signal")
            && log.contains(&format!("{kept} of 90 runs done"))
            && log.contains("--resume"),
        "{log}"
    );
    assert!((10..90).contains(&kept), "{kept} rows kept");
    assert!(!cut.join("table.md").exists());

    let resumed = rths(
        &montecarlo(&cut, &["--resume"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    assert!(
        stderr(&resumed).contains(&format!("progress: 0/{} runs", 90 - kept)),
        "{}",
        stderr(&resumed)
    );
    same_study(&whole, &cut);

    // A finished study's runs.csv resumes to nothing left to run, the same bytes again.
    let again = rths(
        &montecarlo(&cut, &["--resume"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(again.status.success(), "{}", stderr(&again));
    same_study(&whole, &cut);

    // Another seed's study, or another record length, is not this one: refused, saying which.
    for (at, value, says) in [(8, "4", "--seed 4"), (6, "7", "")] {
        let mut other = montecarlo(&cut, &["--resume"]);
        other[at] = value.into();
        let refused = rths(&other.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(refused.status.code(), Some(1), "{}", stderr(&refused));
        let e = stderr(&refused);
        assert!(
            e.contains("a study of other inputs") && e.contains(says),
            "{e}"
        );
    }
    same_study(&whole, &cut);
    // Without runs.csv there is nothing to resume.
    let none = dir.path().join("none");
    let refused = rths(
        &montecarlo(&none, &["--resume"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(
        stderr(&refused).contains("nothing to resume"),
        "{}",
        stderr(&refused)
    );
}
