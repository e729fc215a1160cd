//! Per-tick timing kept in preallocated histograms, and its report (p50, p99, p99.9, max in µs).

use hdrhistogram::Histogram;
pub use rths_model::numerics::percentiles::Percentiles;
use serde::Serialize;

/// Latencies in ns from 100 ns to 100 s at 2 significant digits (1 % resolution).
#[derive(Debug, Clone)]
pub struct Latency {
    hist: Histogram<u64>,
    /// The same values in coarse buckets, for telemetry.
    buckets: crate::buckets::Buckets,
}

impl Default for Latency {
    fn default() -> Self {
        Self::new()
    }
}

impl Latency {
    /// An empty histogram; all its memory is allocated here.
    pub fn new() -> Self {
        let mut hist =
            Histogram::new_with_bounds(100, 100_000_000_000, 2).expect("valid histogram bounds");
        hist.auto(false);
        Latency {
            hist,
            buckets: crate::buckets::Buckets::default(),
        }
    }

    /// Records one value in ns (clamped into range; never allocates).
    #[inline]
    pub fn record_ns(&mut self, ns: u64) {
        self.hist.saturating_record(ns.max(100));
        self.buckets.record_ns(ns);
    }

    /// The values in coarse buckets (for telemetry: a copy of 256 bytes, no walk of the histogram).
    #[inline]
    pub fn buckets(&self) -> crate::buckets::Buckets {
        self.buckets
    }

    /// Number of values recorded.
    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    /// The largest value, µs: cheap, unlike the percentiles, for use inside a loop.
    #[inline]
    pub fn max_us(&self) -> f64 {
        if self.hist.is_empty() {
            0.0
        } else {
            self.hist.max() as f64 / 1e3
        }
    }

    /// The percentiles, µs.
    pub fn percentiles(&self) -> Percentiles {
        let us = |q: f64| {
            if self.hist.is_empty() {
                0.0
            } else {
                self.hist.value_at_quantile(q) as f64 / 1e3
            }
        };
        Percentiles {
            p50: us(0.5),
            p99: us(0.99),
            p999: us(0.999),
            max: self.max_us(),
            count: self.hist.len(),
        }
    }
}

/// Late ticks and the longest run of consecutive misses.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Misses {
    /// Ticks whose command arrived after the next tick's start (or never, under hold).
    pub late_ticks: u64,
    /// Tick slots of the wall clock that passed without a tick (stalls, re-anchoring).
    pub skipped_ticks: u64,
    /// Longest run of consecutive late ticks.
    pub max_consecutive_misses: u64,
    /// The current run of consecutive late ticks.
    #[serde(skip)]
    pub consecutive: u64,
}

impl Misses {
    /// Counts one tick, late or on time.
    #[inline]
    pub fn tick(&mut self, late: bool) {
        if late {
            self.late_ticks += 1;
            self.consecutive += 1;
            self.max_consecutive_misses = self.max_consecutive_misses.max(self.consecutive);
        } else {
            self.consecutive = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_ordered_and_within_one_percent() {
        let mut l = Latency::new();
        for v in 1..=10_000u64 {
            l.record_ns(v * 1000);
        }
        let p = l.percentiles();
        assert!(
            (p.p50 / 5000.0 - 1.0).abs() < 0.01 && (p.p99 / 9900.0 - 1.0).abs() < 0.01,
            "{p:?}"
        );
        assert!(p.p50 <= p.p99 && p.p99 <= p.p999 && p.p999 <= p.max && p.count == 10_000);
    }

    #[test]
    fn misses_track_the_longest_run() {
        let mut m = Misses::default();
        for late in [true, true, false, true, true, true, false] {
            m.tick(late);
        }
        assert_eq!(
            (m.late_ticks, m.max_consecutive_misses, m.consecutive),
            (5, 3, 0)
        );
    }
}
