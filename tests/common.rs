//! Helpers shared by the integration tests: run the real `rths` binary from the workspace root.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root, where `configs/` and `data/` live.
#[allow(dead_code)]
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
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
#[allow(dead_code)] // not every test binary that includes this module uses it
pub fn summary(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "rths failed: {}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("one JSON object on stdout")
}
