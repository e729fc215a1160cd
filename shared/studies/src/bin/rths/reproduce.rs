//! `rths reproduce paper`: Table 4 and Fig 10 (and Fig 6) with fixed seeds, and the report.

use crate::error::ToolError;
use rths_studies::montecarlo::Case;
use std::path::PathBuf;

/// The options of `rths reproduce`.
#[derive(clap::Args)]
pub struct Args {
    /// What to reproduce (only `paper`).
    #[arg(value_parser = ["paper"])]
    what: String,
    /// The base test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
    /// Samples per level.
    #[arg(long, default_value_t = 100)]
    n: usize,
    /// Where the runs go: threads, ranks.
    #[command(flatten)]
    cluster: crate::cluster::Options,
    /// Output directory.
    #[arg(long, default_value = "runs/reproduce-paper")]
    out: PathBuf,
    /// Finish the Monte Carlo study whose runs.csv is in OUT/montecarlo (the same options).
    #[arg(long)]
    resume: bool,
}

/// Runs the paper's Monte Carlo study and the model checks, writes the figures and report.md.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let study = crate::montecarlo::study(&crate::montecarlo::Args {
        config: a.config.clone(),
        n: a.n,
        levels: vec![10.0, 20.0, 30.0],
        half_width: 0.5,
        compensators: Case::ALL.to_vec(),
        seed: 0,
        cluster: a.cluster.clone(),
        duration: None,
        out: a.out.join("montecarlo"),
        resume: a.resume,
    })?;
    // The other ranks of an MPI job ran their share; rank 0 writes the rest.
    let Some((md, result)) = study else {
        return Ok(());
    };
    crate::check_model::run(&crate::check_model::Args {
        config: a.config.clone(),
        out: Some(a.out.clone()),
    })?;
    let report = rths_studies::reproduce::report(&md, &result.table);
    std::fs::write(a.out.join("report.md"), report).map_err(ToolError::io("write report.md"))?;
    outln!("report: {}", a.out.join("report.md").display());
    Ok(())
}
