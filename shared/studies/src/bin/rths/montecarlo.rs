//! `rths montecarlo`: the robustness study of Table 4.

use crate::error::ToolError;
use rths_model::config::Config;
use rths_studies::montecarlo::{
    Case, MonteCarloRuns, MonteCarloStudy, MonteCarloStudyResult, summarise,
};
use std::path::PathBuf;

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
    /// Where the runs go: threads, ranks.
    #[command(flatten)]
    pub cluster: crate::cluster::Options,
    /// Run only the first SECONDS of the record.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Output directory for runs.csv, table.md and table.json.
    #[arg(long, default_value = "runs/montecarlo")]
    pub out: PathBuf,
    /// Finish the study whose runs.csv is in --out: run only the runs it lacks (the same options).
    #[arg(long)]
    pub resume: bool,
}

/// Runs the study, writes runs.csv, the box plots, table.md and table.json, prints the table.
pub fn run(a: &Args) -> Result<(), ToolError> {
    study(a).map(|_| ())
}

/// [`run`], giving back the table as written on rank 0 (table.md's text and table.json's value);
/// `None` on the other ranks of an MPI job, which write nothing.
pub fn study(a: &Args) -> Result<Option<(String, MonteCarloStudyResult)>, ToolError> {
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
    let workers = a.cluster.workers()?;
    let runs = MonteCarloRuns::new(&config, &ag, &study);
    let inputs = || {
        let what = format!(
            "montecarlo --n {} --levels {:?} --half-width {} --compensators {} --seed {}",
            a.n,
            a.levels,
            a.half_width,
            a.compensators
                .iter()
                .map(|c| c.name())
                .collect::<Vec<_>>()
                .join(","),
            a.seed
        );
        crate::cluster::inputs(&what, &[(&config, &ag)])
    };
    let Some(ran) = crate::cluster::run_all(&workers, &runs, &a.out, a.resume, &inputs)? else {
        return Ok(None);
    };
    let (left, wall, journal) = (ran.ran, ran.wall_s, ran.journal);
    let result = summarise(&study, ran.runs);
    let ticks: usize = ag.len() * left.max(1) as usize;
    let jobs = workers.jobs();
    let md = result.markdown()
        + &format!(
            "\n{left} runs in {wall:.1} s {}: {:.1} ns per simulated tick (wall / ticks).\n",
            crate::cluster::on(&workers),
            wall * 1e9 / ticks as f64
        );
    let write = |name: &str, text: &str| {
        let path = a.out.join(name);
        std::fs::write(&path, text).map_err(ToolError::io(format!("write {}", path.display())))
    };
    journal
        .finish(&result.runs_csv())
        .map_err(ToolError::Study)?;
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
    Ok(Some((md, result)))
}
