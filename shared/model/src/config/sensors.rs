//! `[sensors]`: sensor noise and the command's D/A stage.

use super::checks::{non_negative, positive};
use crate::error::InputError;
use serde::{Deserialize, Serialize};

/// Sensor noise (band-limited white noise powers, as Simulink's block takes them) and the D/A stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsSection {
    /// Load-cell noise power; rms = sqrt(P·fs).
    pub load_cell_noise_power_kn2_s: f64,
    /// Piston displacement transducer noise power.
    pub piston_noise_power_mm2_s: f64,
    /// Specimen displacement transducer noise power.
    pub specimen_noise_power_mm2_s: f64,
    /// Specimen velocity sensor noise power ((mm/s)²·s).
    pub specimen_velocity_noise_power_mm2_per_s: f64,
    /// The command's digital-to-analog stage.
    #[serde(default)]
    pub dac: DacSection,
}

impl SensorsSection {
    /// Switches every sensor's noise off.
    pub fn silence(&mut self) {
        self.load_cell_noise_power_kn2_s = 0.0;
        self.piston_noise_power_mm2_s = 0.0;
        self.specimen_noise_power_mm2_s = 0.0;
        self.specimen_velocity_noise_power_mm2_per_s = 0.0;
    }

    /// Whether any sensor is noisy.
    pub fn noisy(&self) -> bool {
        self.load_cell_noise_power_kn2_s > 0.0
            || self.piston_noise_power_mm2_s > 0.0
            || self.specimen_noise_power_mm2_s > 0.0
            || self.specimen_velocity_noise_power_mm2_per_s > 0.0
    }

    /// Checks every noise power, then the D/A stage.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        non_negative(
            "sensors.load_cell_noise_power_kn2_s",
            self.load_cell_noise_power_kn2_s,
        )?;
        non_negative(
            "sensors.piston_noise_power_mm2_s",
            self.piston_noise_power_mm2_s,
        )?;
        non_negative(
            "sensors.specimen_noise_power_mm2_s",
            self.specimen_noise_power_mm2_s,
        )?;
        non_negative(
            "sensors.specimen_velocity_noise_power_mm2_per_s",
            self.specimen_velocity_noise_power_mm2_per_s,
        )?;
        self.dac.validate()
    }
}

/// Saturation and quantisation of the command, as the benchmark's D/A block does.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DacSection {
    /// Whether the stage is applied at all.
    pub enabled: bool,
    /// Symmetric saturation limit.
    pub range_mm: f64,
    /// Resolution over the full range 2·range_mm.
    pub bits: u32,
    /// The quantisation step, mm, when it is not 2·range_mm/2^bits: the benchmark's converters
    /// quantise to 1/2^18 of their unit, not of their range (absent: from the range and bits).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quantum_mm: Option<f64>,
}

impl Default for DacSection {
    fn default() -> Self {
        DacSection {
            enabled: false,
            range_mm: 3.8,
            bits: 18,
            quantum_mm: None,
        }
    }
}

impl DacSection {
    /// Checks the range and the resolution.
    fn validate(&self) -> Result<(), InputError> {
        positive("sensors.dac.range_mm", self.range_mm)?;
        if !(1..=32).contains(&self.bits) {
            return Err(InputError::invalid(
                "sensors.dac.bits",
                self.bits,
                "must be between 1 and 32",
            ));
        }
        if let Some(q) = self.quantum_mm {
            positive("sensors.dac.quantum_mm", q)?;
        }
        Ok(())
    }
}
