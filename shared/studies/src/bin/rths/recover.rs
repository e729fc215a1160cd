//! `rths recover`: the summary of a run whose controller died.

use crate::error::ToolError;
use rths_model::config::Config;
use std::path::PathBuf;

/// The options of `rths recover`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory.
    dir: PathBuf,
    /// The config the run used.
    #[arg(long)]
    config: PathBuf,
    /// Why the run is incomplete (put into the summary).
    #[arg(long)]
    reason: String,
}

/// Rebuilds summary.json from the samples kept, marked incomplete.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let config = Config::load(&a.config)?;
    let n = rths_runtime::run_dir::recover_summary(&a.dir, &config, &a.reason)?;
    eprintln!(
        "summary.json rebuilt from {n} samples: incomplete ({})",
        a.reason
    );
    Ok(())
}
