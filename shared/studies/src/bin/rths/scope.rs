//! `rths scope`: the live scope of a running test, or of a run directory, in the browser.

use crate::error::ToolError;
use rths_studies::scope::ScopeArgs;
use std::path::PathBuf;

/// The options of `rths scope`.
#[derive(clap::Args)]
pub struct Args {
    /// A run directory to show, finished or growing (default: the prefix's running test).
    dir: Option<PathBuf>,
    /// Prefix of the test's iceoryx2 resources.
    #[arg(long, default_value = "rths_")]
    ipc_prefix: String,
    /// Where run directories are, for the running test's.
    #[arg(long, default_value = "runs")]
    runs: PathBuf,
    /// Address to listen on, host:port (another host than 127.0.0.1 is reachable from the network).
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: String,
    /// Connections served at once; more are refused (503). A page holds one, and up to six while
    /// it loads.
    #[arg(long, default_value_t = rths_studies::scope::server::DEFAULT_MAX_CLIENTS as u16,
          value_parser = clap::value_parser!(u16).range(1..))]
    max_clients: u16,
    /// Another name (or address) the scope answers as, NAME or NAME:PORT (repeatable); it answers
    /// as localhost, 127.0.0.1 and the --listen address, and refuses pages naming other hosts.
    #[arg(long = "allow-host", value_name = "NAME")]
    allow_hosts: Vec<String>,
}

/// Serves the scope until interrupted.
pub fn run(a: &Args) -> Result<(), ToolError> {
    rths_studies::scope::run(&ScopeArgs {
        run: a.dir.clone(),
        runs: a.runs.clone(),
        ipc_prefix: a.ipc_prefix.clone(),
        listen: a.listen.clone(),
        max_clients: usize::from(a.max_clients),
        allow_hosts: a.allow_hosts.clone(),
    })
    .map_err(ToolError::Scope)
}
