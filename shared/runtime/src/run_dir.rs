//! A run directory of the three daemons: the merged `summary.json`, and its recovery after a crash.

use crate::daemon::{ClockReport, SafeHold, StageReport, write_json};
use crate::error::DaemonError;
use crate::ipc::{Role, StopReason};
use rths_model::config::{Config, RealtimeSection};
use rths_model::output::{SampleSink, Status, Summary, for_each_sample};
use rths_model::percentiles::Percentiles;
use rths_model::safety::TestState;
use rths_model::simulation::{Outcome, ground_reader};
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
    pub clock: Option<ClockSummary>,
    /// The ramp to a safe hold at the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safe_hold: Option<SafeHold>,
    /// Why the test stopped.
    pub stop_reason: StopReason,
    /// The state the test ended in, as plant-sim saw it.
    #[serde(default)]
    pub test_state: Option<TestState>,
    /// Whether every tick of the record ran and was recorded.
    pub complete: bool,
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
}

/// The clock's timing in a summary (plant-sim's [`ClockReport`] without what the summary has already).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ClockSummary {
    /// Tick slots of the wall clock from the first tick to the last (executed + skipped).
    pub expected_ticks: u64,
    /// Ticks whose command came after the next slot started, or never (hold).
    pub late_ticks: u64,
    /// Tick slots that passed without a tick.
    pub skipped_ticks: u64,
    /// Longest run of consecutive late ticks.
    pub max_consecutive_misses: u64,
    /// Wake-up lateness t_wake - t_slot, µs.
    pub wake_us: Percentiles,
    /// Ring closure t_command - t_slot, µs.
    pub ring_us: Percentiles,
    /// Round trip t_command - t_measurement_sent, µs.
    pub round_trip_us: Percentiles,
    /// UDP rig: command sent → its reading taken, µs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig_round_trip_us: Option<Percentiles>,
    /// UDP rig: datagrams dropped as not this test's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig_refused_datagrams: Option<u64>,
}

impl From<ClockReport> for ClockSummary {
    fn from(c: ClockReport) -> Self {
        ClockSummary {
            expected_ticks: c.expected_ticks,
            late_ticks: c.late_ticks,
            skipped_ticks: c.skipped_ticks,
            max_consecutive_misses: c.max_consecutive_misses,
            wake_us: c.wake_us,
            ring_us: c.ring_us,
            round_trip_us: c.round_trip_us,
            rig_round_trip_us: c.rig_round_trip_us,
            rig_refused_datagrams: c.rig_refused_datagrams,
        }
    }
}

impl RealtimeSummary {
    /// The same summary of a run whose samples writer lost `n` samples (it fell seconds behind):
    /// incomplete whenever any was lost.
    pub fn with_lost_samples(mut self, n: u64) -> Self {
        if n > 0 {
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
    reason: StopReason,
    total_ticks: usize,
    git_commit: &str,
    kernel: &str,
) -> RealtimeSummary {
    let mut s = RealtimeSummary {
        run: base.clone(),
        clock: None,
        safe_hold: None,
        stop_reason: reason,
        test_state: None,
        complete: reason == StopReason::Completed && base.ticks == total_ticks,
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
            s.test_state = Some(report.final_state);
            s.safe_hold = report.safe_hold;
            s.clock = report.clock.map(ClockSummary::from);
        }
    }
    if !s.complete {
        s.incomplete_reason = Some(format!(
            "{}: {} of {total_ticks} ticks recorded",
            reason.name(),
            base.ticks
        ));
    }
    s
}

/// Rebuilds `summary.json` for a run whose controller died before writing it: the criteria over the
/// samples that reached `samples.csv`, the reports that exist, marked incomplete with `reason`.
/// Returns the number of samples recovered.
pub fn recover_summary(dir: &Path, config: &Config, reason: &str) -> Result<usize, DaemonError> {
    let mut sink = SampleSink::<std::io::Sink>::new(config, None);
    for_each_sample(&dir.join("samples.csv"), |s| {
        let _ = sink.push(s); // writing to no file cannot fail
    })
    .map_err(|e| DaemonError::Io {
        what: "recover the run".into(),
        source: std::io::Error::other(e),
    })?;
    let recorded = sink.finish_unwritten();
    let n = recorded.evaluation.ticks;
    let total = ground_reader(config)?.ticks();
    let base = Summary::of(config, &recorded, Outcome::Completed, None, f64::NAN);
    let git = std::env::var("RTHS_GIT_COMMIT").unwrap_or_else(|_| "unknown".into());
    let mut s = realtime_summary(
        &base,
        config,
        dir,
        StopReason::PeerFailed,
        total,
        &git,
        "unknown",
    );
    s.run.status = Status::Incomplete;
    s.complete = false;
    s.incomplete_reason = Some(format!("{reason}; {n} of {total} ticks recorded"));
    s.recovered = true;
    if !dir.join("config.toml").exists() {
        std::fs::write(dir.join("config.toml"), config.to_toml())
            .map_err(DaemonError::io("write config.toml"))?;
    }
    write_json(&dir.join("summary.json"), &s)?;
    Ok(n)
}
