//! Helpers shared by the integration tests: run the real `rths` binary from the workspace root.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root, where `configs/` and `data/` live.
#[allow(dead_code)]
pub fn root() -> PathBuf {
    // The tests belong to shared/studies; the workspace is two levels up.
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs `rths` with `args` from the workspace root.
#[allow(dead_code)]
pub fn rths(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rths"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("rths runs")
}

/// stderr of a run as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The JSON summary a `--json` run printed.
#[allow(dead_code)] // not every test binary that includes this module uses it
pub fn summary(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "rths failed: {}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("one JSON object on stdout")
}

/// Where the binaries of this build are.
#[allow(dead_code)]
pub fn bin_dir() -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_rths"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// A copy of the paper config with `edits` applied; `no_rt` drops pinning and priorities, so that a
/// free-running ring does not starve the machine the tests run on.
#[allow(dead_code)]
pub fn config(dir: &Path, no_rt: bool, edits: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(root().join("configs/paper.toml")).unwrap();
    text = text.replace("../data/", &format!("{}/data/", root().display()));
    if no_rt {
        text = text
            .replace("priorities = [80, 79, 78]", "priorities = [0, 0, 0]")
            .replace("\ncpu = 0 ", "\n# cpu = 0 ");
        text = text
            .replace("lock_memory = true", "lock_memory = false")
            .replace("hold_dma_latency = true", "hold_dma_latency = false");
    }
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?} not in paper.toml");
        text = text.replace(from, to);
    }
    let path = dir.join("test.toml");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// `scripts/run.sh` with `args`, this build's binaries and the bench `prefix`, ready to run or spawn.
#[allow(dead_code)]
pub fn run_sh_command(args: &[&str], prefix: &str) -> Command {
    let mut c = Command::new(root().join("scripts/run.sh"));
    c.args(args)
        .args(["--ipc-prefix", prefix])
        .env("RTHS_BIN_DIR", bin_dir())
        .current_dir(root());
    c
}

/// Runs `scripts/run.sh` with this build's binaries on the bench `prefix`.
#[allow(dead_code)]
pub fn run_sh(args: &[&str], prefix: &str) -> Output {
    run_sh_command(args, prefix).output().expect("run.sh runs")
}

/// Rows of a run's samples.csv (0 when it is missing).
#[allow(dead_code)]
pub fn rows(out: &Path) -> u64 {
    std::fs::read_to_string(out.join("samples.csv"))
        .map_or(0, |t| t.lines().count().saturating_sub(1) as u64)
}

/// A JSON file, parsed.
#[allow(dead_code)]
pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

/// The three daemons' logs of a run directory, for failure messages.
#[allow(dead_code)]
pub fn logs(out: &Path) -> String {
    ["plant-sim", "numerical-substructure", "controller"]
        .iter()
        .map(|r| {
            format!(
                "--- {r}\n{}",
                std::fs::read_to_string(out.join(format!("{r}.log"))).unwrap_or_default()
            )
        })
        .collect()
}

/// Sends `signal` to process `pid` with the system's kill command.
#[allow(dead_code)]
pub fn send_signal(pid: u32, signal: i32) {
    let ok = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{signal} {pid}");
}
