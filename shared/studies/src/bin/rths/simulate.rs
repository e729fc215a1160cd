//! `rths simulate`: the whole virtual test in one process, tick by tick in the daemons' order.

use crate::error::ToolError;
use rths_model::output::{Summary, write_run_dir};
use rths_model::simulation::{Outcome, ground_motion, run_on};
use rths_runtime::cli::ConfigArgs;
use std::path::PathBuf;
use std::time::Instant;

/// The options of `rths simulate`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Write summary.json, samples.csv and the config used into this directory.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

/// Runs the test, writes the run directory if asked, prints the summary; a run that ended early
/// (diverged, rig fault, trip) is an error after its samples are written.
pub fn run(args: &Args) -> Result<(), ToolError> {
    let config = args.config.load()?;
    let ag = ground_motion(&config)?;
    tracing::info!(
        ticks = ag.len(),
        compensator = config.compensator.kind.name(),
        "simulating"
    );
    let rig_name = config.rig.kind.name();
    let rig = rths_runtime::rigs::build(&config).map_err(|fault| ToolError::Rig {
        rig: rig_name,
        fault,
    })?;
    let start = Instant::now();
    let result = run_on(&config, &ag, rig);
    let summary = Summary::new(&config, &result, start.elapsed().as_secs_f64());
    if let Some(dir) = &args.out {
        write_run_dir(dir, &config, &result, &summary)
            .map_err(ToolError::io(format!("write results to {}", dir.display())))?;
        tracing::info!(dir = %dir.display(), "results written");
    }
    if args.json {
        println!("{}", summary.to_json());
    } else {
        println!(
            "{} ({:.3} s)",
            summary.one_line(ag.len()),
            summary.wall_time_s
        );
    }
    match result.outcome {
        Outcome::Completed => Ok(()),
        Outcome::Tripped(t) => Err(ToolError::Tripped(t)),
        Outcome::RigFault { tick } => Err(ToolError::RigFault {
            rig: rig_name,
            tick,
            fault: result.fault,
        }),
        Outcome::Diverged { tick } => Err(ToolError::Diverged {
            tick,
            t_s: tick as f64 / config.test.fs_hz,
            bound_mm: config.test.divergence_bound_mm,
        }),
    }
}
