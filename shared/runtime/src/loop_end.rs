//! How a daemon's loop ended, as it found out, and the daemon's result from it.

use crate::daemon::Daemon;
use crate::error::DaemonError;
use crate::ipc::{Role, StopReason};
use rths_model::tick::ending::Ending;
use rths_model::tick::stages::Stop;

/// How a daemon's loop ended, as it found out (by default: completed, nobody to blame).
#[derive(Debug, Default)]
pub struct LoopEnd {
    /// Ticks executed.
    pub ticks: u64,
    /// Why the test stopped.
    pub reason: StopReason,
    /// The daemon that failed, if one did.
    pub culprit: Option<Role>,
    /// The stop this stage itself raised, and its tick.
    pub own_stop: Option<(u64, Stop)>,
    /// This daemon's own failure, if any.
    pub failure: Option<DaemonError>,
    /// The run of consecutive misses that aborted the test (the clock under `overrun = "abort"`).
    pub overrun_misses: Option<u64>,
    /// Whether the stop of this ending went downstream already (a follower that failed tells it
    /// at once).
    pub told: bool,
    /// Wall time of the loop, s.
    pub wall_s: f64,
}

impl LoopEnd {
    /// How the stop this stage raised itself ended the run, with its tick and trip.
    pub fn own_ending(&self) -> Option<Ending> {
        self.own_stop
            .as_ref()
            .map(|(tick, stop)| Ending::of_stop(*tick, stop))
    }

    /// The daemon's result: its own failure, a peer's, an overrun, its own stop, or success.
    pub fn result(self, d: &Daemon) -> Result<(), DaemonError> {
        if let Some(e) = self.failure {
            return Err(e);
        }
        if self.reason == StopReason::PeerFailed {
            return Err(DaemonError::stopped_by(self.culprit, d.role));
        }
        if let Some(misses) = self.overrun_misses {
            return Err(DaemonError::Overrun {
                misses,
                tick: self.ticks,
            });
        }
        match self.own_ending() {
            Some(Ending::Diverged { tick }) => Err(DaemonError::Diverged {
                tick,
                t_s: tick as f64 / d.config.test.fs_hz,
                bound_mm: d.config.test.divergence_bound_mm,
            }),
            Some(Ending::EnvelopeTrip(Some(t))) => Err(DaemonError::Envelope(t)),
            Some(Ending::HealthTrip(Some(t))) => Err(DaemonError::Health(t)),
            // A rig fault is plant-sim's, found by its pace as a failure.
            _ => Ok(()),
        }
    }
}

/// The stop reason a stage's own stop travels round the ring with.
pub fn reason_of(stop: &Stop) -> StopReason {
    StopReason::of(&Ending::of_stop(0, stop))
}
