//! `[realizability]`: what the realizability verdict is measured against.

use crate::error::InputError;
use serde::{Deserialize, Serialize};

/// `[realizability]`: what the verdict is measured against, beyond the D/A range of `[sensors.dac]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealizabilitySection {
    /// Start of the record's quiet tail, s (El Centro: 35); no tail figure when absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quiet_tail_from_s: Option<f64>,
    /// The actuator's force capacity, kN (the benchmark actuator's 8.9 kN).
    pub actuator_capacity_kn: f64,
}

impl Default for RealizabilitySection {
    fn default() -> Self {
        RealizabilitySection {
            quiet_tail_from_s: None,
            actuator_capacity_kn: 8.9,
        }
    }
}

impl RealizabilitySection {
    /// The tail's start is not negative and the capacity positive.
    pub fn validate(&self) -> Result<(), InputError> {
        if let Some(t) = self.quiet_tail_from_s
            && !(t.is_finite() && t >= 0.0)
        {
            return Err(InputError::invalid(
                "realizability.quiet_tail_from_s",
                t,
                "must be a time in s, 0 or more",
            ));
        }
        let c = self.actuator_capacity_kn;
        if !(c.is_finite() && c > 0.0) {
            return Err(InputError::invalid(
                "realizability.actuator_capacity_kn",
                c,
                "must be positive",
            ));
        }
        Ok(())
    }
}
