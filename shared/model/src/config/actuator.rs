//! `[actuator]` and `[spring]`: servo-valve, actuator and piston, and the compliance spring.

use super::checks::{non_negative, positive};
use crate::error::InputError;
use serde::{Deserialize, Serialize};

/// Servo-valve, actuator (with control-structure interaction) and piston, with the unity P-loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSection {
    /// Servo-valve gain a1·β0 (per s, from mm of error to flow).
    pub a1_beta0: f64,
    /// Natural velocity feedback a2 (kN·s/mm).
    pub a2_kn_s_per_mm: f64,
    /// Actuator leakage pole a3.
    pub a3_per_s: f64,
    /// Servo-valve damping term β1.
    pub beta1_per_s: f64,
    /// Servo-valve stiffness term β2.
    pub beta2_per_s2: f64,
    /// Piston mass mp.
    pub piston_mass_kn_s2_per_mm: f64,
}

impl ActuatorSection {
    /// Checks every coefficient.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        positive("actuator.a1_beta0", self.a1_beta0)?;
        non_negative("actuator.a2_kn_s_per_mm", self.a2_kn_s_per_mm)?;
        non_negative("actuator.a3_per_s", self.a3_per_s)?;
        positive("actuator.beta1_per_s", self.beta1_per_s)?;
        positive("actuator.beta2_per_s2", self.beta2_per_s2)?;
        positive(
            "actuator.piston_mass_kn_s2_per_mm",
            self.piston_mass_kn_s2_per_mm,
        )
    }
}

/// The compliance spring: what the controller believes and what the rig has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpringSection {
    /// Stiffness the controller divides the target force by.
    pub kc_nominal_kn_per_mm: f64,
    /// Stiffness of the spring in the rig, seen by the load cell.
    pub kc_true_kn_per_mm: f64,
}

impl SpringSection {
    /// Checks both stiffnesses.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        positive("spring.kc_nominal_kn_per_mm", self.kc_nominal_kn_per_mm)?;
        positive("spring.kc_true_kn_per_mm", self.kc_true_kn_per_mm)
    }
}
