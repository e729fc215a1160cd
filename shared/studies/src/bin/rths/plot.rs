//! `rths plot`: a run directory's figures.

use crate::error::ToolError;
use std::path::PathBuf;

/// The options of `rths plot`.
#[derive(clap::Args)]
pub struct Args {
    /// The run directory (from rths simulate --out or scripts/run.sh).
    dir: PathBuf,
}

/// Draws the figures and prints their paths.
pub fn run(a: &Args) -> Result<(), ToolError> {
    for f in rths_studies::plots::run_figures(&a.dir).map_err(ToolError::RunFigures)? {
        outln!("{}", f.display());
    }
    Ok(())
}
