//! The benchmark's evaluation criteria J1-J9 (its `F4_evaluation.m`), accumulated tick by tick in
//! bounded memory so a test of any length can be scored.
//!
//! x is the measured DOF-1 displacement, x_t the target (the numerical substructure's DOF 1):
//! - J1: the lag 0…49 samples maximising `corr(x[k+lag], x_t[k])` (Pearson, over the overlapping
//!   samples), in ms.
//! - J2 = 100·std(x − x_t)/std(x_t), J3 = 100·max|x − x_t|/max|x_t|.
//! - J4, J5: the same of x against the reference structure's floor 1 (J4 is `j4_floor1_nrms_pct`
//!   in a summary's `benchmark`, apart from the project's own `j4_pct`).
//! - J6, J7: NRMS (the J2 form) of the hybrid's floors 2 and 3 against the reference's.
//! - J8, J9: peak errors (the J3 form) of floors 2 and 3 against the reference's.

/// The lags J1 searches: 0…49 samples.
pub const J1_LAGS: usize = 50;

/// One tick of the signals the criteria compare (mm).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BenchmarkSample {
    /// The measured DOF-1 displacement x.
    pub measured: f64,
    /// The target x_t.
    pub target: f64,
    /// The hybrid test's floors 2 and 3 (the numerical substructure's DOFs).
    pub upper: [f64; 2],
    /// The reference structure's floors 1, 2 and 3.
    pub reference: [f64; 3],
}

/// J1-J9 of one test.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Criteria {
    /// Tracking delay, ms.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j1_ms: f64,
    /// NRMS tracking error, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j2_pct: f64,
    /// Peak tracking error, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j3_pct: f64,
    /// NRMS error of floor 1 against the reference, %: the benchmark's J4, 100·std(x − x1)/std(x1),
    /// named apart from the summary's top-level `j4_pct` (the project's J4, an RMS error without the
    /// means removed, of x_e against the reference structure). Summaries written before the rename
    /// called it `j4_pct`.
    #[serde(alias = "j4_pct", deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j4_floor1_nrms_pct: f64,
    /// Peak error of floor 1 against the reference, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j5_pct: f64,
    /// NRMS error of floor 2 against the reference, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j6_pct: f64,
    /// NRMS error of floor 3 against the reference, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j7_pct: f64,
    /// Peak error of floor 2 against the reference, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j8_pct: f64,
    /// Peak error of floor 3 against the reference, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j9_pct: f64,
}

/// Running mean and sum of squared deviations (Welford), for a standard deviation in one pass.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Moments {
    n: u64,
    mean: f64,
    m2: f64,
}

impl Moments {
    fn push(&mut self, v: f64) {
        self.n += 1;
        let d = v - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (v - self.mean);
    }

    /// The sum of squared deviations; std ratios over the same count need no normalisation.
    fn spread(&self) -> f64 {
        self.m2
    }
}

/// The NRMS and peak errors of one signal against its reference.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct ErrorPair {
    error: Moments,
    reference: Moments,
    peak_error: f64,
    peak_reference: f64,
}

impl ErrorPair {
    fn push(&mut self, signal: f64, reference: f64) {
        let e = signal - reference;
        self.error.push(e);
        self.reference.push(reference);
        self.peak_error = self.peak_error.max(e.abs());
        self.peak_reference = self.peak_reference.max(reference.abs());
    }

    /// 100·std(e)/std(r).
    fn nrms_pct(&self) -> f64 {
        100.0 * (self.error.spread() / self.reference.spread()).sqrt()
    }

    /// 100·max|e|/max|r|.
    fn peak_pct(&self) -> f64 {
        100.0 * self.peak_error / self.peak_reference
    }
}

/// The sums J1 needs for corr(x[k+lag], x_t[k]) at every lag, in O(lags) memory.
///
/// At lag L over n samples the pairs are x[L..n] with x_t[0..n−L]: the cross sums are accumulated as
/// each x arrives (against the last lags of x_t, kept in a ring), the sums of x over [L, n) are the
/// totals less the first L samples, those of x_t over [0, n−L) the totals less the last L. Values are
/// taken relative to each signal's first sample, so the sums do not cancel for an offset signal.
#[derive(Debug, Clone, PartialEq)]
struct LagCorrelation {
    n: usize,
    x0: f64,
    t0: f64,
    cross: [f64; J1_LAGS],
    sx: f64,
    sxx: f64,
    st: f64,
    stt: f64,
    /// Running sums of x and x² over the first L samples, L = 0…lags−1.
    head_x: [f64; J1_LAGS],
    head_xx: [f64; J1_LAGS],
    /// The last `lags` target values, newest at `(n − 1) % lags`.
    ring: [f64; J1_LAGS],
}

impl LagCorrelation {
    fn new() -> Self {
        LagCorrelation {
            n: 0,
            x0: 0.0,
            t0: 0.0,
            cross: [0.0; J1_LAGS],
            sx: 0.0,
            sxx: 0.0,
            st: 0.0,
            stt: 0.0,
            head_x: [0.0; J1_LAGS],
            head_xx: [0.0; J1_LAGS],
            ring: [0.0; J1_LAGS],
        }
    }

    fn push(&mut self, x: f64, t: f64) {
        if self.n == 0 {
            self.x0 = x;
            self.t0 = t;
        }
        let (x, t) = (x - self.x0, t - self.t0);
        let k = self.n;
        // head_*[L] holds the sums over samples 0..L: sample k enters every L > k.
        if k < J1_LAGS {
            for l in k + 1..J1_LAGS {
                self.head_x[l] += x;
                self.head_xx[l] += x * x;
            }
        }
        self.ring[k % J1_LAGS] = t;
        for (lag, cross) in self.cross.iter_mut().enumerate().take(k + 1) {
            *cross += x * self.ring[(k - lag) % J1_LAGS];
        }
        self.sx += x;
        self.sxx += x * x;
        self.st += t;
        self.stt += t * t;
        self.n += 1;
    }

    /// Pearson's correlation at `lag`, or None when fewer than two pairs overlap or a side is flat.
    fn correlation(&self, lag: usize) -> Option<f64> {
        let pairs = self.n.checked_sub(lag)?;
        if pairs < 2 {
            return None;
        }
        // The last `lag` targets, newest first.
        let (mut tail_t, mut tail_tt) = (0.0, 0.0);
        for j in 0..lag {
            let v = self.ring[(self.n - 1 - j) % J1_LAGS];
            tail_t += v;
            tail_tt += v * v;
        }
        let m = pairs as f64;
        let sx = self.sx - self.head_x[lag];
        let sxx = self.sxx - self.head_xx[lag];
        let st = self.st - tail_t;
        let stt = self.stt - tail_tt;
        let cov = self.cross[lag] - sx * st / m;
        let vx = sxx - sx * sx / m;
        let vt = stt - st * st / m;
        (vx > 0.0 && vt > 0.0).then(|| cov / (vx * vt).sqrt())
    }

    /// The lag (smallest first on ties) with the largest correlation.
    fn best_lag(&self) -> usize {
        let mut best = (0, f64::NEG_INFINITY);
        for lag in 0..J1_LAGS {
            if let Some(r) = self.correlation(lag)
                && r > best.1
            {
                best = (lag, r);
            }
        }
        best.0
    }
}

impl Criteria {
    /// The nine values in order J1…J9.
    pub fn values(&self) -> [f64; 9] {
        [
            self.j1_ms,
            self.j2_pct,
            self.j3_pct,
            self.j4_floor1_nrms_pct,
            self.j5_pct,
            self.j6_pct,
            self.j7_pct,
            self.j8_pct,
            self.j9_pct,
        ]
    }
}

/// J1-J9 accumulated one tick at a time; memory does not grow with the test.
#[derive(Debug, Clone, PartialEq)]
pub struct CriteriaAccumulator {
    fs_hz: f64,
    delay: LagCorrelation,
    tracking: ErrorPair,
    floors: [ErrorPair; 3],
}

impl CriteriaAccumulator {
    /// An empty accumulator for samples at `fs_hz`.
    pub fn new(fs_hz: f64) -> Self {
        CriteriaAccumulator {
            fs_hz,
            delay: LagCorrelation::new(),
            tracking: ErrorPair::default(),
            floors: [ErrorPair::default(); 3],
        }
    }

    /// Adds one tick; no allocation.
    pub fn push(&mut self, s: &BenchmarkSample) {
        self.delay.push(s.measured, s.target);
        self.tracking.push(s.measured, s.target);
        self.floors[0].push(s.measured, s.reference[0]);
        self.floors[1].push(s.upper[0], s.reference[1]);
        self.floors[2].push(s.upper[1], s.reference[2]);
    }

    /// The number of ticks pushed.
    pub fn len(&self) -> usize {
        self.delay.n
    }

    /// Whether no tick has been pushed.
    pub fn is_empty(&self) -> bool {
        self.delay.n == 0
    }

    /// The criteria of the ticks so far (NaN where a reference is flat, as the benchmark's would be).
    pub fn criteria(&self) -> Criteria {
        let [f1, f2, f3] = &self.floors;
        Criteria {
            j1_ms: 1000.0 * self.delay.best_lag() as f64 / self.fs_hz,
            j2_pct: self.tracking.nrms_pct(),
            j3_pct: self.tracking.peak_pct(),
            j4_floor1_nrms_pct: f1.nrms_pct(),
            j5_pct: f1.peak_pct(),
            j6_pct: f2.nrms_pct(),
            j7_pct: f3.nrms_pct(),
            j8_pct: f2.peak_pct(),
            j9_pct: f3.peak_pct(),
        }
    }
}

/// J1-J9 of whole records (all slices the same length as `measured`; a shorter one ends the test).
pub fn criteria(
    fs_hz: f64,
    measured: &[f64],
    target: &[f64],
    upper: [&[f64]; 2],
    reference: [&[f64]; 3],
) -> Criteria {
    let mut acc = CriteriaAccumulator::new(fs_hz);
    let n = [
        measured.len(),
        target.len(),
        upper[0].len(),
        upper[1].len(),
        reference[0].len(),
        reference[1].len(),
        reference[2].len(),
    ]
    .into_iter()
    .min()
    .unwrap_or(0);
    for k in 0..n {
        acc.push(&BenchmarkSample {
            measured: measured[k],
            target: target[k],
            upper: [upper[0][k], upper[1][k]],
            reference: [reference[0][k], reference[1][k], reference[2][k]],
        });
    }
    acc.criteria()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    use std::f64::consts::PI;

    #[test]
    fn the_benchmarks_j4_is_named_apart_and_old_summaries_still_read() {
        let c = Criteria {
            j1_ms: 1.0,
            j2_pct: 2.0,
            j3_pct: 3.0,
            j4_floor1_nrms_pct: 4.0,
            j5_pct: 5.0,
            j6_pct: 6.0,
            j7_pct: 7.0,
            j8_pct: 8.0,
            j9_pct: 9.0,
        };
        let json = serde_json::to_value(c).unwrap();
        assert_eq!(json["j4_floor1_nrms_pct"], 4.0, "{json}");
        assert!(json.get("j4_pct").is_none(), "{json}");
        // A summary written before the rename.
        let old = r#"{"j1_ms":1,"j2_pct":2,"j3_pct":3,"j4_pct":4,"j5_pct":5,"j6_pct":6,"j7_pct":7,"j8_pct":8,"j9_pct":9}"#;
        assert_eq!(serde_json::from_str::<Criteria>(old).unwrap(), c);
    }

    const FS: f64 = 4096.0;

    /// A broadband target: seeded noise smoothed by a short moving average (so lags are distinct but
    /// neighbouring samples correlate, as a displacement's do).
    fn broadband(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let white: Vec<f64> = (0..n + 4)
            .map(|_| StandardNormal.sample(&mut rng))
            .collect();
        (0..n)
            .map(|k| white[k..k + 4].iter().sum::<f64>())
            .collect()
    }

    /// Pearson's correlation of x[lag..] with t[..n−lag], computed directly.
    fn direct_corr(x: &[f64], t: &[f64], lag: usize) -> f64 {
        let a = &x[lag..];
        let b = &t[..t.len() - lag];
        let m = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / m, b.iter().sum::<f64>() / m);
        let cov: f64 = a.iter().zip(b).map(|(p, q)| (p - ma) * (q - mb)).sum();
        let va: f64 = a.iter().map(|p| (p - ma) * (p - ma)).sum();
        let vb: f64 = b.iter().map(|q| (q - mb) * (q - mb)).sum();
        cov / (va * vb).sqrt()
    }

    #[test]
    fn j1_of_a_pure_delay_of_n_samples_is_n_over_fs() {
        let t = broadband(5000, 1);
        for delay in [0usize, 1, 2, 7, 25, 49] {
            // x[k] = x_t[k − delay] (zero before the start), plus an offset J1 must ignore.
            let x: Vec<f64> = (0..t.len())
                .map(|k| 3.0 + if k >= delay { t[k - delay] } else { 0.0 })
                .collect();
            let c = criteria(FS, &x, &t, [&t, &t], [&t, &t, &t]);
            let want = 1000.0 * delay as f64 / FS;
            assert!((c.j1_ms - want).abs() < 1e-12, "{delay}: {} ms", c.j1_ms);
        }
    }

    #[test]
    fn the_accumulated_correlation_is_pearsons_at_every_lag() {
        let t = broadband(3000, 2);
        let x: Vec<f64> = broadband(3000, 3)
            .iter()
            .zip(&t)
            .map(|(n, v)| 0.4 * n + v + 100.0)
            .collect();
        let mut acc = LagCorrelation::new();
        for (a, b) in x.iter().zip(&t) {
            acc.push(*a, *b);
        }
        for lag in 0..J1_LAGS {
            let got = acc.correlation(lag).unwrap();
            let want = direct_corr(&x, &t, lag);
            assert!((got - want).abs() < 1e-9, "lag {lag}: {got} vs {want}");
        }
    }

    #[test]
    fn j2_to_j9_of_scaled_offset_and_quadrature_sines_are_their_closed_forms() {
        // 40 whole periods of 64 samples, so sine and cosine are exactly orthogonal and zero-mean, and
        // the sine reaches ±1 at k = 16, 48 and the cosine 1 at k = 0.
        let n = 64 * 40;
        let w = 2.0 * PI / 64.0;
        let sin = |a: f64| -> Vec<f64> { (0..n).map(|k| a * (w * k as f64).sin()).collect() };
        let cos = |a: f64| -> Vec<f64> { (0..n).map(|k| a * (w * k as f64).cos()).collect() };
        let target = sin(2.0);
        // x = 1.1 x_t + 0.3: std(x − x_t) = 0.1 std(x_t) ⇒ J2 = 10 %; max|0.1 x_t + 0.3| = 0.5 ⇒ J3 = 25 %.
        let measured: Vec<f64> = target.iter().map(|v| 1.1 * v + 0.3).collect();
        // Reference floor 1 = 1.25 x_t: x − r = −0.15 x_t + 0.3 ⇒ J4 = 0.15·2/2.5 = 12 %,
        // max|x − r| = 0.3 + 0.3 = 0.6 against 2.5 ⇒ J5 = 24 %.
        let ref1: Vec<f64> = target.iter().map(|v| 1.25 * v).collect();
        // Floor 2 is 0.95 of its reference: J6 = J8 = 5 %.
        let ref2 = sin(4.0);
        let up2: Vec<f64> = ref2.iter().map(|v| 0.95 * v).collect();
        // Floor 3 is its reference plus a quadrature 0.6 cos against 3 sin: J7 = J9 = 20 %.
        let ref3 = sin(3.0);
        let up3: Vec<f64> = ref3.iter().zip(cos(0.6)).map(|(r, q)| r + q).collect();
        let c = criteria(FS, &measured, &target, [&up2, &up3], [&ref1, &ref2, &ref3]);
        let close = |got: f64, want: f64| (got - want).abs() < 1e-9;
        assert!(close(c.j2_pct, 10.0), "J2 {}", c.j2_pct);
        assert!(close(c.j3_pct, 25.0), "J3 {}", c.j3_pct);
        assert!(
            close(c.j4_floor1_nrms_pct, 12.0),
            "J4 {}",
            c.j4_floor1_nrms_pct
        );
        assert!(close(c.j5_pct, 24.0), "J5 {}", c.j5_pct);
        assert!(close(c.j6_pct, 5.0), "J6 {}", c.j6_pct);
        assert!(close(c.j7_pct, 20.0), "J7 {}", c.j7_pct);
        assert!(close(c.j8_pct, 5.0), "J8 {}", c.j8_pct);
        assert!(close(c.j9_pct, 20.0), "J9 {}", c.j9_pct);
        // x is an affine copy of x_t: no lag.
        assert_eq!(c.j1_ms, 0.0);
    }

    #[test]
    fn ticks_pushed_one_by_one_give_the_criteria_of_the_slices() {
        let t = broadband(2000, 5);
        let x: Vec<f64> = (0..t.len())
            .map(|k| if k >= 3 { 0.9 * t[k - 3] } else { 0.0 })
            .collect();
        let r: Vec<f64> = t.iter().map(|v| 1.02 * v).collect();
        let mut acc = CriteriaAccumulator::new(FS);
        assert!(acc.is_empty());
        for k in 0..t.len() {
            acc.push(&BenchmarkSample {
                measured: x[k],
                target: t[k],
                upper: [t[k], x[k]],
                reference: [r[k], r[k], t[k]],
            });
        }
        assert_eq!(acc.len(), t.len());
        let c = acc.criteria();
        assert_eq!(c, criteria(FS, &x, &t, [&t, &x], [&r, &r, &t]));
        assert!((c.j1_ms - 3000.0 / FS).abs() < 1e-12);
        // Floor 3's "hybrid" is x against t: J7 and J9 are J2 and J3.
        assert!((c.j7_pct - c.j2_pct).abs() < 1e-12 && (c.j9_pct - c.j3_pct).abs() < 1e-12);
    }
}
