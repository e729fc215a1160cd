//! `rths`: the offline tool — the whole virtual test in one process, and the model checks.
//!
//! This file only parses the command line and dispatches; each subcommand is a module of its own
//! with its options and its `run`, and every failure is a [`ToolError`] mapped to one exit code.

/// Prints to stdout as `print!` does, except that a reader that has gone (`rths … | head`) is no
/// panic: the rest is dropped and the tool finishes its work ([`rths_studies::stdout`]).
macro_rules! out {
    ($($arg:tt)*) => {
        rths_studies::stdout::write(format_args!($($arg)*))
    };
}

/// [`out!`] with a newline, as `println!`.
macro_rules! outln {
    ($($arg:tt)*) => {
        rths_studies::stdout::write(format_args!("{}\n", format_args!($($arg)*)))
    };
}

mod benchmark;
mod check_model;
mod clean;
mod cluster;
mod error;
mod identify;
mod monitor;
mod montecarlo;
mod neighbourhood;
mod pinned_cpu;
mod plot;
mod predict;
mod progress;
mod recover;
mod reproduce;
mod rig_server;
mod scope;
mod simulate;
mod stability_map;
mod stability_study;
mod summary;
mod timer;
mod tune;

use clap::{Parser, Subcommand};
use error::ToolError;
use rths_runtime::error::Exit;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "rths",
    version,
    about = "Force-based real-time hybrid simulation: offline virtual tests, model checks, studies, figures and monitoring"
)]
struct Cli {
    #[command(subcommand)]
    action: Action,
}

/// The subcommands; each variant's doc comment is its line in `rths --help`.
#[derive(Subcommand)]
enum Action {
    /// Run the whole virtual test in one process, tick by tick in the daemons' order.
    Simulate(simulate::Args),
    /// Print the model checks: natural frequencies, the rig against Eq 10, A_ini, IFF taps.
    CheckModel(check_model::Args),
    /// Predict the hybrid loop's stability before arming: its least stable mode and its margins
    /// (exit 2 when unstable).
    Predict(predict::Args),
    /// The stability prediction against the simulation over variants of the paper's building,
    /// uniform buildings and the shipped configs: table.md.
    StabilityStudy(stability_study::Args),
    /// The stable region over (numerical-stiffness factor, spring factor) for each compensator,
    /// the config's point marked: stability-map.png and .svg.
    StabilityMap(stability_map::Args),
    /// Watch a running test (tick, misses, latency percentiles, running J2/A2), or the last run.
    Monitor(monitor::Args),
    /// Remove the iceoryx2 resources that dead daemons of an earlier crashed run left behind.
    Clean(clean::Args),
    /// Measure the platform alone: a bare 4096 Hz timer loop's wake-up latency, set up like plant-sim.
    Timer(timer::Args),
    /// Robustness by Monte Carlo: Latin hypercube samples, every compensator on the same samples (Table 4).
    Montecarlo(montecarlo::Args),
    /// The RTHS benchmark: building cases × records, nominal and perturbed plants, J1-J9 per compensator.
    Benchmark(benchmark::Args),
    /// Identify the rig: an open-loop chirp from 0.1 to 20 Hz and a 3-pole, no-zero model (Eq 11).
    Identify(identify::Args),
    /// Neighbourhood maps of Fig 9: two gains fixed at the config's, the other two on a grid.
    Neighbourhood(neighbourhood::Args),
    /// Reproduce the paper's Table 4 and Fig 10 (and Fig 6) with fixed seeds: report.md and figures.
    Reproduce(reproduce::Args),
    /// Tune the AMBC gains: a particle swarm over log10 Γ in the open-loop set-up of Fig 8.
    Tune(tune::Args),
    /// Draw a run directory's figures (PNG and SVG) into RUN_DIR/figures.
    Plot(plot::Args),
    /// Print a run directory's summary.
    Summary(summary::Args),
    /// Write the summary of a run whose controller died: the samples kept, marked incomplete.
    Recover(recover::Args),
    /// Serve a rig over UDP (the stand-in for an external real-time target, docs/hil.md).
    RigServer(rig_server::Args),
    /// Print the CPU a test of the config pins its daemons to (nothing when none): the CPU
    /// scripts/run.sh holds for the test.
    PinnedCpu(pinned_cpu::Args),
    /// Serve a live scope of the running test (or of RUN_DIR) in the browser, on 127.0.0.1.
    Scope(scope::Args),
}

/// The worker threads to use: `--jobs`, or every core.
fn worker_threads(jobs: Option<usize>) -> usize {
    jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        // Colour for a terminal only: a log file gets plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .init();
    let cli = Cli::parse();
    #[cfg(feature = "mpi")]
    let job = match &cli.action {
        Action::Montecarlo(_)
        | Action::Benchmark(_)
        | Action::Neighbourhood(_)
        | Action::Reproduce(_)
        | Action::Tune(_) => cluster::join_job(),
        _ => None,
    };
    let outcome: Result<(), ToolError> = match &cli.action {
        Action::Simulate(a) => simulate::run(a),
        Action::CheckModel(a) => check_model::run(a),
        Action::Predict(a) => predict::run(a),
        Action::StabilityStudy(a) => stability_study::run(a),
        Action::StabilityMap(a) => stability_map::run(a),
        Action::Monitor(a) => monitor::run(a),
        Action::Clean(a) => clean::run(a),
        Action::Timer(a) => timer::run(a),
        Action::Montecarlo(a) => montecarlo::run(a),
        Action::Benchmark(a) => benchmark::run(a),
        Action::Identify(a) => identify::run(a),
        Action::Neighbourhood(a) => neighbourhood::run(a),
        Action::Reproduce(a) => reproduce::run(a),
        Action::Tune(a) => tune::run(a),
        Action::Plot(a) => plot::run(a),
        Action::Summary(a) => summary::run(a),
        Action::Recover(a) => recover::run(a),
        Action::Scope(a) => scope::run(a),
        Action::RigServer(a) => rig_server::run(a),
        Action::PinnedCpu(a) => pinned_cpu::run(a),
    };
    rths_studies::stdout::flush();
    match outcome {
        // A stdout that could not take the results (a full disk, not a closed pipe) is a failure.
        Ok(()) if rths_studies::stdout::failed() => Exit::Failure.into(),
        Ok(()) => Exit::Success.into(),
        Err(e) => {
            eprintln!("error: {e}");
            // One rank's failure ends the job's other ranks, which would wait for it.
            #[cfg(feature = "mpi")]
            if job.is_some() {
                rths_studies::cluster::end_job(e.exit().code());
            }
            e.exit().into()
        }
    }
}
