//! `rths montecarlo`: the robustness study of Table 4.

use crate::error::ToolError;
use rths_model::config::Config;
use rths_studies::montecarlo::{Case, MonteCarloStudy, run_study};
use std::path::PathBuf;
use std::time::Instant;

/// The options of `rths montecarlo`.
#[derive(clap::Args)]
pub struct Args {
    /// The base test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    pub config: PathBuf,
    /// Samples per uncertainty level.
    #[arg(long, default_value_t = 100)]
    pub n: usize,
    /// Uncertainty levels, %.
    #[arg(long, value_delimiter = ',', default_value = "10,20,30")]
    pub levels: Vec<f64>,
    /// Half-width of each factor's range as a fraction of the level (0.5: "30 %" is U[0.85, 1.15]).
    #[arg(long, default_value_t = 0.5)]
    pub half_width: f64,
    /// Cases, run on the same samples: none, iff, ambc as in the paper; a trailing + adds force
    /// tracking (spring estimate, coupling lead, robust AMBC law).
    #[arg(
        long,
        value_delimiter = ',',
        value_parser = Case::parse,
        default_value = "none,iff,ambc"
    )]
    pub compensators: Vec<Case>,
    /// Seed of the sampling and the noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only the first SECONDS of the record.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Output directory for runs.csv, table.md and table.json.
    #[arg(long, default_value = "runs/montecarlo")]
    pub out: PathBuf,
}

/// Runs the study, writes runs.csv, the box plots, table.md and table.json, prints the table.
pub fn run(a: &Args) -> Result<(), ToolError> {
    study(a).map(|_| ())
}

/// [`run`], giving back the table as written: table.md's text and table.json's value.
pub fn study(
    a: &Args,
) -> Result<(String, rths_studies::montecarlo::MonteCarloStudyResult), ToolError> {
    if a.n == 0 {
        return Err(ToolError::Usage("--n must be at least 1".into()));
    }
    if let Some(l) = a
        .levels
        .iter()
        .find(|l| !(l.is_finite() && **l >= 0.0 && **l * a.half_width < 100.0))
    {
        return Err(ToolError::Usage(format!(
            "--levels: {l} % with --half-width {} leaves no positive range",
            a.half_width
        )));
    }
    if !(a.half_width.is_finite() && a.half_width > 0.0) {
        return Err(ToolError::Usage(format!(
            "--half-width {} must be positive",
            a.half_width
        )));
    }
    let mut config = Config::load(&a.config)?;
    ToolError::force_based_only(&config, &a.config, "montecarlo")?;
    if let Some(d) = a.duration {
        config.test.duration_s = Some(d);
        config.validate()?;
    }
    let ag = rths_model::tick::virtual_test::ground_motion(&config)?;
    let study = MonteCarloStudy {
        n: a.n,
        levels_pct: a.levels.clone(),
        half_width: a.half_width,
        cases: a.compensators.clone(),
        seed: a.seed,
        factors: config.montecarlo_factors(),
    };
    // A factor's half-width is its weight times the level's: each range must stay positive.
    let widest = study.factors.iter().map(|f| f.weight).fold(0.0, f64::max);
    if let Some(l) = a
        .levels
        .iter()
        .find(|l| **l * a.half_width * widest >= 100.0)
    {
        return Err(ToolError::Usage(format!(
            "--levels: {l} % with --half-width {} and a factor of weight {widest} in {} leaves no positive range",
            a.half_width,
            a.config.display()
        )));
    }
    let jobs = crate::worker_threads(a.jobs);
    let total = (a.n * a.levels.len() * a.compensators.len()) as u64;
    let bar = crate::progress::Progress::new(total, "runs");
    let start = Instant::now();
    let result = run_study(&config, &ag, &study, jobs, &|| bar.inc()).map_err(ToolError::Study)?;
    bar.finish();
    let wall = start.elapsed().as_secs_f64();
    let ticks: usize = ag.len() * total as usize;
    let md = result.markdown()
        + &format!(
            "\n{total} runs in {wall:.1} s on {jobs} thread(s): {:.1} ns per simulated tick (wall / ticks).\n",
            wall * 1e9 / ticks as f64
        );
    let write = |name: &str, text: &str| {
        let path = a.out.join(name);
        std::fs::write(&path, text).map_err(ToolError::io(format!("write {}", path.display())))
    };
    std::fs::create_dir_all(&a.out)
        .map_err(ToolError::io(format!("create {}", a.out.display())))?;
    write("runs.csv", &result.runs_csv())?;
    rths_studies::plots::montecarlo_figures(&a.out, &result).map_err(ToolError::Figure)?;
    write("table.md", &md)?;
    let json = serde_json::json!({
        "n": result.n, "seed": result.seed, "half_width": result.half_width, "levels_pct": a.levels,
        "jobs": jobs, "wall_time_s": wall, "table": result.table,
    });
    write(
        "table.json",
        &(serde_json::to_string_pretty(&json).expect("serialises") + "\n"),
    )?;
    out!("{md}");
    Ok((md, result))
}
