//! `[test]`: sampling, integration, seed and run bounds.

use super::checks::positive_at_most;

/// The highest tick rate, Hz: sixteen times the paper's 4096 Hz.
pub const MAX_FS_HZ: f64 = 65_536.0;
use crate::error::InputError;
use crate::numerics::lti::Integrator;
use serde::{Deserialize, Serialize};

/// Sampling, integration, seed and run bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestSection {
    /// A short name for the test, used in run directory names.
    pub name: String,
    /// Tick rate of the whole test.
    pub fs_hz: f64,
    /// Discretisation of every continuous model.
    #[serde(default)]
    pub integrator: Integrator,
    /// Seed of every noise stream.
    #[serde(default)]
    pub seed: u64,
    /// Run only this much of the record (the whole record when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// The test stops as diverged when |x_t|, |x_p| or |x_e| exceeds this (or x_c is not finite).
    pub divergence_bound_mm: f64,
}

impl TestSection {
    /// Checks the tick rate, the run bounds and the name.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        positive_at_most("test.fs_hz", self.fs_hz, MAX_FS_HZ)?;
        if let Some(d) = self.duration_s {
            positive_at_most("test.duration_s", d, MAX_RECORD_S)?;
        }
        positive_at_most("test.divergence_bound_mm", self.divergence_bound_mm, 1e4)?;
        if self.name.is_empty() || self.name.contains(['/', '\\']) {
            return Err(InputError::invalid(
                "test.name",
                format!("{:?}", self.name),
                "must be a non-empty name without slashes",
            ));
        }
        Ok(())
    }
}

/// The longest record a test reads, s: a day, far beyond any earthquake's or any test's length, and
/// a bound on the ticks a test can ask for.
pub const MAX_RECORD_S: f64 = 86_400.0;
