//! Why a daemon (or the `rths` tool) stops with an error, and the one table of exit codes.

use crate::ipc::{IpcError, Role};
use rths_model::error::InputError;
use rths_model::rig::RigFault;
use rths_model::safety::{IllegalTransition, Trip};
use std::process::ExitCode;

pub use rths_model::tick::ending::Exit;

/// What went wrong with a peer of the ring, as the daemon that noticed it saw it.
#[derive(Debug, Clone, PartialEq)]
pub enum PeerCause {
    /// iceoryx2 sees its process gone while this daemon waited for tick `tick`.
    Died {
        /// The tick that was due.
        tick: u64,
    },
    /// Nothing from it for `seconds` at tick `tick`.
    Silent {
        /// How long this daemon waited, s.
        seconds: f64,
        /// The tick that was due.
        tick: u64,
    },
    /// It sent tick `sent` where tick `due` was due.
    LostTick {
        /// The tick received.
        sent: u64,
        /// The tick that was due.
        due: u64,
    },
    /// It did not join the ring within the start timeout.
    NeverCame {
        /// The start timeout, s.
        seconds: f64,
        /// What was missing, in words.
        missing: &'static str,
    },
    /// It failed (its own error) and the stop came round the ring.
    Failed,
}

/// Why a daemon stopped with an error; each kind has its [`Exit`] code.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// Bad config, record or arguments.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The three daemons were given different configs.
    #[error(
        "{} runs a different config (hash {theirs:016x}) from {} ({ours:016x}): start all three with the same config and options",
        peer.name(),
        me.name()
    )]
    ConfigMismatch {
        /// The daemon that noticed.
        me: Role,
        /// The daemon whose config differs.
        peer: Role,
        /// The peer's config hash.
        theirs: u64,
        /// Ours.
        ours: u64,
    },
    /// iceoryx2 failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A shared-memory file of the test's prefix is another user's, or unusable: in words, with the
    /// file, its owner and the fix.
    #[error(transparent)]
    ForeignResource(#[from] crate::ipc::ForeignResource),
    /// Another test holds this daemon's iceoryx2 prefix (a daemon of this role runs on it, or a
    /// launcher holds its lock).
    #[error(
        "the iceoryx2 prefix {prefix} is in use by {holder}: {} not started (wait for that test to end, or choose another --ipc-prefix)",
        role.name()
    )]
    PrefixInUse {
        /// The daemon refused.
        role: Role,
        /// The prefix.
        prefix: String,
        /// The test that holds it, in words.
        holder: String,
    },
    /// A peer failed, or was never there; `culprit` is the daemon to blame when it is known.
    #[error("{}", peer_message(*reporter, *culprit, cause))]
    Peer {
        /// The daemon reporting it.
        reporter: Role,
        /// The daemon that failed, if known.
        culprit: Option<Role>,
        /// What happened.
        cause: PeerCause,
    },
    /// The rig failed (plant-sim).
    #[error("rig {rig} {}: {fault}", tick.map_or("failed to arm".to_string(), |k| format!("at tick {k}")))]
    Rig {
        /// The rig's name.
        rig: &'static str,
        /// The tick it failed at; none when it failed to connect or arm.
        tick: Option<u64>,
        /// The rig's fault, with its tick.
        fault: RigFault,
    },
    /// The test diverged and was stopped.
    #[error(
        "the test diverged at tick {tick} (t = {t_s:.4} s): a signal left ±{bound_mm} mm; stopped there"
    )]
    Diverged {
        /// The tick.
        tick: u64,
        /// Its time, s.
        t_s: f64,
        /// The divergence bound, mm.
        bound_mm: f64,
    },
    /// Too many consecutive late commands under `overrun = "abort"`.
    #[error("{misses} consecutive late commands at tick {tick}: test aborted")]
    Overrun {
        /// The run of misses.
        misses: u64,
        /// The tick.
        tick: u64,
    },
    /// Results could not be written.
    #[error("cannot {what}: {source}")]
    Io {
        /// What was being done, e.g. "write summary.json".
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The run directory holds an earlier run's results.
    #[error("{} holds {file} from an earlier run; pass --replace to overwrite", dir.display())]
    RunDirInUse {
        /// The run directory.
        dir: std::path::PathBuf,
        /// The earlier run's file found there.
        file: String,
    },
    /// SIGINT or SIGTERM before the test started.
    #[error("interrupted before the test started")]
    Interrupted,
    /// The rig left its envelope: latched, ramped to a safe hold.
    #[error("the rig left its envelope: {0}; the command ramped to a safe hold")]
    Envelope(Trip),
    /// An online health check tripped: latched, ramped to a safe hold.
    #[error("health check tripped: {0}; the test was stopped and the rig ramped to a safe hold")]
    Health(Trip),
    /// The loop asked the safety state machine for a transition it does not have (a defect).
    #[error(transparent)]
    Safety(#[from] IllegalTransition),
}

fn peer_message(reporter: Role, culprit: Option<Role>, cause: &PeerCause) -> String {
    let who = culprit.map_or("a peer", Role::name);
    let me = reporter.name();
    match cause {
        PeerCause::Died { tick } => format!(
            "{who} died (its process is gone, seen by iceoryx2) while {me} waited for tick {tick}"
        ),
        PeerCause::Silent { seconds, tick } => {
            format!("nothing from {who} for {seconds:.1} s at tick {tick}: {who} is silent")
        }
        PeerCause::LostTick { sent, due } => {
            format!("{who} sent tick {sent} where tick {due} was due: the ring lost a sample")
        }
        PeerCause::NeverCame { seconds, missing } => {
            format!("start barrier: after {seconds:.1} s, {missing}")
        }
        PeerCause::Failed => format!("{who} failed; the test was stopped ({me} stops too)"),
    }
}

impl DaemonError {
    /// The process exit code of this error.
    pub fn exit(&self) -> Exit {
        match self {
            DaemonError::Input(_)
            | DaemonError::ConfigMismatch { .. }
            | DaemonError::RunDirInUse { .. }
            | DaemonError::PrefixInUse { .. }
            | DaemonError::ForeignResource(_) => Exit::BadInput,
            DaemonError::Diverged { .. } => Exit::Diverged,
            DaemonError::Peer { .. } | DaemonError::Rig { .. } => Exit::PeerOrRig,
            DaemonError::Overrun { .. } => Exit::Overrun,
            DaemonError::Envelope(_) => Exit::Envelope,
            DaemonError::Health(_) => Exit::Health,
            DaemonError::Ipc(_) | DaemonError::Io { .. } | DaemonError::Safety(_) => Exit::Failure,
            DaemonError::Interrupted => Exit::Interrupted,
        }
    }

    /// The process exit code: 2 bad input, 3 diverged, 4 peer or rig failure, 5 overrun, 6 envelope
    /// trip, 7 health trip, 130 interrupted before the start, 1 otherwise.
    pub fn exit_code(&self) -> ExitCode {
        self.exit().into()
    }

    /// The daemon this error blames, when it is a peer's failure.
    pub fn culprit(&self) -> Option<Role> {
        match self {
            DaemonError::Peer { culprit, .. } => *culprit,
            _ => None,
        }
    }

    /// The error of a daemon stopped by the ring because `culprit` failed.
    pub fn stopped_by(culprit: Option<Role>, reporter: Role) -> Self {
        DaemonError::Peer {
            reporter,
            culprit,
            cause: PeerCause::Failed,
        }
    }

    /// An I/O failure while doing `what`.
    pub fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> Self {
        let what = what.into();
        move |source| DaemonError::Io { what, source }
    }
}
