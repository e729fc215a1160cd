//! `rths pinned-cpu`: the CPU a test pins its daemons to, which `scripts/run.sh` holds for the test.

use crate::error::ToolError;
use rths_runtime::cli::{ConfigArgs, RealtimeArgs};

/// The options of `rths pinned-cpu`: the daemons' own, so that run.sh passes them unchanged.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    #[command(flatten)]
    realtime: RealtimeArgs,
}

/// Prints the CPU the daemons of this test will be pinned to, or nothing when they are not pinned.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let mut config = a.config.load()?;
    a.realtime.apply(&mut config);
    if let Some(cpu) = config.realtime.cpu {
        outln!("{cpu}");
    }
    Ok(())
}
