//! The test configuration: one TOML file per test, every physical key named with its unit.
//!
//! Units are kN, mm and s throughout. Loading validates everything before anything runs; a bad value
//! is an [`InputError`] naming the key and the value.
//!
//! One file per section (or group of related sections), each with its checks beside its struct.

mod actuator;
mod checks;
mod compensator;
mod faults;
mod ground_motion;
mod health;
mod hysteresis;
mod montecarlo;
mod output;
mod partition;
mod realizability;
mod realtime;
mod rig;
mod sensors;
mod structure;
mod substructure;
mod test;

pub mod arrays;
pub mod input_file;
pub mod matrix_file;

pub use crate::numerics::lti::Integrator;
pub use actuator::{ActuatorSection, SpringSection};
pub use compensator::{
    AmbcSection, CompensatorKind, CompensatorSection, DerivativesSection, ForceLoopSection,
    IffSection, RobustSection, SpringEstimateSection,
};
pub use faults::{FaultStage, FaultsSection, MAX_SLEEP_US};
pub use ground_motion::{
    AccelUnit, G_MM_S2, GroundMotionSection, Interpolation, RecordReadingSection,
};
pub use health::HealthSection;
pub use hysteresis::HysteresisSection;
pub use montecarlo::{
    Factor, FactorSpec, MonteCarloSection, Parameter, hysteresis_factors, paper_factors,
};
pub use output::{OutputSection, SampleFormat};
pub use partition::{PartitionKind, PartitionSection};
pub use realizability::RealizabilitySection;
pub use realtime::{MAX_WAIT_S, Overrun, Pacing, RealtimeSection};
pub use rig::{EnvelopeSection, MAX_LOST_TICKS, RigKind, RigSection, UdpSection};
pub use sensors::{DacSection, SensorsSection};
pub use structure::{
    Damping, LoadedMatrices, MatrixUnits, SYMMETRY_TOLERANCE, StoryHysteresis, StructureSection,
    first_bad_pivot,
};
pub use substructure::{
    CouplingSection, SPECIMEN_TOLERANCE, SpecimenDifference, SpecimenSection,
    SubstructureIntegrator, SubstructureSection, specimen_differences, validate_lowpass,
};
pub use test::{MAX_RECORD_S, TestSection};

use crate::error::InputError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A whole test: loading, structure, specimen, rig, sensors and compensation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Sampling, integration, seed and run bounds.
    pub test: TestSection,
    /// Force- or displacement-based partition; absent means force-based (and is not written out).
    #[serde(default, skip_serializing_if = "PartitionSection::is_force")]
    pub partition: PartitionSection,
    /// The ground-motion record and its scaling.
    pub ground_motion: GroundMotionSection,
    /// The reference structure: a shear building or matrix files, and the interface DOF.
    pub structure: StructureSection,
    /// The numerical substructure's nominal model of the specimen.
    pub substructure: SubstructureSection,
    /// The physical specimen in the rig (its true properties).
    pub specimen: SpecimenSection,
    /// Servo-valve, actuator and piston (Table 2).
    pub actuator: ActuatorSection,
    /// The compliance spring between piston and specimen.
    pub spring: SpringSection,
    /// Sensor noise and the command's D/A stage.
    pub sensors: SensorsSection,
    /// Which rig the plant host drives: the virtual rig, an ideal force source, or a UDP target.
    #[serde(default)]
    pub rig: RigSection,
    /// The compensator and its settings.
    pub compensator: CompensatorSection,
    /// How the three daemons keep time and use the operating system.
    #[serde(default)]
    pub realtime: RealtimeSection,
    /// Online health checks of the running test.
    #[serde(default)]
    pub health: HealthSection,
    /// Deliberate faults, for tests of the real-time behaviour; none by default.
    #[serde(default)]
    pub faults: FaultsSection,
    /// What the summary's realizability verdict is measured against.
    #[serde(default)]
    pub realizability: crate::config::RealizabilitySection,
    /// Which parameters a Monte Carlo study draws; absent, the paper's Table 3 set.
    #[serde(default, skip_serializing_if = "MonteCarloSection::is_default")]
    pub montecarlo: MonteCarloSection,
    /// How the samples are written.
    #[serde(default, skip_serializing_if = "OutputSection::is_default")]
    pub output: OutputSection,
}

fn parse_error(path: &Path, text: &str, err: toml::de::Error) -> InputError {
    let mut message = err.message().replace('\n', " ");
    let line = err.span().map(|span| {
        let start = span.start.min(text.len());
        let number = text[..start].matches('\n').count() + 1;
        // Quote the offending line so that a type error names its key too.
        let source = text.lines().nth(number - 1).unwrap_or("").trim();
        if !source.is_empty() {
            message = format!("`{source}`: {message}");
        }
        number
    });
    InputError::Parse {
        path: path.to_path_buf(),
        line,
        message,
    }
}

impl Config {
    /// Reads, parses and validates a config file; the record path and the UDP key file, relative to the
    /// file, become absolute (and the key file's permissions are checked).
    pub fn load(path: &Path) -> Result<Config, InputError> {
        let text = std::fs::read_to_string(path).map_err(|e| InputError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut config = Config::parse(path, &text)?;
        let base = path.parent().unwrap_or(Path::new(""));
        config.ground_motion.record = absolute(&base.join(&config.ground_motion.record));
        if let Some(key) = &mut config.rig.udp.key_file {
            *key = absolute(&base.join(&*key));
            // Refused at load, before anything is armed: every process that reads the config checks it.
            config.rig.udp.read_key()?;
        }
        Ok(config)
    }

    /// Parses and validates config text; `path` only names the source in errors.
    pub fn parse(path: &Path, text: &str) -> Result<Config, InputError> {
        let mut config: Config = toml::from_str(text).map_err(|e| parse_error(path, text, e))?;
        config
            .structure
            .load_files(path.parent().unwrap_or(Path::new("")))?;
        config.validate()?;
        Ok(config)
    }

    /// The config as TOML text, as written next to a run's results.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a validated config always serialises")
    }

    /// Checks every value's range; the first bad one is returned.
    ///
    /// Each section checks its own keys, beside its struct; the order here decides which of several
    /// bad values is reported, and the tick rate is checked first because later checks divide by it.
    pub fn validate(&self) -> Result<(), InputError> {
        let fs_hz = self.test.fs_hz;
        let c = &self.compensator;
        self.test.validate()?;
        self.ground_motion.validate()?;
        self.structure.validate()?;
        self.substructure.validate()?;
        self.specimen.validate()?;
        self.actuator.validate()?;
        self.spring.validate(self.rig.envelope.stroke_mm)?;
        self.validate_cubic_spring_integrator()?;
        self.sensors.validate()?;
        c.iff.validate()?;
        c.ambc.validate(fs_hz)?;
        self.substructure.coupling.validate()?;
        c.spring_estimate.validate()?;
        c.force_loop.validate(fs_hz)?;
        c.ambc.robust.validate()?;
        c.derivatives.validate(fs_hz)?;
        crate::config::validate_lowpass(self.substructure.coupling.lowpass_hz, fs_hz)?;
        self.realizability.validate()?;
        self.rig.udp.validate()?;
        self.faults.validate()?;
        self.rig.envelope.validate()?;
        self.health.validate(fs_hz)?;
        self.montecarlo
            .validate(&self.structure, self.specimen.hysteretic().is_some())?;
        self.validate_partition()?;
        self.validate_hysteresis()?;
        self.validate_story_hysteresis()?;
        self.rig.udp.validate_arm_timeout()?;
        self.realtime.validate()?;
        self.validate_specimen_against_structure()
    }

    /// The rig's specimen against the structure's interface story (see [`specimen_differences`]);
    /// none for a displacement-based partition, whose specimen is a part of its floor, lighter than
    /// it (checked by the partition), not the whole interface story: there is nothing to match.
    pub fn specimen_differences(&self) -> Option<[SpecimenDifference; 3]> {
        (!self.partition.is_displacement()).then(|| {
            specimen_differences(
                &self.specimen,
                &self.substructure,
                self.structure.mass_at(self.structure.interface()),
                self.structure.interface_dof,
            )
        })
    }

    /// The largest difference beyond [`SPECIMEN_TOLERANCE`], when there is one.
    fn specimen_mismatch(&self) -> Option<SpecimenDifference> {
        self.specimen_differences()?
            .into_iter()
            .filter(|d| d.relative > SPECIMEN_TOLERANCE)
            .max_by(|a, b| a.relative.total_cmp(&b.relative))
    }

    /// A specimen unlike the structure is refused unless `[specimen] unlike_structure` says so: the
    /// test would measure another structure than the reference it is scored against.
    fn validate_specimen_against_structure(&self) -> Result<(), InputError> {
        match self.specimen_mismatch() {
            Some(d) if !self.specimen.unlike_structure => Err(InputError::invalid(
                format!("specimen.{}", d.key),
                d.specimen,
                format!(
                    "differs from the structure's interface story by more than {} %: {}; make [specimen] the specimen of [structure] (or set [specimen] unlike_structure = true when the difference is intended)",
                    100.0 * SPECIMEN_TOLERANCE,
                    d.describe()
                ),
            )),
            _ => Ok(()),
        }
    }

    /// Warnings of a valid config to print on the console: an intended specimen mismatch.
    pub fn warnings(&self) -> Vec<String> {
        self.specimen_mismatch()
            .map(|d| {
                format!(
                    "the specimen differs from the structure's interface story (unlike_structure = true): {}",
                    d.describe()
                )
            })
            .into_iter()
            .collect()
    }

    /// A hysteretic specimen needs the rig and the reference stepped by RK4 (ZOH is exact only for a
    /// linear block), the dense reference and a simulated rig that carries the law (the virtual rig
    /// or the benchmark plant, not an ideal rig).
    fn validate_hysteresis(&self) -> Result<(), InputError> {
        if self.specimen.hysteretic().is_none() {
            return Ok(());
        }
        if self.test.integrator == Integrator::Zoh {
            return Err(InputError::invalid(
                "test.integrator",
                "zoh",
                "cannot step a hysteretic specimen ([specimen.hysteresis] with alpha < 1): ZOH is \
                 exact only for a linear rig; use \"rk4\"",
            ));
        }
        if self.structure.truncation_hz.is_some() {
            return Err(InputError::invalid(
                "structure.truncation_hz",
                self.structure.truncation_hz.unwrap_or(0.0),
                "cannot be used with a hysteretic specimen: the reference structure carries the \
                 specimen's Bouc-Wen law, which has no modes",
            ));
        }
        if self.rig.kind == RigKind::Ideal {
            return Err(InputError::invalid(
                "rig.kind",
                "ideal",
                "cannot carry a hysteretic specimen: the ideal rig's specimen is linear; use \
                 \"virtual\"",
            ));
        }
        Ok(())
    }

    /// Hysteretic stories make the numerical substructure and the reference nonlinear: neither may be
    /// stepped by ZOH (exact only for linear blocks), the reference must be dense (a law on a
    /// drift has no modes) and the partition force-based.
    fn validate_story_hysteresis(&self) -> Result<(), InputError> {
        if self.structure.hysteretic_stories().next().is_none() {
            return Ok(());
        }
        const WHY: &str = "cannot step a hysteretic story ([[structure.hysteresis]] with alpha < 1): \
                           ZOH is exact only for a linear numerical substructure";
        if self.substructure.integrator == Some(SubstructureIntegrator::Zoh) {
            return Err(InputError::invalid(
                "substructure.integrator",
                "zoh",
                format!("{WHY}; use \"rk4\", \"cr\" or \"kr-alpha\""),
            ));
        }
        if self.test.integrator == Integrator::Zoh {
            return Err(InputError::invalid(
                "test.integrator",
                "zoh",
                format!(
                    "{WHY} and the reference structure that carries it; use \"rk4\" (and \
                     [substructure] integrator = \"cr\" or \"kr-alpha\" if wanted)"
                ),
            ));
        }
        if let Some(hz) = self.structure.truncation_hz {
            return Err(InputError::invalid(
                "structure.truncation_hz",
                hz,
                "cannot be used with hysteretic stories: the numerical substructure and the \
                 reference carry the stories' Bouc-Wen law, which has no modes",
            ));
        }
        if self.partition.is_displacement() {
            return Err(InputError::invalid(
                "structure.hysteresis",
                "(present)",
                "is not supported by the displacement-based partition yet: its numerical \
                 substructure is linear",
            ));
        }
        Ok(())
    }

    /// The rig's cubic spring term is integrated by RK4 only: ZOH is exact for linear blocks alone.
    fn validate_cubic_spring_integrator(&self) -> Result<(), InputError> {
        let kc3 = self.spring.kc3_true_kn_per_mm3;
        if kc3 != 0.0 && self.test.integrator != crate::numerics::lti::Integrator::Rk4 {
            return Err(InputError::invalid(
                "spring.kc3_true_kn_per_mm3",
                kc3,
                "a nonlinear spring in the rig needs test.integrator = \"rk4\" (ZOH is exact for \
                 linear blocks only)",
            ));
        }
        Ok(())
    }

    /// A hash of the whole config as run (FNV-1a over its TOML form), compared by the daemons at start.
    pub fn hash(&self) -> u64 {
        self.to_toml()
            .bytes()
            .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
            })
    }

    /// Switches the extensions beyond the paper on or off together: the spring-stiffness estimate,
    /// the coupling lead and the robust AMBC law (their settings stay). The outer force loop is not
    /// among them: at the 30 % level it removes nothing the estimate leaves (A2 0.82 % without it,
    /// 0.86 % with it); it stays a setting of its own, and off for the paper's cases.
    pub fn enable_force_tracking(&mut self, on: bool) {
        self.compensator.spring_estimate.enabled = on;
        if !on {
            self.compensator.force_loop.enabled = false;
        }
        self.substructure.coupling.enabled = on;
        self.compensator.ambc.robust.enabled = on;
    }

    /// The tick period 1/fs.
    pub fn dt(&self) -> f64 {
        1.0 / self.test.fs_hz
    }
}

/// `p` made absolute against the current directory (without resolving links or requiring it to exist).
pub fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Shared fixtures for unit tests.
#[cfg(test)]
pub(crate) mod tests_support {
    use super::*;

    /// The shipped paper config.
    pub fn paper() -> Config {
        Config::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/paper.toml"
        )))
        .unwrap()
    }

    /// A shipped config by name (`configs/{name}.toml`).
    pub fn shipped(name: &str) -> Config {
        Config::load(Path::new(&format!(
            "{}/../../configs/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        )))
        .unwrap()
    }

    /// The shipped config of the RTHS benchmark's building case `case` (displacement-based).
    pub fn benchmark(case: u8) -> Config {
        Config::load(Path::new(&format!(
            "{}/../../configs/benchmark-case{case}.toml",
            env!("CARGO_MANIFEST_DIR")
        )))
        .unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::strategy::Strategy as _;

    fn paper_text() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/paper.toml"
        ))
        .unwrap()
    }

    #[test]
    fn paper_config_parses_and_round_trips() {
        let c = Config::parse(Path::new("paper.toml"), &paper_text()).unwrap();
        let again = Config::parse(Path::new("again.toml"), &c.to_toml()).unwrap();
        assert_eq!(c, again);
    }

    #[test]
    fn negative_stiffness_names_the_key_and_value() {
        let text = paper_text().replace(
            "stiffness_kn_per_mm = 10.79",
            "stiffness_kn_per_mm = -10.79",
        );
        let err = Config::parse(Path::new("x.toml"), &text)
            .unwrap_err()
            .to_string();
        assert!(err.contains("specimen_stiffness_kn_per_mm`"), "{err}");
        assert!(err.contains("-10.79"), "{err}");
    }

    #[test]
    fn a_step_gain_limit_of_two_or_more_is_refused_and_without_the_key_the_law_is_the_papers() {
        let text = paper_text();
        assert!(
            text.contains("max_step_gain = 0.0"),
            "the paper's config names the key"
        );
        let without = text.replace("max_step_gain = 0.0", "");
        let c = Config::parse(Path::new("x.toml"), &without).unwrap();
        assert_eq!(c.compensator.ambc.max_step_gain, 0.0);
        for bad in ["2.0", "-0.5", "nan"] {
            let text = text.replace("max_step_gain = 0.0", &format!("max_step_gain = {bad}"));
            let err = Config::parse(Path::new("x.toml"), &text)
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("compensator.ambc.max_step_gain"),
                "{bad}: {err}"
            );
        }
        let text = text.replace("max_step_gain = 0.0", "max_step_gain = 1.0");
        assert!(Config::parse(Path::new("x.toml"), &text).is_ok());
    }

    #[test]
    fn a_config_without_the_cpu_key_pins_nothing_and_with_it_pins_that_cpu() {
        let text = paper_text();
        let pinned = Config::parse(Path::new("x.toml"), &text).unwrap();
        assert_eq!(pinned.realtime.cpu, Some(0));
        let line = text.lines().find(|l| l.starts_with("cpu =")).unwrap();
        let free = Config::parse(Path::new("x.toml"), &text.replace(line, "")).unwrap();
        assert_eq!(free.realtime.cpu, None);
    }

    #[test]
    fn unknown_key_is_reported_with_its_line() {
        let text = paper_text().replace("[spring]", "[spring]\nkc_typo = 1.0");
        let err = Config::parse(Path::new("x.toml"), &text).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("kc_typo") && msg.contains("line"), "{msg}");
        assert!(!msg.contains('\n'), "one line: {msg}");
    }

    proptest::proptest! {
        /// Any value put in place of any number of the paper config is either accepted by a
        /// validation that still holds, or rejected with one line that names the file.
        #[test]
        fn config_parser_never_panics_on_any_number(index in 0usize..400, value in proptest::prop_oneof![
            proptest::num::f64::ANY.prop_map(|v| format!("{v:?}")),
            proptest::strategy::Just("nan".to_string()),
            proptest::strategy::Just("-inf".to_string()),
            proptest::strategy::Just("\"text\"".to_string()),
            proptest::strategy::Just("[]".to_string()),
            (-1e12f64..1e12).prop_map(|v| format!("{v:?}")),
        ]) {
            let text = paper_text();
            let numbers: Vec<(usize, usize)> = number_spans(&text);
            let (start, end) = numbers[index % numbers.len()];
            let edited = format!("{}{}{}", &text[..start], value, &text[end..]);
            match Config::parse(Path::new("x.toml"), &edited) {
                Ok(c) => proptest::prop_assert!(c.validate().is_ok()),
                Err(e) => {
                    let m = e.to_string();
                    proptest::prop_assert!(m.contains("x.toml") || m.contains('`'), "{}", m);
                    proptest::prop_assert!(!m.contains('\n'), "{}", m);
                }
            }
        }

        /// Arbitrary text is rejected without a panic.
        #[test]
        fn config_parser_never_panics_on_any_text(text in "\\PC{0,300}") {
            let _ = Config::parse(Path::new("x.toml"), &text);
        }
    }

    /// Byte spans of the numeric literals after `=` in TOML text.
    fn number_spans(text: &str) -> Vec<(usize, usize)> {
        let mut spans = Vec::new();
        let bytes = text.as_bytes();
        let mut i = 0;
        while i < bytes.len() {
            let numeric = |b: u8| b.is_ascii_digit() || b"+-.eE".contains(&b);
            if (bytes[i].is_ascii_digit() || bytes[i] == b'-')
                && i > 0
                && matches!(bytes[i - 1], b' ' | b'[' | b',')
            {
                let start = i;
                while i < bytes.len() && numeric(bytes[i]) {
                    i += 1;
                }
                spans.push((start, i));
            } else {
                i += 1;
            }
        }
        spans
    }

    #[test]
    fn the_substructure_integrator_defaults_to_the_tests_and_kr_alpha_takes_rho_infinity_in_range()
    {
        use crate::numerics::integrators::Method;
        let text = paper_text();
        let c = Config::parse(Path::new("paper.toml"), &text).unwrap();
        assert_eq!(c.substructure.integrator, None);
        assert_eq!(
            c.substructure.method(c.test.integrator),
            Method::StateSpace(Integrator::Rk4)
        );
        // Absent, nothing is written: the paper's config and its hash are as before.
        let written = c.to_toml();
        assert!(!written.contains("rho_infinity") && written.matches("integrator").count() == 1);
        let with = |keys: &str| text.replace("[substructure]", &format!("[substructure]\n{keys}"));
        let parse = |keys: &str| Config::parse(Path::new("x.toml"), &with(keys));
        let c = parse("integrator = \"kr-alpha\"\nrho_infinity = 0.5").unwrap();
        assert_eq!(
            c.substructure.method(c.test.integrator),
            Method::KrAlpha { rho_infinity: 0.5 }
        );
        assert_eq!(
            Config::parse(Path::new("again.toml"), &c.to_toml()).unwrap(),
            c
        );
        let c = parse("integrator = \"cr\"").unwrap();
        assert_eq!(c.substructure.method(c.test.integrator), Method::Cr);
        let c = parse("integrator = \"zoh\"").unwrap();
        assert_eq!(
            c.substructure.method(c.test.integrator),
            Method::StateSpace(Integrator::Zoh)
        );
        for rho in ["0.0", "1.0"] {
            assert!(parse(&format!("integrator = \"kr-alpha\"\nrho_infinity = {rho}")).is_ok());
        }
        for bad in [
            "integrator = \"kr-alpha\"\nrho_infinity = 1.5",
            "integrator = \"kr-alpha\"\nrho_infinity = -0.1",
            "integrator = \"kr-alpha\"\nrho_infinity = nan",
            "integrator = \"kr-alpha\"\nrho_infinity = inf",
            "integrator = \"kr-alpha\"",
            "integrator = \"cr\"\nrho_infinity = 0.5",
            "rho_infinity = 0.5",
        ] {
            let e = parse(bad).unwrap_err().to_string();
            assert!(
                e.contains("substructure.rho_infinity") && !e.contains('\n'),
                "{bad}: {e}"
            );
        }
        let e = parse("integrator = \"newmark\"").unwrap_err().to_string();
        assert!(e.contains("newmark") && e.contains("line"), "{e}");
    }

    #[test]
    fn a_config_without_a_partition_is_force_based_and_writes_no_partition() {
        let c = Config::parse(Path::new("paper.toml"), &paper_text()).unwrap();
        assert!(c.partition.is_force());
        assert!(!c.to_toml().contains("partition"));
        let d = tests_support::benchmark(1);
        assert!(d.partition.is_displacement());
        assert!(d.to_toml().contains("[partition]"));
    }

    #[test]
    fn a_displacement_based_test_refuses_the_force_paths_extensions_in_one_line() {
        let mut d = tests_support::benchmark(2);
        d.compensator.force_loop.enabled = true;
        let e = d.validate().unwrap_err().to_string();
        assert!(
            e.contains("compensator.force_loop.enabled") && !e.contains('\n'),
            "{e}"
        );
        let mut d = tests_support::benchmark(2);
        d.specimen.mass_kn_s2_per_mm = 2.0e-3; // heavier than the 1100 kg floor
        let e = d.validate().unwrap_err().to_string();
        assert!(e.contains("specimen.mass_kn_s2_per_mm"), "{e}");
    }

    #[test]
    fn nan_and_zero_fs_are_rejected() {
        let text = paper_text().replace("fs_hz = 4096.0", "fs_hz = 0.0");
        let err = Config::parse(Path::new("x.toml"), &text)
            .unwrap_err()
            .to_string();
        assert!(err.contains("test.fs_hz") && err.contains('0'), "{err}");
        let text = paper_text().replace("pga_fraction = 0.8", "pga_fraction = nan");
        let err = Config::parse(Path::new("x.toml"), &text)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("ground_motion.pga_fraction") && err.contains("NaN"),
            "{err}"
        );
    }
}
