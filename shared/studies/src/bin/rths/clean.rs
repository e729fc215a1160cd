//! `rths clean`: removes what dead daemons left in iceoryx2.

use crate::error::ToolError;

/// The options of `rths clean`.
#[derive(clap::Args)]
pub struct Args {
    /// Prefix of the bench's iceoryx2 resources.
    #[arg(long, default_value = "rths_")]
    ipc_prefix: String,
}

/// Removes the resources of dead daemons and says how many there were.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let n = rths_runtime::ipc::clean_dead_nodes(&a.ipc_prefix)?;
    if n > 0 {
        eprintln!("removed the resources of {n} dead daemon(s)");
    }
    Ok(())
}
