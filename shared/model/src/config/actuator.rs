//! `[actuator]` and `[spring]`: servo-valve, actuator and piston, and the compliance spring.

use super::checks::{finite, non_negative, positive};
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
    /// Cubic coefficient of the law the controller inverts, f_s = kc·δ + kc3·δ³ (0: linear).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub kc3_nominal_kn_per_mm3: f64,
    /// Cubic coefficient of the spring in the rig (0: linear).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub kc3_true_kn_per_mm3: f64,
}

// A linear spring's config reads and hashes as it did before the cubic term existed.
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl SpringSection {
    /// Checks both stiffnesses and both cubic terms: a softening law (kc3 < 0) must stay increasing
    /// over the whole `stroke_mm`, where its inverse is unique.
    pub(super) fn validate(&self, stroke_mm: f64) -> Result<(), InputError> {
        positive("spring.kc_nominal_kn_per_mm", self.kc_nominal_kn_per_mm)?;
        positive("spring.kc_true_kn_per_mm", self.kc_true_kn_per_mm)?;
        for (key, kc, kc3) in [
            (
                "spring.kc3_nominal_kn_per_mm3",
                self.kc_nominal_kn_per_mm,
                self.kc3_nominal_kn_per_mm3,
            ),
            (
                "spring.kc3_true_kn_per_mm3",
                self.kc_true_kn_per_mm,
                self.kc3_true_kn_per_mm3,
            ),
        ] {
            finite(key, kc3)?;
            if kc3 < 0.0 {
                // The tangent kc + 3·kc3·δ² reaches zero at this elongation.
                let peak = (-kc / (3.0 * kc3)).sqrt();
                if peak <= stroke_mm {
                    return Err(InputError::invalid(
                        key,
                        kc3,
                        format!(
                            "the softening spring's tangent kc + 3·kc3·δ² reaches zero at \
                             δ = {peak:.3} mm, within the envelope's stroke of {stroke_mm} mm \
                             (rig.envelope.stroke_mm): the law must stay increasing over the stroke"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}
