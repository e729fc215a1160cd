//! A run's summary: how it ended, its criteria and realizability, the prediction, as
//! `summary.json` holds it and the consoles print it.

use crate::samples::{Assessment, SampleSink};
use rths_model::config::Config;
use rths_model::config::{CompensatorKind, Integrator, RigKind};
use rths_model::evaluation::f64_or_nan;
use rths_model::evaluation::metrics::Metrics;
use rths_model::rig::RigFault;
use rths_model::silva2020::Criteria;
use rths_model::tick::virtual_test::{Ending, RunResult};
use serde::{Deserialize, Serialize};

/// A number missing from an older summary.
fn nan() -> f64 {
    f64::NAN
}

pub use rths_model::tick::ending::Status;

/// The summary of one run, as `rths simulate --json` prints it and `summary.json` holds it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    /// The config's test name.
    pub test: String,
    /// none, iff or ambc.
    pub compensator: CompensatorKind,
    /// The rig driven: virtual, ideal or udp.
    pub rig: RigKind,
    /// How the run ended.
    pub status: Status,
    /// The tick at which a diverged run stopped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diverged_at_tick: Option<usize>,
    /// The rig's fault that stopped the run, and its tick.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig_fault: Option<String>,
    /// The envelope limit or health check that stopped the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trip: Option<String>,
    /// Ticks that ran.
    pub ticks: usize,
    /// Tick rate, Hz.
    #[serde(deserialize_with = "f64_or_nan")]
    pub fs_hz: f64,
    /// Noise seed.
    pub seed: u64,
    /// Whether sensor noise was on.
    pub noise: bool,
    /// rk4 or zoh.
    pub integrator: Integrator,
    /// The ground-motion record.
    pub record: String,
    /// Fraction of the record's PGA applied.
    #[serde(deserialize_with = "f64_or_nan")]
    pub pga_fraction: f64,
    /// The peak ground acceleration the test applied (the record scaled, over the ticks run), mm/s².
    #[serde(default = "nan", deserialize_with = "f64_or_nan")]
    pub pga_applied_mm_s2: f64,
    /// The same in g.
    #[serde(default = "nan", deserialize_with = "f64_or_nan")]
    pub pga_applied_g: f64,
    /// The criteria: J2, A2, τ_d, |FEI|, SNR, J4.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// The RTHS benchmark's J1-J9 of a displacement-based test (absent in a force-based one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub benchmark: Option<Criteria>,
    /// Peak target force, kN.
    #[serde(deserialize_with = "f64_or_nan")]
    pub peak_f_t_kn: f64,
    /// Peak piston displacement, mm.
    #[serde(deserialize_with = "f64_or_nan")]
    pub peak_x_p_mm: f64,
    /// How the record was put onto the tick grid (interpolation, taper at the start).
    pub record_reading: rths_model::config::RecordReadingSection,
    /// Whether the commands could drive a real rig: D/A range, activity, force capacity.
    pub realizability: rths_model::evaluation::realizability::RealizabilityReport,
    /// Wall time of the simulation, s.
    #[serde(deserialize_with = "f64_or_nan")]
    pub wall_time_s: f64,
    /// The energy the hysteretic specimen dissipated, ∮ f_r dx_e, kN·mm; null for a linear one.
    #[serde(default)]
    pub specimen_energy_kn_mm: Option<f64>,
    /// The same in the reference structure, ∮ f_r dx_1, kN·mm; null for a linear specimen.
    #[serde(default)]
    pub specimen_energy_ref_kn_mm: Option<f64>,
    /// Peak |x_e| over the yield displacement (A/(β+γ))^(1/n); null for a linear specimen.
    #[serde(default)]
    pub peak_ductility: Option<f64>,
    /// The same of the reference structure's story 1; null for a linear specimen.
    #[serde(default)]
    pub peak_ductility_ref: Option<f64>,
    /// The hybrid loop's stability as predicted before arming (docs/model.md §9).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prediction: Option<rths_model::preflight::stability::Prediction>,
    /// For the AMBC: the loop's verdict frozen at the parameters the test ended with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prediction_at_end: Option<rths_model::preflight::stability::Prediction>,
    /// Everything the test warned about: the config's and the record's before it ran, then its
    /// results' (commands not realizable, an unstable loop run anyway).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

impl Summary {
    /// The summary of a run of `config` whose samples are all in memory.
    pub fn new(config: &Config, result: &RunResult, wall_time_s: f64) -> Self {
        let mut sink = SampleSink::new(config, None);
        for s in &result.samples {
            // Writing to no file cannot fail.
            let _ = sink.push(s);
        }
        let assessment = sink.finish_unwritten();
        Summary::of(
            config,
            &assessment,
            result.outcome,
            result.fault.as_ref(),
            wall_time_s,
        )
    }

    /// The summary of a run of `config` from what its samples made as they came, how it ended, and
    /// the rig's fault if that ended it.
    pub fn of(
        config: &Config,
        assessment: &Assessment,
        outcome: Ending,
        fault: Option<&RigFault>,
        wall_time_s: f64,
    ) -> Self {
        let status = outcome.status();
        let diverged_at_tick = match outcome {
            Ending::Diverged { tick } => Some(tick as usize),
            _ => None,
        };
        let rig_fault = match (outcome, fault) {
            (Ending::RigFault { tick }, Some(f)) => Some(format!("tick {tick}: {f}")),
            _ => None,
        };
        let trip = outcome.trip().map(|t| t.to_string());
        let e = &assessment.evaluation;
        let d = &assessment.dissipation;
        let hysteretic = config.specimen.hysteretic();
        let yield_mm = hysteretic.map(|h| {
            rths_model::hysteresis::BoucWen::new(config.specimen.stiffness_kn_per_mm, h)
                .yield_displacement()
        });
        Summary {
            test: config.test.name.clone(),
            compensator: config.compensator.kind,
            rig: config.rig.kind,
            status,
            diverged_at_tick,
            rig_fault,
            trip,
            ticks: e.ticks,
            fs_hz: config.test.fs_hz,
            seed: config.test.seed,
            noise: config.sensors.noisy(),
            integrator: config.test.integrator,
            record: config.ground_motion.record.display().to_string(),
            pga_fraction: config.ground_motion.pga_fraction,
            pga_applied_mm_s2: assessment.peak_ag_mm_s2,
            pga_applied_g: assessment.peak_ag_mm_s2 / rths_model::config::G_MM_S2,
            metrics: e.metrics,
            benchmark: assessment.benchmark,
            peak_f_t_kn: e.peak_f_t_kn,
            peak_x_p_mm: e.peak_x_p_mm,
            record_reading: config.ground_motion.reading.clone(),
            realizability: match outcome {
                Ending::Completed => assessment.realizability.clone(),
                _ => assessment.realizability.clone().stopped(status.into()),
            },
            wall_time_s,
            specimen_energy_kn_mm: hysteretic.map(|_| d.energy_kn_mm),
            specimen_energy_ref_kn_mm: hysteretic.map(|_| d.energy_ref_kn_mm),
            peak_ductility: yield_mm.map(|y| d.peak_x_e_mm / y),
            peak_ductility_ref: yield_mm.map(|y| d.peak_x1_ref_mm / y),
            prediction: None,
            prediction_at_end: None,
            warnings: Vec::new(),
        }
    }

    /// Gathers the test's warnings: `before` (the config's and the record's, from loading), then
    /// what the results themselves warn of. Call once the prediction is in.
    pub fn gather_warnings(&mut self, before: &[String]) {
        self.warnings = before.to_vec();
        let r = &self.realizability;
        if !r.realizable {
            self.warnings.push(format!(
                "the commands are not realizable on a real rig: {}",
                r.reason
            ));
        }
        if let Some(p) = self.prediction.as_ref().filter(|p| !p.stable) {
            self.warnings.push(format!(
                "the hybrid loop was predicted unstable (spectral radius {:.6}) and run anyway",
                p.spectral_radius
            ));
        }
        if let Some(p) = self.prediction_at_end.as_ref().filter(|p| !p.stable) {
            self.warnings.push(format!(
                "the loop is predicted unstable at the parameters the test ended with (spectral \
                 radius {:.6})",
                p.spectral_radius
            ));
        }
    }

    /// The summary as one line of JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// The summary in one line for a person, of a test of `total_ticks`.
    pub fn one_line(&self, total_ticks: usize) -> String {
        let m = &self.metrics;
        let line = format!(
            "{} ({}): {} of {total_ticks} ticks, J2 {}, A2 {}, tau_d {}, SNR {}, J4 {}",
            self.test,
            self.compensator.name(),
            self.ticks,
            shown(m.j2_pct, 3, "%"),
            shown(m.a2_pct, 3, "%"),
            shown(m.tau_d_ms, 3, "ms"),
            shown(m.snr_db, 2, "dB"),
            shown(m.j4_pct, 3, "%"),
        );
        match &self.benchmark {
            Some(b) => format!(
                "{line}; benchmark J1 {}, J2-J9 {} %",
                shown(b.j1_ms, 2, "ms"),
                b.values()[1..]
                    .iter()
                    .map(|v| if v.is_finite() {
                        format!("{v:.2}")
                    } else {
                        "n/a".into()
                    })
                    .collect::<Vec<_>>()
                    .join(" / ")
            ),
            None => line,
        }
    }
}

/// A criterion as the console shows it: the number with its unit, or "n/a" where the summary's JSON
/// has none (a noise-free run's SNR, a criterion of a run too short to have one).
fn shown(v: f64, decimals: usize, unit: &str) -> String {
    if v.is_finite() {
        format!("{v:.decimals$} {unit}")
    } else {
        "n/a".into()
    }
}
