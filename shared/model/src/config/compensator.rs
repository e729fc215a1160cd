//! `[compensator]`: which compensator runs, the settings of each, and the extensions beyond the
//! paper (spring estimate, force loop, robust AMBC law).

use super::checks::{bounds_around_one, finite, non_negative, positive};
use crate::error::InputError;
use serde::{Deserialize, Serialize};

/// Which compensator the controller runs.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    Default,
    strum::EnumString,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
pub enum CompensatorKind {
    /// x_c = x_t.
    None,
    /// Inverse feedforward from a third-order plant model.
    Iff,
    /// Adaptive model-based compensation.
    #[default]
    Ambc,
}

impl CompensatorKind {
    /// The name used in configs, on the command line and in summaries.
    pub fn name(self) -> &'static str {
        self.into()
    }
}

/// The compensator and the settings of each kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompensatorSection {
    /// Which compensator runs.
    pub kind: CompensatorKind,
    /// Inverse feedforward settings.
    pub iff: IffSection,
    /// Adaptive model-based settings.
    pub ambc: AmbcSection,
    /// Online estimate of the spring's true stiffness, used in place of the nominal one.
    #[serde(default)]
    pub spring_estimate: SpringEstimateSection,
    /// Slow outer loop on the measured force.
    #[serde(default)]
    pub force_loop: ForceLoopSection,
    /// How the target's derivatives are taken (raw or low-passed backward differences).
    #[serde(default)]
    pub derivatives: crate::config::DerivativesSection,
}

/// Recursive least squares with forgetting on f_m = kc·(x_p - x_e), for every compensator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpringEstimateSection {
    /// Whether the controller divides by the estimate instead of the nominal stiffness.
    pub enabled: bool,
    /// Forgetting factor per tick, in (0, 1]; the memory is about 1/(1 - λ) ticks.
    pub forgetting_factor: f64,
    /// No update while the measured elongation |x_p - x_e| is below this (too little excitation), mm.
    pub min_elongation_mm: f64,
    /// The estimate stays within [lower, upper]·kc_nominal.
    #[serde(deserialize_with = "crate::config::arrays::deserialize")]
    pub bounds: [f64; 2],
}

impl Default for SpringEstimateSection {
    fn default() -> Self {
        SpringEstimateSection {
            enabled: false,
            forgetting_factor: 0.9995,
            min_elongation_mm: 0.01,
            bounds: [0.5, 2.0],
        }
    }
}

impl SpringEstimateSection {
    /// Checks the forgetting factor, the excitation threshold and the bounds.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        let lambda = self.forgetting_factor;
        finite("compensator.spring_estimate.forgetting_factor", lambda)?;
        if !(lambda > 0.0 && lambda <= 1.0) {
            return Err(InputError::invalid(
                "compensator.spring_estimate.forgetting_factor",
                lambda,
                "must be in (0, 1]",
            ));
        }
        positive(
            "compensator.spring_estimate.min_elongation_mm",
            self.min_elongation_mm,
        )?;
        bounds_around_one("compensator.spring_estimate.bounds", self.bounds)
    }
}

/// Integral correction of the target displacement from the force error, with bounded authority.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceLoopSection {
    /// Whether the loop runs.
    pub enabled: bool,
    /// Integral gain: the correction grows by dt·gain·(f_t - f_m)/kc per tick, 1/s.
    pub gain_per_s: f64,
    /// The correction stays within ±limit, mm.
    pub limit_mm: f64,
}

impl Default for ForceLoopSection {
    fn default() -> Self {
        ForceLoopSection {
            enabled: false,
            gain_per_s: 5.0,
            limit_mm: 0.5,
        }
    }
}

impl ForceLoopSection {
    /// Checks the gain (well below the tick rate `fs_hz`) and the authority.
    pub(super) fn validate(&self, fs_hz: f64) -> Result<(), InputError> {
        non_negative("compensator.force_loop.gain_per_s", self.gain_per_s)?;
        if self.gain_per_s >= fs_hz / 10.0 {
            return Err(InputError::invalid(
                "compensator.force_loop.gain_per_s",
                self.gain_per_s,
                format!(
                    "must stay well below the tick rate (under fs/10 = {} 1/s)",
                    fs_hz / 10.0
                ),
            ));
        }
        non_negative("compensator.force_loop.limit_mm", self.limit_mm)
    }
}

/// The third-order plant model G(s) = gain / (s³ + d2 s² + d1 s + d0) the IFF inverts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IffSection {
    /// Numerator gain of the model.
    pub model_gain: f64,
    /// Denominator coefficients from s³ down to s⁰.
    #[serde(deserialize_with = "crate::config::arrays::deserialize")]
    pub model_denominator: [f64; 4],
}

impl IffSection {
    /// Checks the model's gain and denominator.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        positive("compensator.iff.model_gain", self.model_gain)?;
        positive(
            "compensator.iff.model_denominator[0]",
            self.model_denominator[0],
        )?;
        for (i, d) in self.model_denominator.iter().enumerate() {
            non_negative(&format!("compensator.iff.model_denominator[{i}]"), *d)?;
        }
        Ok(())
    }
}

/// Adaptation gains and the filter of the adaptive law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AmbcSection {
    /// log10 of the diagonal adaptation gains Γ for a0..a3.
    #[serde(deserialize_with = "crate::config::arrays::deserialize")]
    pub log10_gamma: [f64; 4],
    /// Cut-off of the 4th-order Butterworth low-pass on command and measurement.
    pub filter_cutoff_hz: f64,
    /// Largest step gain μ = dt·x̃ᵀΓx̃/m² of one adaptation step, in (0, 2): the normaliser m² rises
    /// above 1 + x̃ᵀx̃ when needed to keep μ at most this, so no step overshoots (0: off, the paper's law).
    #[serde(default)]
    pub max_step_gain: f64,
    /// Robust modifications of the adaptive law; off by default (the paper's law).
    #[serde(default)]
    pub robust: RobustSection,
    /// The starting coefficients A_ini [a0, a1, a2, a3] when not the bare actuator's inverse (Eq 18):
    /// the inverse of a model of another plant (the benchmark's); absent for the paper's.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::config::arrays::deserialize_option"
    )]
    pub a_ini: Option<[f64; 4]>,
}

impl AmbcSection {
    /// Checks the gains and the filter (below Nyquist of the tick rate `fs_hz`); the robust law is
    /// checked with the other extensions, by `Config`.
    pub(super) fn validate(&self, fs_hz: f64) -> Result<(), InputError> {
        for (i, g) in self.log10_gamma.iter().enumerate() {
            finite(&format!("compensator.ambc.log10_gamma[{i}]"), *g)?;
        }
        positive("compensator.ambc.filter_cutoff_hz", self.filter_cutoff_hz)?;
        if let Some(a) = &self.a_ini {
            for (i, v) in a.iter().enumerate() {
                non_negative(&format!("compensator.ambc.a_ini[{i}]"), *v)?;
            }
            positive("compensator.ambc.a_ini[0]", a[0])?;
        }
        if self.filter_cutoff_hz >= fs_hz / 2.0 {
            return Err(InputError::invalid(
                "compensator.ambc.filter_cutoff_hz",
                self.filter_cutoff_hz,
                format!(
                    "must be below the Nyquist frequency fs/2 = {} Hz",
                    fs_hz / 2.0
                ),
            ));
        }
        let mu = self.max_step_gain;
        finite("compensator.ambc.max_step_gain", mu)?;
        if !(0.0..2.0).contains(&mu) {
            return Err(InputError::invalid(
                "compensator.ambc.max_step_gain",
                mu,
                "must be in [0, 2): 0 is off, and a step gain of 2 or more overshoots",
            ));
        }
        Ok(())
    }
}

/// Projection, leakage and dead zone for the AMBC's adaptive law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobustSection {
    /// Whether the law is modified at all.
    pub enabled: bool,
    /// Each A_i is projected onto [lower, upper]·A_ini_i (the integrator itself, so it cannot wind up).
    #[serde(deserialize_with = "crate::config::arrays::deserialize")]
    pub projection: [f64; 2],
    /// σ-modification: every tick A leaks towards A_ini at this rate, 1/s (0: none).
    pub leakage_per_s: f64,
    /// No gradient step while the normalised error |ε| is below this, mm (0: none).
    pub dead_zone_mm: f64,
}

impl Default for RobustSection {
    fn default() -> Self {
        RobustSection {
            enabled: false,
            projection: [0.7, 1.3],
            leakage_per_s: 0.01,
            dead_zone_mm: 0.0,
        }
    }
}

impl RobustSection {
    /// Checks the projection bounds, the leakage and the dead zone.
    pub(super) fn validate(&self) -> Result<(), InputError> {
        bounds_around_one("compensator.ambc.robust.projection", self.projection)?;
        non_negative("compensator.ambc.robust.leakage_per_s", self.leakage_per_s)?;
        non_negative("compensator.ambc.robust.dead_zone_mm", self.dead_zone_mm)
    }
}

/// `[compensator.derivatives]`: the low-pass in front of each derivative order of x_t.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DerivativesSection {
    /// Cut-off of the 4th-order Butterworth before the 1st, 2nd and 3rd backward difference, Hz
    /// (0: the raw difference, the paper's).
    pub lowpass_hz: [f64; 3],
}

impl Default for DerivativesSection {
    fn default() -> Self {
        DerivativesSection {
            lowpass_hz: [0.0; 3],
        }
    }
}

impl DerivativesSection {
    /// Whether any order is filtered.
    pub fn filtered(&self) -> bool {
        self.lowpass_hz.iter().any(|&f| f > 0.0)
    }

    /// Each cut-off is 0 or positive and below the Nyquist frequency.
    pub fn validate(&self, fs_hz: f64) -> Result<(), InputError> {
        for (i, &f) in self.lowpass_hz.iter().enumerate() {
            if !(f.is_finite() && f >= 0.0 && f < fs_hz / 2.0) {
                return Err(InputError::invalid(
                    format!("compensator.derivatives.lowpass_hz[{i}]"),
                    f,
                    format!("must be 0 (off) or in (0, fs/2 = {} Hz)", fs_hz / 2.0),
                ));
            }
        }
        Ok(())
    }
}
