//! `[substructure]` and `[specimen]`: the numerical substructure's nominal specimen and the physical
//! one (`[structure]`, the building of any size, is `crate::structure_config`).

use super::checks::{finite, non_negative, positive};
use crate::error::InputError;
use serde::{Deserialize, Serialize};

/// What the numerical substructure assumes the specimen provides physically.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubstructureSection {
    /// Nominal specimen damping, removed from row 1 of the target force.
    pub specimen_damping_kn_s_per_mm: f64,
    /// Nominal specimen stiffness, removed from row 1 of the target force.
    pub specimen_stiffness_kn_per_mm: f64,
    /// Compensation of the one-tick coupling delay between the substructure and the specimen.
    #[serde(default)]
    pub coupling: CouplingSection,
}

impl SubstructureSection {
    /// Checks the nominal specimen (the coupling is checked with the other extensions, by `Config`).
    pub(super) fn validate(&self) -> Result<(), InputError> {
        non_negative(
            "substructure.specimen_damping_kn_s_per_mm",
            self.specimen_damping_kn_s_per_mm,
        )?;
        positive(
            "substructure.specimen_stiffness_kn_per_mm",
            self.specimen_stiffness_kn_per_mm,
        )
    }
}

/// Linear extrapolation of the target force by a fraction of a tick, against the coupling delay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CouplingSection {
    /// Whether the target force is extrapolated at all.
    pub enabled: bool,
    /// Ticks ahead: f_t + lead·(f_t[k] - f_t[k-1]).
    pub lead_ticks: f64,
    /// Low-pass of the change f_t[k] - f_t[k-1] before it is extrapolated, Hz (0: raw).
    pub lowpass_hz: f64,
}

impl Default for CouplingSection {
    fn default() -> Self {
        CouplingSection {
            enabled: false,
            lead_ticks: 0.5,
            lowpass_hz: 0.0,
        }
    }
}

impl CouplingSection {
    /// Checks the lead.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        let lead = self.lead_ticks;
        finite("substructure.coupling.lead_ticks", lead)?;
        if !(0.0..=2.0).contains(&lead) {
            return Err(InputError::invalid(
                "substructure.coupling.lead_ticks",
                lead,
                "must be between 0 and 2 ticks",
            ));
        }
        Ok(())
    }
}

/// The physical specimen's true properties.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecimenSection {
    /// Specimen mass me.
    pub mass_kn_s2_per_mm: f64,
    /// Specimen damping ce.
    pub damping_kn_s_per_mm: f64,
    /// Specimen stiffness ke.
    pub stiffness_kn_per_mm: f64,
}

impl SpecimenSection {
    /// Checks mass, damping and stiffness.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        positive("specimen.mass_kn_s2_per_mm", self.mass_kn_s2_per_mm)?;
        non_negative("specimen.damping_kn_s_per_mm", self.damping_kn_s_per_mm)?;
        positive("specimen.stiffness_kn_per_mm", self.stiffness_kn_per_mm)
    }
}
