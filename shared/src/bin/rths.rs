//! `rths`: the offline tool — the whole virtual test in one process, and the model checks.

use clap::{Parser, Subcommand};
use rths::cli::ConfigArgs;
use rths::config::Config;
use rths::model_check::ModelCheck;
use rths::output::{Summary, write_run_dir};
use rths::simulation::{Outcome, ground_motion, run_on};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Exit code of bad input (config, record, arguments), as clap uses for bad arguments.
const EXIT_INPUT: u8 = 2;
/// Exit code of a test that diverged and was stopped.
const EXIT_DIVERGED: u8 = 3;
/// Exit code of a failure to write results.
const EXIT_IO: u8 = 1;
/// Exit code of a rig that failed (cannot be reached, timed out, tripped), as the daemons use.
const EXIT_RIG: u8 = 4;
/// Exit code of a test stopped because the rig left its envelope.
const EXIT_ENVELOPE: u8 = 6;
/// Exit code of a test stopped by an online health check.
const EXIT_HEALTH: u8 = 7;

/// Reports an error on stderr and gives the exit code to leave with.
fn fail(code: u8, msg: String) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(code)
}

#[derive(Parser)]
#[command(
    name = "rths",
    version,
    about = "Force-based real-time hybrid simulation: offline virtual tests, model checks, studies, figures and monitoring"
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
        /// Also draw the Bode plot of Fig 6 (bode.png, bode.svg) into this directory.
        #[arg(long)]
        out: Option<PathBuf>,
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
    /// Serve a live scope of the running test (or of RUN_DIR) in the browser, on 127.0.0.1.
    Scope {
        /// A run directory to show, finished or growing (default: the bench's running test).
        dir: Option<PathBuf>,
        /// Prefix of the bench's iceoryx2 resources.
        #[arg(long, default_value = "rths_")]
        ipc_prefix: String,
        /// Where run directories are, for the running test's.
        #[arg(long, default_value = "runs")]
        runs: PathBuf,
        /// Address to listen on, host:port (another host than 127.0.0.1 is reachable from the network).
        #[arg(long, default_value = "127.0.0.1:8080")]
        listen: String,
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
    /// Robustness by Monte Carlo: Latin hypercube samples, every compensator on the same samples (Table 4).
    Montecarlo(MontecarloArgs),
    /// Identify the rig: an open-loop chirp from 0.1 to 20 Hz and a 3-pole, no-zero model (Eq 11).
    Identify {
        /// The test config (TOML).
        #[arg(long, default_value = "configs/paper.toml")]
        config: PathBuf,
        /// Chirp length, s.
        #[arg(long, default_value_t = 60.0)]
        duration: f64,
        /// Chirp amplitude, mm.
        #[arg(long, default_value_t = 1.0)]
        amplitude: f64,
        /// Seed of the sensor noise.
        #[arg(long)]
        seed: Option<u64>,
        /// Output directory for identified.toml.
        #[arg(long, default_value = "runs/identify")]
        out: PathBuf,
    },
    /// Neighbourhood maps of Fig 9: two gains fixed at the config's, the other two on a grid.
    Neighbourhood {
        /// The test config (TOML); its log10_gamma is the point mapped around.
        #[arg(long, default_value = "configs/paper.toml")]
        config: PathBuf,
        /// Calibration samples (Table 3) per grid point.
        #[arg(long, default_value_t = 20)]
        samples: usize,
        /// Grid points per axis.
        #[arg(long, default_value_t = 11)]
        grid: usize,
        /// Half-width of each axis in decades of Γ.
        #[arg(long, default_value_t = 2.0)]
        span: f64,
        /// Scored window of the record, s (start,end).
        #[arg(long, value_delimiter = ',', default_value = "5,12")]
        window: Vec<f64>,
        /// Seed of the samples and the noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Output directory: maps.csv and the figure.
        #[arg(long, default_value = "runs/neighbourhood")]
        out: PathBuf,
    },
    /// Reproduce the paper's Table 4 and Fig 10 (and Fig 6) with fixed seeds: report.md and figures.
    Reproduce {
        /// What to reproduce (only `paper`).
        #[arg(value_parser = ["paper"])]
        what: String,
        /// The base test config (TOML).
        #[arg(long, default_value = "configs/paper.toml")]
        config: PathBuf,
        /// Samples per level.
        #[arg(long, default_value_t = 100)]
        n: usize,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Output directory.
        #[arg(long, default_value = "runs/reproduce-paper")]
        out: PathBuf,
    },
    /// Tune the AMBC gains: a particle swarm over log10 Γ in the open-loop set-up of Fig 8.
    Tune(TuneArgs),
    /// Draw a run directory's figures (PNG and SVG) into RUN_DIR/figures.
    Plot {
        /// The run directory (from rths simulate --out or scripts/run.sh).
        dir: PathBuf,
    },
    /// Print a run directory's summary.
    Summary {
        /// The run directory.
        dir: PathBuf,
    },
    /// Write the summary of a run whose controller died: the samples kept, marked incomplete.
    Recover {
        /// The run directory.
        dir: PathBuf,
        /// The config the run used.
        #[arg(long)]
        config: PathBuf,
        /// Why the run is incomplete (put into the summary).
        #[arg(long)]
        reason: String,
    },
    /// Serve a rig over UDP (the stand-in for an external real-time target, docs/hil.md).
    RigServer {
        /// The test config (TOML): the served rig's model, noise and seed.
        #[arg(long, default_value = "configs/paper.toml")]
        config: PathBuf,
        /// The rig behind the socket.
        #[arg(long, value_enum, default_value = "virtual")]
        rig: rths::config::RigKind,
        /// Address to listen on, host:port.
        #[arg(long, default_value = "127.0.0.1:47100")]
        listen: String,
        /// Exit after the first test is disarmed.
        #[arg(long)]
        once: bool,
    },
}

#[derive(clap::Args)]
struct MontecarloArgs {
    /// The base test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
    /// Samples per uncertainty level.
    #[arg(long, default_value_t = 100)]
    n: usize,
    /// Uncertainty levels, %.
    #[arg(long, value_delimiter = ',', default_value = "10,20,30")]
    levels: Vec<f64>,
    /// Half-width of each factor's range as a fraction of the level (0.5: "30 %" is U[0.85, 1.15]).
    #[arg(long, default_value_t = 0.5)]
    half_width: f64,
    /// Cases, run on the same samples: none, iff, ambc as in the paper; a trailing + adds force
    /// tracking (spring estimate, coupling lead, robust AMBC law).
    #[arg(
        long,
        value_delimiter = ',',
        value_parser = rths::montecarlo::Case::parse,
        default_value = "none,iff,ambc"
    )]
    compensators: Vec<rths::montecarlo::Case>,
    /// Seed of the sampling and the noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only the first SECONDS of the record.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Output directory for runs.csv, table.md and table.json.
    #[arg(long, default_value = "runs/montecarlo")]
    out: PathBuf,
}

fn montecarlo(a: &MontecarloArgs) -> Result<ExitCode, ExitCode> {
    if a.n == 0 {
        return Err(fail(EXIT_INPUT, "--n must be at least 1".into()));
    }
    if let Some(l) = a
        .levels
        .iter()
        .find(|l| !(l.is_finite() && **l >= 0.0 && **l * a.half_width < 100.0))
    {
        return Err(fail(
            EXIT_INPUT,
            format!(
                "--levels: {l} % with --half-width {} leaves no positive range",
                a.half_width
            ),
        ));
    }
    if !(a.half_width.is_finite() && a.half_width > 0.0) {
        return Err(fail(
            EXIT_INPUT,
            format!("--half-width {} must be positive", a.half_width),
        ));
    }
    let mut config = Config::load(&a.config).map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    if let Some(d) = a.duration {
        config.test.duration_s = Some(d);
        config
            .validate()
            .map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    }
    let ag =
        rths::simulation::ground_motion(&config).map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    let study = rths::montecarlo::Study {
        n: a.n,
        levels_pct: a.levels.clone(),
        half_width: a.half_width,
        cases: a.compensators.clone(),
        seed: a.seed,
    };
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let total = (a.n * a.levels.len() * a.compensators.len()) as u64;
    let bar = indicatif::ProgressBar::new(total).with_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} runs, eta {eta}",
        )
        .expect("valid template"),
    );
    let start = Instant::now();
    let result = rths::montecarlo::run_study(&config, &ag, &study, jobs, &|| bar.inc(1))
        .map_err(|e| fail(EXIT_IO, e))?;
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let ticks: usize = ag.len() * total as usize;
    let md = result.markdown()
        + &format!(
            "\n{total} runs in {wall:.1} s on {jobs} thread(s): {:.1} ns per simulated tick (wall / ticks).\n",
            wall * 1e9 / ticks as f64
        );
    let write = |name: &str, text: &str| {
        std::fs::write(a.out.join(name), text).map_err(|e| {
            fail(
                EXIT_IO,
                format!("cannot write {}: {e}", a.out.join(name).display()),
            )
        })
    };
    std::fs::create_dir_all(&a.out)
        .map_err(|e| fail(EXIT_IO, format!("cannot create {}: {e}", a.out.display())))?;
    write("runs.csv", &result.runs_csv())?;
    rths::plots::montecarlo_figures(&a.out, &result).map_err(|e| fail(EXIT_IO, e))?;
    write("table.md", &md)?;
    let json = serde_json::json!({
        "n": result.n, "seed": result.seed, "half_width": result.half_width, "levels_pct": a.levels,
        "jobs": jobs, "wall_time_s": wall, "table": result.table,
    });
    write(
        "table.json",
        &(serde_json::to_string_pretty(&json).expect("serialises") + "\n"),
    )?;
    print!("{md}");
    Ok(ExitCode::SUCCESS)
}

#[derive(clap::Args)]
struct TuneArgs {
    /// The base test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
    /// Particles.
    #[arg(long, default_value_t = 20)]
    particles: usize,
    /// Generations.
    #[arg(long, default_value_t = 50)]
    generations: usize,
    /// Calibration samples (Table 3, Latin hypercube) per particle.
    #[arg(long, default_value_t = 100)]
    samples: usize,
    /// Scored window of the record, s (start,end).
    #[arg(long, value_delimiter = ',', default_value = "5,12")]
    window: Vec<f64>,
    /// Lower bounds of log10 Γ.
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        default_value = "2,0,-2,-4"
    )]
    lower: Vec<f64>,
    /// Upper bounds of log10 Γ.
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        default_value = "10,8,6,4"
    )]
    upper: Vec<f64>,
    /// Inertia weight.
    #[arg(long, default_value_t = 0.5)]
    inertia: f64,
    /// Acceleration weights towards the particle's and the swarm's best.
    #[arg(long, value_delimiter = ',', default_value = "0.5,0.5")]
    weights: Vec<f64>,
    /// Seed of the samples, the noise and the swarm.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Continue from the checkpoint in --out.
    #[arg(long)]
    resume: bool,
    /// Output directory: checkpoint.json, history.csv, best.toml.
    #[arg(long, default_value = "runs/tune")]
    out: PathBuf,
}

fn identify(
    path: &std::path::Path,
    duration: f64,
    amplitude: f64,
    seed: Option<u64>,
    out: &std::path::Path,
) -> Result<ExitCode, ExitCode> {
    if !(duration.is_finite() && duration >= 10.0 && amplitude.is_finite() && amplitude > 0.0) {
        return Err(fail(
            EXIT_INPUT,
            format!(
                "--duration {duration} must be at least 10 s and --amplitude {amplitude} positive"
            ),
        ));
    }
    let mut config = Config::load(path).map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    if let Some(s) = seed {
        config.test.seed = s;
    }
    let chirp = rths::identify::Chirp {
        duration_s: duration,
        amplitude_mm: amplitude,
        ..Default::default()
    };
    let found = rths::identify::identify(&config, &chirp);
    let m = found.model.monic();
    let taps = rths::compensator::Iff::new(&m, config.dt()).taps();
    let text = format!(
        "# Identified by rths identify: chirp 0.1-20 Hz, {duration} s, {amplitude} mm; fit {:.3} % (paper: 99.97 %)\n\
         # IFF taps at {} Hz: 1e4*[{:.4}, {:.4}, {:.4}, {:.4}]\n[compensator.iff]\nmodel_gain = {:.6e}\nmodel_denominator = [1.0, {:.6e}, {:.6e}, {:.6e}]\n",
        found.fit_pct,
        config.test.fs_hz,
        taps[0] / 1e4,
        taps[1] / 1e4,
        taps[2] / 1e4,
        taps[3] / 1e4,
        m.num[0],
        m.den[1],
        m.den[2],
        m.den[3]
    );
    std::fs::create_dir_all(out)
        .map_err(|e| fail(EXIT_IO, format!("cannot create {}: {e}", out.display())))?;
    std::fs::write(out.join("identified.toml"), &text)
        .map_err(|e| fail(EXIT_IO, format!("cannot write identified.toml: {e}")))?;
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}

#[allow(clippy::too_many_arguments)] // one per command-line option
fn neighbourhood(
    path: &std::path::Path,
    samples: usize,
    grid: usize,
    span: f64,
    window: &[f64],
    seed: u64,
    jobs: Option<usize>,
    out: &std::path::Path,
) -> Result<ExitCode, ExitCode> {
    if samples == 0
        || grid < 2
        || !(span.is_finite() && span > 0.0)
        || window.len() != 2
        || window[0] >= window[1]
    {
        return Err(fail(
            EXIT_INPUT,
            "--samples ≥ 1, --grid ≥ 2, --span > 0 and --window start,end increasing".into(),
        ));
    }
    let config = Config::load(path).map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    let ag =
        rths::simulation::ground_motion(&config).map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    let fs = config.test.fs_hz;
    let win = (
        (window[0] * fs) as usize,
        ((window[1] * fs) as usize).min(ag.len()),
    );
    let draws = rths::tuning::table3_samples(samples, seed);
    let centre = config.compensator.ambc.log10_gamma;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| fail(EXIT_IO, e.to_string()))?;
    let pairs: Vec<(usize, usize)> = (0..4)
        .flat_map(|i| ((i + 1)..4).map(move |j| (i, j)))
        .collect();
    let axis = |c: f64| {
        (0..grid)
            .map(|k| c - span + 2.0 * span * k as f64 / (grid - 1) as f64)
            .collect::<Vec<f64>>()
    };
    let bar = indicatif::ProgressBar::new((pairs.len() * grid * grid) as u64);
    let mut csv = String::from("gain_x,gain_y,log10_gamma_x,log10_gamma_y,r2_pct\n");
    let mut maps = Vec::new();
    for &(i, j) in &pairs {
        let (xs, ys) = (axis(centre[i]), axis(centre[j]));
        let mut z = vec![vec![0.0; grid]; grid];
        for (a, &x) in xs.iter().enumerate() {
            for (b, &y) in ys.iter().enumerate() {
                let mut g = centre;
                g[i] = x;
                g[j] = y;
                z[a][b] = pool.install(|| rths::tuning::r2(&config, &ag, &draws, win, g));
                csv += &format!("{i},{j},{x},{y},{}\n", z[a][b]);
                bar.inc(1);
            }
        }
        maps.push(rths::plots::Map {
            title: format!("R2 over log10 Γ{i} and log10 Γ{j}"),
            labels: (format!("log10 Γ{i}"), format!("log10 Γ{j}")),
            x: xs,
            y: ys,
            z,
            mark: (centre[i], centre[j]),
        });
    }
    bar.finish_and_clear();
    std::fs::create_dir_all(out)
        .map_err(|e| fail(EXIT_IO, format!("cannot create {}: {e}", out.display())))?;
    std::fs::write(out.join("maps.csv"), csv)
        .map_err(|e| fail(EXIT_IO, format!("cannot write maps.csv: {e}")))?;
    rths::plots::maps(&out.join("neighbourhood"), &maps).map_err(|e| fail(EXIT_IO, e))?;
    println!(
        "{} grid points × {samples} samples around log10 Γ = {centre:?}: {}",
        pairs.len() * grid * grid,
        out.join("neighbourhood.png").display()
    );
    Ok(ExitCode::SUCCESS)
}

fn reproduce(
    config: &std::path::Path,
    n: usize,
    jobs: Option<usize>,
    out: &std::path::Path,
) -> Result<ExitCode, ExitCode> {
    let mc = out.join("montecarlo");
    let args = MontecarloArgs {
        config: config.to_path_buf(),
        n,
        levels: vec![10.0, 20.0, 30.0],
        half_width: 0.5,
        compensators: rths::montecarlo::Case::ALL.to_vec(),
        seed: 0,
        jobs,
        duration: None,
        out: mc.clone(),
    };
    montecarlo(&args)?;
    check_model(config, Some(out))?;
    let table: serde_json::Value = std::fs::read_to_string(mc.join("table.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .ok_or_else(|| ExitCode::from(EXIT_IO))?;
    let mut report = String::from("# The paper's Table 4 and Fig 10, reproduced\n\n");
    report += "Command: `rths reproduce paper` (seed 0, 100 Latin hypercube samples per level, El Centro 1940 NS).\n\n";
    report += &std::fs::read_to_string(mc.join("table.md")).unwrap_or_default();
    report += "\n## Against the paper at 30 %\n\n| case | criterion | paper | ours (mean) | ours (median) | off by (mean) |\n|---|---|---|---|---|---|\n";
    let mut far = Vec::new();
    for row in table["table"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|r| r["level_pct"].as_f64() == Some(30.0))
    {
        let case = row["compensator"].as_str().unwrap_or("?");
        let Some(paper) = rths::montecarlo::paper_table4(case) else {
            continue;
        };
        for (i, key) in ["a2_pct", "j2_pct", "tau_d_ms", "snr_db"]
            .iter()
            .enumerate()
        {
            let (mean, median) = (
                row[key]["mean"].as_f64().unwrap_or(f64::NAN),
                row[key]["median"].as_f64().unwrap_or(f64::NAN),
            );
            let off = 100.0 * (mean / paper[i] - 1.0);
            report += &format!(
                "| {case} | {key} | {} | {mean:.3} | {median:.3} | {off:+.1} % |\n",
                paper[i]
            );
            if case != "none" && *key != "tau_d_ms" && off.abs() > 15.0 {
                far.push(format!(
                    "{case} {key}: {off:+.1} % (median {median:.3} against {})",
                    paper[i]
                ));
            }
        }
    }
    report += "\n";
    if far.is_empty() {
        report += "Every IFF and AMBC value of A2, J2 and SNR is within 15 % of the paper's.\n";
    } else {
        report += "Further than 15 % from the paper (IFF and AMBC, A2, J2, SNR):\n\n";
        for f in &far {
            report += &format!("- {f}\n");
        }
        report += "\nWhy: with Γ* the AMBC loop sits near its stability margin in this plant (MODEL.md §4); a few \
                   samples per level diverge (listed above, left out) and a few more come close, so the mean J2 is \
                   carried by a handful of runs; compare the medians. The paper reports no diverged run and does \
                   not say whether its cells are means or medians.\n";
    }
    report += &beyond_paper(&table);
    report += "\n## Figures\n\n- R2 box plots per case and level (Fig 10): `montecarlo/r2-boxplot.png`\n\
               - A2, J2 and J4 of every case at 30 %: `montecarlo/criteria-boxplot.png`\n\
               - Bode plot of G_ini, G_e, G_p and the IFF model (Fig 6): `bode.png`\n";
    std::fs::write(out.join("report.md"), report).map_err(|e| {
        eprintln!("error: cannot write report.md: {e}");
        ExitCode::from(EXIT_IO)
    })?;
    println!("report: {}", out.join("report.md").display());
    Ok(ExitCode::SUCCESS)
}

/// The force-tracking cases against the paper's at 30 %: A2 below 2 %, J4 at least halved, J2 no
/// worse than the paper's AMBC, no diverged run.
fn beyond_paper(table: &serde_json::Value) -> String {
    let row = |case: &str| {
        table["table"].as_array().into_iter().flatten().find(|r| {
            r["level_pct"].as_f64() == Some(30.0) && r["compensator"].as_str() == Some(case)
        })
    };
    let get =
        |r: &serde_json::Value, key: &str, what: &str| r[key][what].as_f64().unwrap_or(f64::NAN);
    let mut s = String::from(
        "\n## Beyond the paper at 30 %: force tracking (cases with +)\n\n\
         Targets: A2 < 2 %, J4 at most half the paper case's, J2 no worse than the paper's AMBC (mean and \
         median), no diverged run.\n\n\
         | case | A2 mean [%] | J4 mean [%] (paper case) | J2 mean / median [%] (paper AMBC) | diverged | all met |\n\
         |---|---|---|---|---|---|\n",
    );
    let Some(ambc) = row("ambc") else {
        return s + "(the study has no 30 % AMBC row)\n";
    };
    for (plus, base) in [("iff+", "iff"), ("ambc+", "ambc")] {
        let (Some(p), Some(b)) = (row(plus), row(base)) else {
            continue;
        };
        let (a2, j4, j4_base) = (
            get(p, "a2_pct", "mean"),
            get(p, "j4_pct", "mean"),
            get(b, "j4_pct", "mean"),
        );
        let (j2, j2_med) = (get(p, "j2_pct", "mean"), get(p, "j2_pct", "median"));
        let (j2_ambc, j2_ambc_med) = (get(ambc, "j2_pct", "mean"), get(ambc, "j2_pct", "median"));
        let diverged = p["diverged"].as_u64().unwrap_or(u64::MAX);
        // J2 is judged by mean and median both: the paper's AMBC mean carries a few near-divergent runs.
        let met = a2 < 2.0
            && j4 <= 0.5 * j4_base
            && j2 <= j2_ambc
            && j2_med <= j2_ambc_med
            && diverged == 0;
        s += &format!(
            "| {plus} | {a2:.2} | {j4:.2} ({j4_base:.2}) | {j2:.3} / {j2_med:.3} ({j2_ambc:.3} / {j2_ambc_med:.3}) | {diverged} | {} |\n",
            if met { "yes" } else { "no" }
        );
    }
    s
}

fn rig_server(
    config: &std::path::Path,
    kind: rths::config::RigKind,
    listen: &str,
    once: bool,
) -> Result<ExitCode, ExitCode> {
    use rths::config::RigKind;
    let config = Config::load(config).map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    let socket = std::net::UdpSocket::bind(listen)
        .map_err(|e| fail(EXIT_RIG, format!("cannot listen on {listen}: {e}")))?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed))
        .map_err(|e| fail(EXIT_IO, format!("cannot handle Ctrl-C: {e}")))?;
    let mut make = || -> Box<dyn rths::rig::Rig> {
        match kind {
            RigKind::Ideal => Box::new(rths::rig::IdealRig::new(&config)),
            // A UDP server serves the simulated rig: it is the stand-in for the external target.
            RigKind::Virtual | RigKind::Udp => Box::new(rths::rig::VirtualRig::new(&config)),
        }
    };
    eprintln!("serving the {} rig on {listen}", kind.name());
    let stats = rths::rig::udp::serve(&socket, &mut make, &stop, once)
        .map_err(|e| fail(EXIT_RIG, format!("rig server: {e}")))?;
    eprintln!(
        "served {} test(s), {} steps, {} datagrams refused",
        stats.tests, stats.steps, stats.refused
    );
    Ok(ExitCode::SUCCESS)
}

fn four(name: &str, v: &[f64]) -> Result<[f64; 4], String> {
    <[f64; 4]>::try_from(v)
        .map_err(|_| format!("--{name} takes 4 comma-separated numbers, got {}", v.len()))
}

fn tune(a: &TuneArgs) -> Result<ExitCode, ExitCode> {
    use rths::tuning::{Swarm, SwarmState, r2, table3_samples};
    let (lower, upper) = (
        four("lower", &a.lower).map_err(|e| fail(EXIT_INPUT, e))?,
        four("upper", &a.upper).map_err(|e| fail(EXIT_INPUT, e))?,
    );
    let increasing = |a: f64, b: f64| a.is_finite() && b.is_finite() && a < b;
    if (0..4).any(|d| !increasing(lower[d], upper[d])) {
        return Err(fail(
            EXIT_INPUT,
            format!("--lower {lower:?} must be below --upper {upper:?}"),
        ));
    }
    if a.particles == 0
        || a.samples == 0
        || a.window.len() != 2
        || a.weights.len() != 2
        || !increasing(a.window[0], a.window[1])
    {
        return Err(fail(EXIT_INPUT, "--particles and --samples must be positive, --window start,end increasing, --weights two numbers".into()));
    }
    let config = Config::load(&a.config).map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    let ag =
        rths::simulation::ground_motion(&config).map_err(|e| fail(EXIT_INPUT, e.to_string()))?;
    let fs = config.test.fs_hz;
    let window = (
        (a.window[0] * fs) as usize,
        ((a.window[1] * fs) as usize).min(ag.len()),
    );
    let settings = Swarm {
        particles: a.particles,
        generations: a.generations,
        samples: a.samples,
        lower,
        upper,
        inertia: a.inertia,
        cognitive: a.weights[0],
        social: a.weights[1],
        window_s: (a.window[0], a.window[1]),
        seed: a.seed,
    };
    std::fs::create_dir_all(&a.out)
        .map_err(|e| fail(EXIT_IO, format!("cannot create {}: {e}", a.out.display())))?;
    let checkpoint = a.out.join("checkpoint.json");
    let mut state = if a.resume {
        let text = std::fs::read_to_string(&checkpoint).map_err(|e| {
            fail(
                EXIT_INPUT,
                format!("cannot resume from {}: {e}", checkpoint.display()),
            )
        })?;
        let mut s: SwarmState = serde_json::from_str(&text)
            .map_err(|e| fail(EXIT_INPUT, format!("{}: {e}", checkpoint.display())))?;
        // Only the number of generations may change on resume.
        if (Swarm {
            generations: s.settings.generations,
            ..settings.clone()
        }) != s.settings
        {
            return Err(fail(
                EXIT_INPUT,
                format!(
                    "{} was written with other settings: resume with the same options",
                    checkpoint.display()
                ),
            ));
        }
        s.settings.generations = settings.generations;
        s
    } else {
        SwarmState::new(settings.clone())
    };
    let samples = table3_samples(a.samples, a.seed);
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| fail(EXIT_IO, e.to_string()))?;
    let left = (a.generations.saturating_sub(state.generation) * a.particles) as u64;
    let bar = indicatif::ProgressBar::new(left).with_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} particles, eta {eta} {msg}",
        )
        .expect("valid template"),
    );
    let start = Instant::now();
    let mut evaluated = 0u64;
    while state.generation < a.generations {
        pool.install(|| {
            state.step(&mut |p| {
                let v = r2(&config, &ag, &samples, window, *p);
                bar.inc(1);
                evaluated += 1;
                v
            })
        });
        bar.set_message(format!("best R2 {:.3} %", state.global.1));
        let json = serde_json::to_string_pretty(&state).expect("state serialises");
        std::fs::write(&checkpoint, json).map_err(|e| {
            fail(
                EXIT_IO,
                format!("cannot write {}: {e}", checkpoint.display()),
            )
        })?;
    }
    bar.finish_and_clear();
    let wall = start.elapsed().as_secs_f64();
    let mut history = String::from("generation,best_r2_pct,mean_r2_pct\n");
    for (g, (best, mean)) in state.history.iter().enumerate() {
        history += &format!("{},{best},{mean}\n", g + 1);
    }
    let (g, r) = state.global;
    let best = format!(
        "# Best gains of rths tune ({} particles x {} generations x {} samples, seed {}): R2 = {r:.4} %\n[compensator.ambc]\nlog10_gamma = [{:.3}, {:.3}, {:.3}, {:.3}]\n",
        a.particles, a.generations, a.samples, a.seed, g[0], g[1], g[2], g[3]
    );
    for (name, text) in [("history.csv", &history), ("best.toml", &best)] {
        std::fs::write(a.out.join(name), text)
            .map_err(|e| fail(EXIT_IO, format!("cannot write {name}: {e}")))?;
    }
    rths::plots::convergence(&a.out, &state.history).map_err(|e| fail(EXIT_IO, e))?;
    let sims = evaluated * a.samples as u64;
    let ticks = sims * (window.1 - window.0) as u64;
    print!("{best}");
    println!(
        "{sims} simulations in {wall:.1} s on {jobs} thread(s) ({:.1} ns per rig tick, wall / ticks); paper: Γ* = [4.311, 5.852, 2.373, -1.726], R2 = 4.55 %",
        if ticks > 0 {
            wall * 1e9 / ticks as f64
        } else {
            0.0
        }
    );
    Ok(ExitCode::SUCCESS)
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
    let rig = rths::rig::build(&config)
        .map_err(|e| fail(EXIT_RIG, format!("rig {}: {e}", config.rig.kind.name())))?;
    let start = Instant::now();
    let result = run_on(&config, &ag, rig);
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
        Outcome::Tripped(t) => Err(fail(
            if t.limit.is_envelope() {
                EXIT_ENVELOPE
            } else {
                EXIT_HEALTH
            },
            format!("stopped: {t}; the samples up to it are kept"),
        )),
        Outcome::RigFault { tick } => Err(fail(
            EXIT_RIG,
            format!(
                "rig {} failed at tick {tick}: {}; the samples up to it are kept",
                config.rig.kind.name(),
                result.fault.as_ref().map_or("?".into(), |f| f.to_string())
            ),
        )),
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

fn check_model(
    path: &std::path::Path,
    out: Option<&std::path::Path>,
) -> Result<ExitCode, ExitCode> {
    let config = Config::load(path).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(EXIT_INPUT)
    })?;
    print!("{}", ModelCheck::new(&config).report());
    if let Some(dir) = out {
        use rths::rig::{RigModel, actuator_against_spring, bare_actuator};
        let f: Vec<f64> = (0..=300)
            .map(|i| 10f64.powf(-1.0 + 2.5 * i as f64 / 300.0))
            .collect();
        let act = &config.actuator;
        let g_ini = bare_actuator(act);
        let g_e = actuator_against_spring(act, config.specimen.stiffness_kn_per_mm);
        let rig = RigModel::from_config(&config);
        let iff = &config.compensator.iff;
        let g_est = rths::transfer::TransferFunction::new(
            vec![iff.model_gain],
            iff.model_denominator.to_vec(),
        );
        let curves = [
            (
                "G_ini: actuator alone",
                f.iter().map(|&x| g_ini.at_hz(x)).collect(),
            ),
            (
                "G_e: actuator on the specimen",
                f.iter().map(|&x| g_e.at_hz(x)).collect(),
            ),
            (
                "G_p: with the compliance spring",
                f.iter().map(|&x| rig.piston_response_at_hz(x)).collect(),
            ),
            (
                "G_est: the IFF model",
                f.iter().map(|&x| g_est.at_hz(x)).collect(),
            ),
        ];
        std::fs::create_dir_all(dir).map_err(|e| {
            eprintln!("error: cannot create {}: {e}", dir.display());
            ExitCode::from(EXIT_IO)
        })?;
        rths::plots::bode(&dir.join("bode"), &f, &curves).map_err(|e| {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_IO)
        })?;
        println!("\nBode plot: {}", dir.join("bode.png").display());
    }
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
        Command::CheckModel { config, out } => check_model(config, out.as_deref()),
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
        Command::Scope {
            dir,
            ipc_prefix,
            runs,
            listen,
        } => rths::scope::run(&rths::scope::ScopeArgs {
            run: dir.clone(),
            runs: runs.clone(),
            ipc_prefix: ipc_prefix.clone(),
            listen: listen.clone(),
        })
        .map(|()| ExitCode::SUCCESS)
        .map_err(|e| match e {
            rths::scope::ScopeError::Input(m) => fail(EXIT_INPUT, m),
            rths::scope::ScopeError::Other(m) => fail(EXIT_IO, m),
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
        Command::Montecarlo(args) => montecarlo(args),
        Command::Plot { dir } => match rths::plots::run_figures(dir) {
            Ok(files) => {
                for f in files {
                    println!("{}", f.display());
                }
                Ok(ExitCode::SUCCESS)
            }
            Err(e) => {
                eprintln!("error: {e}");
                Err(ExitCode::from(EXIT_INPUT))
            }
        },
        Command::Tune(args) => tune(args),
        Command::Reproduce {
            what: _,
            config,
            n,
            jobs,
            out,
        } => reproduce(config, *n, *jobs, out),
        Command::Neighbourhood {
            config,
            samples,
            grid,
            span,
            window,
            seed,
            jobs,
            out,
        } => neighbourhood(config, *samples, *grid, *span, window, *seed, *jobs, out),
        Command::Identify {
            config,
            duration,
            amplitude,
            seed,
            out,
        } => identify(config, *duration, *amplitude, *seed, out),
        Command::RigServer {
            config,
            rig,
            listen,
            once,
        } => rig_server(config, *rig, listen, *once),
        Command::Recover {
            dir,
            config,
            reason,
        } => Config::load(config)
            .map_err(|e| fail(EXIT_INPUT, e.to_string()))
            .and_then(|c| {
                rths::output::recover_summary(dir, &c, reason).map_err(|e| fail(EXIT_IO, e))
            })
            .map(|n| {
                eprintln!("summary.json rebuilt from {n} samples: incomplete ({reason})");
                ExitCode::SUCCESS
            }),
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
