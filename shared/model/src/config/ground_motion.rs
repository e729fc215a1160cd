//! `[ground_motion]`: the record and its scaling.

use super::checks::positive;
use crate::error::InputError;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Units of acceleration in a two-column CSV record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum AccelUnit {
    /// Metres per second squared.
    #[default]
    #[serde(rename = "m/s2")]
    MPerS2,
    /// Millimetres per second squared.
    #[serde(rename = "mm/s2")]
    MmPerS2,
    /// Standard gravity (9.80665 m/s²).
    #[serde(rename = "g")]
    G,
}

impl AccelUnit {
    /// The unit as configs spell it.
    pub fn name(self) -> &'static str {
        match self {
            AccelUnit::MPerS2 => "m/s2",
            AccelUnit::MmPerS2 => "mm/s2",
            AccelUnit::G => "g",
        }
    }

    /// Factor that turns a value in this unit into mm/s².
    pub fn to_mm_s2(self) -> f64 {
        match self {
            AccelUnit::MPerS2 => 1000.0,
            AccelUnit::MmPerS2 => 1.0,
            AccelUnit::G => crate::config::G_MM_S2,
        }
    }
}

/// The ground-motion record and its scaling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundMotionSection {
    /// A two-column CSV (time, acceleration) or a PEER NGA `.AT2` file, relative to the config file.
    pub record: PathBuf,
    /// Fraction of the record's own PGA to apply (0.8 = 80 %).
    pub pga_fraction: f64,
    /// Acceleration unit of a CSV record (`.AT2` files are always in g).
    #[serde(default)]
    pub csv_units: AccelUnit,
    /// Interpolation onto the tick grid and the taper at the start.
    #[serde(default)]
    pub reading: crate::config::RecordReadingSection,
}

impl GroundMotionSection {
    /// Checks the scaling (the record itself is checked when it is read).
    pub(super) fn validate(&self) -> Result<(), InputError> {
        positive("ground_motion.pga_fraction", self.pga_fraction)?;
        self.reading.validate()
    }
}

/// Interpolation between the record's samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Interpolation {
    /// Straight lines between samples (the paper's reading).
    #[default]
    Linear,
    /// A natural cubic spline through the samples (continuous second derivative).
    CubicSpline,
}

impl Interpolation {
    /// The name used in configs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Interpolation::Linear => "linear",
            Interpolation::CubicSpline => "cubic-spline",
        }
    }
}

/// `[ground_motion.reading]`: the interpolation and the taper at the record's start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordReadingSection {
    /// Interpolation onto the tick grid.
    pub interpolation: Interpolation,
    /// Length of a cosine (Hann) taper 0.5·(1 - cos(π t / T)) over the first T seconds, s (0: none).
    pub taper_in_s: f64,
}

impl Default for RecordReadingSection {
    fn default() -> Self {
        RecordReadingSection {
            interpolation: Interpolation::Linear,
            taper_in_s: 0.0,
        }
    }
}

impl RecordReadingSection {
    /// Checks the taper length.
    pub fn validate(&self) -> Result<(), InputError> {
        let t = self.taper_in_s;
        if !(t.is_finite() && t >= 0.0) {
            return Err(InputError::invalid(
                "ground_motion.reading.taper_in_s",
                t,
                "must be a finite number of seconds, 0 or more",
            ));
        }
        Ok(())
    }
}

/// Standard gravity in mm/s².
pub const G_MM_S2: f64 = 9806.65;
