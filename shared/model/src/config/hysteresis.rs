//! `[specimen.hysteresis]`: the Bouc-Wen law's parameters, checked (docs/model.md §10).

use crate::error::InputError;
use serde::{Deserialize, Serialize};

/// The Bouc-Wen law f_r = α·k·x + (1 − α)·k·z, ż = A·ẋ − β·|ẋ|·|z|^(n−1)·z − γ·ẋ·|z|^n (z in mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HysteresisSection {
    /// Post-yield to elastic stiffness ratio α (1: linear).
    pub alpha: f64,
    /// A, dimensionless (1: the elastic stiffness is k).
    #[serde(default = "one")]
    pub a: f64,
    /// β, mm^−n.
    pub beta_per_mm_n: f64,
    /// γ, mm^−n.
    pub gamma_per_mm_n: f64,
    /// The exponent n, dimensionless (sharper yield as it grows).
    pub n: f64,
}

fn one() -> f64 {
    1.0
}

impl HysteresisSection {
    /// Checks 0 ≤ α ≤ 1, n ≥ 1, A > 0, β ≥ 0, β + γ > 0, all finite; `key` names the section in errors
    /// (e.g. `specimen.hysteresis`).
    pub fn validate(&self, key: &str) -> Result<(), InputError> {
        let named = |k: &str| format!("{key}.{k}");
        for (k, v) in [
            ("alpha", self.alpha),
            ("a", self.a),
            ("beta_per_mm_n", self.beta_per_mm_n),
            ("gamma_per_mm_n", self.gamma_per_mm_n),
            ("n", self.n),
        ] {
            if !v.is_finite() {
                return Err(InputError::invalid(named(k), v, "must be a finite number"));
            }
        }
        if !(0.0..=1.0).contains(&self.alpha) {
            return Err(InputError::invalid(
                named("alpha"),
                self.alpha,
                "must be in [0, 1] (1: linear)",
            ));
        }
        if self.n < 1.0 {
            return Err(InputError::invalid(named("n"), self.n, "must be 1 or more"));
        }
        if self.a <= 0.0 {
            return Err(InputError::invalid(named("a"), self.a, "must be positive"));
        }
        if self.beta_per_mm_n < 0.0 {
            // On unloading from z = D_y the tangent of z is A·2β/(β+γ): negative β makes z run away.
            return Err(InputError::invalid(
                named("beta_per_mm_n"),
                self.beta_per_mm_n,
                "must be 0 or more: with β < 0 the hysteretic displacement z grows without bound on unloading",
            ));
        }
        if self.beta_per_mm_n + self.gamma_per_mm_n <= 0.0 {
            // β ≥ 0 here, so γ is what keeps z from saturating.
            return Err(InputError::invalid(
                named("gamma_per_mm_n"),
                self.gamma_per_mm_n,
                format!(
                    "β + γ must be positive (β = {}): the hysteretic displacement z must saturate",
                    self.beta_per_mm_n
                ),
            ));
        }
        Ok(())
    }

    /// Whether the law is today's linear spring (α = 1).
    pub fn is_linear(&self) -> bool {
        self.alpha == 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_wall() -> HysteresisSection {
        HysteresisSection {
            alpha: 0.1,
            a: 1.0,
            beta_per_mm_n: 78.125,
            gamma_per_mm_n: 78.125,
            n: 2.0,
        }
    }

    #[test]
    fn each_bad_parameter_is_refused_naming_its_key() {
        assert!(paper_wall().validate("specimen.hysteresis").is_ok());
        type Spoil = fn(&mut HysteresisSection);
        let cases: [(&str, Spoil); 9] = [
            ("alpha", |h| h.alpha = 1.5),
            ("alpha", |h| h.alpha = -0.1),
            ("n", |h| h.n = 0.5),
            ("a", |h| h.a = 0.0),
            ("beta_per_mm_n", |h| {
                h.beta_per_mm_n = -1.0;
                h.gamma_per_mm_n = 0.5
            }),
            // β + γ > 0 but β < 0: z would grow without bound on unloading.
            ("beta_per_mm_n", |h| {
                h.beta_per_mm_n = -1.0;
                h.gamma_per_mm_n = 200.0
            }),
            ("gamma_per_mm_n", |h| h.gamma_per_mm_n = -100.0),
            ("gamma_per_mm_n", |h| h.gamma_per_mm_n = f64::NAN),
            ("n", |h| h.n = f64::INFINITY),
        ];
        for (key, spoil) in cases {
            let mut h = paper_wall();
            spoil(&mut h);
            let e = h.validate("specimen.hysteresis").unwrap_err().to_string();
            assert!(
                e.contains(&format!("specimen.hysteresis.{key}")),
                "{key}: {e}"
            );
        }
    }
}
