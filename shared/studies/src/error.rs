//! Why a study could not run, or a run directory could not be read or followed.

use std::net::SocketAddr;
use std::path::PathBuf;

/// Why a study, the reading of a run directory or the scope's server failed, in one line that names
/// the file (or address) and what failed.
#[derive(Debug, thiserror::Error)]
pub enum StudiesError {
    /// The worker threads of a study could not be started.
    #[error("{0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
    /// A Monte Carlo case name that is none of the six.
    #[error("unknown case {0:?}: expected one of none, iff, ambc, none+, iff+, ambc+")]
    UnknownCase(String),
    /// A file of a run directory could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// A `summary.json` that is neither the daemons' nor `rths simulate`'s.
    #[error("{} is not a run's summary: {source}", path.display())]
    NotSummary {
        /// The file.
        path: PathBuf,
        /// Why it does not read as `rths simulate`'s summary.
        #[source]
        source: serde_json::Error,
    },
    /// What should be a run directory is not a directory.
    #[error("{}: not a directory", dir.display())]
    NotDirectory {
        /// The path given.
        dir: PathBuf,
    },
    /// A directory without `samples.csv` (nor `samples.parquet`).
    #[error("{}: not a run directory (no samples.csv)", dir.display())]
    NotRunDirectory {
        /// The directory.
        dir: PathBuf,
    },
    /// A `samples.csv` whose header is not that of rths.
    #[error("{}: not a samples.csv of rths (its header differs)", path.display())]
    NotSamples {
        /// The file.
        path: PathBuf,
    },
    /// A run that wrote `samples.parquet`, which the scope cannot follow live.
    #[error(
        "{}: the scope reads samples.csv only, and this run wrote samples.parquet (run with \
         --format csv to watch it; rths plot, summary and recover read either)",
        dir.display()
    )]
    ParquetRun {
        /// The run directory.
        dir: PathBuf,
    },
    /// A followed `samples.csv` could not be read.
    #[error("{}: {source}", path.display())]
    Follow {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// A followed `samples.csv` got shorter than what was read of it.
    #[error("{} was truncated", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
    },
    /// A followed `samples.csv` with a line too long to be a row.
    #[error("{}: a line longer than {max} bytes is not a row of rths", path.display())]
    LongLine {
        /// The file.
        path: PathBuf,
        /// The longest line a row may be, bytes.
        max: usize,
    },
    /// The scope's server could not listen on its address.
    #[error("cannot listen on {addr}: {source}")]
    Listen {
        /// The address.
        addr: SocketAddr,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The scope's server thread could not be started.
    #[error("cannot start the server thread: {0}")]
    ServerThread(#[source] std::io::Error),
    /// A runs.csv that `--resume` cannot go on from.
    #[error("cannot resume from {}: line {line}: {why}", path.display())]
    Resume {
        /// The file.
        path: PathBuf,
        /// Its line, from 1.
        line: usize,
        /// Why.
        why: String,
    },
    /// A study's file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// A rank of an MPI study was lost or silent, or its results did not arrive whole.
    #[error("{why}")]
    Rank {
        /// What happened, naming the rank and what it was running.
        why: String,
    },
    /// A signal stopped the study (Ctrl-C, or `mpirun` ending the job when a rank died).
    #[error("the study was stopped by a signal with {what}{ranks}")]
    Stopped {
        /// The runs done and where they are kept.
        what: String,
        /// What each rank was running, and which one had ended.
        ranks: String,
    },
    /// `--resume` without a runs.csv (or runs.study) to resume from.
    #[error("nothing to resume: {} is not there (run without --resume to start the study)", path.display())]
    NothingToResume {
        /// The file looked for.
        path: PathBuf,
    },
    /// `--resume` with other inputs than the study that wrote runs.csv.
    #[error("{} was written by a study of other inputs: then {then:?}, now {now:?}; resume with the same config, record and options, or run without --resume", path.display())]
    OtherInputs {
        /// runs.study.
        path: PathBuf,
        /// The inputs now.
        now: String,
        /// What runs.study says.
        then: String,
    },
    /// A study that names a run twice (a level, case, record or compensator given twice).
    #[error("the study names a run twice: give each level, case, record and compensator once")]
    TwiceNamed,
}
