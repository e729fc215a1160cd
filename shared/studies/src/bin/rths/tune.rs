//! `rths tune`: the AMBC gains by a particle swarm over log10 Γ (Fig 8), resumable.

use crate::error::ToolError;
use rths_model::config::Config;
use rths_studies::tuning::{Calibration, Swarm, SwarmState, r2_batch, table3_samples};
use std::path::PathBuf;
use std::time::Instant;

/// The options of `rths tune`.
#[derive(clap::Args)]
pub struct Args {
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
    /// Where the simulations go: threads, ranks.
    #[command(flatten)]
    cluster: crate::cluster::Options,
    /// Continue from the checkpoint in --out.
    #[arg(long)]
    resume: bool,
    /// Output directory: checkpoint.json, history.csv, best.toml.
    #[arg(long, default_value = "runs/tune")]
    out: PathBuf,
}

/// The four numbers of a log10 Γ option.
fn four(name: &str, v: &[f64]) -> Result<[f64; 4], ToolError> {
    <[f64; 4]>::try_from(v).map_err(|_| {
        ToolError::Usage(format!(
            "--{name} takes 4 comma-separated numbers, got {}",
            v.len()
        ))
    })
}

/// The swarm's settings from the options, checked.
fn settings(a: &Args) -> Result<Swarm, ToolError> {
    let (lower, upper) = (four("lower", &a.lower)?, four("upper", &a.upper)?);
    let increasing = |a: f64, b: f64| a.is_finite() && b.is_finite() && a < b;
    if (0..4).any(|d| !increasing(lower[d], upper[d])) {
        return Err(ToolError::Usage(format!(
            "--lower {lower:?} must be below --upper {upper:?}"
        )));
    }
    if a.particles == 0
        || a.samples == 0
        || a.window.len() != 2
        || a.weights.len() != 2
        || !increasing(a.window[0], a.window[1])
    {
        return Err(ToolError::Usage("--particles and --samples must be positive, --window start,end increasing, --weights two numbers".into()));
    }
    Ok(Swarm {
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
    })
}

/// The swarm to run: a new one, or the checkpoint's under `--resume`.
/// Under MPI rank 0 reads the checkpoint and every rank starts from its text.
fn start(
    a: &Args,
    settings: Swarm,
    checkpoint: &std::path::Path,
    workers: &rths_studies::cluster::Workers,
) -> Result<SwarmState, ToolError> {
    if !a.resume {
        return Ok(SwarmState::new(settings));
    }
    let text = match workers.is_root() {
        true => std::fs::read_to_string(checkpoint).map_err(|source| ToolError::Read {
            what: format!("resume from {}", checkpoint.display()),
            source,
        })?,
        false => String::new(),
    };
    let text = workers.root_text(text);
    let mut s: SwarmState =
        serde_json::from_str(&text).map_err(|source| ToolError::Checkpoint {
            path: checkpoint.to_path_buf(),
            source,
        })?;
    if !s.resumable_with(&settings) {
        return Err(ToolError::CheckpointSettings {
            path: checkpoint.to_path_buf(),
        });
    }
    s.settings.generations = settings.generations;
    Ok(s)
}

/// Runs the swarm with a checkpoint after each generation, writes history.csv, best.toml and the
/// convergence figure, prints the best gains.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let settings = settings(a)?;
    let config = Config::load(&a.config)?;
    ToolError::force_based_only(&config, &a.config, "tune")?;
    let ag = rths_model::tick::virtual_test::ground_motion(&config)?;
    let fs = config.test.fs_hz;
    let window = (
        (a.window[0] * fs) as usize,
        ((a.window[1] * fs) as usize).min(ag.len()),
    );
    let workers = a.cluster.workers()?;
    let root = workers.is_root();
    if root {
        std::fs::create_dir_all(&a.out)
            .map_err(ToolError::io(format!("create {}", a.out.display())))?;
    }
    // Every rank starts from the same state (a resumed one from rank 0's checkpoint) and moves the
    // swarm by the same scores.
    let checkpoint = a.out.join("checkpoint.json");
    let mut state = start(a, settings, &checkpoint, &workers)?;
    let samples = table3_samples(a.samples, a.seed);
    let set = Calibration {
        base: &config,
        ag: &ag,
        samples: &samples,
        window,
    };
    let left = (a.generations.saturating_sub(state.generation) * a.particles * a.samples) as u64;
    let bar = crate::progress::Progress::shown(root, left, "simulations");
    let start = Instant::now();
    let mut evaluated = 0u64;
    while state.generation < a.generations {
        let what = format!("generation {}", state.generation + 1);
        let scores = r2_batch(&workers, &set, &state.position, &|| bar.inc(), &what)
            .map_err(ToolError::Study)?;
        evaluated += scores.len() as u64;
        state.step_scored(&scores);
        if root {
            bar.note(format!("best R2 {:.3} %", state.global.1));
            let json = serde_json::to_string_pretty(&state).expect("state serialises");
            std::fs::write(&checkpoint, json)
                .map_err(ToolError::io(format!("write {}", checkpoint.display())))?;
        }
    }
    if !root {
        return Ok(());
    }
    bar.finish();
    let wall = start.elapsed().as_secs_f64();
    let best = state.best_toml();
    for (name, text) in [("history.csv", &state.history_csv()), ("best.toml", &best)] {
        std::fs::write(a.out.join(name), text).map_err(ToolError::io(format!("write {name}")))?;
    }
    rths_studies::plots::convergence(&a.out, &state.history).map_err(ToolError::Figure)?;
    let sims = evaluated * a.samples as u64;
    let ticks = sims * (window.1 - window.0) as u64;
    out!("{best}");
    outln!(
        "{sims} simulations in {wall:.1} s {} ({:.1} ns per rig tick, wall / ticks){}; paper: Γ* = [4.311, 5.852, 2.373, -1.726], R2 = 4.55 %",
        crate::cluster::on(&workers),
        if ticks > 0 {
            wall * 1e9 / ticks as f64
        } else {
            0.0
        },
        workers.exchange_note()
    );
    Ok(())
}
