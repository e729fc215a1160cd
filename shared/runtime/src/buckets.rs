//! Coarse latency histograms with fixed log-spaced buckets: cheap enough to fill on every tick (a
//! shift and an add, no allocation) and small enough to ride in telemetry, for the scope's histograms.

use iceoryx2::prelude::ZeroCopySend;

/// Buckets per histogram.
pub const BUCKETS: usize = 64;
/// The first bucket starts at 2^7 ns = 128 ns (everything shorter counts there).
const FIRST_OCTAVE: u32 = 7;
/// Four buckets per octave: edges at 1, 1.25, 1.5, 1.75 × 2^n ns.
const SUB_BITS: u32 = 2;

/// Counts per log-spaced bucket; the last one also counts everything above it (from 7.3 ms).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Buckets {
    /// Values counted in each bucket.
    pub counts: [u32; BUCKETS],
}

impl Default for Buckets {
    fn default() -> Self {
        Buckets {
            counts: [0; BUCKETS],
        }
    }
}

impl Buckets {
    /// The bucket of a value in ns.
    #[inline]
    pub fn index(ns: u64) -> usize {
        let v = ns.max(1 << FIRST_OCTAVE);
        let octave = 63 - v.leading_zeros();
        let sub = (v >> (octave - SUB_BITS)) & ((1 << SUB_BITS) - 1);
        let i = (((octave - FIRST_OCTAVE) as u64) << SUB_BITS) + sub;
        (i as usize).min(BUCKETS - 1)
    }

    /// Counts one value in ns.
    #[inline]
    pub fn record_ns(&mut self, ns: u64) {
        let c = &mut self.counts[Self::index(ns)];
        *c = c.saturating_add(1);
    }

    /// The lower edge of bucket `i`, ns.
    pub fn lower_edge_ns(i: usize) -> f64 {
        let octave = FIRST_OCTAVE + (i >> SUB_BITS) as u32;
        let sub = (i & ((1 << SUB_BITS) - 1)) as f64;
        2f64.powi(octave as i32) * (1.0 + sub / f64::from(1u32 << SUB_BITS))
    }

    /// Values counted.
    pub fn total(&self) -> u64 {
        self.counts.iter().map(|&c| u64::from(c)).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_value_falls_between_its_buckets_edges() {
        for ns in [
            128u64, 129, 159, 160, 191, 1000, 24_414, 244_140, 1_000_000, 7_000_000,
        ] {
            let i = Buckets::index(ns);
            assert!(Buckets::lower_edge_ns(i) <= ns as f64, "{ns} in {i}");
            assert!((ns as f64) < Buckets::lower_edge_ns(i + 1), "{ns} in {i}");
        }
        assert_eq!(Buckets::index(0), 0);
        assert_eq!(Buckets::index(u64::MAX), BUCKETS - 1);
        assert!(Buckets::lower_edge_ns(BUCKETS - 1) > 7e6);
    }

    #[test]
    fn counts_add_up() {
        let mut b = Buckets::default();
        for ns in (0..10_000u64).map(|k| k * 37) {
            b.record_ns(ns);
        }
        assert_eq!(b.total(), 10_000);
        assert!(b.counts.iter().filter(|&&c| c > 0).count() > 10);
    }
}
