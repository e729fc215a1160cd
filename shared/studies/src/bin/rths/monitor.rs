//! `rths monitor`: the terminal view of a running test, or of the last run.

use crate::error::ToolError;
use std::path::PathBuf;
use std::time::Duration;

/// The options of `rths monitor`.
#[derive(clap::Args)]
pub struct Args {
    /// Prefix of the test's iceoryx2 resources.
    #[arg(long, default_value = "rths_")]
    ipc_prefix: String,
    /// Where run directories are, for the last run when none is running.
    #[arg(long, default_value = "runs")]
    runs: PathBuf,
    /// Print one screen and exit.
    #[arg(long)]
    once: bool,
    /// Refresh period, ms.
    #[arg(long, default_value_t = 200)]
    interval_ms: u64,
}

/// Watches the prefix's test until Ctrl-C (or one screen with `--once`).
pub fn run(a: &Args) -> Result<(), ToolError> {
    rths_studies::monitor::run(
        &a.ipc_prefix,
        &a.runs,
        a.once,
        Duration::from_millis(a.interval_ms),
    )?;
    Ok(())
}
