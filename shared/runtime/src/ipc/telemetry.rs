//! The telemetry message every daemon publishes beside the ring.

use iceoryx2::prelude::ZeroCopySend;

/// Telemetry of one daemon, published about ten times a second outside the ring's messages.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct TelemetryMsg {
    /// A [`Role`] code.
    pub role: u32,
    /// A [`rths_model::safety::TestState`] code.
    pub state: u32,
    /// Ticks done.
    pub tick: u64,
    /// Ticks of the whole test.
    pub ticks_total: u64,
    /// Tick rate, Hz.
    pub fs_hz: f64,
    /// Late ticks so far (plant-sim).
    pub late_ticks: u64,
    /// Skipped tick slots so far (plant-sim).
    pub skipped_ticks: u64,
    /// Longest run of consecutive misses (plant-sim).
    pub max_consecutive_misses: u64,
    /// Wake-up lateness p50, p99, p99.9, max, µs (plant-sim).
    pub wake_us: [f64; 4],
    /// Ring closure after the tick p50, p99, p99.9, max, µs (plant-sim).
    pub ring_us: [f64; 4],
    /// This stage's compute time: last and max, µs.
    pub compute_us: [f64; 2],
    /// Running J2 and A2, % (controller).
    pub running_pct: [f64; 2],
    /// This stage's compute times so far, in coarse buckets.
    pub compute_hist: crate::buckets::Buckets,
    /// Wake-up lateness so far, in coarse buckets (plant-sim).
    pub wake_hist: crate::buckets::Buckets,
    /// Ring closure so far, in coarse buckets (plant-sim).
    pub ring_hist: crate::buckets::Buckets,
}
