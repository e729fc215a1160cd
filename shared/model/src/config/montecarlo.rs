//! `[montecarlo]`: which parameters a Monte Carlo study draws (docs/model.md §6), each with the
//! weight of its range. Absent, the study draws the paper's Table 3 set, and with a hysteretic
//! specimen its Bouc-Wen law's α, β, γ and n too ([`Config::montecarlo_factors`]).

use super::checks::positive;
use crate::config::{Config, StructureSection};
use crate::error::InputError;
use serde::{Deserialize, Serialize};

/// The parameters a Monte Carlo study perturbs; without `factors`, the paper's Table 3 set.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonteCarloSection {
    /// The factors, in the order they are drawn; none: [`paper_factors`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub factors: Option<Vec<FactorSpec>>,
}

/// One uncertain parameter as the config names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FactorSpec {
    /// The parameter, e.g. "spring.kc_true" or "structure.stiffness[3]" (see [`Parameter::parse`]).
    pub parameter: String,
    /// Its half-width relative to the study's (1: the level's range, 0.5: half of it).
    #[serde(default = "one")]
    pub weight: f64,
}

fn one() -> f64 {
    1.0
}

/// A parameter a Monte Carlo factor multiplies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Parameter {
    /// `specimen.mass`: the true specimen's mass.
    SpecimenMass,
    /// `specimen.damping`: the true specimen's damping.
    SpecimenDamping,
    /// `specimen.stiffness`: the true specimen's stiffness.
    SpecimenStiffness,
    /// `spring.kc_true`: the rig's true spring stiffness.
    SpringKcTrue,
    /// `spring.kc3_true`: the cubic coefficient of the rig's true spring (not in the paper's set).
    SpringKc3True,
    /// `structure.mass[J]`: the mass of story J (1-based) of a shear building.
    StoryMass(usize),
    /// `structure.stiffness[J]`: the stiffness of story J (1-based) of a shear building.
    StoryStiffness(usize),
    /// `structure.damping_ratio`: every modal damping ratio.
    DampingRatio,
    /// `ground_motion.pga_fraction`: the record's scale.
    PgaFraction,
    /// `specimen.hysteresis.alpha`: the Bouc-Wen post-yield stiffness ratio α (a draw is clipped
    /// into [0, 1]).
    HysteresisAlpha,
    /// `specimen.hysteresis.beta`: the Bouc-Wen β (a draw is clipped to 0 at least).
    HysteresisBeta,
    /// `specimen.hysteresis.gamma`: the Bouc-Wen γ (a draw is clipped to just above −β: z must
    /// saturate).
    HysteresisGamma,
    /// `specimen.hysteresis.n`: the Bouc-Wen exponent n (a draw is clipped to 1 at least).
    HysteresisN,
}

/// The names [`Parameter::parse`] takes, for error messages.
const NAMES: &str = "specimen.mass, specimen.damping, specimen.stiffness, spring.kc_true, \
                     spring.kc3_true, \
                     structure.mass[J], structure.stiffness[J], structure.damping_ratio, \
                     ground_motion.pga_fraction, specimen.hysteresis.alpha, \
                     specimen.hysteresis.beta, specimen.hysteresis.gamma, specimen.hysteresis.n";

impl Parameter {
    /// The parameter a config name denotes, if any.
    pub fn parse(name: &str) -> Option<Parameter> {
        let story = |prefix: &str| {
            name.strip_prefix(prefix)?
                .strip_suffix(']')?
                .parse::<usize>()
                .ok()
        };
        Some(match name {
            "specimen.mass" => Parameter::SpecimenMass,
            "specimen.damping" => Parameter::SpecimenDamping,
            "specimen.stiffness" => Parameter::SpecimenStiffness,
            "spring.kc_true" => Parameter::SpringKcTrue,
            "spring.kc3_true" => Parameter::SpringKc3True,
            "structure.damping_ratio" => Parameter::DampingRatio,
            "ground_motion.pga_fraction" => Parameter::PgaFraction,
            "specimen.hysteresis.alpha" => Parameter::HysteresisAlpha,
            "specimen.hysteresis.beta" => Parameter::HysteresisBeta,
            "specimen.hysteresis.gamma" => Parameter::HysteresisGamma,
            "specimen.hysteresis.n" => Parameter::HysteresisN,
            _ => {
                if let Some(j) = story("structure.mass[") {
                    Parameter::StoryMass(j)
                } else {
                    Parameter::StoryStiffness(story("structure.stiffness[")?)
                }
            }
        })
    }

    /// The short column label of runs.csv (the paper's names: me, ce, ke, kc_true, m2, k3, ...).
    pub fn label(self) -> String {
        match self {
            Parameter::SpecimenMass => "me".into(),
            Parameter::SpecimenDamping => "ce".into(),
            Parameter::SpecimenStiffness => "ke".into(),
            Parameter::SpringKcTrue => "kc_true".into(),
            Parameter::SpringKc3True => "kc3_true".into(),
            Parameter::StoryMass(j) => format!("m{j}"),
            Parameter::StoryStiffness(j) => format!("k{j}"),
            Parameter::DampingRatio => "zeta".into(),
            Parameter::PgaFraction => "pga_scale".into(),
            Parameter::HysteresisAlpha => "bw_alpha".into(),
            Parameter::HysteresisBeta => "bw_beta".into(),
            Parameter::HysteresisGamma => "bw_gamma".into(),
            Parameter::HysteresisN => "bw_n".into(),
        }
    }

    /// Whether it is a factor of the specimen's Bouc-Wen law.
    pub fn is_hysteresis(self) -> bool {
        matches!(
            self,
            Parameter::HysteresisAlpha
                | Parameter::HysteresisBeta
                | Parameter::HysteresisGamma
                | Parameter::HysteresisN
        )
    }
}

/// A factor of a study: the parameter it multiplies and the weight of its range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Factor {
    /// What it multiplies.
    pub parameter: Parameter,
    /// Its half-width relative to the study's.
    pub weight: f64,
}

/// The paper's Table 3 set, in its order: specimen m, c, k; the true spring; stories 2-3 mass and
/// stiffness; the damping ratios; the record's scale. Its story factors leave a structure without
/// those stories (or given by matrices) as it is.
pub fn paper_factors() -> Vec<Factor> {
    use Parameter::*;
    [
        SpecimenMass,
        SpecimenDamping,
        SpecimenStiffness,
        SpringKcTrue,
        StoryMass(2),
        StoryMass(3),
        StoryStiffness(2),
        StoryStiffness(3),
        DampingRatio,
        PgaFraction,
    ]
    .into_iter()
    .map(|parameter| Factor {
        parameter,
        weight: 1.0,
    })
    .collect()
}

/// The factors of a hysteretic specimen's Bouc-Wen law, in their order: α, β, γ, n (weight 1 each).
pub fn hysteresis_factors() -> Vec<Factor> {
    use Parameter::*;
    [
        HysteresisAlpha,
        HysteresisBeta,
        HysteresisGamma,
        HysteresisN,
    ]
    .into_iter()
    .map(|parameter| Factor {
        parameter,
        weight: 1.0,
    })
    .collect()
}

impl Config {
    /// The factors a Monte Carlo study of this config draws: the `[montecarlo]` ones when named;
    /// otherwise the paper's Table 3 set, then (with a hysteretic specimen only) the Bouc-Wen
    /// factors of [`hysteresis_factors`]: a linear specimen's study draws what it always drew.
    pub fn montecarlo_factors(&self) -> Vec<Factor> {
        let mut f = self.montecarlo.factors();
        if self.montecarlo.factors.is_none() && self.specimen.hysteretic().is_some() {
            f.extend(hysteresis_factors());
        }
        f
    }
}

impl MonteCarloSection {
    /// Whether the section is absent (the paper's set), so that a config without it is written
    /// back without it.
    pub fn is_default(&self) -> bool {
        self.factors.is_none()
    }

    /// The factors a study draws (call after [`MonteCarloSection::validate`]).
    pub fn factors(&self) -> Vec<Factor> {
        match &self.factors {
            None => paper_factors(),
            Some(list) => list
                .iter()
                .filter_map(|f| {
                    Some(Factor {
                        parameter: Parameter::parse(&f.parameter)?,
                        weight: f.weight,
                    })
                })
                .collect(),
        }
    }

    /// Checks every named factor against the structure it perturbs: a known name, a story the
    /// structure has (as story arrays), ratios to scale, a Bouc-Wen law to perturb (`hysteretic`:
    /// the specimen has one), no name twice, a positive weight.
    pub(super) fn validate(
        &self,
        s: &StructureSection,
        hysteretic: bool,
    ) -> Result<(), InputError> {
        let Some(list) = &self.factors else {
            return Ok(());
        };
        if list.is_empty() {
            return Err(InputError::invalid(
                "montecarlo.factors",
                "[]",
                "names no parameter (remove the key for the paper's Table 3 set)",
            ));
        }
        let stories = s.mass_kn_s2_per_mm.len();
        for (i, f) in list.iter().enumerate() {
            let key = format!("montecarlo.factors[{i}].parameter");
            let name = format!("{:?}", f.parameter);
            let bad = |reason: String| Err(InputError::invalid(key.clone(), &name, reason));
            let Some(p) = Parameter::parse(&f.parameter) else {
                return bad(format!("is not a parameter; expected one of {NAMES}"));
            };
            match p {
                Parameter::StoryMass(j) | Parameter::StoryStiffness(j) => {
                    if s.matrices.is_some() {
                        return bad("names a story, but the structure is given by matrix files \
                                    (no story arrays to perturb)"
                            .into());
                    }
                    if j == 0 || j > stories {
                        return bad(format!(
                            "names story {j}, beyond the structure's stories 1 to {stories}"
                        ));
                    }
                    if matches!(p, Parameter::StoryMass(_)) && j == s.interface_dof {
                        return bad(format!(
                            "is the interface DOF {j}, whose mass the specimen carries \
                             (name specimen.mass)"
                        ));
                    }
                }
                Parameter::DampingRatio if s.damping_ratio.is_empty() => {
                    return bad("the structure has no damping_ratio to scale".into());
                }
                p if p.is_hysteresis() && !hysteretic => {
                    return bad(
                        "names the specimen's Bouc-Wen law, but the specimen is linear \
                                ([specimen.hysteresis] absent or alpha = 1)"
                            .into(),
                    );
                }
                _ => {}
            }
            if list[..i]
                .iter()
                .any(|g| Parameter::parse(&g.parameter) == Some(p))
            {
                return bad("is named twice".into());
            }
            positive(&format!("montecarlo.factors[{i}].weight"), f.weight)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::tests_support::paper;

    fn naming(names: &[&str]) -> MonteCarloSection {
        MonteCarloSection {
            factors: Some(
                names
                    .iter()
                    .map(|n| FactorSpec {
                        parameter: n.to_string(),
                        weight: 1.0,
                    })
                    .collect(),
            ),
        }
    }

    #[test]
    fn every_name_parses_to_its_parameter_and_back_to_the_papers_label() {
        let labels: Vec<String> = paper_factors()
            .iter()
            .map(|f| f.parameter.label())
            .collect();
        assert_eq!(
            labels,
            [
                "me",
                "ce",
                "ke",
                "kc_true",
                "m2",
                "m3",
                "k2",
                "k3",
                "zeta",
                "pga_scale"
            ]
        );
        assert_eq!(
            Parameter::parse("structure.stiffness[12]"),
            Some(Parameter::StoryStiffness(12))
        );
        for bad in [
            "structure.mass[x]",
            "structure.mass[2",
            "spring.kc",
            "mass[2]",
        ] {
            assert_eq!(Parameter::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn absent_factors_are_the_papers_table_3_set_and_named_ones_keep_their_order() {
        assert_eq!(MonteCarloSection::default().factors(), paper_factors());
        let s = naming(&["structure.stiffness[3]", "spring.kc_true"]);
        s.validate(&paper().structure, false).unwrap();
        let p: Vec<Parameter> = s.factors().iter().map(|f| f.parameter).collect();
        assert_eq!(p, [Parameter::StoryStiffness(3), Parameter::SpringKcTrue]);
    }

    #[test]
    fn unknown_names_stories_beyond_the_structure_and_repeats_are_refused_naming_key_and_value() {
        let structure = paper().structure;
        for (names, key, words) in [
            (
                vec!["spring.kc"],
                "factors[0].parameter",
                "is not a parameter",
            ),
            (
                vec!["structure.mass[4]"],
                "factors[0].parameter",
                "story 4, beyond",
            ),
            (
                vec!["structure.stiffness[0]"],
                "factors[0].parameter",
                "story 0",
            ),
            (
                vec!["structure.mass[1]"],
                "factors[0].parameter",
                "interface DOF 1",
            ),
            (
                vec!["ke_dummy", "spring.kc_true"],
                "factors[0].parameter",
                "expected one of",
            ),
            (
                vec!["spring.kc_true", "spring.kc_true"],
                "factors[1].parameter",
                "named twice",
            ),
            (vec![], "montecarlo.factors", "names no parameter"),
        ] {
            let e = naming(&names)
                .validate(&structure, false)
                .unwrap_err()
                .to_string();
            assert!(e.contains(key) && e.contains(words), "{names:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
        let mut s = naming(&["spring.kc_true"]);
        s.factors.as_mut().unwrap()[0].weight = -0.5;
        let e = s.validate(&structure, false).unwrap_err().to_string();
        assert!(e.contains("factors[0].weight") && e.contains("-0.5"), "{e}");
        let mut rayleigh = structure.clone();
        rayleigh.damping_ratio.clear();
        let e = naming(&["structure.damping_ratio"])
            .validate(&rayleigh, false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no damping_ratio"), "{e}");
    }

    #[test]
    fn the_bouc_wen_factors_parse_and_are_refused_on_a_linear_specimen() {
        let structure = paper().structure;
        let names = [
            "specimen.hysteresis.alpha",
            "specimen.hysteresis.beta",
            "specimen.hysteresis.gamma",
            "specimen.hysteresis.n",
        ];
        let s = naming(&names);
        s.validate(&structure, true).unwrap();
        let p: Vec<Parameter> = s.factors().iter().map(|f| f.parameter).collect();
        let expected: Vec<Parameter> = hysteresis_factors().iter().map(|f| f.parameter).collect();
        assert_eq!(p, expected);
        let labels: Vec<String> = p.iter().map(|p| p.label()).collect();
        assert_eq!(labels, ["bw_alpha", "bw_beta", "bw_gamma", "bw_n"]);
        let e = naming(&["spring.kc_true", "specimen.hysteresis.n"])
            .validate(&structure, false)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("factors[1].parameter") && e.contains("linear"),
            "{e}"
        );
    }

    #[test]
    fn a_hysteretic_specimen_adds_its_bouc_wen_factors_to_the_default_set_only() {
        let mut c = paper();
        assert_eq!(c.montecarlo_factors(), paper_factors());
        c.specimen.hysteresis = Some(crate::config::HysteresisSection {
            alpha: 0.1,
            a: 1.0,
            beta_per_mm_n: 78.125,
            gamma_per_mm_n: 78.125,
            n: 2.0,
        });
        let mut expected = paper_factors();
        expected.extend(hysteresis_factors());
        assert_eq!(c.montecarlo_factors(), expected);
        // Named factors are drawn as named.
        c.montecarlo = naming(&["spring.kc_true"]);
        assert_eq!(c.montecarlo_factors().len(), 1);
        // α = 1 is the linear spring: nothing new.
        c.montecarlo = MonteCarloSection::default();
        if let Some(h) = &mut c.specimen.hysteresis {
            h.alpha = 1.0;
        }
        assert_eq!(c.montecarlo_factors(), paper_factors());
    }
}
