//! The RTHS benchmark study (Silva et al. 2020; docs/model.md §8): for each building case and record,
//! the nominal plant and N perturbed ones (β1, β2, a3, k_e drawn normal with the benchmark's σ, each
//! from its own seed), every compensator on the same plants, scored by J1-J9, with the realizability
//! verdict of every run; in parallel, reproducible.

use crate::StudiesError;
use crate::cluster::{NotRow, Runs, Workers, after_key, flag};
use rths_model::config::{CompensatorKind, Config};
use rths_model::silva2020::{Criteria, PlantParameters};
use rths_model::tick::virtual_rig;
use rths_model::tick::virtual_test::{Ending, run_each};
use rths_results::samples::SampleSink;
use serde::Serialize;
use std::fmt::Write as _;

/// The plant of a run: the nominal one, or perturbed draw `i` (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Plant {
    /// The benchmark's nominal transfer system.
    Nominal,
    /// Perturbed draw i, 1…N.
    Perturbed(usize),
}

/// The seed of a study's perturbed plant `i` and of its sensor noise: seed·1000 + i, so that the
/// plants of seed s are not those of seed s+1.
pub fn plant_seed(seed: u64, i: usize) -> u64 {
    seed.wrapping_mul(1000).wrapping_add(i as u64)
}

/// The config of `base` with the plant `p` in the rig; the specimen's k_e and c_e go into the
/// numerical substructure too (the benchmark partitions with the drawn specimen, so the hybrid
/// truth stays the case's reference structure).
pub fn with_plant(base: &Config, p: &PlantParameters) -> Config {
    let mut c = base.clone();
    let a = &mut c.actuator;
    a.beta1_per_s = p.beta1_per_s;
    a.beta2_per_s2 = p.beta2_per_s2;
    a.a3_per_s = p.a3_per_s;
    let s = &p.specimen;
    c.specimen.stiffness_kn_per_mm = s.stiffness_kn_per_mm;
    c.specimen.damping_kn_s_per_mm = s.damping_kn_s_per_mm;
    c.substructure.specimen_stiffness_kn_per_mm = s.stiffness_kn_per_mm;
    c.substructure.specimen_damping_kn_s_per_mm = s.damping_kn_s_per_mm;
    c
}

/// What a study runs.
#[derive(Debug, Clone)]
pub struct BenchmarkStudy {
    /// Perturbed plants per case and record.
    pub n: usize,
    /// The compensators, each on the same plants.
    pub compensators: Vec<CompensatorKind>,
    /// Seed of the plants and the noise.
    pub seed: u64,
}

/// One (case, record) of the study: its base config (the case's, with the record) and ground motion.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The building case, 1…4.
    pub case: u8,
    /// The record's name.
    pub record: String,
    /// The config: the case's, the record set.
    pub config: Config,
    /// The ground motion on the tick grid, mm/s².
    pub ag: Vec<f64>,
}

/// One run's result.
#[derive(Debug, Clone, Serialize)]
pub struct BenchmarkRun {
    /// Building case.
    pub case: u8,
    /// Record name.
    pub record: String,
    /// Compensator.
    pub compensator: &'static str,
    /// The plant.
    pub plant: Plant,
    /// The plant's β1, β2, a3 and k_e (1/s, 1/s², 1/s, kN/mm).
    pub parameters: [f64; 4],
    /// Noise seed.
    pub seed: u64,
    /// completed, diverged, rig fault, tripped, …
    pub status: String,
    /// Ticks that ran.
    pub ticks: usize,
    /// J1-J9 over those ticks.
    pub criteria: Criteria,
    /// Whether the commands and forces fit the converter and the actuator.
    pub realizable: bool,
    /// Why (or why not).
    pub reason: String,
    /// Commands beyond the converter's range.
    pub clipped_ticks: u64,
    /// Peak measured force, kN.
    pub peak_force_kn: f64,
}

/// Minimum, maximum, mean and sample standard deviation of one criterion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Mean.
    pub mean: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
    /// Sample standard deviation (0 for one value).
    pub std: f64,
}

/// The spread of the finite values of `v` (NaN everywhere when there are none): the mean and
/// standard deviation of [`crate::montecarlo::stat`], with the extremes.
pub fn spread(v: &[f64]) -> Spread {
    let crate::montecarlo::Stat { mean, std, .. } = crate::montecarlo::stat(v);
    let finite = || v.iter().copied().filter(|x| x.is_finite());
    // Folded from NaN, which f64::min and max pass over: NaN only when there is no finite value.
    Spread {
        mean,
        min: finite().fold(f64::NAN, f64::min),
        max: finite().fold(f64::NAN, f64::max),
        std,
    }
}

/// One row of the table: a compensator on a case and record.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Building case.
    pub case: u8,
    /// Record name.
    pub record: String,
    /// Compensator.
    pub compensator: &'static str,
    /// J1-J9 of the nominal plant (None when it did not complete).
    pub nominal: Option<[f64; 9]>,
    /// Whether the nominal run was realizable.
    pub nominal_realizable: bool,
    /// J1-J9 over the completed perturbed runs.
    pub perturbed: [Spread; 9],
    /// Perturbed runs that completed.
    pub completed: usize,
    /// Perturbed runs in all.
    pub runs: usize,
    /// Perturbed runs whose commands and forces were realizable.
    pub realizable: usize,
}

/// A finished study.
#[derive(Debug, Clone, Serialize)]
pub struct BenchmarkStudyResult {
    /// Perturbed plants per case and record.
    pub n: usize,
    /// Seed.
    pub seed: u64,
    /// The table.
    pub table: Vec<Row>,
    /// Every run.
    pub runs: Vec<BenchmarkRun>,
}

/// Runs one plant of one scenario with one compensator, scored to its end or its stop.
pub fn run_one(
    sc: &Scenario,
    plant: Plant,
    p: &PlantParameters,
    kind: CompensatorKind,
    seed: u64,
) -> BenchmarkRun {
    let mut c = with_plant(&sc.config, p);
    c.compensator.kind = kind;
    // A study scores every run to its end (or divergence); the live test's trips are off.
    c.rig.envelope.enabled = false;
    c.health.enabled = false;
    c.test.seed = seed;
    let mut sink = SampleSink::new(&c, None);
    let ag = &sc.ag;
    let (outcome, _) = run_each(
        &c,
        virtual_rig(&c),
        ag.len(),
        |k| ag[k as usize],
        |s| sink.push(s).is_ok(),
    );
    let ticks = sink.ticks();
    let assessment = sink.finish_unwritten();
    let status: &str = match outcome {
        Ending::Completed => "completed",
        Ending::Diverged { .. } => "diverged",
        Ending::RigFault { .. } => "rig fault",
        Ending::EnvelopeTrip(_) | Ending::HealthTrip(_) => "tripped",
        other => other.status().into(),
    };
    let mut verdict = assessment.realizability;
    if status != "completed" {
        verdict = verdict.stopped(status);
    }
    let nan = Criteria {
        j1_ms: f64::NAN,
        j2_pct: f64::NAN,
        j3_pct: f64::NAN,
        j4_floor1_nrms_pct: f64::NAN,
        j5_pct: f64::NAN,
        j6_pct: f64::NAN,
        j7_pct: f64::NAN,
        j8_pct: f64::NAN,
        j9_pct: f64::NAN,
    };
    BenchmarkRun {
        case: sc.case,
        record: sc.record.clone(),
        compensator: kind.name(),
        plant,
        parameters: [
            p.beta1_per_s,
            p.beta2_per_s2,
            p.a3_per_s,
            p.specimen.stiffness_kn_per_mm,
        ],
        seed,
        status: status.to_string(),
        ticks,
        criteria: assessment.benchmark.unwrap_or(nan),
        realizable: verdict.realizable,
        reason: verdict.reason,
        clipped_ticks: verdict.clipped_ticks,
        peak_force_kn: verdict.peak_force_kn,
    }
}

/// The runs of a study: for each scenario and compensator the nominal plant, then draws 1…N, in
/// that order.
pub struct BenchmarkRuns<'a> {
    scenarios: &'a [Scenario],
    study: &'a BenchmarkStudy,
}

impl<'a> BenchmarkRuns<'a> {
    /// The runs of `study` over `scenarios`.
    pub fn new(scenarios: &'a [Scenario], study: &'a BenchmarkStudy) -> Self {
        BenchmarkRuns { scenarios, study }
    }

    /// Run `i`: its scenario, compensator, plant, the plant's parameters and the seed.
    fn at(&self, i: usize) -> (&Scenario, CompensatorKind, Plant, PlantParameters, u64) {
        let plants = self.study.n + 1;
        let per_scenario = plants * self.study.compensators.len();
        let sc = &self.scenarios[i / per_scenario];
        let kind = self.study.compensators[i % per_scenario / plants];
        let (plant, p) = match i % plants {
            0 => (Plant::Nominal, PlantParameters::nominal()),
            k => (
                Plant::Perturbed(k),
                PlantParameters::perturbed(plant_seed(self.study.seed, k)),
            ),
        };
        (sc, kind, plant, p, plant_seed(self.study.seed, i % plants))
    }
}

/// A plant's name in runs.csv: `nominal`, or the draw's number.
fn plant_name(p: Plant) -> String {
    match p {
        Plant::Nominal => "nominal".to_string(),
        Plant::Perturbed(i) => i.to_string(),
    }
}

/// runs.csv's header.
const CSV_HEADER: &str = "case,record,compensator,plant,beta1_per_s,beta2_per_s2,a3_per_s,ke_kn_per_mm,seed,status,ticks,j1_ms,j2_pct,j3_pct,j4_floor1_nrms_pct,j5_pct,j6_pct,j7_pct,j8_pct,j9_pct,realizable,clipped_ticks,peak_force_kn,reason";

impl Runs for BenchmarkRuns<'_> {
    type Run = BenchmarkRun;

    fn count(&self) -> usize {
        self.scenarios.len() * self.study.compensators.len() * (self.study.n + 1)
    }

    fn run(&self, i: usize) -> BenchmarkRun {
        let (sc, kind, plant, p, seed) = self.at(i);
        run_one(sc, plant, &p, kind, seed)
    }

    fn header(&self) -> String {
        CSV_HEADER.to_string()
    }

    fn key(&self, i: usize) -> String {
        let (sc, kind, plant, _, _) = self.at(i);
        format!(
            "{},{},{},{}",
            sc.case,
            sc.record,
            kind.name(),
            plant_name(plant)
        )
    }

    fn describe(&self, i: usize) -> String {
        let (sc, kind, plant, _, _) = self.at(i);
        format!(
            "case {}, {}, {}, {} plant",
            sc.case,
            sc.record,
            kind.name(),
            plant_name(plant)
        )
    }

    fn row(&self, r: &BenchmarkRun) -> String {
        r.csv_row()
    }

    fn parse(&self, i: usize, row: &str) -> Result<BenchmarkRun, NotRow> {
        let (sc, kind, plant, p, seed) = self.at(i);
        let key = self.key(i);
        let rest = after_key(row, &key)?;
        // The reason, last, is quoted (it may hold commas).
        let (rest, reason) = rest
            .split_once(",\"")
            .and_then(|(a, b)| Some((a, b.strip_suffix('"')?)))
            .ok_or_else(|| NotRow("no quoted reason at its end".into()))?;
        let cols: Vec<&str> = rest.split(',').collect();
        if cols.len() != 19 {
            return Err(NotRow(format!(
                "{} columns between its name and its reason, not 19",
                cols.len()
            )));
        }
        let num = |j: usize| -> Result<f64, NotRow> {
            cols[j]
                .parse::<f64>()
                .map_err(|_| NotRow(format!("column {} is {:?}, not a number", j + 5, cols[j])))
        };
        let int = |j: usize| -> Result<u64, NotRow> {
            cols[j]
                .parse::<u64>()
                .map_err(|_| NotRow(format!("column {} is {:?}, not a count", j + 5, cols[j])))
        };
        let parameters = [
            p.beta1_per_s,
            p.beta2_per_s2,
            p.a3_per_s,
            p.specimen.stiffness_kn_per_mm,
        ];
        for (j, v) in parameters.iter().enumerate() {
            if num(j)?.to_bits() != v.to_bits() {
                return Err(NotRow(
                    "its plant is not this study's draw (another seed?)".into(),
                ));
            }
        }
        if int(4)? != seed {
            return Err(NotRow(format!("its seed {} is not this study's", cols[4])));
        }
        let mut j = [0.0; 9];
        for (k, v) in j.iter_mut().enumerate() {
            *v = num(7 + k)?;
        }
        let realizable = flag(cols[16], "realizable")?;
        Ok(BenchmarkRun {
            case: sc.case,
            record: sc.record.clone(),
            compensator: kind.name(),
            plant,
            parameters,
            seed,
            status: cols[5].to_string(),
            ticks: int(6)? as usize,
            criteria: Criteria {
                j1_ms: j[0],
                j2_pct: j[1],
                j3_pct: j[2],
                j4_floor1_nrms_pct: j[3],
                j5_pct: j[4],
                j6_pct: j[5],
                j7_pct: j[6],
                j8_pct: j[7],
                j9_pct: j[8],
            },
            realizable,
            reason: reason.replace("\"\"", "\""),
            clipped_ticks: int(17)?,
            peak_force_kn: num(18)?,
        })
    }
}

/// Runs a study over `scenarios` on `jobs` threads of this machine, nothing kept on the way;
/// `progress` is called once per finished run. The result does not depend on `jobs`: every run has
/// its own seed and the runs keep a fixed order.
pub fn run_study(
    scenarios: &[Scenario],
    study: &BenchmarkStudy,
    jobs: usize,
    progress: &(dyn Fn() + Sync),
) -> Result<BenchmarkStudyResult, StudiesError> {
    let runs = BenchmarkRuns::new(scenarios, study);
    let all = Workers::threads(jobs)?.run_all(&runs, Vec::new(), None, progress)?;
    Ok(summarise(scenarios, study, all.unwrap_or_default()))
}

/// The study's table from its runs (in the order of [`BenchmarkRuns`]).
pub fn summarise(
    scenarios: &[Scenario],
    study: &BenchmarkStudy,
    runs: Vec<BenchmarkRun>,
) -> BenchmarkStudyResult {
    let mut table = Vec::new();
    for sc in scenarios {
        for &kind in &study.compensators {
            let of = |r: &&BenchmarkRun| {
                r.case == sc.case && r.record == sc.record && r.compensator == kind.name()
            };
            let nominal = runs.iter().filter(of).find(|r| r.plant == Plant::Nominal);
            let perturbed: Vec<&BenchmarkRun> = runs
                .iter()
                .filter(of)
                .filter(|r| r.plant != Plant::Nominal)
                .collect();
            let done: Vec<&&BenchmarkRun> = perturbed
                .iter()
                .filter(|r| r.status == "completed")
                .collect();
            let per = std::array::from_fn(|j| {
                spread(
                    &done
                        .iter()
                        .map(|r| r.criteria.values()[j])
                        .collect::<Vec<_>>(),
                )
            });
            table.push(Row {
                case: sc.case,
                record: sc.record.clone(),
                compensator: kind.name(),
                nominal: nominal
                    .filter(|r| r.status == "completed")
                    .map(|r| r.criteria.values()),
                nominal_realizable: nominal.is_some_and(|r| r.realizable),
                perturbed: per,
                completed: done.len(),
                runs: perturbed.len(),
                realizable: perturbed.iter().filter(|r| r.realizable).count(),
            });
        }
    }
    BenchmarkStudyResult {
        n: study.n,
        seed: study.seed,
        table,
        runs,
    }
}

/// One statistic of a [`Spread`].
type SpreadField = fn(&Spread) -> f64;

/// A criterion in a table cell, to the benchmark's rounding (0.1 ms, 0.01 %).
fn cell(v: f64, j: usize) -> String {
    match (v.is_finite(), j) {
        (false, _) => "–".into(),
        (true, 0) => format!("{v:.1}"),
        (true, _) => format!("{v:.2}"),
    }
}

impl BenchmarkStudyResult {
    /// The table as Markdown: per case and record, each compensator's nominal run and the mean,
    /// std, min and max over the completed perturbed runs.
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let _ = writeln!(
            md,
            "J1 in ms, J2-J9 in %; the nominal plant and {} perturbed plants (seed {}), each with its \
             realizability verdict (converter range, 8.9 kN actuator capacity).\n",
            self.n, self.seed
        );
        let mut last = None;
        for r in &self.table {
            if last != Some((r.case, &r.record)) {
                let _ = writeln!(md, "\n### Case {}, {}\n", r.case, r.record);
                let _ = writeln!(
                    md,
                    "| compensator | plant | J1 | J2 | J3 | J4 | J5 | J6 | J7 | J8 | J9 | realizable |"
                );
                let _ = writeln!(md, "|---|---|{}", "---:|".repeat(9) + "---|");
                last = Some((r.case, &r.record));
            }
            let nominal = match &r.nominal {
                Some(v) => (0..9)
                    .map(|j| cell(v[j], j))
                    .collect::<Vec<_>>()
                    .join(" | "),
                None => ["diverged"; 9].join(" | "),
            };
            let _ = writeln!(
                md,
                "| {} | nominal | {nominal} | {} |",
                r.compensator,
                if r.nominal_realizable { "yes" } else { "no" }
            );
            let rows: [(&str, SpreadField); 4] = [
                ("mean", |s| s.mean),
                ("std", |s| s.std),
                ("min", |s| s.min),
                ("max", |s| s.max),
            ];
            for (name, f) in rows {
                let vals = (0..9)
                    .map(|j| cell(f(&r.perturbed[j]), j))
                    .collect::<Vec<_>>()
                    .join(" | ");
                let tail = if name == "mean" {
                    format!("{} of {} ({} completed)", r.realizable, r.runs, r.completed)
                } else {
                    String::new()
                };
                let _ = writeln!(
                    md,
                    "| {} | {name} of {} | {vals} | {tail} |",
                    r.compensator, r.completed
                );
            }
        }
        md
    }

    /// Every run as CSV, one line each.
    pub fn runs_csv(&self) -> String {
        let mut s = format!("{CSV_HEADER}\n");
        for r in &self.runs {
            s += &r.csv_row();
            s.push('\n');
        }
        s
    }
}

impl BenchmarkRun {
    /// The run's row of runs.csv (no newline): the reason last, quoted.
    pub fn csv_row(&self) -> String {
        let p = self.parameters;
        let j = self.criteria.values();
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"",
            self.case,
            self.record,
            self.compensator,
            plant_name(self.plant),
            p[0],
            p[1],
            p[2],
            p[3],
            self.seed,
            self.status,
            self.ticks,
            j[0],
            j[1],
            j[2],
            j[3],
            j[4],
            j[5],
            j[6],
            j[7],
            j[8],
            self.realizable,
            self.clipped_ticks,
            self.peak_force_kn,
            self.reason.replace('"', "\"\"")
        )
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn spread_of_a_small_set_ignores_what_is_not_finite() {
        let s = spread(&[1.0, 2.0, 3.0, 10.0, f64::NAN]);
        assert_eq!((s.mean, s.min, s.max), (4.0, 1.0, 10.0));
        assert!((s.std - ((9.0f64 + 4.0 + 1.0 + 36.0) / 3.0).sqrt()).abs() < 1e-12);
        assert!(spread(&[f64::NAN]).mean.is_nan());
    }

    fn case1() -> Config {
        Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/benchmark-case1.toml"
        )))
        .unwrap()
    }

    #[test]
    fn a_row_of_runs_csv_reads_back_to_the_same_run_whatever_its_values() {
        let c = case1();
        // A record named with a comma and a quote, and a reason with both.
        let sc = [Scenario {
            case: 1,
            record: "el centro, \"ns\"".into(),
            config: c,
            ag: vec![0.0; 8],
        }];
        let study = BenchmarkStudy {
            n: 2,
            compensators: vec![CompensatorKind::Iff, CompensatorKind::Ambc],
            seed: 3,
        };
        let runs = BenchmarkRuns::new(&sc, &study);
        assert_eq!(runs.count(), 6);
        for i in 0..runs.count() {
            let (_, kind, plant, p, seed) = runs.at(i);
            let odd = [
                f64::NAN,
                f64::INFINITY,
                -0.0,
                1e-300,
                -f64::INFINITY,
                0.1 + 0.2,
            ];
            let v = |k: usize| odd[(i + k) % odd.len()];
            let run = BenchmarkRun {
                case: 1,
                record: sc[0].record.clone(),
                compensator: kind.name(),
                plant,
                parameters: [
                    p.beta1_per_s,
                    p.beta2_per_s2,
                    p.a3_per_s,
                    p.specimen.stiffness_kn_per_mm,
                ],
                seed,
                status: "rig fault".into(),
                ticks: 17 + i,
                criteria: Criteria {
                    j1_ms: v(0),
                    j2_pct: v(1),
                    j3_pct: v(2),
                    j4_floor1_nrms_pct: v(3),
                    j5_pct: v(4),
                    j6_pct: v(5),
                    j7_pct: v(6),
                    j8_pct: v(7),
                    j9_pct: v(8),
                },
                realizable: i % 2 == 0,
                reason: format!("peak 9.1 kN, beyond \"capacity\" ({i})"),
                clipped_ticks: 3,
                peak_force_kn: v(9),
            };
            let row = runs.row(&run);
            assert!(row.starts_with(&format!("{},", runs.key(i))), "{row}");
            let back = runs.parse(i, &row).unwrap();
            assert_eq!(runs.row(&back), row);
            assert_eq!(back.reason, run.reason);
            assert_eq!(
                back.criteria.j3_pct.to_bits(),
                run.criteria.j3_pct.to_bits()
            );
            // Another run's row is not this run's, nor one with another plant.
            assert!(runs.parse((i + 1) % 6, &row).is_err());
        }
    }

    #[test]
    fn a_study_gives_the_same_table_on_any_number_of_threads_and_scores_every_plant() {
        let mut c = case1();
        c.test.duration_s = Some(7.0);
        let ag = rths_model::tick::virtual_test::ground_motion(&c).unwrap();
        let sc = [Scenario {
            case: 1,
            record: "elcentro".into(),
            config: c,
            ag,
        }];
        let study = BenchmarkStudy {
            n: 2,
            compensators: vec![CompensatorKind::None, CompensatorKind::Iff],
            seed: 5,
        };
        let one = run_study(&sc, &study, 1, &|| ()).unwrap();
        let two = run_study(&sc, &study, 2, &|| ()).unwrap();
        assert_eq!(one.runs.len(), 6);
        for (a, b) in one.runs.iter().zip(&two.runs) {
            assert_eq!(a.criteria, b.criteria);
        }
        // The perturbed plants differ from the nominal one and from each other.
        let p: Vec<[f64; 4]> = one.runs[..3].iter().map(|r| r.parameters).collect();
        assert!(p[0] != p[1] && p[1] != p[2]);
        // IFF tracks better than nothing on every plant.
        for (none, iff) in one.runs[..3].iter().zip(&one.runs[3..]) {
            assert!(
                iff.criteria.j2_pct < none.criteria.j2_pct,
                "{none:?} {iff:?}"
            );
            assert!(iff.criteria.j1_ms < none.criteria.j1_ms);
        }
        let md = one.markdown();
        assert!(
            md.contains("| iff | nominal |") && md.contains("| none | max of "),
            "{md}"
        );
        assert_eq!(one.runs_csv().lines().count(), 7);
        assert_eq!(one.table[1].runs, 2);
    }

    #[test]
    fn a_plant_goes_into_the_rig_and_the_partition_alike() {
        let base = case1();
        let p = PlantParameters::perturbed(plant_seed(0, 3));
        let c = with_plant(&base, &p);
        let back = PlantParameters::of_config(&c);
        assert_eq!(back.beta1_per_s, p.beta1_per_s);
        assert_eq!(back.beta2_per_s2, p.beta2_per_s2);
        assert_eq!(back.a3_per_s, p.a3_per_s);
        assert_eq!(
            back.specimen.stiffness_kn_per_mm,
            p.specimen.stiffness_kn_per_mm
        );
        assert_eq!(
            back.specimen.damping_kn_s_per_mm,
            p.specimen.damping_kn_s_per_mm
        );
        assert!(
            (back.specimen.mass_kn_s2_per_mm / p.specimen.mass_kn_s2_per_mm - 1.0).abs() < 1e-12
        );
        assert_eq!(
            c.substructure.specimen_stiffness_kn_per_mm,
            p.specimen.stiffness_kn_per_mm
        );
        // The nominal plant is the config's own (to the config's printed digits).
        let nominal = PlantParameters::of_config(&base);
        let want = PlantParameters::nominal();
        assert!((nominal.a1_beta0 / want.a1_beta0 - 1.0).abs() < 1e-12);
        assert!(
            (nominal.specimen.damping_kn_s_per_mm / want.specimen.damping_kn_s_per_mm - 1.0).abs()
                < 1e-12
        );
        assert_ne!(plant_seed(0, 1), plant_seed(1, 1));
    }
}
