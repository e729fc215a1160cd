//! `[realtime]`: how the three daemons keep time and use the operating system.

use super::checks::positive_at_most;
use crate::error::InputError;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The longest wait a daemon is allowed to be told to make, s: an hour.
pub const MAX_WAIT_S: f64 = 3600.0;

/// How ticks follow each other.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    Default,
    strum::EnumString,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
pub enum Pacing {
    /// One tick per period of the wall clock.
    #[default]
    Realtime,
    /// The next tick as soon as the ring closes (lockstep as fast as possible).
    Free,
}

/// What the rig does when the command of a tick is late.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    Default,
    strum::EnumString,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
pub enum Overrun {
    /// Wait for it: numerics stay exact, the lateness is recorded, the schedule re-anchors.
    #[default]
    Wait,
    /// Apply the previous command and count the miss (what hardware does).
    Hold,
    /// Like hold, but stop the test after `abort_after_misses` consecutive misses.
    Abort,
}

/// Real-time settings of the daemons; each OS facility that is refused is warned about once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeSection {
    /// Wall-clock or free pacing.
    pub pacing: Pacing,
    /// Behaviour on a late command.
    pub overrun: Overrun,
    /// Consecutive misses that stop a test under `overrun = "abort"`.
    pub abort_after_misses: u32,
    /// A daemon whose input is silent this long stops, naming the silent peer.
    pub input_timeout_s: f64,
    /// How long the clock waits for the whole ring at start.
    pub start_timeout_s: f64,
    /// Round trips of the ring before tick 0 (warm caches, faulted pages).
    pub warmup_rounds: u32,
    /// CPU all three daemons are pinned to (none: no pinning).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priorities of plant-sim, numerical-substructure and controller (0: no change).
    #[serde(deserialize_with = "crate::config::arrays::deserialize")]
    pub priorities: [i32; 3],
    /// Lock all memory (mlockall) before the loop.
    pub lock_memory: bool,
    /// Hold /dev/cpu_dma_latency at 0 in the clock process.
    pub hold_dma_latency: bool,
    /// Telemetry messages per second from each daemon.
    pub telemetry_hz: f64,
}

impl Default for RealtimeSection {
    fn default() -> Self {
        RealtimeSection {
            pacing: Pacing::Realtime,
            overrun: Overrun::Wait,
            abort_after_misses: 10,
            input_timeout_s: 2.0,
            start_timeout_s: 10.0,
            warmup_rounds: 256,
            // A config without the key pins nothing, as its comment in the configs says.
            cpu: None,
            priorities: [80, 79, 78],
            lock_memory: true,
            hold_dma_latency: true,
            telemetry_hz: 10.0,
        }
    }
}

impl RealtimeSection {
    /// Checks the miss count, the timeouts, the telemetry rate and the priorities.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        if self.abort_after_misses == 0 {
            return Err(InputError::invalid(
                "realtime.abort_after_misses",
                0,
                "must be at least 1",
            ));
        }
        positive_at_most("realtime.input_timeout_s", self.input_timeout_s, MAX_WAIT_S)?;
        positive_at_most("realtime.start_timeout_s", self.start_timeout_s, MAX_WAIT_S)?;
        positive_at_most("realtime.telemetry_hz", self.telemetry_hz, 1000.0)?;
        if self.warmup_rounds > 100_000 {
            return Err(InputError::invalid(
                "realtime.warmup_rounds",
                self.warmup_rounds,
                "must be at most 100000",
            ));
        }
        for (i, p) in self.priorities.iter().enumerate() {
            if !(0..=99).contains(p) {
                return Err(InputError::invalid(
                    format!("realtime.priorities[{i}]"),
                    p,
                    "must be between 0 and 99",
                ));
            }
        }
        Ok(())
    }

    /// How long a daemon waits for its input before it names the silent peer.
    pub fn input_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.input_timeout_s.clamp(0.0, MAX_WAIT_S))
    }

    /// How long the clock waits for the whole ring at start.
    pub fn start_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.start_timeout_s.clamp(0.0, MAX_WAIT_S))
    }
}
