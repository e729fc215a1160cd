//! `rths summary`: a run directory's summary, in words.

use crate::error::ToolError;
use std::path::PathBuf;

/// The options of `rths summary`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory.
    dir: PathBuf,
}

/// Prints the summary of the run.
pub fn run(a: &Args) -> Result<(), ToolError> {
    out!(
        "{}",
        rths_studies::monitor::describe_run(&a.dir).map_err(ToolError::RunDir)?
    );
    Ok(())
}
