//! A run directory of the three daemons: the merged `summary.json`, and its recovery after a crash.

use crate::error::DaemonError;
use crate::ipc::{Role, StopReason};
use crate::report::{ClockTiming, SafeHold, StageReport, write_json};
use rths_model::config::{Config, RealtimeSection};
use rths_model::numerics::percentiles::Percentiles;
use rths_model::safety::TestState;
use rths_model::tick::virtual_test::{Ending, ground_reader};
use rths_results::samples::{SampleSink, for_each_sample, samples_file};
use rths_results::summary::Summary;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The summary of a run through the three daemons: the offline summary's keys, plus the clock's
/// timing, each stage's compute time and allocations, the settings, the git commit and the kernel.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RealtimeSummary {
    /// What `rths simulate` would say of the same samples.
    #[serde(flatten)]
    pub run: Summary,
    /// The clock's timing: late and skipped ticks, wake-up, ring and round-trip percentiles.
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub clock: Option<ClockTiming>,
    /// The ramp to a safe hold at the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safe_hold: Option<SafeHold>,
    /// Why the test stopped.
    pub stop_reason: StopReason,
    /// The daemon that failed, when one did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub culprit: Option<Role>,
    /// The exit code of the run (run.sh's, the first daemon to fail).
    #[serde(default)]
    pub exit_code: Option<u8>,
    /// The state the test ended in: done after a ramp-out, latched after a fault.
    #[serde(default)]
    pub test_state: Option<TestState>,
    /// Whether every tick of the record ran and was recorded.
    pub complete: bool,
    /// The ticks the test was to run (its record and duration at the config's rate).
    #[serde(default)]
    pub ticks_planned: Option<usize>,
    /// Why not, when it is not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub incomplete_reason: Option<String>,
    /// Each daemon's error, if it had one.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub errors: BTreeMap<Role, String>,
    /// Each stage's compute time per tick, µs.
    pub compute_us: BTreeMap<Role, Percentiles>,
    /// Each loop's heap allocations in steady state.
    pub loop_allocations: BTreeMap<Role, u64>,
    /// The real-time facilities each daemon was refused.
    pub realtime_refused: BTreeMap<Role, Vec<String>>,
    /// The real-time settings of the run.
    pub realtime: RealtimeSection,
    /// The commit the binaries were built from.
    pub git_commit: String,
    /// The kernel release.
    pub kernel: String,
    /// Reports missing from the run directory (a daemon that died).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub missing_reports: Vec<Role>,
    /// Whether the summary was rebuilt by `rths recover`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub recovered: bool,
    /// What `rths recover` found: the rows kept against the ticks the rig applied, a torn row cut,
    /// how the controller ended.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovery: Option<Recovery>,
}

/// What a rebuilt summary knows of the samples the controller took with it when it died.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Recovery {
    /// Whole rows in the samples file: the ticks the rebuilt criteria are over.
    pub rows_kept: u64,
    /// Bytes of a torn last row cut from `samples.csv` (a row the controller was writing when it
    /// died; the rows before it are whole).
    pub torn_bytes_dropped: u64,
    /// Ticks whose command from the controller the rig applied, from plant-sim's report (none
    /// without the report).
    #[serde(default)]
    pub rig_commanded_ticks: Option<u64>,
    /// Ticks the rig applied whose row is not in the file: their samples were still in the
    /// controller's memory (its ring, and the writer's time between drains, 20 ms) when it died.
    #[serde(default)]
    pub rows_lost: Option<u64>,
    /// How the controller ended, as its launcher saw it ("killed by signal 9 (exit 137)", "exit 1"),
    /// or "unknown" when nobody told `rths recover`.
    pub controller_end: String,
}

/// What the launcher of a run knows of how it ended, for `rths recover`.
#[derive(Debug, Clone, Default)]
pub struct RecoverFacts {
    /// Why the run is incomplete, in words.
    pub reason: String,
    /// The daemon that failed first, if known.
    pub culprit: Option<Role>,
    /// The run's exit code (run.sh's), if known.
    pub exit_code: Option<u8>,
    /// The controller's own exit status as a shell reports it (128 + n: killed by signal n).
    pub controller_exit: Option<u8>,
}

/// How [`recover_summary`] went.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// What the summary says of the recovery.
    pub recovery: Recovery,
    /// Planned ticks of the test.
    pub ticks_planned: usize,
}

impl RealtimeSummary {
    /// Sets everything that says how the test ended from `ending`, with `culprit` the daemon that
    /// failed, if one did.
    pub fn with_outcome(mut self, ending: &Ending, culprit: Option<Role>) -> Self {
        self.run.status = ending.status();
        self.complete = ending.is_complete();
        self.test_state = Some(ending.test_state());
        self.exit_code = Some(ending.exit().code());
        self.culprit = match ending {
            Ending::Completed | Ending::Interrupted | Ending::Recovered => None,
            _ => culprit,
        };
        self.recovered = *ending == Ending::Recovered;
        self
    }

    /// The same summary of a run whose samples writer lost `n` samples (it fell seconds behind):
    /// incomplete whenever any was lost.
    pub fn with_lost_samples(mut self, n: u64) -> Self {
        if n > 0 {
            if self.complete {
                self = self.with_outcome(&Ending::Incomplete, None);
            }
            self.complete = false;
            let before = self.incomplete_reason.take();
            self.incomplete_reason = Some(match before {
                Some(r) => format!("{r}; {n} samples lost by the writer"),
                None => format!("{n} samples lost by the writer"),
            });
        }
        self
    }
}

impl RealtimeSummary {
    /// The same summary of a run whose results could not all be written (`error`, the controller's
    /// error in words): incomplete, for that reason.
    pub fn with_write_error(mut self, error: Option<String>) -> Self {
        if let Some(e) = error {
            self = self.with_outcome(&Ending::WriteFailed, Some(Role::Controller));
            self.incomplete_reason = Some(e.clone());
            self.errors.insert(Role::Controller, e);
        }
        self
    }
}

/// Whether `name` is a file a run writes into its directory: samples, summary, config, each
/// daemon's report (`*.json`) and log (`*.log`).
fn is_run_file(name: &str) -> bool {
    is_samples_file(name)
        || name == "config.toml"
        || name.ends_with(".json")
        || name.ends_with(".log")
}

/// Whether `name` is a run's samples file, in either format.
pub fn is_samples_file(name: &str) -> bool {
    name == "samples.csv" || name == "samples.parquet"
}

/// The earlier run's files in `dir` that `keep` selects, the summary first: regular files only,
/// so that a link the user put there on purpose (samples.csv onto another disk) is written through,
/// never taken for results or removed.
pub fn earlier_run_files(dir: &Path, keep: impl Fn(&str) -> bool) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| is_run_file(n) && keep(n))
        .collect();
    names.sort_by_key(|n| (n != "summary.json", !is_samples_file(n), n.clone()));
    names
}

/// Makes `dir` ready for a new run: refused (exit 2) when it holds an earlier run's files selected
/// by `keep`, unless `replace`, which removes them so that nothing old is left beside new results.
pub fn claim_run_dir(
    dir: &Path,
    replace: bool,
    keep: impl Fn(&str) -> bool,
) -> Result<(), DaemonError> {
    let earlier = earlier_run_files(dir, keep);
    match earlier.first() {
        None => Ok(()),
        Some(file) if !replace => Err(DaemonError::RunDirInUse {
            dir: dir.to_path_buf(),
            file: file.clone(),
        }),
        Some(_) => earlier.iter().try_for_each(|f| {
            std::fs::remove_file(dir.join(f))
                .map_err(DaemonError::io(format!("remove {}", dir.join(f).display())))
        }),
    }
}

/// Reads the report of daemon `role` from a run directory, if it is there and readable.
pub fn read_report(dir: &Path, role: Role) -> Option<StageReport> {
    let text = std::fs::read_to_string(dir.join(format!("{}.json", role.name()))).ok()?;
    serde_json::from_str(&text).ok()
}

/// The summary of a run through the three daemons, merged from `base` and the reports in `dir`.
pub fn realtime_summary(
    base: &Summary,
    config: &Config,
    dir: &Path,
    (reason, culprit): (StopReason, Option<Role>),
    total_ticks: usize,
    git_commit: &str,
    kernel: &str,
) -> RealtimeSummary {
    let ending = reason.ending(base.ticks as u64, total_ticks as u64);
    let mut run = base.clone();
    // The prediction `rths predict` made before the daemons started (run.sh writes it there).
    if run.prediction.is_none() {
        run.prediction = std::fs::read_to_string(dir.join("prediction.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
    }
    let before = std::mem::take(&mut run.warnings);
    run.gather_warnings(&before);
    let mut s = RealtimeSummary {
        run,
        clock: None,
        safe_hold: None,
        stop_reason: reason,
        culprit: None,
        exit_code: None,
        test_state: None,
        complete: false,
        ticks_planned: Some(total_ticks),
        incomplete_reason: None,
        errors: BTreeMap::new(),
        compute_us: BTreeMap::new(),
        loop_allocations: BTreeMap::new(),
        realtime_refused: BTreeMap::new(),
        realtime: config.realtime.clone(),
        git_commit: git_commit.into(),
        kernel: kernel.into(),
        missing_reports: Vec::new(),
        recovered: false,
        recovery: None,
    };
    for role in Role::ALL {
        let Some(report) = read_report(dir, role) else {
            s.missing_reports.push(role);
            continue;
        };
        s.compute_us.insert(role, report.compute_us);
        s.loop_allocations.insert(role, report.loop_allocations);
        s.realtime_refused.insert(role, report.realtime_refused);
        if let Some(e) = report.error {
            s.errors.insert(role, e);
        }
        if role == Role::PlantSim {
            s.safe_hold = report.safe_hold;
            s.clock = report.clock.map(|c| c.timing);
        }
    }
    let mut s = s.with_outcome(&ending, culprit);
    if !s.complete {
        s.incomplete_reason = Some(format!(
            "{}: {} of {total_ticks} ticks recorded",
            reason.name(),
            base.ticks
        ));
    }
    if let Some(h) = s.safe_hold.as_ref().filter(|h| !h.complete) {
        let said = ramp_incomplete(h, s.errors.get(&Role::PlantSim));
        s.errors.insert(Role::PlantSim, said);
    }
    s
}

/// What a summary says of a ramp to the safe hold that did not run all its ticks, after
/// plant-sim's own error if it had one.
fn ramp_incomplete(h: &SafeHold, error: Option<&String>) -> String {
    let said = format!(
        "the ramp to the safe hold did not complete: {} of {} ticks{} (the rig may not be at the \
         hold)",
        h.ramp_ticks,
        h.planned_ticks,
        h.failure
            .as_ref()
            .map_or(String::new(), |f| format!(", ended by {f}"))
    );
    match error {
        Some(e) => format!("{e}; {said}"),
        None => said,
    }
}

/// Cuts a CSV samples file back to its last whole row (a controller killed mid-write leaves a
/// torn one); returns the bytes dropped. A Parquet file is left as it is (its reader keeps the whole
/// row groups).
fn cut_torn_row(path: &Path) -> Result<u64, DaemonError> {
    if rths_results::samples::is_parquet(path) {
        return Ok(0);
    }
    let what = || format!("cut the torn last row of {}", path.display());
    let before = std::fs::metadata(path)
        .map_err(DaemonError::io(what()))?
        .len();
    rths_results::samples::truncate_csv_to_whole_rows(path).map_err(DaemonError::io(what()))?;
    let after = std::fs::metadata(path)
        .map_err(DaemonError::io(what()))?
        .len();
    Ok(before - after)
}

/// How the controller ended, in words, from its exit status as a shell reports it.
fn controller_end(status: Option<u8>) -> String {
    match status {
        None => "unknown".into(),
        Some(s) if s > 128 => format!("killed by signal {} (exit {s})", s - 128),
        Some(s) => format!("exit {s}"),
    }
}

/// Rebuilds `summary.json` for a run whose controller died before writing it: the criteria over the
/// samples that reached `samples.csv` (cut back to its last whole row first) or `samples.parquet`
/// (its whole row groups), the reports that exist, marked incomplete with `facts.reason`; the
/// culprit and exit code the launcher gives (none, not a guess, without them), and the ticks the
/// rig applied that have no row. What an earlier summary of the run said and the samples cannot
/// (the SNR needs the noise-free force, the commit the binaries were built from) is kept.
pub fn recover_summary(
    dir: &Path,
    config: &Config,
    facts: &RecoverFacts,
) -> Result<Recovered, DaemonError> {
    let file = samples_file(dir);
    let torn = cut_torn_row(&file)?;
    let mut sink = SampleSink::new(config, None);
    for_each_sample(&file, |s| {
        let _ = sink.push(s); // writing to no file cannot fail
    })
    .map_err(|e| DaemonError::Io {
        what: "recover the run".into(),
        source: std::io::Error::other(e),
    })?;
    let assessment = sink.finish_unwritten();
    let n = assessment.evaluation.ticks;
    let total = ground_reader(config)?.ticks();
    let base = Summary::of(config, &assessment, Ending::Completed, None, f64::NAN);
    let git = std::env::var("RTHS_GIT_COMMIT").unwrap_or_else(|_| "unknown".into());
    let mut s = realtime_summary(
        &base,
        config,
        dir,
        (StopReason::PeerFailed, None),
        total,
        &git,
        "unknown",
    )
    .with_outcome(&Ending::Recovered, None);
    // Only what the launcher saw: a code made up here would contradict run.sh's.
    s.culprit = facts.culprit;
    s.exit_code = facts.exit_code;
    let commanded = read_report(dir, Role::PlantSim)
        .map(|r| r.clock.and_then(|c| c.commanded_ticks).unwrap_or(r.ticks));
    let recovery = Recovery {
        rows_kept: n as u64,
        torn_bytes_dropped: torn,
        rig_commanded_ticks: commanded,
        rows_lost: commanded.map(|m| m.saturating_sub(n as u64)),
        controller_end: controller_end(facts.controller_exit),
    };
    let mut reason = format!("{}; {n} of {total} ticks recorded", facts.reason);
    if let (Some(m), Some(lost)) = (recovery.rig_commanded_ticks, recovery.rows_lost) {
        reason += &format!(
            "; the rig applied {m} commanded ticks, {lost} of them without a row (in the \
             controller's memory when it died)"
        );
    }
    if torn > 0 {
        reason += &format!("; a torn last row of {torn} bytes cut");
    }
    s.incomplete_reason = Some(reason);
    s.recovery = Some(recovery.clone());
    if !dir.join("config.toml").exists() {
        std::fs::write(dir.join("config.toml"), config.to_toml())
            .map_err(DaemonError::io("write config.toml"))?;
    }
    let path = dir.join("summary.json");
    let mut value = serde_json::to_value(&s).map_err(|e| DaemonError::Io {
        what: "serialise summary.json".into(),
        source: e.into(),
    })?;
    let earlier = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    if let (Some(serde_json::Value::Object(old)), serde_json::Value::Object(new)) =
        (earlier, &mut value)
    {
        for (key, v) in old {
            let unknown = match new.get(&key) {
                None | Some(serde_json::Value::Null) => true,
                Some(serde_json::Value::String(s)) => s == "unknown",
                Some(_) => false,
            };
            if unknown {
                new.insert(key, v);
            }
        }
    }
    write_json(&path, &value)?;
    Ok(Recovered {
        recovery,
        ticks_planned: total,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rths_results::summary::Status;

    /// A summary of no ticks of the paper's config, with no reports beside it.
    fn summary() -> RealtimeSummary {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper.toml");
        let c = Config::load(&path).expect("configs/paper.toml loads");
        let assessment = SampleSink::new(&c, None).finish_unwritten();
        let base = Summary::of(&c, &assessment, Ending::Completed, None, f64::NAN);
        let nowhere = Path::new("/nonexistent/run");
        realtime_summary(&base, &c, nowhere, (StopReason::Completed, None), 0, "", "")
    }

    #[test]
    fn every_stop_reason_travels_as_its_ending_and_back() {
        use strum::IntoEnumIterator;
        for reason in StopReason::iter() {
            for (ticks, total) in [(10, 10), (7, 10)] {
                let e = reason.ending(ticks, total);
                assert_eq!(StopReason::of(&e), reason, "{reason:?} → {e:?}");
                assert_eq!(
                    e.is_complete(),
                    reason == StopReason::Completed && ticks == total,
                    "{reason:?}"
                );
                // The ring's fault flag and the ending's agree, so the loop's final state and the
                // summary's cannot differ.
                assert_eq!(e.is_fault(), reason.is_fault(), "{reason:?}");
                let s = summary().with_outcome(&e, Some(Role::PlantSim));
                assert_eq!(s.complete, e.is_complete());
                assert_eq!(s.exit_code, Some(e.exit().code()));
                assert_eq!(
                    s.culprit.is_some(),
                    !e.is_complete() && reason != StopReason::Interrupted
                );
            }
        }
        let recovered = summary().with_outcome(&Ending::Recovered, None);
        assert_eq!(recovered.run.status, Status::Incomplete);
        assert_eq!(recovered.test_state, Some(TestState::Latched));
        assert!(recovered.recovered);
    }
}
