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
            AccelUnit::G => crate::ground_motion::G_MM_S2,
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
    pub reading: crate::ground_motion::reading::RecordReadingSection,
}

impl GroundMotionSection {
    /// Checks the scaling (the record itself is checked when it is read).
    pub(super) fn validate(&self) -> Result<(), InputError> {
        positive("ground_motion.pga_fraction", self.pga_fraction)?;
        self.reading.validate()
    }
}
