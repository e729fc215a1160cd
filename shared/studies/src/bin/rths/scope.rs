//! `rths scope`: the live scope of a running test, or of a run directory, in the browser.

use crate::error::ToolError;
use rths_studies::scope::{ScopeArgs, ScopeError};
use std::path::PathBuf;

/// The options of `rths scope`.
#[derive(clap::Args)]
pub struct Args {
    /// A run directory to show, finished or growing (default: the bench's running test).
    dir: Option<PathBuf>,
    /// Prefix of the bench's iceoryx2 resources.
    #[arg(long, default_value = "rths_")]
    ipc_prefix: String,
    /// Where run directories are, for the running test's.
    #[arg(long, default_value = "runs")]
    runs: PathBuf,
    /// Address to listen on, host:port (another host than 127.0.0.1 is reachable from the network).
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: String,
}

/// Serves the scope until interrupted.
pub fn run(a: &Args) -> Result<(), ToolError> {
    rths_studies::scope::run(&ScopeArgs {
        run: a.dir.clone(),
        runs: a.runs.clone(),
        ipc_prefix: a.ipc_prefix.clone(),
        listen: a.listen.clone(),
    })
    .map_err(|e| match e {
        ScopeError::Input(m) => ToolError::Usage(m),
        ScopeError::Other(m) => ToolError::Study(m),
    })
}
