//! `[faults]`: deliberate faults, for tests of the real-time behaviour.

use super::checks::{at_most, non_negative};
use super::realtime::MAX_WAIT_S;
use crate::error::InputError;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The longest sleep a fault may inject per tick, µs: a second, beyond every timeout worth testing.
pub const MAX_SLEEP_US: u64 = 1_000_000;

/// The daemon a fault is injected into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FaultStage {
    /// No fault.
    #[default]
    None,
    /// The rig and clock.
    PlantSim,
    /// Floors 2-3.
    NumericalSubstructure,
    /// Compensation.
    Controller,
}

/// A stage that sleeps past its deadline every so many ticks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FaultsSection {
    /// Which daemon sleeps.
    pub stage: FaultStage,
    /// It sleeps on every tick k with k % every_ticks == every_ticks - 1 (0: never).
    pub every_ticks: u64,
    /// For this long, µs, before it publishes that tick's output.
    pub sleep_us: u64,
    /// The stage stalls once, at this tick, for `stall_s` (a hung process).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stall_at_tick: Option<u64>,
    /// How long the stall lasts, s.
    pub stall_s: f64,
    /// The load cell reads NaN at this tick (plant-sim; a broken sensor).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nan_at_tick: Option<u64>,
}

impl FaultsSection {
    /// Checks the sleep's and the stall's length.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        if self.sleep_us > MAX_SLEEP_US {
            return Err(InputError::invalid(
                "faults.sleep_us",
                self.sleep_us,
                format!("must be at most {MAX_SLEEP_US}"),
            ));
        }
        non_negative("faults.stall_s", self.stall_s)?;
        at_most("faults.stall_s", self.stall_s, MAX_WAIT_S)
    }

    /// The sleep of a faulty tick.
    pub fn sleep(&self) -> Duration {
        Duration::from_micros(self.sleep_us.min(MAX_SLEEP_US))
    }

    /// The stall's length.
    pub fn stall(&self) -> Duration {
        Duration::from_secs_f64(self.stall_s.clamp(0.0, MAX_WAIT_S))
    }
}
