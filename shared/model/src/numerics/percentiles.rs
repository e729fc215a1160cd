//! Percentiles of a distribution of times, as reports and summaries give them.

use serde::{Deserialize, Serialize};

/// Percentiles of a latency histogram, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest value.
    pub max: f64,
    /// Number of values.
    pub count: u64,
}
