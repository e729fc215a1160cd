//! `rths predict`: the hybrid loop's stability before arming, the gate `scripts/run.sh` passes first.

use crate::error::ToolError;
use rths_model::config::Config;
use rths_model::preflight::stability::{Prediction, predict};
use rths_runtime::cli::{ConfigArgs, RealtimeArgs};
use std::path::{Path, PathBuf};

/// The options of `rths predict`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Accepted (and unused) so that run.sh can pass the daemons' options unchanged.
    #[command(flatten)]
    _realtime: RealtimeArgs,
    /// Write prediction.json into this directory (the run directory: the summary carries it).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Exit 0 even when the loop is predicted unstable (the prediction is still printed and kept).
    #[arg(long)]
    allow_unstable: bool,
    /// Print the prediction as JSON.
    #[arg(long)]
    json: bool,
}

/// Predicts, prints, keeps the prediction beside the run, and refuses an unstable loop.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let config = a.config.load()?;
    let p = predict(&config);
    if a.json {
        outln!("{}", serde_json::to_string(&p).unwrap_or_default());
    } else {
        outln!("prediction: {}", p.line());
    }
    if let Some(dir) = &a.out {
        write(dir, &p)?;
    }
    gate(&config, &p, a.allow_unstable)
}

/// Writes `prediction.json` into `dir`.
pub fn write(dir: &Path, p: &Prediction) -> Result<(), ToolError> {
    let path = dir.join("prediction.json");
    let json = serde_json::to_string_pretty(p).unwrap_or_default() + "\n";
    std::fs::write(&path, json).map_err(ToolError::io(format!("write {}", path.display())))
}

/// Refuses an unstable loop unless it is allowed.
pub fn gate(config: &Config, p: &Prediction, allow_unstable: bool) -> Result<(), ToolError> {
    if p.stable || allow_unstable {
        return Ok(());
    }
    Err(ToolError::Unstable {
        config: config.test.name.clone(),
        line: p.line(),
    })
}
