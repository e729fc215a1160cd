//! What a daemon writes when it stops: its report (`<role>.json`), the clock's view of the ring, the safe hold.

use crate::error::DaemonError;
use crate::ipc::{Role, StopReason};
use crate::timing::Percentiles;
use rths_model::safety::TestState;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Writes pretty JSON to a file.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), DaemonError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| DaemonError::Io {
        what: format!("serialise {}", path.display()),
        source: e.into(),
    })? + "\n";
    std::fs::write(path, text).map_err(|e| {
        // No empty or torn file is left to be read as a report or summary.
        let _ = std::fs::remove_file(path);
        DaemonError::io(format!("write {}", path.display()))(e)
    })
}

/// What one daemon reports when it stops.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
pub struct StageReport {
    /// The daemon.
    pub role: Role,
    /// Ticks it executed.
    pub ticks: u64,
    /// Why the test stopped, as this daemon saw it.
    pub stop_reason: StopReason,
    /// The error that stopped it, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Its compute time per tick, µs.
    pub compute_us: Percentiles,
    /// Heap allocations of the loop thread in steady state (from tick 1024 on), all of them.
    pub loop_allocations: u64,
    /// Of those, the ones made inside iceoryx2's send path.
    pub loop_allocations_iceoryx2: u64,
    /// Real-time facilities obtained.
    pub realtime_obtained: Vec<String>,
    /// Real-time facilities the OS refused.
    pub realtime_refused: Vec<String>,
    /// The clock's timing (plant-sim only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock: Option<ClockReport>,
    /// The state the test ended in, as this daemon saw it: done or latched.
    pub final_state: TestState,
    /// The ramp to a safe hold (plant-sim only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safe_hold: Option<SafeHold>,
    /// The process's peak resident memory when it stopped, MiB (`VmHWM`).
    #[serde(default)]
    pub peak_rss_mib: Option<f64>,
}

/// The calling process's peak resident memory so far, MiB, from `/proc/self/status`.
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// How the rig was brought to a safe hold at the end of a test.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
pub struct SafeHold {
    /// The tick of the fault or stop the ramp started from.
    pub from_tick: u64,
    /// Ticks of the ramp until the hold was reached.
    pub ramp_ticks: u64,
    /// The command the ramp started from, mm.
    pub from_mm: f64,
    /// The hold: the piston's measured position when the ramp started, mm.
    pub hold_mm: f64,
    /// Seconds from the fault or stop to the hold (wall clock).
    pub seconds: f64,
    /// Ticks the ramp was to take (`ramp_s` at the tick rate).
    #[serde(default)]
    pub planned_ticks: u64,
    /// Whether the ramp ran all its ticks; false when the rig failed during it (the rig may not
    /// be at the hold).
    #[serde(default = "ramp_complete_by_default")]
    pub complete: bool,
    /// What ended an incomplete ramp.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

/// A report from before ramps were checked says nothing: take it as complete.
fn ramp_complete_by_default() -> bool {
    true
}

/// The clock's timing: late and skipped ticks, wake-up, ring and round-trip percentiles, and the
/// UDP rig's counts; what a summary shows of plant-sim's clock.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
pub struct ClockTiming {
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
    /// UDP rig: command sent → its reading taken, µs. Under realtime pacing the reading is taken at
    /// the next tick slot, so this sits near one period unless the target is late.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig_round_trip_us: Option<Percentiles>,
    /// UDP rig: datagrams dropped as not this test's own (forged, replayed, another session).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig_refused_datagrams: Option<u64>,
    /// UDP rig: readings lost (none within `timeout_ms`) and replaced by the last one held.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig_lost_readings: Option<u64>,
    /// UDP rig: the longest run of consecutive lost readings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rig_longest_lost_run: Option<u64>,
}

/// plant-sim's clock in its report: the timing, the rig driven, the wall time and the ticks commanded.
#[derive(Debug, Clone, Serialize, Deserialize, Default, PartialEq)]
pub struct ClockReport {
    /// The timing, as the summary shows it.
    #[serde(flatten)]
    pub timing: ClockTiming,
    /// The rig driven (virtual, ideal, udp).
    pub rig: String,
    /// Wall time from the first tick to the last, s.
    pub wall_time_s: f64,
    /// Ticks up to and including the last whose command came from the controller (not a hold):
    /// what a rebuilt summary compares the rows kept with.
    #[serde(default)]
    pub commanded_ticks: Option<u64>,
}
