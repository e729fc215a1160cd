//! `rths clean`: removes what dead daemons left in iceoryx2.

use crate::error::ToolError;

/// The options of `rths clean`.
#[derive(clap::Args)]
pub struct Args {
    /// Prefix of the test's iceoryx2 resources.
    #[arg(long, default_value = "rths_")]
    ipc_prefix: String,
}

/// Removes the resources of dead daemons and says how many there were; refuses a prefix that a
/// running test holds (except for the launcher that holds it, which cleans before it starts).
pub fn run(a: &Args) -> Result<(), ToolError> {
    let prefix = &a.ipc_prefix;
    let holder = rths_runtime::prefix_lock::holder(prefix);
    let parent = rths_runtime::realtime::parent_pid();
    if let Some(h) = holder.filter(|h| h.pid != Some(parent)) {
        return Err(ToolError::Usage(format!(
            "the iceoryx2 prefix {prefix} is in use by {}: not cleaned (a running test's resources are not stale)",
            h.describe()
        )));
    }
    let alive = rths_runtime::ipc::alive_daemons(prefix)?;
    if !alive.is_empty() {
        let names: Vec<&str> = alive.iter().map(|r| r.name()).collect();
        return Err(ToolError::Usage(format!(
            "the iceoryx2 prefix {prefix} is in use by running daemons ({}): not cleaned",
            names.join(", ")
        )));
    }
    let n = rths_runtime::ipc::clean_dead_nodes(prefix)?;
    if n > 0 {
        eprintln!("removed the resources of {n} dead daemon(s)");
    }
    // Nothing runs on the prefix: this user's leftovers go; another user's are named, with the fix.
    // The node counter every run leaves, a clean one too, goes silently: a warning is for a run
    // that died (its dead daemons, above) or for a file nobody can use.
    let removed = rths_runtime::ipc::remove_shm_leftovers(prefix);
    if removed.unusable > 0 {
        eprintln!(
            "removed {} unusable leftover shared-memory file(s) of the prefix {prefix}",
            removed.unusable
        );
    }
    rths_runtime::ipc::check_shm_files(prefix).map_err(|e| ToolError::Usage(e.to_string()))?;
    Ok(())
}
