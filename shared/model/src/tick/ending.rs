//! How a run ends: the one value a run's status, completeness, final state and exit code derive
//! from, offline and through the three daemons alike, so that they cannot disagree.

use crate::safety::{TestState, Trip};
use crate::tick::stages::Stop;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ending {
    /// Every tick of the record ran (and, through the daemons, was recorded).
    Completed,
    /// A signal left the divergence bound (or went non-finite) at this tick; the test stopped there.
    Diverged {
        /// The tick.
        tick: u64,
    },
    /// The rig reported a fault at this tick; the test stopped there.
    RigFault {
        /// The tick.
        tick: u64,
    },
    /// The rig left its envelope: the trip, when this process saw it (a daemon downstream hears
    /// only that it happened).
    EnvelopeTrip(Option<Trip>),
    /// An online health check tripped: the trip, when this process saw it.
    HealthTrip(Option<Trip>),
    /// SIGINT or SIGTERM: the rig ramped out, the results so far are kept.
    Interrupted,
    /// Too many consecutive late commands under `overrun = "abort"`.
    Overrun,
    /// The results could not be written.
    WriteFailed,
    /// A daemon failed (died, went silent, its rig faulted) and the others stopped.
    PeerFailed,
    /// The record ran to its end but samples were lost on the way.
    Incomplete,
    /// Rebuilt by `rths recover` from the samples that reached the disk after the controller died.
    Recovered,
}

impl Ending {
    /// The ending a stage's own stop at tick `tick` gives: the one mapping from [`Stop`].
    pub fn of_stop(tick: u64, stop: &Stop) -> Self {
        match stop {
            Stop::Diverged => Ending::Diverged { tick },
            Stop::Tripped(t) if t.limit.is_envelope() => Ending::EnvelopeTrip(Some(*t)),
            Stop::Tripped(t) => Ending::HealthTrip(Some(*t)),
            Stop::Rig(_) => Ending::RigFault { tick },
        }
    }

    /// The status a summary says.
    pub fn status(&self) -> Status {
        match self {
            Ending::Completed => Status::Completed,
            Ending::Diverged { .. } => Status::Diverged,
            Ending::RigFault { .. } => Status::RigFault,
            Ending::EnvelopeTrip(_) => Status::EnvelopeTrip,
            Ending::HealthTrip(_) => Status::HealthTrip,
            Ending::Interrupted => Status::Interrupted,
            Ending::Overrun => Status::Overrun,
            Ending::WriteFailed => Status::WriteFailed,
            Ending::PeerFailed => Status::PeerFailed,
            Ending::Incomplete | Ending::Recovered => Status::Incomplete,
        }
    }

    /// Whether every tick ran and was kept.
    pub fn is_complete(&self) -> bool {
        *self == Ending::Completed
    }

    /// Whether the run ended on a latched fault (Abort → Latched), not on a clean end, a stop request
    /// or samples lost by a slow writer (RampOut → Done).
    pub fn is_fault(&self) -> bool {
        !matches!(
            self,
            Ending::Completed | Ending::Interrupted | Ending::Incomplete
        )
    }

    /// The state the test ended in.
    pub fn test_state(&self) -> TestState {
        if self.is_fault() {
            TestState::Latched
        } else {
            TestState::Done
        }
    }

    /// The run's exit code, from the one table.
    pub fn exit(&self) -> Exit {
        match self {
            Ending::Completed => Exit::Success,
            Ending::Diverged { .. } => Exit::Diverged,
            Ending::RigFault { .. } | Ending::PeerFailed | Ending::Recovered => Exit::PeerOrRig,
            Ending::EnvelopeTrip(_) => Exit::Envelope,
            Ending::HealthTrip(_) => Exit::Health,
            Ending::Interrupted => Exit::Interrupted,
            Ending::Overrun => Exit::Overrun,
            Ending::WriteFailed | Ending::Incomplete => Exit::Failure,
        }
    }

    /// The tick the test stopped at, when a signal, the rig or a limit stopped it.
    pub fn stopped_at(&self) -> Option<u64> {
        match self {
            Ending::Diverged { tick } | Ending::RigFault { tick } => Some(*tick),
            Ending::EnvelopeTrip(t) | Ending::HealthTrip(t) => t.map(|t| t.tick),
            _ => None,
        }
    }

    /// The trip that ended the run, when this process saw it.
    pub fn trip(&self) -> Option<Trip> {
        match self {
            Ending::EnvelopeTrip(t) | Ending::HealthTrip(t) => *t,
            _ => None,
        }
    }
}

/// How a run ended, as summaries say it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, strum::IntoStaticStr,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
pub enum Status {
    /// Every tick ran (and, through the daemons, was recorded).
    Completed,
    /// A signal left the divergence bound.
    Diverged,
    /// The rig reported a fault.
    RigFault,
    /// The rig left its envelope.
    EnvelopeTrip,
    /// A health check tripped.
    HealthTrip,
    /// Rebuilt after a crash from the samples that reached the disk, or samples were lost.
    Incomplete,
    /// Stopped by SIGINT or SIGTERM (through the daemons): ramped out.
    Interrupted,
    /// Too many consecutive late commands under `overrun = "abort"`.
    Overrun,
    /// A daemon failed (died, went silent) and the others stopped.
    PeerFailed,
    /// The results could not be written.
    WriteFailed,
}

/// The exit codes of every binary of the project, one per kind of ending.
#[derive(Debug, Clone, Copy, PartialEq, Eq, strum::IntoStaticStr, strum::EnumIter)]
#[strum(serialize_all = "kebab-case")]
#[repr(u8)]
pub enum Exit {
    /// The test (or the command) completed.
    Success = 0,
    /// Results could not be written, or iceoryx2 failed.
    Failure = 1,
    /// Bad config, record or arguments, or mismatched configs.
    BadInput = 2,
    /// The test diverged and was stopped.
    Diverged = 3,
    /// A peer or the rig failed: went silent, died, never came.
    PeerOrRig = 4,
    /// Too many consecutive late commands under `overrun = "abort"`.
    Overrun = 5,
    /// The rig left its envelope.
    Envelope = 6,
    /// An online health check tripped.
    Health = 7,
    /// SIGINT or SIGTERM.
    Interrupted = 130,
}

impl Exit {
    /// The numeric code.
    pub fn code(self) -> u8 {
        self as u8
    }
}

impl From<Exit> for std::process::ExitCode {
    fn from(e: Exit) -> Self {
        std::process::ExitCode::from(e.code())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::Limit;

    fn trip(limit: Limit) -> Trip {
        Trip {
            limit,
            tick: 7,
            value: 1.0,
            bound: 0.5,
        }
    }

    fn every_ending() -> Vec<Ending> {
        vec![
            Ending::Completed,
            Ending::Diverged { tick: 3 },
            Ending::RigFault { tick: 4 },
            Ending::EnvelopeTrip(Some(trip(Limit::Stroke))),
            Ending::EnvelopeTrip(None),
            Ending::HealthTrip(Some(trip(Limit::RunningJ2))),
            Ending::HealthTrip(None),
            Ending::Interrupted,
            Ending::Overrun,
            Ending::WriteFailed,
            Ending::PeerFailed,
            Ending::Incomplete,
            Ending::Recovered,
        ]
    }

    #[test]
    fn only_a_completed_run_is_complete_succeeds_and_says_completed() {
        for e in every_ending() {
            let completed = e == Ending::Completed;
            assert_eq!(e.is_complete(), completed, "{e:?}");
            assert_eq!(e.exit() == Exit::Success, completed, "{e:?}");
            assert_eq!(e.status() == Status::Completed, completed, "{e:?}");
        }
    }

    #[test]
    fn a_fault_latches_and_a_clean_end_or_stop_request_is_done() {
        for e in every_ending() {
            let clean = matches!(
                e,
                Ending::Completed | Ending::Interrupted | Ending::Incomplete
            );
            let want = if clean {
                TestState::Done
            } else {
                TestState::Latched
            };
            assert_eq!(e.test_state(), want, "{e:?}");
        }
    }

    #[test]
    fn a_stage_stop_keeps_its_tick_and_an_envelope_trip_is_told_from_a_health_trip() {
        let d = Ending::of_stop(12, &Stop::Diverged);
        assert_eq!((d.stopped_at(), d.exit()), (Some(12), Exit::Diverged));
        let envelope = Ending::of_stop(5, &Stop::Tripped(trip(Limit::Force)));
        let health = Ending::of_stop(5, &Stop::Tripped(trip(Limit::TrackingIndicator)));
        assert_eq!(envelope.status(), Status::EnvelopeTrip);
        assert_eq!(health.status(), Status::HealthTrip);
        assert_eq!(
            (envelope.exit(), health.exit()),
            (Exit::Envelope, Exit::Health)
        );
        // A trip stops the test at the tick whose signal tripped it, not at the stage's.
        assert_eq!(health.stopped_at(), Some(7));
    }
}
