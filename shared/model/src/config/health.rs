//! `[health]`: the online health checks of a running test.

use super::checks::{finite, non_negative, positive};
use crate::error::InputError;
use serde::{Deserialize, Serialize};

/// Online health checks run by the controller every tick; a trip is a latched fault (exit code 7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HealthSection {
    /// Whether the checks run (the studies switch them off to score every run).
    pub enabled: bool,
    /// Window of the running criteria, s.
    pub window_s: f64,
    /// Below this rms of x_t over the window the running criteria are not judged (noise only), mm.
    pub min_rms_mm: f64,
    /// Trip when the running J2 over the window exceeds this, % (0: off).
    pub running_j2_pct: f64,
    /// Trip when the normalised tracking indicator falls below this, in (-1, 0) (0: off).
    pub tracking_indicator_min: f64,
    /// Trip when an AMBC parameter grows beyond this multiple of A_ini (0: off).
    pub ambc_growth: f64,
}

impl Default for HealthSection {
    fn default() -> Self {
        HealthSection {
            enabled: true,
            window_s: 1.0,
            min_rms_mm: 0.05,
            // The paper's uncompensated case runs at J2 ≈ 71 % with a tracking indicator that sinks
            // below -0.8 (its 18 ms lag injects energy); the defaults let it run, to compare against:
            // the indicator is off unless set.
            running_j2_pct: 100.0,
            tracking_indicator_min: 0.0,
            ambc_growth: 10.0,
        }
    }
}

impl HealthSection {
    /// Checks the window (against the tick rate `fs_hz`) and every threshold.
    pub(super) fn validate(&self, fs_hz: f64) -> Result<(), InputError> {
        positive("health.window_s", self.window_s)?;
        if self.window_s * fs_hz > 1e7 {
            return Err(InputError::invalid(
                "health.window_s",
                self.window_s,
                "is longer than 10 million ticks",
            ));
        }
        non_negative("health.min_rms_mm", self.min_rms_mm)?;
        non_negative("health.running_j2_pct", self.running_j2_pct)?;
        finite("health.tracking_indicator_min", self.tracking_indicator_min)?;
        if !(-1.0..=0.0).contains(&self.tracking_indicator_min) {
            return Err(InputError::invalid(
                "health.tracking_indicator_min",
                self.tracking_indicator_min,
                "must be in [-1, 0] (0: off)",
            ));
        }
        non_negative("health.ambc_growth", self.ambc_growth)
    }
}
