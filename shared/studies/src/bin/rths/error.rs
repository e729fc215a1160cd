//! Why an `rths` subcommand failed, and the one place its exit code is chosen.

use rths_model::error::InputError;
use rths_model::rig::RigFault;
use rths_model::safety::Trip;
use rths_runtime::error::{DaemonError, Exit};
use rths_runtime::ipc::IpcError;
use rths_studies::StudiesError;
use rths_studies::plots::PlotError;
use rths_studies::scope::ScopeError;
use std::path::PathBuf;

/// Why a subcommand of `rths` failed; [`ToolError::exit`] gives its exit code.
#[derive(Debug, thiserror::Error)]
pub enum ToolError {
    /// Bad config or record.
    #[error(transparent)]
    Input(#[from] InputError),
    /// A command-line option out of its range, in words naming the option and its value.
    #[error("{0}")]
    Usage(String),
    /// An input file of the command could not be read.
    #[error("cannot {what}: {source}")]
    Read {
        /// What was being done, e.g. "resume from runs/tune/checkpoint.json".
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The tuning checkpoint is not one `rths tune` wrote.
    #[error("{}: {source}", path.display())]
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// What is wrong with its JSON.
        source: serde_json::Error,
    },
    /// The tuning checkpoint was written with other options than the resumed run's.
    #[error("{} was written with other settings: resume with the same options", path.display())]
    CheckpointSettings {
        /// The checkpoint file.
        path: PathBuf,
    },
    /// A run directory's summary could not be read.
    #[error("{0}")]
    RunDir(#[source] StudiesError),
    /// A run directory's figures could not be drawn (its samples unreadable, most often).
    #[error("{0}")]
    RunFigures(#[source] PlotError),
    /// Results could not be written.
    #[error("cannot {what}: {source}")]
    Io {
        /// What was being done, e.g. "write table.md".
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error("{0}")]
    Figure(#[source] PlotError),
    /// A study could not run.
    #[error("{0}")]
    Study(#[source] StudiesError),
    /// The scope could not start.
    #[error(transparent)]
    Scope(#[from] ScopeError),
    /// The hybrid loop is predicted unstable before arming, and the run was not forced.
    #[error(
        "{config}: the hybrid loop is predicted unstable before arming, so the test was not run.\n  {line}\n  \
         Change the structure, the integrator or the compensator (docs/measurements.md: your own structure), or pass \
         --allow-unstable to run it anyway."
    )]
    Unstable {
        /// The config.
        config: String,
        /// The prediction's line: the mode and the margins.
        line: String,
    },
    /// The worker threads could not be started.
    #[error(transparent)]
    Threads(#[from] rayon::ThreadPoolBuildError),
    /// Ctrl-C could not be caught.
    #[error("cannot handle Ctrl-C: {0}")]
    Signal(#[from] ctrlc::Error),
    /// iceoryx2 failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The runtime failed as a daemon would have.
    #[error(transparent)]
    Daemon(#[from] DaemonError),
    /// The rig could not be built or armed.
    #[error("rig {rig}: {fault}")]
    Rig {
        /// The rig's name.
        rig: &'static str,
        /// Why.
        fault: RigFault,
    },
    /// The rig server could not listen on its address.
    #[error("cannot listen on {addr}: {source}")]
    Listen {
        /// The address, host:port.
        addr: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The rig server failed while serving.
    #[error("rig server: {0}")]
    Serve(RigFault),
    /// The test diverged and was stopped.
    #[error(
        "the test diverged at tick {tick} (t = {t_s:.4} s): a signal left ±{bound_mm} mm; stopped there"
    )]
    Diverged {
        /// The tick.
        tick: usize,
        /// Its time, s.
        t_s: f64,
        /// The divergence bound, mm.
        bound_mm: f64,
    },
    /// The rig failed during the test.
    #[error(
        "rig {rig} failed at tick {tick}: {}; the samples up to it are kept",
        fault.as_ref().map_or("?".into(), |f| f.to_string())
    )]
    RigFault {
        /// The rig's name.
        rig: &'static str,
        /// The tick.
        tick: usize,
        /// The rig's fault, when it said.
        fault: Option<RigFault>,
    },
    /// The envelope or a health check stopped the test.
    #[error("stopped: {0}; the samples up to it are kept")]
    Tripped(Trip),
}

impl ToolError {
    /// An I/O failure while doing `what`, for `map_err`.
    pub fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> Self {
        let what = what.into();
        move |source| ToolError::Io { what, source }
    }

    /// Refuses a study of the force-based test (the paper's uncertain factors, gains and tuning) on
    /// a displacement-based config, whose study is `rths benchmark`.
    pub fn force_based_only(
        config: &rths_model::config::Config,
        path: &std::path::Path,
        study: &str,
    ) -> Result<(), ToolError> {
        if config.partition.is_displacement() {
            return Err(ToolError::Usage(format!(
                "{}: partition.kind = \"displacement\": rths {study} studies the force-based test \
                 (the spring, the paper's factors and gains); run `rths benchmark` for a \
                 displacement-based one",
                path.display()
            )));
        }
        Ok(())
    }

    /// The process exit code of this error, from the project's one table.
    pub fn exit(&self) -> Exit {
        match self {
            ToolError::Input(_)
            | ToolError::Usage(_)
            | ToolError::Read { .. }
            | ToolError::Checkpoint { .. }
            | ToolError::CheckpointSettings { .. }
            | ToolError::RunDir(_)
            | ToolError::RunFigures(_)
            | ToolError::Unstable { .. } => Exit::BadInput,
            ToolError::Scope(e) if e.is_input() => Exit::BadInput,
            ToolError::Io { .. }
            | ToolError::Figure(_)
            | ToolError::Study(_)
            | ToolError::Scope(_)
            | ToolError::Threads(_)
            | ToolError::Signal(_)
            | ToolError::Ipc(_) => Exit::Failure,
            ToolError::Daemon(e) => e.exit(),
            ToolError::Rig { .. }
            | ToolError::Listen { .. }
            | ToolError::Serve(_)
            | ToolError::RigFault { .. } => Exit::PeerOrRig,
            ToolError::Diverged { .. } => Exit::Diverged,
            ToolError::Tripped(t) if t.limit.is_envelope() => Exit::Envelope,
            ToolError::Tripped(_) => Exit::Health,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_diverged_run_reads_and_exits_as_it_does_through_the_daemons() {
        let offline = ToolError::Diverged {
            tick: 4096,
            t_s: 1.0,
            bound_mm: 50.0,
        };
        let daemons = DaemonError::Diverged {
            tick: 4096,
            t_s: 1.0,
            bound_mm: 50.0,
        };
        assert_eq!(offline.to_string(), daemons.to_string());
        assert_eq!(offline.exit(), daemons.exit());
    }

    #[test]
    fn a_runtime_error_keeps_the_runtimes_exit_code() {
        let e = ToolError::from(DaemonError::Interrupted);
        assert_eq!(e.exit(), Exit::Interrupted);
        assert_eq!(e.to_string(), DaemonError::Interrupted.to_string());
    }

    #[test]
    fn reading_is_bad_input_and_writing_is_a_failure() {
        let os = || std::io::Error::from(std::io::ErrorKind::NotFound);
        let read = ToolError::Read {
            what: "resume from x".into(),
            source: os(),
        };
        assert_eq!(read.exit(), Exit::BadInput);
        assert_eq!(ToolError::io("write y")(os()).exit(), Exit::Failure);
    }
}
