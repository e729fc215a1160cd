//! `rths recover`: the summary of a run whose controller died.

use crate::error::ToolError;
use rths_model::config::Config;
use rths_runtime::ipc::Role;
use rths_runtime::run_dir::RecoverFacts;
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
    /// The daemon that failed first, as the launcher saw it (default: unknown).
    #[arg(long, value_parser = |s: &str| s.parse::<Role>())]
    culprit: Option<Role>,
    /// The run's exit code, as the launcher exits with it (default: unknown).
    #[arg(long)]
    exit_code: Option<u8>,
    /// The controller's exit status as the shell reports it (137: killed by signal 9).
    #[arg(long)]
    controller_exit: Option<u8>,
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
    let facts = RecoverFacts {
        reason: a.reason.clone(),
        culprit: a.culprit,
        exit_code: a.exit_code,
        controller_exit: a.controller_exit,
    };
    let r = rths_runtime::run_dir::recover_summary(&a.dir, &config, &facts)?.recovery;
    if r.torn_bytes_dropped > 0 {
        eprintln!(
            "samples: the last row was torn: {} bytes cut, {} whole rows kept",
            r.torn_bytes_dropped, r.rows_kept
        );
    }
    if let (Some(m), Some(lost)) = (r.rig_commanded_ticks, r.rows_lost) {
        eprintln!(
            "the rig applied {m} commanded ticks; {lost} of them have no row (their samples were \
             in the controller's memory when it died)"
        );
    }
    eprintln!(
        "summary.json rebuilt from {} samples: incomplete ({}); the controller: {}",
        r.rows_kept, a.reason, r.controller_end
    );
    Ok(())
}
