//! `rths recover`: the summary of a run whose controller died.

use crate::error::ToolError;
use rths_model::config::Config;
use std::path::PathBuf;

/// The options of `rths recover`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory.
    dir: PathBuf,
    /// The config the run used (default: the run directory's config.toml, the config as run).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Why the run is incomplete (put into the summary).
    #[arg(long)]
    reason: String,
    /// Rebuild the summary of a run that completed, too.
    #[arg(long)]
    force: bool,
}

/// Rebuilds summary.json from the samples kept, marked incomplete.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let summary = a.dir.join("summary.json");
    let complete = std::fs::read_to_string(&summary)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| v["complete"] == serde_json::Value::Bool(true));
    if complete && !a.force {
        return Err(ToolError::Usage(format!(
            "{} says the run completed: nothing to recover (pass --force to rebuild it anyway)",
            summary.display()
        )));
    }
    let path = a
        .config
        .clone()
        .unwrap_or_else(|| a.dir.join("config.toml"));
    let config = Config::load(&path)?;
    let n = rths_runtime::run_dir::recover_summary(&a.dir, &config, &a.reason)?;
    eprintln!(
        "summary.json rebuilt from {n} samples: incomplete ({})",
        a.reason
    );
    Ok(())
}
