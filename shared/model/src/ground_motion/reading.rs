//! How a ground-motion record is put onto the tick grid: the interpolation between its samples, a
//! taper at its start, and the check that a test starts at rest.
//!
//! Linear interpolation (what Simulink's From Workspace does, the paper's reading) leaves a kink at
//! every record sample; the compensators' second and third differences turn each kink into a spike of
//! the command. A natural cubic spline through the same samples is twice continuously differentiable,
//! so its differences stay bounded. A record that does not start at rest is a step of the target force
//! at tick 0; it is either tapered in or refused.

use crate::config::{Interpolation, RecordReadingSection};
use crate::error::InputError;
use crate::ground_motion::Record;
use crate::ground_motion::columns::Column;
use std::f64::consts::PI;

/// A record's first sample counts as at rest when it is within this fraction of the record's peak.
pub const AT_REST_FRACTION: f64 = 1e-3;

/// Samples either side of a spline's second derivative that [`spline_second_derivative`] solves
/// over. The natural spline's equations are diagonally dominant, so a sample's influence falls by at
/// least half per sample (by 2 − √3 ≈ 0.27 on an even grid): beyond 64 it is below 2⁻⁶⁴ of the
/// spline's curvature, under f64's rounding.
pub const SPLINE_WINDOW: usize = 64;

/// The second derivative at sample `i` of the natural cubic spline through (t, y) (zero at both
/// ends), from the spline's equations within [`SPLINE_WINDOW`] samples of `i`, the second derivative
/// taken as zero at the window's ends: the whole record's equations give the same to rounding (where
/// the window reaches an end of the record it is that end's own condition). Bounded work and no
/// memory per sample, so a record of any length is read as it goes.
///
/// Row r of the equations: h[r-1]·M[r-1] + 2(h[r-1] + h[r])·M[r] + h[r]·M[r+1] = 6·(slope[r] -
/// slope[r-1]). They are eliminated from both ends of the window towards `i`.
pub fn spline_second_derivative(t: &Column, y: &Column, i: usize) -> f64 {
    let n = t.len();
    if n < 3 || i == 0 || i >= n - 1 {
        return 0.0;
    }
    let (lo, hi) = (
        i.saturating_sub(SPLINE_WINDOW),
        (i + SPLINE_WINDOW).min(n - 1),
    );
    // Row r's coefficients (a, b, c) and right-hand side d from the samples r-1, r, r+1, the
    // samples read once each as the sweeps move along.
    let row = |[t0, t1, t2]: [f64; 3], [y0, y1, y2]: [f64; 3]| {
        let (h0, h1) = (t1 - t0, t2 - t1);
        (
            h0,
            2.0 * (h0 + h1),
            h1,
            6.0 * ((y2 - y1) / h1 - (y1 - y0) / h0),
        )
    };
    let at = |r: usize| (t.get(r), y.get(r));
    // From the left, M[r] = p·M[r+1] + q (M[lo] = 0), rows lo+1 ..= i-1.
    let (mut p, mut q) = (0.0, 0.0);
    let ((t0, y0), (t1, y1)) = (at(lo), at(lo + 1));
    let (mut ts, mut ys) = ([t0, t1, 0.0], [y0, y1, 0.0]);
    for r in lo + 1..i {
        (ts[2], ys[2]) = at(r + 1);
        let (a, b, c, d) = row(ts, ys);
        let den = b + a * p;
        (p, q) = (-c / den, (d - a * q) / den);
        (ts, ys) = ([ts[1], ts[2], 0.0], [ys[1], ys[2], 0.0]);
    }
    // From the right, M[r] = u·M[r-1] + v (M[hi] = 0), rows hi-1 down to i+1.
    let (mut u, mut v) = (0.0, 0.0);
    let ((t2, y2), (t1, y1)) = (at(hi), at(hi - 1));
    let (mut tr, mut yr) = ([0.0, t1, t2], [0.0, y1, y2]);
    for r in (i + 1..hi).rev() {
        (tr[0], yr[0]) = at(r - 1);
        let (a, b, c, d) = row(tr, yr);
        let den = b + c * u;
        (u, v) = (-a / den, (d - c * v) / den);
        (tr, yr) = ([0.0, tr[0], tr[1]], [0.0, yr[0], yr[1]]);
    }
    let ((ta, ya), (tb, yb), (tc, yc)) = (at(i - 1), at(i), at(i + 1));
    let (a, b, c, d) = row([ta, tb, tc], [ya, yb, yc]);
    (d - a * q - c * v) / (b + a * p + c * u)
}

/// A record read onto the tick grid one tick at a time: the value of tick k is computed when asked,
/// so a test of any length takes the memory of its record, not of its ticks (and the record is held
/// compactly: 4 bytes a sample for a CSV of evenly spaced decimals, see [`Column`]). The spline's
/// second derivatives are solved for as the intervals are entered, none kept.
#[derive(Debug, Clone)]
pub struct GroundMotion {
    time_s: Column,
    accel_mm_s2: Column,
    /// The record's first time, s.
    t0: f64,
    /// The times and values of the ends of interval `j`, read once each time it advances.
    ends: [f64; 4],
    /// Whether the record is read by the cubic spline (else linearly).
    spline: bool,
    /// The spline's second derivatives at the ends of interval `j` (zero under linear reading).
    curvature: [f64; 2],
    scale: f64,
    fs_hz: f64,
    ticks: usize,
    taper_ticks: usize,
    taper_in_s: f64,
    /// The record interval of the last tick asked for: ticks are asked in order, so it only advances.
    j: usize,
}

impl GroundMotion {
    /// The record scaled by `scale` on the ticks t_k = k/fs (within `duration_s` when given), read by
    /// `reading`, starting at the record's first sample. A record whose first value is not at rest is
    /// refused unless tapered in.
    pub fn new(
        record: &Record,
        fs_hz: f64,
        scale: f64,
        duration_s: Option<f64>,
        reading: &RecordReadingSection,
    ) -> Result<Self, InputError> {
        Self::of_record(record.clone(), fs_hz, scale, duration_s, reading)
    }

    /// [`GroundMotion::new`] taking the record over: its samples are kept, not copied (a long
    /// record is otherwise in memory twice while it is read).
    pub fn of_record(
        record: Record,
        fs_hz: f64,
        scale: f64,
        duration_s: Option<f64>,
        reading: &RecordReadingSection,
    ) -> Result<Self, InputError> {
        // A test longer than its record would quietly end early: say so instead. Half a tick of
        // slack lets `duration_s` name the record's own length up to rounding.
        if let Some(d) = duration_s
            && d > record.duration_s() + 0.5 / fs_hz
        {
            return Err(InputError::invalid(
                "test.duration_s",
                d,
                format!(
                    "is longer than the record {} ({} s)",
                    record.source.display(),
                    record.duration_s()
                ),
            ));
        }
        let span = duration_s.map_or(record.duration_s(), |d| d.min(record.duration_s()));
        // A tiny tolerance keeps the last sample when span·fs is an integer up to rounding.
        let ticks = (span * fs_hz * (1.0 + 1e-12)).floor() as usize + 1;
        let spline = reading.interpolation == Interpolation::CubicSpline;
        let taper_ticks = if reading.taper_in_s > 0.0 {
            (reading.taper_in_s * fs_hz).ceil() as usize
        } else {
            0
        };
        let peak = scale.abs() * record.pga_mm_s2();
        let Record {
            source,
            time_s,
            accel_mm_s2,
        } = record;
        let mut g = GroundMotion {
            t0: time_s.get(0),
            ends: [0.0; 4],
            time_s,
            accel_mm_s2,
            spline,
            curvature: [0.0; 2],
            scale,
            fs_hz,
            ticks,
            taper_ticks,
            taper_in_s: reading.taper_in_s,
            j: 0,
        };
        // The at-rest check against the record's own peak: one pass over the record, not over
        // every tick of a test that may last a day.
        g.enter(0);
        let first = g.at(0);
        g.enter(0);
        if first.abs() > AT_REST_FRACTION * peak {
            return Err(InputError::Record {
                path: source,
                line: None,
                message: format!(
                    "starts at {first:.4} mm/s² ({:.2} % of its peak), not at rest: tick 0 would be a \
                     step of the target force; set ground_motion.reading.taper_in_s (e.g. 1.0) to taper it in",
                    100.0 * first.abs() / peak
                ),
            });
        }
        Ok(g)
    }

    /// Ticks of the test.
    pub fn ticks(&self) -> usize {
        self.ticks
    }

    /// Makes `j` the current interval, reading its ends. Only `enter(0)` (the first call, made at
    /// construction, and restarts) and `enter(self.j + 1)` occur, so `curvature[1]` is always the
    /// right end's of the interval left.
    #[inline]
    fn enter(&mut self, j: usize) {
        let next = j == self.j + 1;
        self.j = j;
        let (t, y) = (&self.time_s, &self.accel_mm_s2);
        self.ends = [t.get(j), t.get(j + 1), y.get(j), y.get(j + 1)];
        if self.spline {
            // Moving on by one interval, its left end's curvature is the last right end's.
            let left = if next {
                self.curvature[1]
            } else {
                spline_second_derivative(t, y, j)
            };
            self.curvature = [left, spline_second_derivative(t, y, j + 1)];
        }
    }

    /// Ground acceleration at tick `k`, mm/s²; quickest when asked in tick order (an earlier tick
    /// than the last one asked for starts the search over from the record's start, at a spline
    /// solve per interval passed: the loops ask in order, never back).
    #[inline]
    pub fn at(&mut self, k: u64) -> f64 {
        let tk = self.t0 + k as f64 / self.fs_hz;
        if tk < self.ends[0] {
            self.enter(0);
        }
        while self.j + 2 < self.time_s.len() && self.ends[1] <= tk {
            self.enter(self.j + 1);
        }
        let [ta, tb, ya, yb] = self.ends;
        let v = if !self.spline {
            let w = ((tk - ta) / (tb - ta)).clamp(0.0, 1.0);
            self.scale * (ya + w * (yb - ya))
        } else {
            let [ma, mb] = self.curvature;
            let h = tb - ta;
            let a = ((tb - tk) / h).clamp(0.0, 1.0);
            let b = 1.0 - a;
            let v = a * ya + b * yb + ((a * a * a - a) * ma + (b * b * b - b) * mb) * h * h / 6.0;
            self.scale * v
        };
        if (k as usize) < self.taper_ticks {
            let ts = k as f64 / self.fs_hz;
            v * (0.5 * (1.0 - (PI * ts / self.taper_in_s).cos()))
        } else {
            v
        }
    }

    /// Every tick's value, in order (a test's whole ground motion in memory: for studies).
    pub fn collect(mut self) -> Vec<f64> {
        (0..self.ticks as u64).map(|k| self.at(k)).collect()
    }
}

/// The record scaled by `scale` on the tick grid, read by `reading`: [`GroundMotion`] for every tick.
/// With linear interpolation and no taper this is exactly [`Record::on_tick_grid`].
pub fn tick_grid(
    record: &Record,
    fs_hz: f64,
    scale: f64,
    duration_s: Option<f64>,
    reading: &RecordReadingSection,
) -> Result<Vec<f64>, InputError> {
    Ok(GroundMotion::new(record, fs_hz, scale, duration_s, reading)?.collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn record(t: Vec<f64>, a: Vec<f64>) -> Record {
        Record::of_samples(&PathBuf::from("r.csv"), &t, &a)
    }

    fn spline() -> RecordReadingSection {
        RecordReadingSection {
            interpolation: Interpolation::CubicSpline,
            taper_in_s: 0.0,
        }
    }

    #[test]
    fn linear_reading_without_taper_is_the_papers() {
        let r = record(vec![0.0, 0.02, 0.04], vec![0.0, 1.0, -1.0]);
        let got = tick_grid(&r, 100.0, 0.5, None, &RecordReadingSection::default()).unwrap();
        assert_eq!(got, r.on_tick_grid(100.0, 0.5, None));
    }

    #[test]
    fn spline_passes_through_the_samples_and_reproduces_a_cubic_inside() {
        // A natural spline is exact for a straight line, and passes through every sample.
        let t: Vec<f64> = (0..21).map(|i| i as f64 * 0.02).collect();
        let line: Vec<f64> = t.iter().map(|t| 3.0 * t).collect();
        let g = tick_grid(&record(t.clone(), line), 1000.0, 1.0, None, &spline()).unwrap();
        for (k, v) in g.iter().enumerate() {
            assert!((v - 3.0 * k as f64 / 1000.0).abs() < 1e-12, "{k}: {v}");
        }
        let y: Vec<f64> = t.iter().map(|t| (7.0 * t).sin()).collect();
        let g = tick_grid(&record(t.clone(), y.clone()), 1000.0, 2.0, None, &spline()).unwrap();
        for (i, yi) in y.iter().enumerate() {
            assert!((g[i * 20] - 2.0 * yi).abs() < 1e-12);
        }
        // Between samples it follows a smooth signal far closer than the chord does.
        let mid = |k: usize| (7.0 * k as f64 / 1000.0).sin();
        let lin = tick_grid(
            &record(t, y),
            1000.0,
            1.0,
            None,
            &RecordReadingSection::default(),
        )
        .unwrap();
        let (k, s) = (190, g[190] / 2.0);
        assert!(
            (s - mid(k)).abs() < 0.05 * (lin[k] - mid(k)).abs(),
            "{s} {}",
            lin[k]
        );
    }

    #[test]
    fn spline_has_no_kinks_where_linear_has() {
        // A triangle: the line's slope jumps at the apex (a second difference concentrated on one
        // tick); the spline's second difference is continuous across it.
        let r = record(
            vec![0.0, 0.02, 0.04, 0.06, 0.08],
            vec![0.0, 0.0, 1.0, 0.0, 0.0],
        );
        let d2 = |g: &[f64], k: usize| g[k + 1] - 2.0 * g[k] + g[k - 1];
        let lin = tick_grid(&r, 1000.0, 1.0, None, &RecordReadingSection::default()).unwrap();
        let spl = tick_grid(&r, 1000.0, 1.0, None, &spline()).unwrap();
        // At the apex (tick 40) the linear slope turns by 2·(1/20) in one tick, and not at all beside it.
        assert!((d2(&lin, 40) + 0.1).abs() < 1e-9 && d2(&lin, 39).abs() < 1e-12);
        let (before, at, after) = (d2(&spl, 39), d2(&spl, 40), d2(&spl, 41));
        assert!(
            (after - before).abs() < 0.01 * 0.1 && (at - before).abs() < 0.01 * 0.1,
            "{before} {at} {after}"
        );
    }

    #[test]
    fn a_record_not_at_rest_is_refused_or_tapered_in() {
        let t: Vec<f64> = (0..200).map(|i| i as f64 * 0.01).collect();
        let a: Vec<f64> = t.iter().map(|t| 190.0 + 1000.0 * (9.0 * t).sin()).collect();
        let r = record(t, a);
        let e = tick_grid(&r, 1000.0, 1.0, None, &RecordReadingSection::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("not at rest") && e.contains("taper_in_s") && !e.contains('\n'),
            "{e}"
        );
        let taper = RecordReadingSection {
            interpolation: Interpolation::Linear,
            taper_in_s: 0.5,
        };
        let g = tick_grid(&r, 1000.0, 1.0, None, &taper).unwrap();
        let plain = r.on_tick_grid(1000.0, 1.0, None);
        assert_eq!(g[0], 0.0);
        // Half way through the taper the weight is one half; after it, the record is untouched.
        assert!((g[250] - 0.5 * plain[250]).abs() < 1e-9);
        assert_eq!(&g[500..], &plain[500..]);
        // The taper's weight rises monotonically and smoothly (no step at tick 0).
        assert!((g[1] - g[0]).abs() < 1e-3 * plain[1].abs());
    }

    /// The natural spline's second derivatives from the whole record's equations (Thomas algorithm).
    fn global_second_derivatives(t: &[f64], y: &[f64]) -> Vec<f64> {
        let n = t.len();
        let mut m = vec![0.0; n];
        let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        let (mut diag, mut rhs) = (vec![0.0; n], vec![0.0; n]);
        for i in 1..n - 1 {
            diag[i] = 2.0 * (h[i - 1] + h[i]);
            rhs[i] = 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1]);
        }
        for i in 2..n - 1 {
            let w = h[i - 1] / diag[i - 1];
            diag[i] -= w * h[i - 1];
            rhs[i] -= w * rhs[i - 1];
        }
        for i in (1..n - 1).rev() {
            m[i] = (rhs[i] - h[i] * m[i + 1]) / diag[i];
        }
        m
    }

    #[test]
    fn windowed_spline_matches_the_whole_records_equations() {
        // An even grid and a ragged one (steps from 0.2 to 1.8 of the mean), a rough signal, long
        // enough that most samples are far from both ends.
        for ragged in [false, true] {
            let n = 1000;
            let mut t = vec![0.0];
            for i in 1..n {
                let step = if ragged {
                    0.02 * (1.0 + 0.8 * (i as f64 * 2.3).sin())
                } else {
                    0.02
                };
                t.push(t[i - 1] + step);
            }
            let y: Vec<f64> = (0..n)
                .map(|i| (i as f64 * 0.37).sin() * 900.0 + ((i * i) % 17) as f64 * 50.0)
                .collect();
            let global = global_second_derivatives(&t, &y);
            let (tc, yc) = (Column::of(&t), Column::of(&y));
            let peak = global.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            for (i, g) in global.iter().enumerate() {
                let w = spline_second_derivative(&tc, &yc, i);
                assert!(
                    (w - g).abs() <= 1e-12 * peak,
                    "ragged {ragged}, sample {i}: windowed {w}, whole {g}"
                );
            }
        }
    }

    #[test]
    fn negative_taper_is_rejected_naming_the_key() {
        let s = RecordReadingSection {
            interpolation: Interpolation::Linear,
            taper_in_s: -1.0,
        };
        assert!(s.validate().unwrap_err().to_string().contains("taper_in_s"));
    }
}
