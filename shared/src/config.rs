//! The test configuration: one TOML file per test, every physical key named with its unit.
//!
//! Units are kN, mm and s throughout. Loading validates everything before anything runs; a bad value
//! is an [`InputError`] naming the key and the value.

use crate::error::InputError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use crate::structure_config::StructureSection;

/// A whole test: loading, structure, specimen, rig, sensors and compensation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Sampling, integration, seed and run bounds.
    pub test: TestSection,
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
}

/// The daemon a fault is injected into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FaultStage {
    /// No fault.
    #[default]
    None,
    /// The rig and clock.
    PlantSim,
    /// Floors 2-3.
    NumericalSubstructure,
    /// Compensation.
    Controller,
}

/// A stage that sleeps past its deadline every so many ticks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FaultsSection {
    /// Which daemon sleeps.
    pub stage: FaultStage,
    /// It sleeps on every tick k with k % every_ticks == every_ticks - 1 (0: never).
    pub every_ticks: u64,
    /// For this long, µs, before it publishes that tick's output.
    pub sleep_us: u64,
    /// The stage stalls once, at this tick, for `stall_s` (a hung process).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stall_at_tick: Option<u64>,
    /// How long the stall lasts, s.
    pub stall_s: f64,
    /// The load cell reads NaN at this tick (plant-sim; a broken sensor).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nan_at_tick: Option<u64>,
}

/// How each subsystem's continuous model is turned into a per-tick step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Fixed-step fourth-order Runge-Kutta with inputs held over the step (the paper's solver).
    #[default]
    Rk4,
    /// Exact zero-order-hold discretisation.
    Zoh,
}

/// Which compensator the controller runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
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
        match self {
            CompensatorKind::None => "none",
            CompensatorKind::Iff => "iff",
            CompensatorKind::Ambc => "ambc",
        }
    }
}

/// Sampling, integration, seed and run bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestSection {
    /// A short name for the test, used in run directory names.
    pub name: String,
    /// Tick rate of the whole test.
    pub fs_hz: f64,
    /// Discretisation of every continuous model.
    #[serde(default)]
    pub integrator: Integrator,
    /// Seed of every noise stream.
    #[serde(default)]
    pub seed: u64,
    /// Run only this much of the record (the whole record when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// The test stops as diverged when |x_t|, |x_p| or |x_e| exceeds this (or x_c is not finite).
    pub divergence_bound_mm: f64,
}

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
    /// Factor that turns a value in this unit into mm/s².
    pub fn to_mm_s2(self) -> f64 {
        match self {
            AccelUnit::MPerS2 => 1000.0,
            AccelUnit::MmPerS2 => 1.0,
            AccelUnit::G => crate::record::G_MM_S2,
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
}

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

/// Linear extrapolation of the target force by a fraction of a tick, against the coupling delay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CouplingSection {
    /// Whether the target force is extrapolated at all.
    pub enabled: bool,
    /// Ticks ahead: f_t + lead·(f_t[k] - f_t[k-1]).
    pub lead_ticks: f64,
}

impl Default for CouplingSection {
    fn default() -> Self {
        CouplingSection {
            enabled: false,
            lead_ticks: 0.5,
        }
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

/// The compliance spring: what the controller believes and what the rig has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpringSection {
    /// Stiffness the controller divides the target force by.
    pub kc_nominal_kn_per_mm: f64,
    /// Stiffness of the spring in the rig, seen by the load cell.
    pub kc_true_kn_per_mm: f64,
}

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
}

impl Default for DacSection {
    fn default() -> Self {
        DacSection {
            enabled: false,
            range_mm: 3.8,
            bits: 18,
        }
    }
}

/// The kinds of rig behind the plant host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum RigKind {
    /// The simulated servo-hydraulic rig with spring, specimen and sensors.
    #[default]
    Virtual,
    /// The target force applied exactly to the specimen (isolates the coupling error).
    Ideal,
    /// An external real-time target over UDP.
    Udp,
}

impl RigKind {
    /// The name used in configs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            RigKind::Virtual => "virtual",
            RigKind::Ideal => "ideal",
            RigKind::Udp => "udp",
        }
    }
}

/// The rig the plant host drives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RigSection {
    /// Which rig.
    pub kind: RigKind,
    /// Settings of the UDP bridge.
    pub udp: UdpSection,
    /// The limits the host checks on every measurement and command, for every rig.
    pub envelope: EnvelopeSection,
}

/// The rig's envelope: leaving it is a latched fault (ramp to a safe hold, stop, exit code 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvelopeSection {
    /// Whether the limits are checked (the studies switch them off to score every run).
    pub enabled: bool,
    /// Piston stroke, |x_p| at most this, mm.
    pub stroke_mm: f64,
    /// Piston velocity from two measurements, |v_p| at most this, mm/s.
    pub velocity_mm_per_s: f64,
    /// Actuator force capacity on the load cell, |f_m| at most this, kN (8.9 kN: the benchmark's).
    pub force_kn: f64,
    /// Command range, |x_c| at most this, mm.
    pub command_mm: f64,
    /// Specimen displacement, |x_e| at most this, mm.
    pub specimen_mm: f64,
    /// Time of the ramp from the last command to the safe hold, s.
    pub ramp_s: f64,
}

impl Default for EnvelopeSection {
    fn default() -> Self {
        // The paper's El Centro case peaks at |x_p| 3.4 mm, |v_p| 160 mm/s, |f_m| 1.75 kN,
        // |x_e| 0.16 mm; IFF and AMBC commands spike to about 90 mm for single ticks at the record's
        // kinks (their third-derivative term), which the rig filters out.
        EnvelopeSection {
            enabled: true,
            stroke_mm: 10.0,
            velocity_mm_per_s: 500.0,
            force_kn: 8.9,
            command_mm: 200.0,
            specimen_mm: 1.0,
            ramp_s: 0.25,
        }
    }
}

/// Online health checks run by the controller every tick; a trip is a latched fault (exit code 7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HealthSection {
    /// Whether the checks run (the studies switch them off to score every run).
    pub enabled: bool,
    /// Window of the running criteria, s.
    pub window_s: f64,
    /// Below this rms of x_t over the window the running criteria are not judged (noise only), mm.
    pub min_rms_mm: f64,
    /// Trip when the running J2 over the window exceeds this, % (0: off).
    pub running_j2_pct: f64,
    /// Trip when the normalised tracking indicator falls below this, in (-1, 0) (0: off).
    pub tracking_indicator_min: f64,
    /// Trip when an AMBC parameter grows beyond this multiple of A_ini (0: off).
    pub ambc_growth: f64,
}

impl Default for HealthSection {
    fn default() -> Self {
        HealthSection {
            enabled: true,
            window_s: 1.0,
            min_rms_mm: 0.05,
            // The paper's uncompensated case runs at J2 ≈ 71 % with a tracking indicator that sinks
            // below -0.8 (its 18 ms lag injects energy); the defaults let it run, to compare against:
            // the indicator is off unless set.
            running_j2_pct: 100.0,
            tracking_indicator_min: 0.0,
            ambc_growth: 10.0,
        }
    }
}

/// Where the UDP target is and how long to wait for it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UdpSection {
    /// The target's address, host:port.
    pub target: String,
    /// The local address to bind, host:port (port 0: any).
    pub bind: String,
    /// Longest wait for a tick's reading before the test stops, ms.
    pub timeout_ms: f64,
    /// Longest wait for the target to answer the arming, ms.
    pub arm_timeout_ms: f64,
}

impl Default for UdpSection {
    fn default() -> Self {
        UdpSection {
            target: "127.0.0.1:47100".into(),
            bind: "0.0.0.0:0".into(),
            timeout_ms: 100.0,
            arm_timeout_ms: 5000.0,
        }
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
    #[serde(deserialize_with = "crate::fixed_len::deserialize")]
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

/// The third-order plant model G(s) = gain / (s³ + d2 s² + d1 s + d0) the IFF inverts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IffSection {
    /// Numerator gain of the model.
    pub model_gain: f64,
    /// Denominator coefficients from s³ down to s⁰.
    #[serde(deserialize_with = "crate::fixed_len::deserialize")]
    pub model_denominator: [f64; 4],
}

/// Adaptation gains and the filter of the adaptive law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AmbcSection {
    /// log10 of the diagonal adaptation gains Γ for a0..a3.
    #[serde(deserialize_with = "crate::fixed_len::deserialize")]
    pub log10_gamma: [f64; 4],
    /// Cut-off of the 4th-order Butterworth low-pass on command and measurement.
    pub filter_cutoff_hz: f64,
    /// Robust modifications of the adaptive law; off by default (the paper's law).
    #[serde(default)]
    pub robust: RobustSection,
}

/// Projection, leakage and dead zone for the AMBC's adaptive law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobustSection {
    /// Whether the law is modified at all.
    pub enabled: bool,
    /// Each A_i is projected onto [lower, upper]·A_ini_i (the integrator itself, so it cannot wind up).
    #[serde(deserialize_with = "crate::fixed_len::deserialize")]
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

/// How ticks follow each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Pacing {
    /// One tick per period of the wall clock.
    #[default]
    Realtime,
    /// The next tick as soon as the ring closes (lockstep as fast as possible).
    Free,
}

/// What the rig does when the command of a tick is late.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Overrun {
    /// Wait for it: numerics stay exact, the lateness is recorded, the schedule re-anchors.
    #[default]
    Wait,
    /// Apply the previous command and count the miss (what hardware does).
    Hold,
    /// Like hold, but stop the test after `abort_after_misses` consecutive misses.
    Abort,
}

/// Real-time settings of the daemons; each OS facility that is refused is warned about once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeSection {
    /// Wall-clock or free pacing.
    pub pacing: Pacing,
    /// Behaviour on a late command.
    pub overrun: Overrun,
    /// Consecutive misses that stop a test under `overrun = "abort"`.
    pub abort_after_misses: u32,
    /// A daemon whose input is silent this long stops, naming the silent peer.
    pub input_timeout_s: f64,
    /// How long the clock waits for the whole ring at start.
    pub start_timeout_s: f64,
    /// Round trips of the ring before tick 0 (warm caches, faulted pages).
    pub warmup_rounds: u32,
    /// CPU all three daemons are pinned to (none: no pinning).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priorities of plant-sim, numerical-substructure and controller (0: no change).
    #[serde(deserialize_with = "crate::fixed_len::deserialize")]
    pub priorities: [i32; 3],
    /// Lock all memory (mlockall) before the loop.
    pub lock_memory: bool,
    /// Hold /dev/cpu_dma_latency at 0 in the clock process.
    pub hold_dma_latency: bool,
    /// Telemetry messages per second from each daemon.
    pub telemetry_hz: f64,
}

impl Default for RealtimeSection {
    fn default() -> Self {
        RealtimeSection {
            pacing: Pacing::Realtime,
            overrun: Overrun::Wait,
            abort_after_misses: 10,
            input_timeout_s: 2.0,
            start_timeout_s: 10.0,
            warmup_rounds: 256,
            cpu: Some(0),
            priorities: [80, 79, 78],
            lock_memory: true,
            hold_dma_latency: true,
            telemetry_hz: 10.0,
        }
    }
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
    /// Reads, parses and validates a config file; the record path, relative to the file, becomes absolute.
    pub fn load(path: &Path) -> Result<Config, InputError> {
        let text = std::fs::read_to_string(path).map_err(|e| InputError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut config = Config::parse(path, &text)?;
        let base = path.parent().unwrap_or(Path::new(""));
        config.ground_motion.record = absolute(&base.join(&config.ground_motion.record));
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
    pub fn validate(&self) -> Result<(), InputError> {
        let t = &self.test;
        positive("test.fs_hz", t.fs_hz)?;
        if let Some(d) = t.duration_s {
            positive("test.duration_s", d)?;
        }
        positive("test.divergence_bound_mm", t.divergence_bound_mm)?;
        if t.name.is_empty() || t.name.contains(['/', '\\']) {
            return Err(InputError::invalid(
                "test.name",
                format!("{:?}", t.name),
                "must be a non-empty name without slashes",
            ));
        }
        positive(
            "ground_motion.pga_fraction",
            self.ground_motion.pga_fraction,
        )?;
        self.structure.validate()?;
        non_negative(
            "substructure.specimen_damping_kn_s_per_mm",
            self.substructure.specimen_damping_kn_s_per_mm,
        )?;
        positive(
            "substructure.specimen_stiffness_kn_per_mm",
            self.substructure.specimen_stiffness_kn_per_mm,
        )?;
        let sp = &self.specimen;
        positive("specimen.mass_kn_s2_per_mm", sp.mass_kn_s2_per_mm)?;
        non_negative("specimen.damping_kn_s_per_mm", sp.damping_kn_s_per_mm)?;
        positive("specimen.stiffness_kn_per_mm", sp.stiffness_kn_per_mm)?;
        let a = &self.actuator;
        positive("actuator.a1_beta0", a.a1_beta0)?;
        non_negative("actuator.a2_kn_s_per_mm", a.a2_kn_s_per_mm)?;
        non_negative("actuator.a3_per_s", a.a3_per_s)?;
        positive("actuator.beta1_per_s", a.beta1_per_s)?;
        positive("actuator.beta2_per_s2", a.beta2_per_s2)?;
        positive(
            "actuator.piston_mass_kn_s2_per_mm",
            a.piston_mass_kn_s2_per_mm,
        )?;
        positive(
            "spring.kc_nominal_kn_per_mm",
            self.spring.kc_nominal_kn_per_mm,
        )?;
        positive("spring.kc_true_kn_per_mm", self.spring.kc_true_kn_per_mm)?;
        let n = &self.sensors;
        non_negative(
            "sensors.load_cell_noise_power_kn2_s",
            n.load_cell_noise_power_kn2_s,
        )?;
        non_negative(
            "sensors.piston_noise_power_mm2_s",
            n.piston_noise_power_mm2_s,
        )?;
        non_negative(
            "sensors.specimen_noise_power_mm2_s",
            n.specimen_noise_power_mm2_s,
        )?;
        non_negative(
            "sensors.specimen_velocity_noise_power_mm2_per_s",
            n.specimen_velocity_noise_power_mm2_per_s,
        )?;
        positive("sensors.dac.range_mm", n.dac.range_mm)?;
        if !(1..=32).contains(&n.dac.bits) {
            return Err(InputError::invalid(
                "sensors.dac.bits",
                n.dac.bits,
                "must be between 1 and 32",
            ));
        }
        let iff = &self.compensator.iff;
        positive("compensator.iff.model_gain", iff.model_gain)?;
        positive(
            "compensator.iff.model_denominator[0]",
            iff.model_denominator[0],
        )?;
        for (i, d) in iff.model_denominator.iter().enumerate() {
            non_negative(&format!("compensator.iff.model_denominator[{i}]"), *d)?;
        }
        let ambc = &self.compensator.ambc;
        for (i, g) in ambc.log10_gamma.iter().enumerate() {
            finite(&format!("compensator.ambc.log10_gamma[{i}]"), *g)?;
        }
        positive("compensator.ambc.filter_cutoff_hz", ambc.filter_cutoff_hz)?;
        if ambc.filter_cutoff_hz >= t.fs_hz / 2.0 {
            return Err(InputError::invalid(
                "compensator.ambc.filter_cutoff_hz",
                ambc.filter_cutoff_hz,
                format!(
                    "must be below the Nyquist frequency fs/2 = {} Hz",
                    t.fs_hz / 2.0
                ),
            ));
        }
        self.validate_force_tracking()?;
        let u = &self.rig.udp;
        for (key, addr) in [("rig.udp.target", &u.target), ("rig.udp.bind", &u.bind)] {
            if addr.parse::<std::net::SocketAddr>().is_err() {
                return Err(InputError::invalid(
                    key,
                    format!("{addr:?}"),
                    "must be an IP address with a port, like 127.0.0.1:47100",
                ));
            }
        }
        positive("rig.udp.timeout_ms", u.timeout_ms)?;
        non_negative("faults.stall_s", self.faults.stall_s)?;
        let e = &self.rig.envelope;
        positive("rig.envelope.stroke_mm", e.stroke_mm)?;
        positive("rig.envelope.velocity_mm_per_s", e.velocity_mm_per_s)?;
        positive("rig.envelope.force_kn", e.force_kn)?;
        positive("rig.envelope.command_mm", e.command_mm)?;
        positive("rig.envelope.specimen_mm", e.specimen_mm)?;
        positive("rig.envelope.ramp_s", e.ramp_s)?;
        let h = &self.health;
        positive("health.window_s", h.window_s)?;
        if h.window_s * t.fs_hz > 1e7 {
            return Err(InputError::invalid(
                "health.window_s",
                h.window_s,
                "is longer than 10 million ticks",
            ));
        }
        non_negative("health.min_rms_mm", h.min_rms_mm)?;
        non_negative("health.running_j2_pct", h.running_j2_pct)?;
        finite("health.tracking_indicator_min", h.tracking_indicator_min)?;
        if !(-1.0..=0.0).contains(&h.tracking_indicator_min) {
            return Err(InputError::invalid(
                "health.tracking_indicator_min",
                h.tracking_indicator_min,
                "must be in [-1, 0] (0: off)",
            ));
        }
        non_negative("health.ambc_growth", h.ambc_growth)?;
        positive("rig.udp.arm_timeout_ms", u.arm_timeout_ms)?;
        let r = &self.realtime;
        if r.abort_after_misses == 0 {
            return Err(InputError::invalid(
                "realtime.abort_after_misses",
                0,
                "must be at least 1",
            ));
        }
        positive("realtime.input_timeout_s", r.input_timeout_s)?;
        positive("realtime.start_timeout_s", r.start_timeout_s)?;
        positive("realtime.telemetry_hz", r.telemetry_hz)?;
        for (i, p) in r.priorities.iter().enumerate() {
            if !(0..=99).contains(p) {
                return Err(InputError::invalid(
                    format!("realtime.priorities[{i}]"),
                    p,
                    "must be between 0 and 99",
                ));
            }
        }
        Ok(())
    }

    fn validate_force_tracking(&self) -> Result<(), InputError> {
        let lead = self.substructure.coupling.lead_ticks;
        finite("substructure.coupling.lead_ticks", lead)?;
        if !(0.0..=2.0).contains(&lead) {
            return Err(InputError::invalid(
                "substructure.coupling.lead_ticks",
                lead,
                "must be between 0 and 2 ticks",
            ));
        }
        let e = &self.compensator.spring_estimate;
        let lambda = e.forgetting_factor;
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
            e.min_elongation_mm,
        )?;
        bounds_around_one("compensator.spring_estimate.bounds", e.bounds)?;
        let f = &self.compensator.force_loop;
        non_negative("compensator.force_loop.gain_per_s", f.gain_per_s)?;
        if f.gain_per_s >= self.test.fs_hz / 10.0 {
            return Err(InputError::invalid(
                "compensator.force_loop.gain_per_s",
                f.gain_per_s,
                format!(
                    "must stay well below the tick rate (under fs/10 = {} 1/s)",
                    self.test.fs_hz / 10.0
                ),
            ));
        }
        non_negative("compensator.force_loop.limit_mm", f.limit_mm)?;
        let r = &self.compensator.ambc.robust;
        bounds_around_one("compensator.ambc.robust.projection", r.projection)?;
        non_negative("compensator.ambc.robust.leakage_per_s", r.leakage_per_s)?;
        non_negative("compensator.ambc.robust.dead_zone_mm", r.dead_zone_mm)?;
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

fn finite(key: &str, v: f64) -> Result<(), InputError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(InputError::invalid(key, v, "must be a finite number"))
    }
}

fn positive(key: &str, v: f64) -> Result<(), InputError> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(InputError::invalid(key, v, "must be positive"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), InputError> {
    finite(key, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(InputError::invalid(key, v, "must not be negative"))
    }
}

/// A pair of factors [lower, upper] with 0 < lower ≤ 1 ≤ upper.
fn bounds_around_one(key: &str, b: [f64; 2]) -> Result<(), InputError> {
    positive(&format!("{key}[0]"), b[0])?;
    positive(&format!("{key}[1]"), b[1])?;
    if b[0] <= 1.0 && 1.0 <= b[1] {
        Ok(())
    } else {
        Err(InputError::invalid(
            key,
            format!("[{}, {}]", b[0], b[1]),
            "must be [lower, upper] with lower <= 1 <= upper",
        ))
    }
}

/// Shared fixtures for unit tests.
#[cfg(test)]
pub(crate) mod tests_support {
    use super::*;

    /// The shipped paper config.
    pub fn paper() -> Config {
        Config::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/paper.toml"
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
            "/../configs/paper.toml"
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
