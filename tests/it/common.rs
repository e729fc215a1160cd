//! Helpers shared by the integration tests: run the real `rths` binary from the workspace root.

use rths_model::config::Config;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// The bench lock: a test holds it for its whole length when it starts the daemons (by hand or
/// through `scripts/run.sh`), a `rths rig-server` or UDP rig on loopback, or a `rths scope` on an
/// iceoryx2 prefix, or when it times how fast something stops. Such tests share the machine's CPU 0
/// (the daemons' pin, at real-time priority in some tests), run.sh's lock on that CPU (a second
/// pinned test is refused while one holds it), iceoryx2's directory and loopback's ports, and
/// their time limits assume nothing else of theirs runs. The tests are threads of one process:
/// this lock runs them one at a time.
static BENCH: Mutex<()> = Mutex::new(());

/// Takes [`BENCH`] until the guard is dropped; a test that failed holding it does not block the
/// next.
pub fn bench() -> MutexGuard<'static, ()> {
    BENCH.lock().unwrap_or_else(|e| e.into_inner())
}

/// The workspace root, where `configs/` and `data/` live.
pub fn root() -> PathBuf {
    // The tests belong to shared/studies; the workspace is two levels up.
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs `rths` with `args` from the workspace root.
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
pub fn summary(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "rths failed: {}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("one JSON object on stdout")
}

/// Where the binaries of this build are.
pub fn bin_dir() -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_rths"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The paper config as loaded: validated, its record path made absolute.
pub fn paper() -> Config {
    Config::load(&root().join("configs/paper.toml")).expect("configs/paper.toml loads")
}

/// Writes `config` as `dir/name` and returns the file's path; nothing is checked, so that a test of
/// bad input can write a bad value.
pub fn write_config(dir: &Path, name: &str, config: &Config) -> String {
    let path = dir.join(name);
    std::fs::write(&path, config.to_toml()).unwrap();
    path.to_str().unwrap().to_string()
}

/// The paper config changed by `edit`, written as `dir/test.toml`; `no_rt` drops the priorities,
/// the memory lock and the DMA latency hold, so that a free-running ring does not starve the
/// machine the tests run on (the daemons stay pinned to CPU 0, as paper.toml says). The file is
/// read back to check that it holds exactly the config meant.
pub fn config(dir: &Path, no_rt: bool, edit: impl FnOnce(&mut Config)) -> String {
    let mut c = paper();
    if no_rt {
        let r = &mut c.realtime;
        r.priorities = [0, 0, 0];
        r.lock_memory = false;
        r.hold_dma_latency = false;
    }
    edit(&mut c);
    let path = write_config(dir, "test.toml", &c);
    let back = Config::load(Path::new(&path)).unwrap_or_else(|e| panic!("{path}: {e}"));
    assert_eq!(back, c, "{path} does not read back as written");
    path
}

/// Waits until the samples.csv in `out` holds at least `ticks` rows; fails after a minute.
pub fn wait_for_ticks(out: &Path, ticks: u64) {
    let start = Instant::now();
    while rows(out) < ticks {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the test did not reach tick {ticks}:\n{}",
            logs(out)
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// `scripts/run.sh` with `args`, this build's binaries and the iceoryx2 prefix `prefix`, ready to
/// run or spawn.
pub fn run_sh_command(args: &[&str], prefix: &str) -> Command {
    // Through `env --default-signal=INT`: a test runner started in the background has SIGINT
    // ignored, which run.sh would inherit and could not trap (bash keeps signals ignored at entry),
    // so a Ctrl-C test would pass or fail by how the suite was started.
    let mut c = Command::new("env");
    c.arg("--default-signal=INT")
        .arg(root().join("scripts/run.sh"))
        .args(args)
        .args(["--ipc-prefix", prefix])
        .env("RTHS_BIN_DIR", bin_dir())
        .current_dir(root());
    c
}

/// Runs `scripts/run.sh` with this build's binaries on the iceoryx2 prefix `prefix`.
pub fn run_sh(args: &[&str], prefix: &str) -> Output {
    run_sh_command(args, prefix).output().expect("run.sh runs")
}

/// Rows of a run's samples.csv (0 when it is missing).
pub fn rows(out: &Path) -> u64 {
    std::fs::read_to_string(out.join("samples.csv"))
        .map_or(0, |t| t.lines().count().saturating_sub(1) as u64)
}

/// A JSON file, parsed.
pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

/// The three daemons' logs of a run directory, for failure messages.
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
pub fn send_signal(pid: u32, signal: i32) {
    let ok = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{signal} {pid}");
}

/// Waits for a child up to `limit`; kills it and fails the test if it has not ended by then.
pub fn wait_within(
    child: &mut std::process::Child,
    limit: Duration,
    what: &str,
) -> (Option<i32>, Duration) {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return (status.code(), start.elapsed());
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("{what} did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A free UDP port on loopback (bound and released; a test's rig-server takes it next).
pub fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The daemons in the order run.sh starts them.
pub const ROLES: [&str; 3] = ["controller", "numerical-substructure", "plant-sim"];

/// Starts the three daemons directly (no run.sh) on a cleaned `prefix`, controller first as run.sh
/// does, each with free pacing, `--out out`, `extra` and its stderr in `out/<role>.log`.
pub fn spawn_all(cfg: &str, out: &Path, prefix: &str, extra: &[&str]) -> Vec<Child> {
    spawn_all_with(cfg, out, prefix, extra, |_, program| Command::new(program))
}

/// [`spawn_all`], each daemon started by `command(role, program)` (under a limit, say).
pub fn spawn_all_with(
    cfg: &str,
    out: &Path,
    prefix: &str,
    extra: &[&str],
    command: impl Fn(&str, &Path) -> Command,
) -> Vec<Child> {
    let clean = Command::new(bin_dir().join("rths"))
        .args(["clean", "--ipc-prefix", prefix])
        .status()
        .expect("rths clean runs");
    assert!(clean.success());
    std::fs::create_dir_all(out).expect("run directory");
    ROLES
        .iter()
        .map(|role| {
            let log = std::fs::File::create(out.join(format!("{role}.log"))).expect("log file");
            command(role, &bin_dir().join(format!("rths-{role}")))
                .args(["--config", cfg, "--ipc-prefix", prefix, "--pacing", "free"])
                .args(["--out", out.to_str().expect("a UTF-8 path")])
                .args(extra)
                .stderr(Stdio::from(log))
                .spawn()
                .expect("the daemon starts")
        })
        .collect()
}
