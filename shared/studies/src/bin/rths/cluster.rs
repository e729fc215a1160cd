//! Where a study runs: the options every study shares (threads, and the ranks of an MPI job), and
//! the MPI job itself when the tool is built with the `mpi` feature and started by a launcher.

use crate::error::ToolError;
use rths_studies::cluster::journal::Journal;
use rths_studies::cluster::{Runs, Workers};
use std::path::Path;
use std::time::{Duration, Instant};

/// The options of a study for where it runs.
#[derive(clap::Args, Clone, Debug)]
pub struct Options {
    /// Worker threads (on every rank under MPI; default: all cores, shared among the ranks of a
    /// node, or Slurm's --cpus-per-task).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Under MPI: end the study when a rank has sent nothing for SECONDS (hung, stopped or lost).
    #[arg(long, value_name = "SECONDS", default_value_t = 60.0)]
    pub rank_timeout: f64,
}

impl Options {
    /// The workers: these threads, on every rank of the job when there is one.
    pub fn workers(&self) -> Result<Workers, ToolError> {
        let timeout = Duration::try_from_secs_f64(self.rank_timeout)
            .ok()
            .filter(|t| !t.is_zero())
            .ok_or_else(|| {
                ToolError::Usage(format!(
                    "--rank-timeout {} must be a positive number of seconds",
                    self.rank_timeout
                ))
            })?;
        let jobs = self.jobs.unwrap_or_else(threads_of_a_rank);
        Workers::join(jobs, timeout).map_err(ToolError::Study)
    }
}

/// The threads a rank takes by default: Slurm's CPUs per task, or the node's cores shared among the
/// ranks a launcher put on it (all of them without a launcher).
fn threads_of_a_rank() -> usize {
    let var = |name: &str| {
        std::env::var(name)
            .ok()
            .and_then(|v| v.parse::<usize>().ok())
            .filter(|&n| n > 0)
    };
    let cores = crate::worker_threads(None);
    var("SLURM_CPUS_PER_TASK").unwrap_or_else(|| {
        let ranks_here = var("OMPI_COMM_WORLD_LOCAL_SIZE")
            .or_else(|| var("MPI_LOCALNRANKS"))
            .unwrap_or(1);
        (cores / ranks_here).max(1)
    })
}

/// A study's runs as rank 0 has them: every result in index order, runs.csv still to be rewritten,
/// how many ran now (not resumed) and how long they took, s.
pub struct Ran<T> {
    /// Every result, resumed ones too, in index order.
    pub runs: Vec<T>,
    /// runs.csv as the runs finished.
    pub journal: Journal,
    /// Runs run by this invocation.
    pub ran: u64,
    /// Their wall time, s.
    pub wall_s: f64,
}

/// Runs `runs` on `workers`, rank 0 keeping runs.csv in `out` as they finish (with `resume`, going on
/// from it; `inputs` names the study for runs.study) and showing the progress. `None` on the other
/// ranks.
pub fn run_all<R: Runs>(
    workers: &Workers,
    runs: &R,
    out: &Path,
    resume: bool,
    inputs: &dyn Fn() -> String,
) -> Result<Option<Ran<R::Run>>, ToolError> {
    let mut journal = None;
    let mut resumed = Vec::new();
    if workers.is_root() {
        std::fs::create_dir_all(out).map_err(ToolError::io(format!("create {}", out.display())))?;
        let (j, r) = Journal::open(runs, &out.join("runs.csv"), resume, &inputs())
            .map_err(ToolError::Study)?;
        (journal, resumed) = (Some(j), r);
    }
    let ran = (runs.count() - resumed.iter().filter(|r| r.is_some()).count()) as u64;
    let bar = crate::progress::Progress::shown(workers.is_root(), ran, "runs");
    let start = Instant::now();
    let all = workers
        .run_all(runs, resumed, journal.as_mut(), &|| bar.inc())
        .map_err(ToolError::Study)?;
    bar.finish();
    Ok(all.zip(journal).map(|(runs, journal)| Ran {
        runs,
        journal,
        ran,
        wall_s: start.elapsed().as_secs_f64(),
    }))
}

/// What a study's results come from, for runs.study: the tool's version, `what` (the study and its
/// options), a digest of each config (as loaded) and of each record on its tick grid.
pub fn inputs(what: &str, configs: &[(&rths_model::config::Config, &[f64])]) -> String {
    use rths_studies::cluster::journal::digest;
    let mut s = format!("rths {} {what}", env!("CARGO_PKG_VERSION"));
    for (c, ag) in configs {
        let record: Vec<u8> = ag.iter().flat_map(|a| a.to_bits().to_le_bytes()).collect();
        s += &format!(
            "; config {:016x}, record {:016x}",
            digest(format!("{c:?}").as_bytes()),
            digest(&record)
        );
    }
    s
}

/// "on 2 thread(s)", or "on 3 ranks × 2 thread(s)".
pub fn on(w: &Workers) -> String {
    match w.ranks() {
        1 => format!("on {} thread(s)", w.jobs()),
        r => format!("on {r} ranks × {} thread(s)", w.jobs()),
    }
}

/// The MPI job, initialised when a launcher (mpirun, mpiexec, srun) started this process; kept
/// for the process's life (its drop finalises MPI).
#[cfg(feature = "mpi")]
pub fn join_job() -> Option<mpi::environment::Universe> {
    // Launchers name the job's size in the environment: Open MPI, MPICH's Hydra and PMI-2, PMIx.
    let launched = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"]
        .iter()
        .any(|v| std::env::var_os(v).is_some());
    if !launched {
        return None;
    }
    // Only the main thread of a rank talks MPI; its threads run the runs.
    let (universe, level) = mpi::initialize_with_threading(mpi::Threading::Funneled)?;
    if level == mpi::Threading::Single {
        eprintln!(
            "warning: this MPI library gives threads no support (MPI_THREAD_SINGLE); each rank talks \
             MPI from its main thread only, which most libraries allow, but run --jobs 1 if it fails"
        );
    }
    Some(universe)
}
