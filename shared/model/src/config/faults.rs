//! `[faults]`: deliberate faults, for tests of the real-time behaviour.

use super::checks::non_negative;
use crate::error::InputError;
use serde::{Deserialize, Serialize};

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
    /// Checks the stall's length.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        non_negative("faults.stall_s", self.stall_s)
    }
}
