//! `rths`: the offline tool — the whole virtual test in one process, and the model checks.

use clap::{Parser, Subcommand};
use rths::cli::ConfigArgs;
use rths::config::Config;
use rths::model_check::ModelCheck;
use rths::output::{Summary, write_run_dir};
use rths::simulation::{Outcome, ground_motion, run};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Exit code of bad input (config, record, arguments), as clap uses for bad arguments.
const EXIT_INPUT: u8 = 2;
/// Exit code of a test that diverged and was stopped.
const EXIT_DIVERGED: u8 = 3;
/// Exit code of a failure to write results.
const EXIT_IO: u8 = 1;

#[derive(Parser)]
#[command(
    name = "rths",
    version,
    about = "Force-based real-time hybrid simulation: offline virtual tests and model checks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the whole virtual test in one process, tick by tick in the daemons' order.
    Simulate(SimulateArgs),
    /// Print the model checks: natural frequencies, the rig against Eq 10, A_ini, IFF taps.
    CheckModel {
        /// The test config (TOML).
        #[arg(long, default_value = "configs/paper.toml")]
        config: PathBuf,
    },
    /// Watch a running test (tick, misses, latency percentiles, running J2/A2), or the last run.
    Monitor {
        /// Prefix of the bench's iceoryx2 resources.
        #[arg(long, default_value = "rths_")]
        ipc_prefix: String,
        /// Where run directories are, for the last run when none is running.
        #[arg(long, default_value = "runs")]
        runs: PathBuf,
        /// Print one screen and exit.
        #[arg(long)]
        once: bool,
        /// Refresh period, ms.
        #[arg(long, default_value_t = 200)]
        interval_ms: u64,
    },
    /// Remove the iceoryx2 resources that dead daemons of an earlier crashed run left behind.
    Clean {
        /// Prefix of the bench's iceoryx2 resources.
        #[arg(long, default_value = "rths_")]
        ipc_prefix: String,
    },
    /// Measure the platform alone: a bare 4096 Hz timer loop's wake-up latency, set up like plant-sim.
    Timer {
        /// How long to run, s.
        #[arg(long, default_value_t = 41.18)]
        seconds: f64,
        /// Tick rate, Hz.
        #[arg(long, default_value_t = 4096.0)]
        fs_hz: f64,
        /// SCHED_FIFO priority (0: none).
        #[arg(long, default_value_t = 80)]
        priority: i32,
        /// CPU to pin to (negative: none).
        #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
        cpu: i64,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print a run directory's summary.
    Summary {
        /// The run directory.
        dir: PathBuf,
    },
}

#[derive(clap::Args)]
struct SimulateArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Write summary.json, samples.csv and the config used into this directory.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

fn simulate(args: &SimulateArgs) -> Result<ExitCode, ExitCode> {
    let fail = |code: u8, msg: String| {
        eprintln!("error: {msg}");
        ExitCode::from(code)
    };
    let config = args
        .config
        .load()
        .map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    let ag = ground_motion(&config).map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    tracing::info!(
        ticks = ag.len(),
        compensator = config.compensator.kind.name(),
        "simulating"
    );
    let start = Instant::now();
    let result = run(&config, &ag);
    let summary = Summary::new(&config, &result, start.elapsed().as_secs_f64());
    if let Some(dir) = &args.out {
        write_run_dir(dir, &config, &result, &summary).map_err(|e| {
            fail(
                EXIT_IO,
                format!("cannot write results to {}: {e}", dir.display()),
            )
        })?;
        tracing::info!(dir = %dir.display(), "results written");
    }
    if args.json {
        println!("{}", summary.to_json());
    } else {
        println!(
            "{} ({}): {} of {} ticks, J2 {:.3} %, A2 {:.3} %, tau_d {:.3} ms, SNR {:.2} dB, J4 {:.3} % ({:.3} s)",
            summary.test,
            summary.compensator,
            summary.ticks,
            ag.len(),
            summary.metrics.j2_pct,
            summary.metrics.a2_pct,
            summary.metrics.tau_d_ms,
            summary.metrics.snr_db,
            summary.metrics.j4_pct,
            summary.wall_time_s
        );
    }
    match result.outcome {
        Outcome::Completed => Ok(ExitCode::SUCCESS),
        Outcome::Diverged { tick } => Err(fail(
            EXIT_DIVERGED,
            format!(
                "the test diverged at tick {tick} (t = {:.4} s): a signal left ±{} mm; stopped there",
                tick as f64 / config.test.fs_hz,
                config.test.divergence_bound_mm
            ),
        )),
    }
}

fn check_model(path: &std::path::Path) -> Result<ExitCode, ExitCode> {
    let config = Config::load(path).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(EXIT_INPUT)
    })?;
    print!("{}", ModelCheck::new(&config).report());
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .init();
    let cli = Cli::parse();
    let outcome = match &cli.command {
        Command::Simulate(args) => simulate(args),
        Command::CheckModel { config } => check_model(config),
        Command::Monitor {
            ipc_prefix,
            runs,
            once,
            interval_ms,
        } => rths::monitor::run(
            ipc_prefix,
            runs,
            *once,
            std::time::Duration::from_millis(*interval_ms),
        )
        .map(|()| ExitCode::SUCCESS)
        .map_err(|e| {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_IO)
        }),
        Command::Clean { ipc_prefix } => match rths::ipc::clean_dead_nodes(ipc_prefix) {
            Ok(n) => {
                if n > 0 {
                    eprintln!("removed the resources of {n} dead daemon(s)");
                }
                Ok(ExitCode::SUCCESS)
            }
            Err(e) => {
                eprintln!("error: {e}");
                Err(ExitCode::from(EXIT_IO))
            }
        },
        Command::Timer {
            seconds,
            fs_hz,
            priority,
            cpu,
            json,
        } => {
            let cpu = usize::try_from(*cpu).ok();
            let report = rths::realtime::timer_loop(*seconds, *fs_hz, cpu, *priority);
            if *json {
                println!(
                    "{}",
                    serde_json::to_string(&report).expect("report serialises")
                );
            } else {
                let w = report.wake_us;
                println!(
                    "bare timer loop, {} ticks at {} Hz: wake-up p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs; \
                     late {} ({:.3} %), skipped slots {}",
                    report.ticks,
                    fs_hz,
                    w.p50,
                    w.p99,
                    w.p999,
                    w.max,
                    report.late_ticks,
                    100.0 * report.late_ticks as f64 / report.ticks.max(1) as f64,
                    report.skipped_ticks
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Summary { dir } => match rths::monitor::describe_run(dir) {
            Ok(text) => {
                print!("{text}");
                Ok(ExitCode::SUCCESS)
            }
            Err(e) => {
                eprintln!("error: {e}");
                Err(ExitCode::from(EXIT_INPUT))
            }
        },
    };
    outcome.unwrap_or_else(|code| code)
}
