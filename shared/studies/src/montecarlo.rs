//! Robustness by Monte Carlo (Sec 5.1, Table 4, docs/model.md §6): Latin hypercube samples of the
//! uncertain parameters, every compensator run on the same samples, in parallel, reproducible.

use crate::StudiesError;
use crate::cluster::{NotRow, Runs, Workers, after_key, flag};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rths_model::config::{CompensatorKind, Config, Factor, Parameter};
use rths_model::evaluation::metrics::Metrics;
use rths_model::tick::virtual_test::run;
use serde::Serialize;
use std::fmt::Write as _;

/// Latin hypercube: `n` points in [0, 1)^D, one in each of the n strata of every dimension.
pub fn latin_hypercube<const D: usize>(n: usize, rng: &mut ChaCha8Rng) -> Vec<[f64; D]> {
    latin_hypercube_dims(n, D, rng)
        .into_iter()
        .map(|p| <[f64; D]>::try_from(p).expect("every point has D coordinates"))
        .collect()
}

/// [`latin_hypercube`] with the dimension `dims` known at run time (the same draws for the same
/// dimension).
pub fn latin_hypercube_dims(n: usize, dims: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    let mut points = vec![vec![0.0; dims]; n];
    for d in 0..dims {
        let mut strata: Vec<usize> = (0..n).collect();
        strata.shuffle(rng);
        for (p, s) in points.iter_mut().zip(strata) {
            p[d] = (s as f64 + rng.random::<f64>()) / n as f64;
        }
    }
    points
}

/// The config of one sample: each factor `f[i]` multiplies the parameter of `factors[i]` (the
/// damping ratio factor scales every ratio). Story factors of the paper's default set leave a
/// structure without that story as it is; named ones were checked against the structure at load.
///
/// The Bouc-Wen factors (a hysteretic specimen only) are clipped, not redrawn, into the law's valid
/// range: α into [0, 1], n to 1 at least, β to 0 at least, γ to just above −β (β + γ > 0: z must
/// saturate). The Latin hypercube stays whole and runs.csv keeps the factor drawn; at the usual
/// levels only α near 1 or n near 1 meet a limit.
pub fn perturb(base: &Config, factors: &[Factor], f: &[f64]) -> Config {
    let mut c = base.clone();
    for (factor, &x) in factors.iter().zip(f) {
        match factor.parameter {
            Parameter::SpecimenMass => c.specimen.mass_kn_s2_per_mm *= x,
            Parameter::SpecimenDamping => c.specimen.damping_kn_s_per_mm *= x,
            Parameter::SpecimenStiffness => c.specimen.stiffness_kn_per_mm *= x,
            Parameter::SpringKcTrue => c.spring.kc_true_kn_per_mm *= x,
            Parameter::SpringKc3True => c.spring.kc3_true_kn_per_mm3 *= x,
            Parameter::StoryMass(j) => {
                if let Some(m) = c.structure.mass_kn_s2_per_mm.get_mut(j.wrapping_sub(1)) {
                    *m *= x;
                }
            }
            Parameter::StoryStiffness(j) => {
                if let Some(k) = c.structure.stiffness_kn_per_mm.get_mut(j.wrapping_sub(1)) {
                    *k *= x;
                }
            }
            Parameter::DampingRatio => {
                for z in &mut c.structure.damping_ratio {
                    *z *= x;
                }
            }
            Parameter::PgaFraction => c.ground_motion.pga_fraction *= x,
            p if p.is_hysteresis() => {
                if let Some(h) = &mut c.specimen.hysteresis {
                    perturb_hysteresis(h, p, x);
                }
            }
            _ => {}
        }
    }
    c
}

/// One Bouc-Wen factor applied, clipped into the law's valid range (see [`perturb`]).
fn perturb_hysteresis(h: &mut rths_model::config::HysteresisSection, p: Parameter, x: f64) {
    match p {
        Parameter::HysteresisAlpha => h.alpha = (h.alpha * x).clamp(0.0, 1.0),
        Parameter::HysteresisBeta => h.beta_per_mm_n = (h.beta_per_mm_n * x).max(0.0),
        Parameter::HysteresisGamma => {
            // β + γ stays a millionth of the law's scale above 0.
            let floor = -h.beta_per_mm_n + 1e-6 * (h.beta_per_mm_n + h.gamma_per_mm_n.abs());
            h.gamma_per_mm_n = (h.gamma_per_mm_n * x).max(floor);
        }
        Parameter::HysteresisN => h.n = (h.n * x).max(1.0),
        _ => {}
    }
}

/// A row of the study: a compensator as the paper runs it, or with this platform's force tracking.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Case {
    /// The compensator.
    pub kind: CompensatorKind,
    /// With the spring estimate, the coupling lead and (AMBC) the robust law.
    pub plus: bool,
}

impl Case {
    /// The paper's cases, then the same compensators with force tracking.
    pub const ALL: [Case; 6] = [
        Case::paper(CompensatorKind::None),
        Case::paper(CompensatorKind::Iff),
        Case::paper(CompensatorKind::Ambc),
        Case::plus(CompensatorKind::None),
        Case::plus(CompensatorKind::Iff),
        Case::plus(CompensatorKind::Ambc),
    ];

    /// The compensator exactly as in the paper (every extension off).
    pub const fn paper(kind: CompensatorKind) -> Self {
        Case { kind, plus: false }
    }

    /// The compensator with every force-tracking extension on.
    pub const fn plus(kind: CompensatorKind) -> Self {
        Case { kind, plus: true }
    }

    /// The case's name in tables: `ambc`, or `ambc+` with the extensions.
    pub fn name(self) -> &'static str {
        match (self.kind, self.plus) {
            (CompensatorKind::None, false) => "none",
            (CompensatorKind::Iff, false) => "iff",
            (CompensatorKind::Ambc, false) => "ambc",
            (CompensatorKind::None, true) => "none+",
            (CompensatorKind::Iff, true) => "iff+",
            (CompensatorKind::Ambc, true) => "ambc+",
        }
    }

    /// Parses a case name (`none`, `iff`, `ambc`, each optionally followed by `+`).
    pub fn parse(s: &str) -> Result<Case, StudiesError> {
        Case::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| StudiesError::UnknownCase(s.to_string()))
    }

    /// The config of this case: the compensator set, the extensions switched on or off (their
    /// settings are the config's).
    pub fn apply(self, c: &mut Config) {
        c.compensator.kind = self.kind;
        c.enable_force_tracking(self.plus);
    }
}

/// What a study runs.
#[derive(Debug, Clone)]
pub struct MonteCarloStudy {
    /// Samples per uncertainty level.
    pub n: usize,
    /// Uncertainty levels, % (the total width of each factor's range under the default reading).
    pub levels_pct: Vec<f64>,
    /// Half-width of a factor's range as a fraction of the level: 0.5 reads "30 %" as U[0.85, 1.15].
    pub half_width: f64,
    /// Cases, each run on the same samples.
    pub cases: Vec<Case>,
    /// Seed of the sampling and, per sample, of the noise.
    pub seed: u64,
    /// The uncertain parameters drawn, in order (the config's `[montecarlo]`).
    pub factors: Vec<Factor>,
}

/// One run of the study.
#[derive(Debug, Clone, Serialize)]
pub struct MonteCarloRun {
    /// Uncertainty level, %.
    pub level_pct: f64,
    /// Sample index within the level.
    pub sample: usize,
    /// Case (compensator, `+` with force tracking).
    pub compensator: &'static str,
    /// The sample's factors, in the order of the study's.
    pub factors: Vec<f64>,
    /// Noise seed of the run.
    pub seed: u64,
    /// The tick at which the run diverged and was stopped, if it did.
    pub diverged_at_tick: Option<usize>,
    /// Whether its commands fit the converter's range and the actuator's capacity.
    pub realizable: bool,
    /// Peak |x_c|, mm.
    pub peak_x_c_mm: f64,
    /// Criteria (over the ticks that ran).
    pub metrics: Metrics,
}

/// Mean, standard deviation and median of one criterion.
#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct Stat {
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation.
    pub std: f64,
    /// Median.
    pub median: f64,
}

/// The statistics of a criterion over the completed runs of one row.
pub fn stat(values: &[f64]) -> Stat {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return Stat {
            mean: f64::NAN,
            std: f64::NAN,
            median: f64::NAN,
        };
    }
    let n = finite.len() as f64;
    let mean = finite.iter().sum::<f64>() / n;
    let var = if finite.len() > 1 {
        finite.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    let mut sorted = finite.clone();
    sorted.sort_by(f64::total_cmp);
    let m = sorted.len();
    let median = if m % 2 == 1 {
        sorted[m / 2]
    } else {
        0.5 * (sorted[m / 2 - 1] + sorted[m / 2])
    };
    Stat {
        mean,
        std: var.sqrt(),
        median,
    }
}

/// One row of the Table 4 layout: a compensator at an uncertainty level.
#[derive(Debug, Clone, Serialize)]
pub struct TableRow {
    /// Uncertainty level, %.
    pub level_pct: f64,
    /// Compensator.
    pub compensator: &'static str,
    /// Runs that completed.
    pub completed: usize,
    /// Runs that diverged and were stopped (not in the statistics).
    pub diverged: usize,
    /// Runs whose commands were realizable (of all runs, diverged or not).
    pub realizable: usize,
    /// A2, %.
    pub a2_pct: Stat,
    /// J2, %.
    pub j2_pct: Stat,
    /// τ_d, ms.
    pub tau_d_ms: Stat,
    /// SNR, dB.
    pub snr_db: Stat,
    /// J4, %.
    pub j4_pct: Stat,
}

/// A finished study.
#[derive(Debug, Clone, Serialize)]
pub struct MonteCarloStudyResult {
    /// Half-width of the factor ranges as a fraction of the level.
    pub half_width: f64,
    /// Samples per level.
    pub n: usize,
    /// Seed.
    pub seed: u64,
    /// The factors' column labels (me, ce, ke, ...), in the order of each run's factors.
    pub factor_labels: Vec<String>,
    /// Every run, in a fixed order (level, sample, compensator).
    pub runs: Vec<MonteCarloRun>,
    /// The table.
    pub table: Vec<TableRow>,
}

/// The samples of every level, drawn in a fixed order from the seed.
pub fn samples(study: &MonteCarloStudy) -> Vec<(f64, usize, Vec<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(study.seed);
    let mut out = Vec::new();
    for &level in &study.levels_pct {
        let hw = study.half_width * level / 100.0;
        for (i, u) in latin_hypercube_dims(study.n, study.factors.len(), &mut rng)
            .into_iter()
            .enumerate()
        {
            let f = u
                .iter()
                .zip(&study.factors)
                .map(|(x, factor)| {
                    let h = hw * factor.weight;
                    1.0 - h + 2.0 * h * x
                })
                .collect();
            out.push((level, i, f));
        }
    }
    out
}

/// The runs of a study: every draw with every case, in a fixed order (level, sample, case).
pub struct MonteCarloRuns<'a> {
    base: &'a Config,
    ag_base: &'a [f64],
    study: &'a MonteCarloStudy,
    draws: Vec<(f64, usize, Vec<f64>)>,
}

impl<'a> MonteCarloRuns<'a> {
    /// The runs of `study` about `base`, whose record on the tick grid is `ag_base`.
    pub fn new(base: &'a Config, ag_base: &'a [f64], study: &'a MonteCarloStudy) -> Self {
        MonteCarloRuns {
            base,
            ag_base,
            study,
            draws: samples(study),
        }
    }

    /// Run `i`: its level, sample, factors and case.
    fn at(&self, i: usize) -> (f64, usize, &[f64], Case) {
        let cases = self.study.cases.len().max(1);
        let (level, sample, f) = &self.draws[i / cases];
        (*level, *sample, f, self.study.cases[i % cases])
    }

    /// The noise seed of a sample's runs.
    fn seed(&self, sample: usize) -> u64 {
        self.study.seed.wrapping_add(sample as u64)
    }
}

impl Runs for MonteCarloRuns<'_> {
    type Run = MonteCarloRun;

    fn count(&self) -> usize {
        self.draws.len() * self.study.cases.len()
    }

    fn run(&self, i: usize) -> MonteCarloRun {
        let (level, sample, factors, kind) = self.at(i);
        let base = self.base;
        let mut c = perturb(base, &self.study.factors, factors);
        kind.apply(&mut c);
        // A study scores every run to its end (or divergence); the live test's trips are off.
        c.rig.envelope.enabled = false;
        c.health.enabled = false;
        c.test.seed = self.seed(sample);
        // The record scales linearly: scale the base tick grid instead of reloading it.
        let scale = c.ground_motion.pga_fraction / base.ground_motion.pga_fraction;
        let ag: Vec<f64> = self.ag_base.iter().map(|a| a * scale).collect();
        let r = run(&c, &ag);
        let mut check = rths_model::evaluation::realizability::Realizability::of(&c);
        for (k, s) in r.samples.iter().enumerate() {
            check.push(k as u64, s.x_c, s.x_t, s.f_m);
        }
        let verdict = check.report();
        MonteCarloRun {
            level_pct: level,
            sample,
            compensator: kind.name(),
            factors: factors.to_vec(),
            seed: c.test.seed,
            diverged_at_tick: r.outcome.stopped_at().map(|t| t as usize),
            realizable: verdict.realizable,
            peak_x_c_mm: verdict.peak_x_c_mm,
            metrics: r.metrics,
        }
    }

    fn header(&self) -> String {
        let labels: Vec<String> = self
            .study
            .factors
            .iter()
            .map(|f| f.parameter.label())
            .collect();
        csv_header(&labels)
    }

    fn key(&self, i: usize) -> String {
        let (level, sample, _, kind) = self.at(i);
        format!("{level},{sample},{}", kind.name())
    }

    fn describe(&self, i: usize) -> String {
        let (level, sample, _, kind) = self.at(i);
        format!("level {level} %, sample {sample}, {}", kind.name())
    }

    fn row(&self, r: &MonteCarloRun) -> String {
        r.csv_row()
    }

    fn parse(&self, i: usize, row: &str) -> Result<MonteCarloRun, NotRow> {
        let (level, sample, factors, kind) = self.at(i);
        let key = self.key(i);
        let rest = after_key(row, &key)?;
        let cols: Vec<&str> = rest.split(',').collect();
        let k = factors.len();
        if cols.len() != k + 10 {
            return Err(NotRow(format!(
                "{} columns after the run's name, not {}",
                cols.len(),
                k + 10
            )));
        }
        let num = |j: usize| -> Result<f64, NotRow> {
            cols[j]
                .parse::<f64>()
                .map_err(|_| NotRow(format!("column {} is {:?}, not a number", j + 4, cols[j])))
        };
        for (j, f) in factors.iter().enumerate() {
            if num(j)?.to_bits() != f.to_bits() {
                return Err(NotRow(
                    "its factors are not this study's draw (another seed, --n or config?)".into(),
                ));
            }
        }
        if cols[k] != self.seed(sample).to_string() {
            return Err(NotRow(format!(
                "its noise seed {} is not this study's",
                cols[k]
            )));
        }
        let diverged_at_tick = match cols[k + 1] {
            "" => None,
            t => Some(
                t.parse()
                    .map_err(|_| NotRow(format!("diverged_at_tick {t:?}")))?,
            ),
        };
        let realizable = flag(cols[k + 2], "realizable")?;
        Ok(MonteCarloRun {
            level_pct: level,
            sample,
            compensator: kind.name(),
            factors: factors.to_vec(),
            seed: self.seed(sample),
            diverged_at_tick,
            realizable,
            peak_x_c_mm: num(k + 3)?,
            metrics: Metrics {
                j2_pct: num(k + 4)?,
                a2_pct: num(k + 5)?,
                tau_d_ms: num(k + 6)?,
                snr_db: num(k + 7)?,
                j4_pct: num(k + 8)?,
                fei_amplitude: num(k + 9)?,
            },
        })
    }
}

/// runs.csv's header for factors labelled `labels`.
fn csv_header(labels: &[String]) -> String {
    format!(
        "level_pct,sample,compensator,{},seed,diverged_at_tick,realizable,peak_x_c_mm,j2_pct,a2_pct,tau_d_ms,snr_db,j4_pct,fei_amplitude",
        labels.join(",")
    )
}

/// Runs a study on `jobs` threads of this machine, nothing kept on the way; `progress` is called
/// once per finished run. The result does not depend on `jobs`: every run has its own seed and the
/// records keep a fixed order.
pub fn run_study(
    base: &Config,
    ag_base: &[f64],
    study: &MonteCarloStudy,
    jobs: usize,
    progress: &(dyn Fn() + Sync),
) -> Result<MonteCarloStudyResult, StudiesError> {
    let workers = Workers::threads(jobs)?;
    let runs = MonteCarloRuns::new(base, ag_base, study);
    let all = workers.run_all(&runs, Vec::new(), None, progress)?;
    Ok(summarise(study, all.unwrap_or_default()))
}

/// The study's table from its runs (in the order of [`MonteCarloRuns`]).
pub fn summarise(study: &MonteCarloStudy, runs: Vec<MonteCarloRun>) -> MonteCarloStudyResult {
    let mut table = Vec::new();
    for &level in &study.levels_pct {
        for &kind in &study.cases {
            let row: Vec<&MonteCarloRun> = runs
                .iter()
                .filter(|r| r.level_pct == level && r.compensator == kind.name())
                .collect();
            let ok: Vec<&&MonteCarloRun> = row
                .iter()
                .filter(|r| r.diverged_at_tick.is_none())
                .collect();
            let col = |f: fn(&Metrics) -> f64| {
                stat(&ok.iter().map(|r| f(&r.metrics)).collect::<Vec<_>>())
            };
            table.push(TableRow {
                level_pct: level,
                compensator: kind.name(),
                completed: ok.len(),
                diverged: row.len() - ok.len(),
                realizable: row.iter().filter(|r| r.realizable).count(),
                a2_pct: col(|m| m.a2_pct),
                j2_pct: col(|m| m.j2_pct),
                tau_d_ms: col(|m| m.tau_d_ms),
                snr_db: col(|m| m.snr_db),
                j4_pct: col(|m| m.j4_pct),
            });
        }
    }
    MonteCarloStudyResult {
        half_width: study.half_width,
        n: study.n,
        seed: study.seed,
        factor_labels: study.factors.iter().map(|f| f.parameter.label()).collect(),
        runs,
        table,
    }
}

/// The paper's Table 4 (30 % level): A2 %, J2 %, τ_d ms, SNR dB.
pub fn paper_table4(kind: &str) -> Option<[f64; 4]> {
    match kind {
        "none" => Some([70.30, 61.02, 20.07, 39.13]),
        "iff" => Some([6.99, 1.68, 0.316, 45.01]),
        "ambc" => Some([7.49, 0.75, 0.042, 45.77]),
        _ => None,
    }
}

impl MonteCarloStudyResult {
    /// The table as Markdown, in the layout of Table 4, with the paper's values beside the 30 % rows.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let reading = if (self.half_width - 0.5).abs() < 1e-12 {
            "total-width reading: level L means factors in U[1 - L/2, 1 + L/2]".to_string()
        } else {
            format!(
                "factors in U[1 - {0}·L, 1 + {0}·L] for level L",
                self.half_width
            )
        };
        let _ = writeln!(
            s,
            "Monte Carlo: {} samples per level, seed {}, {reading}.\n",
            self.n, self.seed
        );
        let _ = writeln!(s, "Cells: mean ± std (median) over the completed runs.\n");
        let _ = writeln!(
            s,
            "| level | case | runs ok / diverged | realizable | A2 [%] | J2 [%] | τ_d [ms] | SNR [dB] | J4 [%] |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
        let cell = |st: &Stat, digits: usize| {
            format!(
                "{:.d$} ± {:.d$} ({:.d$})",
                st.mean,
                st.std,
                st.median,
                d = digits
            )
        };
        for r in &self.table {
            let _ = writeln!(
                s,
                "| {} % | {} | {} / {} | {} | {} | {} | {} | {} | {} |",
                r.level_pct,
                r.compensator,
                r.completed,
                r.diverged,
                r.realizable,
                cell(&r.a2_pct, 2),
                cell(&r.j2_pct, 3),
                cell(&r.tau_d_ms, 3),
                cell(&r.snr_db, 2),
                cell(&r.j4_pct, 2)
            );
            if (r.level_pct - 30.0).abs() < 1e-9
                && let Some(p) = paper_table4(r.compensator)
            {
                let _ = writeln!(
                    s,
                    "| 30 % | {} (paper) | | | {} | {} | {} | {} | |",
                    r.compensator, p[0], p[1], p[2], p[3]
                );
            }
        }
        let diverged: Vec<&MonteCarloRun> = self
            .runs
            .iter()
            .filter(|r| r.diverged_at_tick.is_some())
            .collect();
        if !diverged.is_empty() {
            let _ = writeln!(
                s,
                "\nDiverged runs (stopped at the divergence bound, left out of the statistics):\n"
            );
            for r in diverged {
                let _ = writeln!(
                    s,
                    "- level {} %, sample {}, {}: tick {}; factors {:?}",
                    r.level_pct,
                    r.sample,
                    r.compensator,
                    r.diverged_at_tick.unwrap_or(0),
                    r.factors
                        .iter()
                        .map(|f| (f * 1e4).round() / 1e4)
                        .collect::<Vec<_>>()
                );
            }
        }
        s
    }

    /// Every run as CSV: level, sample, compensator, factors, seed, status, criteria.
    pub fn runs_csv(&self) -> String {
        let mut s = csv_header(&self.factor_labels) + "\n";
        for r in &self.runs {
            s += &r.csv_row();
            s.push('\n');
        }
        s
    }
}

impl MonteCarloRun {
    /// The run's row of runs.csv (no newline).
    pub fn csv_row(&self) -> String {
        let f: Vec<String> = self.factors.iter().map(|v| v.to_string()).collect();
        let m = &self.metrics;
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.level_pct,
            self.sample,
            self.compensator,
            f.join(","),
            self.seed,
            self.diverged_at_tick
                .map_or(String::new(), |t| t.to_string()),
            self.realizable,
            self.peak_x_c_mm,
            m.j2_pct,
            m.a2_pct,
            m.tau_d_ms,
            m.snr_db,
            m.j4_pct,
            m.fei_amplitude
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latin_hypercube_puts_one_point_in_every_stratum() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pts = latin_hypercube::<4>(50, &mut rng);
        for d in 0..4 {
            let mut strata: Vec<usize> = pts.iter().map(|p| (p[d] * 50.0) as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..50).collect::<Vec<_>>());
        }
    }

    #[test]
    fn samples_respect_the_total_width_reading() {
        let study = MonteCarloStudy {
            n: 20,
            levels_pct: vec![30.0],
            half_width: 0.5,
            cases: vec![],
            seed: 1,
            factors: rths_model::config::paper_factors(),
        };
        let s = samples(&study);
        assert_eq!(s.len(), 20);
        let all: Vec<f64> = s.iter().flat_map(|(_, _, f)| f.clone()).collect();
        assert!(all.iter().all(|&f| (0.85..1.15).contains(&f)));
        assert!(all.iter().any(|&f| f < 0.87) && all.iter().any(|&f| f > 1.13));
    }

    fn paper_config() -> Config {
        Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/paper.toml"
        )))
        .unwrap()
    }

    #[test]
    fn a_config_naming_only_the_spring_perturbs_only_the_spring() {
        let mut base = paper_config();
        base.montecarlo.factors = Some(vec![rths_model::config::FactorSpec {
            parameter: "spring.kc_true".into(),
            weight: 0.5,
        }]);
        base.validate().unwrap();
        let study = MonteCarloStudy {
            n: 8,
            levels_pct: vec![30.0],
            half_width: 0.5,
            cases: vec![],
            seed: 4,
            factors: base.montecarlo.factors(),
        };
        let draws = samples(&study);
        for (_, _, f) in &draws {
            assert_eq!(f.len(), 1);
            // Weight 0.5: half the level's range, U[0.925, 1.075] at 30 %.
            assert!((0.925..1.075).contains(&f[0]), "{f:?}");
            let c = perturb(&base, &study.factors, f);
            let mut expected = base.clone();
            expected.spring.kc_true_kn_per_mm *= f[0];
            assert_ne!(c.spring.kc_true_kn_per_mm, base.spring.kc_true_kn_per_mm);
            assert_eq!(c, expected);
        }
    }

    #[test]
    fn the_default_factors_are_the_papers_table_3_set_applied_as_before() {
        let base = paper_config();
        assert!(base.montecarlo.factors.is_none());
        let factors = base.montecarlo.factors();
        let f = [0.91, 0.92, 0.93, 0.94, 0.95, 0.96, 0.97, 0.98, 0.99, 1.01];
        let c = perturb(&base, &factors, &f);
        // The paper's Table 3 set, each factor on its parameter (stories 2 and 3 of the building).
        let mut e = base.clone();
        e.specimen.mass_kn_s2_per_mm *= 0.91;
        e.specimen.damping_kn_s_per_mm *= 0.92;
        e.specimen.stiffness_kn_per_mm *= 0.93;
        e.spring.kc_true_kn_per_mm *= 0.94;
        e.structure.mass_kn_s2_per_mm[1] *= 0.95;
        e.structure.mass_kn_s2_per_mm[2] *= 0.96;
        e.structure.stiffness_kn_per_mm[1] *= 0.97;
        e.structure.stiffness_kn_per_mm[2] *= 0.98;
        for z in &mut e.structure.damping_ratio {
            *z *= 0.99;
        }
        e.ground_motion.pga_fraction *= 1.01;
        assert_eq!(c, e);
    }

    fn hysteretic_config() -> Config {
        Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/hysteretic.toml"
        )))
        .unwrap()
    }

    #[test]
    fn a_hysteretic_specimen_draws_its_bouc_wen_factors_clipped_into_the_valid_range() {
        let base = hysteretic_config();
        let factors = base.montecarlo_factors();
        assert_eq!(factors.len(), 14);
        let study = MonteCarloStudy {
            n: 10,
            levels_pct: vec![30.0],
            half_width: 0.5,
            cases: vec![],
            seed: 2,
            factors: factors.clone(),
        };
        let h0 = base.specimen.hysteresis.unwrap();
        for (_, _, f) in samples(&study) {
            let c = perturb(&base, &factors, &f);
            let h = c.specimen.hysteresis.unwrap();
            // α, β, γ, n are the last four factors, each on its parameter.
            assert_eq!(h.alpha, h0.alpha * f[10]);
            assert_eq!(h.beta_per_mm_n, h0.beta_per_mm_n * f[11]);
            assert_eq!(h.gamma_per_mm_n, h0.gamma_per_mm_n * f[12]);
            assert_eq!(h.n, h0.n * f[13]);
            assert_ne!(h, h0);
            h.validate("specimen.hysteresis").unwrap();
        }
        // Draws beyond the valid range are clipped to its edge.
        let mut h = h0;
        h.alpha = 0.95;
        perturb_hysteresis(&mut h, Parameter::HysteresisAlpha, 1.1);
        assert_eq!(h.alpha, 1.0);
        h.n = 1.05;
        perturb_hysteresis(&mut h, Parameter::HysteresisN, 0.9);
        assert_eq!(h.n, 1.0);
        perturb_hysteresis(&mut h, Parameter::HysteresisBeta, -0.5);
        assert_eq!(h.beta_per_mm_n, 0.0);
        h.gamma_per_mm_n = 10.0;
        perturb_hysteresis(&mut h, Parameter::HysteresisGamma, -1.0);
        assert!(h.gamma_per_mm_n > 0.0, "{}", h.gamma_per_mm_n);
        h.validate("specimen.hysteresis").unwrap();
        // A linear specimen draws the paper's set: nothing new.
        assert_eq!(
            paper_config().montecarlo_factors(),
            rths_model::config::paper_factors()
        );
    }

    #[test]
    fn case_names_parse_back_and_plus_switches_every_extension() {
        for case in Case::ALL {
            assert_eq!(Case::parse(case.name()).ok(), Some(case));
        }
        assert!(
            Case::parse("ambc++")
                .unwrap_err()
                .to_string()
                .contains("ambc+")
        );
        let mut c = rths_model::config::Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/paper.toml"
        )))
        .unwrap();
        Case::plus(CompensatorKind::Iff).apply(&mut c);
        assert!(c.compensator.spring_estimate.enabled && !c.compensator.force_loop.enabled);
        assert!(c.substructure.coupling.enabled && c.compensator.ambc.robust.enabled);
        Case::paper(CompensatorKind::Ambc).apply(&mut c);
        assert!(!c.compensator.spring_estimate.enabled && !c.compensator.ambc.robust.enabled);
        assert_eq!(c.compensator.kind, CompensatorKind::Ambc);
    }

    #[test]
    fn a_row_of_runs_csv_reads_back_to_the_same_run_whatever_its_values() {
        let base = paper_config();
        let study = MonteCarloStudy {
            n: 3,
            levels_pct: vec![10.0, 30.0],
            half_width: 0.5,
            cases: vec![
                Case::paper(CompensatorKind::None),
                Case::plus(CompensatorKind::Ambc),
            ],
            seed: 7,
            factors: base.montecarlo_factors(),
        };
        let ag = [0.0; 4];
        let runs = MonteCarloRuns::new(&base, &ag, &study);
        assert_eq!(runs.count(), 12);
        let odd = [
            f64::NAN,
            f64::INFINITY,
            -0.0,
            5e-324,
            -f64::INFINITY,
            0.1 + 0.2,
        ];
        for i in 0..runs.count() {
            let (level, sample, factors, kind) = runs.at(i);
            let v = |k: usize| odd[(i + k) % odd.len()];
            let run = MonteCarloRun {
                level_pct: level,
                sample,
                compensator: kind.name(),
                factors: factors.to_vec(),
                seed: 7 + sample as u64,
                diverged_at_tick: (i % 3 == 0).then_some(40 + i),
                realizable: i % 2 == 1,
                peak_x_c_mm: v(0),
                metrics: Metrics {
                    j2_pct: v(1),
                    a2_pct: v(2),
                    tau_d_ms: v(3),
                    fei_amplitude: v(4),
                    snr_db: v(5),
                    j4_pct: v(6),
                },
            };
            let row = runs.row(&run);
            assert!(row.starts_with(&format!("{},", runs.key(i))), "{row}");
            let back = runs.parse(i, &row).unwrap();
            assert_eq!(runs.row(&back), row);
            assert_eq!(back.diverged_at_tick, run.diverged_at_tick);
            assert_eq!(back.metrics.a2_pct.to_bits(), run.metrics.a2_pct.to_bits());
            // The same row is not that of another sample's run.
            assert!(runs.parse((i + 2) % 12, &row).is_err());
        }
    }

    #[test]
    fn stats_of_a_small_set() {
        let s = stat(&[1.0, 2.0, 3.0, 10.0, f64::NAN]);
        assert_eq!((s.mean, s.median), (4.0, 2.5));
        assert!((s.std - ((9.0f64 + 4.0 + 1.0 + 36.0) / 3.0).sqrt()).abs() < 1e-12);
    }
}
