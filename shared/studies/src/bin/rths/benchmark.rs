//! `rths benchmark`: the RTHS benchmark study (docs/model.md §8): building cases × records, the nominal
//! and N perturbed plants, each compensator, J1-J9 with the realizability verdict of every run.

use crate::error::ToolError;
use rths_model::config::{CompensatorKind, Config};
use rths_studies::benchmark::{BenchmarkRuns, BenchmarkStudy, Scenario, summarise};
use std::path::PathBuf;

/// The options of `rths benchmark`.
#[derive(clap::Args)]
pub struct Args {
    /// The directory of the case configs benchmark-case1.toml … benchmark-case4.toml.
    #[arg(long, default_value = "configs")]
    pub configs: PathBuf,
    /// Building cases, 1 to 4.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,4")]
    pub cases: Vec<u8>,
    /// Records (CSV or PEER .AT2), each at the configs' intensity (default: the configs' own, El
    /// Centro 1940 NS).
    #[arg(long, value_delimiter = ',')]
    pub records: Vec<PathBuf>,
    /// Compensators, run on the same plants.
    #[arg(
        long,
        value_delimiter = ',',
        value_parser = rths_runtime::cli::choice::<CompensatorKind>(),
        default_value = "none,iff,ambc"
    )]
    pub compensators: Vec<CompensatorKind>,
    /// Perturbed plants per case and record (besides the nominal one).
    #[arg(long, default_value_t = 20)]
    pub n: usize,
    /// Seed of the plants and the noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Where the runs go: threads, ranks.
    #[command(flatten)]
    pub cluster: crate::cluster::Options,
    /// Run only the first SECONDS of each record.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Output directory for runs.csv, table.md and table.json.
    #[arg(long, default_value = "runs/benchmark")]
    pub out: PathBuf,
    /// Run the cases even where the hybrid loop is predicted unstable before arming.
    #[arg(long)]
    pub allow_unstable: bool,
    /// Finish the study whose runs.csv is in --out: run only the runs it lacks (the same options).
    #[arg(long)]
    pub resume: bool,
}

/// The name of a record in the table: its file name without the extension.
fn record_name(p: &std::path::Path) -> String {
    p.file_stem()
        .map_or_else(|| p.display().to_string(), |s| s.to_string_lossy().into())
}

/// Runs the study, writes runs.csv, table.md and table.json, prints the table.
pub fn run(a: &Args) -> Result<(), ToolError> {
    if let Some(c) = a.cases.iter().find(|c| !(1..=4).contains(*c)) {
        return Err(ToolError::Usage(format!(
            "--cases: {c} is not a building case of the benchmark (1 to 4)"
        )));
    }
    let mut scenarios = Vec::new();
    for &case in &a.cases {
        let path = a.configs.join(format!("benchmark-case{case}.toml"));
        let base = Config::load(&path)?;
        if !base.partition.is_displacement() {
            return Err(ToolError::Usage(format!(
                "{}: not a displacement-based test ([partition] kind = \"displacement\")",
                path.display()
            )));
        }
        let records = match a.records.is_empty() {
            true => vec![base.ground_motion.record.clone()],
            false => a.records.clone(),
        };
        for record in records {
            let mut c = base.clone();
            c.ground_motion.record = rths_model::config::absolute(&record);
            if let Some(d) = a.duration {
                c.test.duration_s = Some(d);
            }
            c.validate()?;
            // Each case's loop, with each compensator of the study, predicted before it runs.
            for &kind in &a.compensators {
                let mut k = c.clone();
                k.compensator.kind = kind;
                let p = rths_model::preflight::stability::predict(&k);
                crate::predict::gate(&k, &p, a.allow_unstable)?;
            }
            let ag = rths_model::tick::virtual_test::ground_motion(&c)?;
            scenarios.push(Scenario {
                case,
                record: record_name(&record),
                config: c,
                ag,
            });
        }
    }
    let study = BenchmarkStudy {
        n: a.n,
        compensators: a.compensators.clone(),
        seed: a.seed,
    };
    let workers = a.cluster.workers()?;
    let runs = BenchmarkRuns::new(&scenarios, &study);
    let inputs = || {
        let what = format!(
            "benchmark --n {} --compensators {} --seed {}",
            a.n,
            a.compensators
                .iter()
                .map(|c| c.name())
                .collect::<Vec<_>>()
                .join(","),
            a.seed
        );
        let configs: Vec<(&Config, &[f64])> = scenarios
            .iter()
            .map(|s| (&s.config, s.ag.as_slice()))
            .collect();
        crate::cluster::inputs(&what, &configs)
    };
    let Some(ran) = crate::cluster::run_all(&workers, &runs, &a.out, a.resume, &inputs)? else {
        return Ok(());
    };
    let (left, wall, journal) = (ran.ran, ran.wall_s, ran.journal);
    let result = summarise(&scenarios, &study, ran.runs);
    let jobs = workers.jobs();
    let md = result.markdown()
        + &format!(
            "\n{left} runs in {wall:.1} s {}.\n",
            crate::cluster::on(&workers)
        );
    let write = |name: &str, text: &str| {
        let path = a.out.join(name);
        std::fs::write(&path, text).map_err(ToolError::io(format!("write {}", path.display())))
    };
    journal
        .finish(&result.runs_csv())
        .map_err(ToolError::Study)?;
    write("table.md", &md)?;
    let json = serde_json::json!({
        "n": result.n, "seed": result.seed, "jobs": jobs, "wall_time_s": wall,
        "table": result.table, "runs": result.runs,
    });
    write(
        "table.json",
        &(serde_json::to_string_pretty(&json).expect("serialises") + "\n"),
    )?;
    out!("{md}");
    Ok(())
}
