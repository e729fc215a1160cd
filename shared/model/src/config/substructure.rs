//! `[substructure]` and `[specimen]`: the numerical substructure's nominal specimen and the physical
//! one (`[structure]`, the building of any size, is `crate::config::structure`).

use super::checks::{finite, non_negative, positive};
use crate::error::InputError;
use crate::numerics::integrators::Method;
use crate::numerics::lti::Integrator;
use serde::{Deserialize, Serialize};

/// How the numerical substructure alone is stepped (the rig and the reference structure keep
/// `[test] integrator`).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    strum::EnumString,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
pub enum SubstructureIntegrator {
    /// Fourth-order Runge-Kutta on the state space, inputs held.
    Rk4,
    /// Exact zero-order-hold discretisation of the state space.
    Zoh,
    /// The CR algorithm (Chen & Ricles 2008): explicit, unconditionally stable, no dissipation.
    Cr,
    /// The KR-α algorithm (Kolay & Ricles 2014): explicit, unconditionally stable, dissipation set
    /// by `rho_infinity`.
    KrAlpha,
}

/// What the numerical substructure assumes the specimen provides physically.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubstructureSection {
    /// Nominal specimen damping, removed from row 1 of the target force.
    pub specimen_damping_kn_s_per_mm: f64,
    /// Nominal specimen stiffness, removed from row 1 of the target force.
    pub specimen_stiffness_kn_per_mm: f64,
    /// How the numerical substructure is stepped; absent, as `[test] integrator` says.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub integrator: Option<SubstructureIntegrator>,
    /// KR-α's spectral radius at infinite frequency, in [0, 1] (1: no numerical dissipation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho_infinity: Option<f64>,
    /// Compensation of the one-tick coupling delay between the substructure and the specimen.
    #[serde(default)]
    pub coupling: CouplingSection,
}

impl SubstructureSection {
    /// Checks the nominal specimen and the integrator's parameter (the coupling is checked with the
    /// other extensions, by `Config`).
    pub(super) fn validate(&self) -> Result<(), InputError> {
        non_negative(
            "substructure.specimen_damping_kn_s_per_mm",
            self.specimen_damping_kn_s_per_mm,
        )?;
        positive(
            "substructure.specimen_stiffness_kn_per_mm",
            self.specimen_stiffness_kn_per_mm,
        )?;
        const KEY: &str = "substructure.rho_infinity";
        match (self.integrator, self.rho_infinity) {
            (Some(SubstructureIntegrator::KrAlpha), None) => Err(InputError::invalid(
                KEY,
                "(absent)",
                "is required with integrator = \"kr-alpha\" (0: the most dissipation, 1: none)",
            )),
            (Some(SubstructureIntegrator::KrAlpha), Some(r)) => {
                finite(KEY, r)?;
                if (0.0..=1.0).contains(&r) {
                    Ok(())
                } else {
                    Err(InputError::invalid(KEY, r, "must be between 0 and 1"))
                }
            }
            (_, Some(r)) => Err(InputError::invalid(
                KEY,
                r,
                "applies to integrator = \"kr-alpha\" only",
            )),
            (_, None) => Ok(()),
        }
    }

    /// The substructure's stepping method, `test` (`[test] integrator`) when none is given.
    pub fn method(&self, test: Integrator) -> Method {
        match self.integrator {
            None => Method::StateSpace(test),
            Some(SubstructureIntegrator::Rk4) => Method::StateSpace(Integrator::Rk4),
            Some(SubstructureIntegrator::Zoh) => Method::StateSpace(Integrator::Zoh),
            Some(SubstructureIntegrator::Cr) => Method::Cr,
            Some(SubstructureIntegrator::KrAlpha) => Method::KrAlpha {
                // Validated: present with kr-alpha.
                rho_infinity: self.rho_infinity.unwrap_or(1.0),
            },
        }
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
    /// The specimen's Bouc-Wen hysteresis (docs/model.md §10); absent, a linear spring.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hysteresis: Option<super::HysteresisSection>,
    /// The specimen is meant to differ from the structure's interface story (a study of a mismatched
    /// specimen): a difference beyond [`SPECIMEN_TOLERANCE`] is then a warning, not an error.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unlike_structure: bool,
}

impl SpecimenSection {
    /// Checks mass, damping and stiffness.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        positive("specimen.mass_kn_s2_per_mm", self.mass_kn_s2_per_mm)?;
        non_negative("specimen.damping_kn_s_per_mm", self.damping_kn_s_per_mm)?;
        positive("specimen.stiffness_kn_per_mm", self.stiffness_kn_per_mm)?;
        match &self.hysteresis {
            Some(h) => h.validate("specimen.hysteresis"),
            None => Ok(()),
        }
    }

    /// The hysteresis when the specimen has any: absent or α = 1 is the linear spring.
    pub fn hysteretic(&self) -> Option<&super::HysteresisSection> {
        self.hysteresis.as_ref().filter(|h| !h.is_linear())
    }
}

/// The largest relative difference between the rig's specimen and the structure's interface story
/// accepted without `[specimen] unlike_structure = true`: 5 %, beyond a lab's knowledge of its
/// specimen (a mass or stiffness measured to a few per cent) and already several times the AMBC J4 of
/// a matched test (0.44 % against 1.30 % for the 22 % mass difference of a 5-story edit).
pub const SPECIMEN_TOLERANCE: f64 = 0.05;

/// One property of the rig's specimen against what the structure assigns to the physical part.
#[derive(Debug, Clone, PartialEq)]
pub struct SpecimenDifference {
    /// The `[specimen]` key.
    pub key: &'static str,
    /// Its value.
    pub specimen: f64,
    /// What the structure's partition assigns to the physical part.
    pub structure: f64,
    /// Where the structure's value comes from (a key or the interface DOF's mass).
    pub source: String,
    /// |specimen - structure| / |structure| (infinite against a zero).
    pub relative: f64,
}

impl SpecimenDifference {
    /// The difference as text: "specimen.mass_kn_s2_per_mm = 5e-4 against 1.2e-4 (…): 317 %".
    pub fn describe(&self) -> String {
        format!(
            "specimen.{} = {:e} against {:e} ({}): {:.1} %",
            self.key,
            self.specimen,
            self.structure,
            self.source,
            100.0 * self.relative
        )
    }
}

/// The rig's specimen (mass, damping, stiffness) against the structure's interface story: its mass
/// M_ii (`interface_mass`, which the specimen carries) and the damping and stiffness the partition
/// leaves to the physical part (`[substructure] specimen_*`, removed from the target force).
pub fn specimen_differences(
    specimen: &SpecimenSection,
    substructure: &SubstructureSection,
    interface_mass: f64,
    interface_dof: usize,
) -> [SpecimenDifference; 3] {
    let relative = |a: f64, b: f64| {
        if a == b {
            0.0
        } else if b == 0.0 {
            f64::INFINITY
        } else {
            (a - b).abs() / b.abs()
        }
    };
    let one = |key, specimen: f64, structure: f64, source: String| SpecimenDifference {
        key,
        specimen,
        structure,
        source,
        relative: relative(specimen, structure),
    };
    [
        one(
            "mass_kn_s2_per_mm",
            specimen.mass_kn_s2_per_mm,
            interface_mass,
            format!("the structure's mass at interface DOF {interface_dof}"),
        ),
        one(
            "damping_kn_s_per_mm",
            specimen.damping_kn_s_per_mm,
            substructure.specimen_damping_kn_s_per_mm,
            "substructure.specimen_damping_kn_s_per_mm".into(),
        ),
        one(
            "stiffness_kn_per_mm",
            specimen.stiffness_kn_per_mm,
            substructure.specimen_stiffness_kn_per_mm,
            "substructure.specimen_stiffness_kn_per_mm".into(),
        ),
    ]
}

/// The lead's low-pass is 0 (off) or a frequency below Nyquist.
pub fn validate_lowpass(lowpass_hz: f64, fs_hz: f64) -> Result<(), InputError> {
    if lowpass_hz.is_finite() && lowpass_hz >= 0.0 && lowpass_hz < fs_hz / 2.0 {
        Ok(())
    } else {
        Err(InputError::invalid(
            "substructure.coupling.lowpass_hz",
            lowpass_hz,
            format!("must be 0 (off) or in (0, fs/2 = {} Hz)", fs_hz / 2.0),
        ))
    }
}
