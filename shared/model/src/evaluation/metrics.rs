//! Evaluation criteria (Sec 2.4, docs/model.md §5): J2, A2, τ_d, SNR and J4.

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Normalised root-mean-square error in percent: 100·sqrt(Σ(m - t)² / Σ t²).
pub fn nrmse_pct(measured: &[f64], target: &[f64]) -> f64 {
    let (mut err, mut norm) = (0.0, 0.0);
    for (m, t) in measured.iter().zip(target) {
        err += (m - t) * (m - t);
        norm += t * t;
    }
    100.0 * (err / norm).sqrt()
}

/// Signal-to-noise ratio in dB: 10·log10(Σ s² / Σ n²).
pub fn snr_db(signal: &[f64], noise: &[f64]) -> f64 {
    let ps: f64 = signal.iter().map(|s| s * s).sum();
    let pn: f64 = noise.iter().map(|n| n * n).sum();
    10.0 * (ps / pn).log10()
}

/// The frequency evaluation index of `measured` against `target` (Guo, Chen, Xu & Sanchez 2014).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrequencyEvaluation {
    /// Spectrum-weighted mean frequency of the target, Hz.
    pub f_eq_hz: f64,
    /// |FEI|: the amplitude ratio.
    pub amplitude: f64,
    /// Phase of FEI, rad.
    pub phase_rad: f64,
    /// Time delay −φ/(2π f_eq), s.
    pub delay_s: f64,
}

/// The sums of the frequency evaluation over one stretch of the signals: Σ|I|², Σ|I|²·f and Σ O·conj(I)
/// over the one-sided spectra of that stretch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpectralSums {
    p: f64,
    pf: f64,
    cross: Complex<f64>,
}

impl SpectralSums {
    /// The sums of `target` and `measured` (the same length) sampled at `fs_hz`.
    pub fn of(target: &[f64], measured: &[f64], fs_hz: f64) -> Self {
        let n = target.len().min(measured.len());
        let complex = |x: &[f64]| -> Vec<Complex<f64>> {
            x[..n].iter().map(|&v| Complex::new(v, 0.0)).collect()
        };
        let (mut i_buf, mut o_buf) = (complex(target), complex(measured));
        let mut fft = StretchFft::default();
        fft.sums(&mut i_buf, &mut o_buf, fs_hz, 1)
    }

    /// The sums of two stretches together.
    pub fn add(&mut self, other: &SpectralSums) {
        self.p += other.p;
        self.pf += other.pf;
        self.cross += other.cross;
    }

    /// The frequency evaluation these sums give.
    pub fn evaluation(&self) -> FrequencyEvaluation {
        let fei = self.cross / self.p;
        let f_eq_hz = self.pf / self.p;
        let phase_rad = fei.im.atan2(fei.re);
        FrequencyEvaluation {
            f_eq_hz,
            amplitude: fei.norm(),
            phase_rad,
            delay_s: -phase_rad / (2.0 * std::f64::consts::PI * f_eq_hz),
        }
    }
}

/// `n` zeros written into memory now: `vec![0; n]` takes fresh zeroed pages that become resident
/// only as a test first writes them, so a short test would seem to take less than a long one. The
/// zero is opaque to the compiler, which would otherwise turn the writes back into a zeroed
/// allocation.
fn resident_zeros(n: usize) -> Vec<Complex<f64>> {
    vec![std::hint::black_box(Complex::new(0.0, 0.0)); n]
}

/// The spectral sums of stretches with one plan and one scratch buffer kept from stretch to stretch:
/// a long test's stretches, all of one length, take no new memory each (a fresh plan and buffers for
/// every stretch left the allocator holding more than one at a time).
#[derive(Default)]
struct StretchFft {
    /// The plan of the last length asked for.
    plan: Option<Arc<dyn Fft<f64>>>,
    scratch: Vec<Complex<f64>>,
}

impl std::fmt::Debug for StretchFft {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StretchFft")
            .field("len", &self.plan.as_ref().map(|p| p.len()))
            .finish()
    }
}

impl Clone for StretchFft {
    fn clone(&self) -> Self {
        StretchFft {
            plan: self.plan.clone(),
            scratch: Vec::new(),
        }
    }
}

impl StretchFft {
    /// A plan of `n` points and its scratch, made and touched now rather than when the first stretch
    /// of that length closes.
    fn planned(n: usize) -> Self {
        let plan = FftPlanner::<f64>::new().plan_fft_forward(n);
        let scratch = resident_zeros(plan.get_inplace_scratch_len());
        StretchFft {
            plan: Some(plan),
            scratch,
        }
    }

    /// The sums of the stretch `i` (target) and `o` (measured), the same length, transformed in place
    /// (the spectra are left in them), over bins `first_bin` to the Nyquist bin. The same FFT as
    /// `Fft::process`, whose scratch is zeroed too.
    fn sums(
        &mut self,
        i: &mut [Complex<f64>],
        o: &mut [Complex<f64>],
        fs_hz: f64,
        first_bin: usize,
    ) -> SpectralSums {
        let n = i.len().min(o.len());
        let mut sums = SpectralSums::default();
        if n == 0 {
            return sums;
        }
        let plan = match &self.plan {
            Some(p) if p.len() == n => p.clone(),
            _ => {
                // The old plan and its scratch go before the new ones are made: only one is held
                // at a time (a scratch grown in place would be held twice while it is copied).
                self.plan = None;
                self.scratch = Vec::new();
                let p = FftPlanner::<f64>::new().plan_fft_forward(n);
                self.plan = Some(p.clone());
                p
            }
        };
        let scratch_len = plan.get_inplace_scratch_len();
        for buf in [&mut i[..n], &mut o[..n]] {
            self.scratch.clear();
            self.scratch.resize(scratch_len, Complex::new(0.0, 0.0));
            plan.process_with_scratch(buf, &mut self.scratch);
        }
        for k in first_bin.max(1)..=n / 2 {
            let f = k as f64 * fs_hz / n as f64;
            let pi = i[k].norm_sqr();
            sums.p += pi;
            sums.pf += pi * f;
            sums.cross += o[k] * i[k].conj();
        }
        sums
    }
}

/// The sums of a stretch of `n` ticks held at the start of `i` and `o` (whole stretches), zeroed
/// beyond `n` and transformed at the whole length. The padded spectrum samples the stretch's
/// spectrum more finely: its sums run over the frequencies the stretch resolves (from fs/n up, as
/// the unpadded spectrum's do: below, a stretch's mean leaks in) and are weighted by n / length, so
/// that they count the stretch's ticks as the unpadded sums do (Parseval).
fn padded_sums(
    fft: &mut StretchFft,
    i: &mut [Complex<f64>],
    o: &mut [Complex<f64>],
    n: usize,
    fs_hz: f64,
) -> SpectralSums {
    let len = i.len().min(o.len());
    i[n..len].fill(Complex::new(0.0, 0.0));
    o[n..len].fill(Complex::new(0.0, 0.0));
    let s = fft.sums(&mut i[..len], &mut o[..len], fs_hz, len.div_ceil(n));
    let w = n as f64 / len as f64;
    SpectralSums {
        p: w * s.p,
        pf: w * s.pf,
        cross: s.cross * w,
    }
}

/// FEI = Σ (O/I)|I|² / Σ|I|² = Σ O·conj(I) / Σ|I|² over the one-sided spectra, and the delay it implies.
pub fn frequency_evaluation(target: &[f64], measured: &[f64], fs_hz: f64) -> FrequencyEvaluation {
    SpectralSums::of(target, measured, fs_hz).evaluation()
}

/// Ticks of one stretch of the frequency evaluation in a running test: a test up to this long (64 s
/// at 4096 Hz) is evaluated over its whole signal; a longer one stretch by stretch, whose spectral sums
/// add up, so that the memory it takes does not grow with the test (32 bytes a tick of the stretch, its
/// two signals kept as the complex buffers their FFTs work in, and the FFT's plan and scratch).
pub const FEI_STRETCH_TICKS: usize = 1 << 18;

/// The criteria of a test accumulated tick by tick, in memory that does not grow with its length.
#[derive(Debug, Clone)]
pub struct Accumulator {
    fs_hz: f64,
    ticks: usize,
    err_x: f64,
    norm_x: f64,
    err_f: f64,
    norm_f: f64,
    err_j4: f64,
    norm_j4: f64,
    signal: f64,
    noise: f64,
    peak_f_t: f64,
    peak_x_p: f64,
    /// The stretch's two signals, as the complex buffers their FFTs work in; `filled` ticks of each
    /// are the stretch so far.
    stretch_t: Vec<Complex<f64>>,
    stretch_p: Vec<Complex<f64>>,
    filled: usize,
    fft: StretchFft,
    spectral: SpectralSums,
}

/// One tick's signals as the criteria read them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickSignals {
    /// Target displacement, mm.
    pub x_t: f64,
    /// Measured piston displacement, mm.
    pub x_p: f64,
    /// Target force, kN.
    pub f_t: f64,
    /// Measured force, kN.
    pub f_m: f64,
    /// True spring force, kN (NaN where unknown).
    pub f_true: f64,
    /// Measured specimen displacement, mm.
    pub x_e: f64,
    /// The reference structure's floor-1 displacement, mm.
    pub x1_ref: f64,
}

/// The criteria of a finished test, with its length and peaks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// Ticks evaluated.
    pub ticks: usize,
    /// The criteria.
    pub metrics: Metrics,
    /// Peak |f_t|, kN.
    pub peak_f_t_kn: f64,
    /// Peak |x_p|, mm.
    pub peak_x_p_mm: f64,
}

impl Accumulator {
    /// An empty accumulator for a test at `fs_hz` whose stretch grows as ticks come and whose FFT is
    /// planned when a stretch closes: for studies, whose runs are short and many.
    pub fn new(fs_hz: f64) -> Self {
        Accumulator {
            fs_hz,
            ticks: 0,
            err_x: 0.0,
            norm_x: 0.0,
            err_f: 0.0,
            norm_f: 0.0,
            err_j4: 0.0,
            norm_j4: 0.0,
            signal: 0.0,
            noise: 0.0,
            peak_f_t: 0.0,
            peak_x_p: 0.0,
            stretch_t: Vec::new(),
            stretch_p: Vec::new(),
            filled: 0,
            fft: StretchFft::default(),
            spectral: SpectralSums::default(),
        }
    }

    /// An empty accumulator for a test at `fs_hz` holding, from the start, all the memory a test of
    /// any length takes: a whole stretch of both signals (8 MiB, touched) and the FFT plan and
    /// scratch of a whole stretch (about 8 MiB more). A 41 s test then takes what an hour takes.
    /// A test shorter than a stretch is planned at its own length when it closes (after the test),
    /// the whole stretch's plan dropped first; the short last stretch of a longer test is
    /// zero-padded and needs no plan of its own.
    pub fn preallocated(fs_hz: f64) -> Self {
        Accumulator {
            stretch_t: resident_zeros(FEI_STRETCH_TICKS),
            stretch_p: resident_zeros(FEI_STRETCH_TICKS),
            fft: StretchFft::planned(FEI_STRETCH_TICKS),
            ..Accumulator::new(fs_hz)
        }
    }

    /// Adds one tick (in tick order). Every FEI_STRETCH_TICKS ticks this takes one FFT of the stretch:
    /// keep it off a real-time loop's thread.
    pub fn add(&mut self, s: &TickSignals) {
        self.ticks += 1;
        self.err_x += (s.x_p - s.x_t) * (s.x_p - s.x_t);
        self.norm_x += s.x_t * s.x_t;
        self.err_f += (s.f_m - s.f_t) * (s.f_m - s.f_t);
        self.norm_f += s.f_t * s.f_t;
        self.err_j4 += (s.x_e - s.x1_ref) * (s.x_e - s.x1_ref);
        self.norm_j4 += s.x1_ref * s.x1_ref;
        let n = s.f_m - s.f_true;
        self.signal += s.f_true * s.f_true;
        self.noise += n * n;
        self.peak_f_t = self.peak_f_t.max(s.f_t.abs());
        self.peak_x_p = self.peak_x_p.max(s.x_p.abs());
        let (t, p) = (Complex::new(s.x_t, 0.0), Complex::new(s.x_p, 0.0));
        if self.filled < self.stretch_t.len() {
            self.stretch_t[self.filled] = t;
            self.stretch_p[self.filled] = p;
        } else {
            self.stretch_t.push(t);
            self.stretch_p.push(p);
        }
        self.filled += 1;
        if self.filled == FEI_STRETCH_TICKS {
            self.close_stretch();
        }
    }

    fn close_stretch(&mut self) {
        let n = self.filled;
        if n == 0 {
            return;
        }
        let sums = if n < FEI_STRETCH_TICKS && self.ticks > n {
            // The short last stretch of a test of several: zero-padded to a whole stretch, so that
            // the whole stretch's plan serves it and no plan of its own length (a Bluestein plan of
            // several whole stretches' size for an awkward length) is made after the test.
            self.stretch_t
                .resize(FEI_STRETCH_TICKS, Complex::new(0.0, 0.0));
            self.stretch_p
                .resize(FEI_STRETCH_TICKS, Complex::new(0.0, 0.0));
            padded_sums(
                &mut self.fft,
                &mut self.stretch_t,
                &mut self.stretch_p,
                n,
                self.fs_hz,
            )
        } else {
            self.fft.sums(
                &mut self.stretch_t[..n],
                &mut self.stretch_p[..n],
                self.fs_hz,
                1,
            )
        };
        self.spectral.add(&sums);
        self.filled = 0;
    }

    /// Ticks added so far.
    pub fn ticks(&self) -> usize {
        self.ticks
    }

    /// The criteria of every tick added.
    pub fn finish(mut self) -> Evaluation {
        self.close_stretch();
        let fe = self.spectral.evaluation();
        let pct = |err: f64, norm: f64| 100.0 * (err / norm).sqrt();
        Evaluation {
            ticks: self.ticks,
            metrics: Metrics {
                j2_pct: pct(self.err_x, self.norm_x),
                a2_pct: pct(self.err_f, self.norm_f),
                tau_d_ms: 1e3 * fe.delay_s,
                fei_amplitude: fe.amplitude,
                snr_db: 10.0 * (self.signal / self.noise).log10(),
                j4_pct: pct(self.err_j4, self.norm_j4),
            },
            peak_f_t_kn: self.peak_f_t,
            peak_x_p_mm: self.peak_x_p,
        }
    }
}

/// The criteria of one test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Displacement tracking x_p vs x_t, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j2_pct: f64,
    /// Force tracking f_m vs f_t, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub a2_pct: f64,
    /// Delay of x_p behind x_t by the frequency evaluation index, ms.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub tau_d_ms: f64,
    /// Amplitude |FEI| of x_p against x_t.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub fei_amplitude: f64,
    /// Signal-to-noise ratio of the measured force, dB.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub snr_db: f64,
    /// End-to-end error of the hybrid x_e against the reference structure's x1, %.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub j4_pct: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// A periodic band-limited signal: a few tones between 4 and 12 Hz, whole periods in the window.
    fn band_limited(n: usize, fs: f64) -> Vec<f64> {
        let t_total = n as f64 / fs;
        (0..n)
            .map(|k| {
                let t = k as f64 / fs;
                [
                    (4.0, 1.0, 0.3),
                    (6.0, 0.7, 1.1),
                    (9.0, 0.5, 2.0),
                    (12.0, 0.3, 0.4),
                ]
                .iter()
                .map(|&(f, a, ph)| {
                    let f = (f * t_total).round() / t_total;
                    a * (2.0 * PI * f * t + ph).sin()
                })
                .sum()
            })
            .collect()
    }

    #[test]
    fn pure_delay_of_n_samples_gives_n_dt() {
        let fs = 4096.0;
        let x = band_limited(4096 * 8, fs);
        for delay in [1usize, 3, 10] {
            let y: Vec<f64> = (0..x.len())
                .map(|k| x[(k + x.len() - delay) % x.len()])
                .collect();
            let fe = frequency_evaluation(&x, &y, fs);
            let want = delay as f64 / fs;
            assert!(
                (fe.delay_s / want - 1.0).abs() < 0.01,
                "delay {delay}: {} vs {want}",
                fe.delay_s
            );
            assert!(fe.amplitude <= 1.0 + 1e-9 && fe.amplitude > 0.99);
        }
        let fe = frequency_evaluation(&x, &x.iter().map(|v| 0.5 * v).collect::<Vec<_>>(), fs);
        assert!((fe.amplitude - 0.5).abs() < 1e-12 && fe.delay_s.abs() < 1e-12);
    }

    #[test]
    fn a_test_of_several_stretches_is_evaluated_as_the_sum_of_each_stretch_on_its_own() {
        // Two whole stretches (one plan kept between them) and a shorter last one (zero-padded to a
        // whole stretch): the same sums, to the bit, as each stretch's FFT planned afresh (the last
        // one's reference is the same padded sums: what is checked to the bit is that the
        // accumulator takes each stretch the right way; the padding itself is checked below).
        let (fs, n) = (4096.0, 2 * FEI_STRETCH_TICKS + 5000);
        let x = band_limited(n, fs);
        let y: Vec<f64> = (0..n).map(|k| 0.9 * x[k.saturating_sub(7)]).collect();
        let mut sums = SpectralSums::default();
        for (t, m) in x.chunks(FEI_STRETCH_TICKS).zip(y.chunks(FEI_STRETCH_TICKS)) {
            if t.len() == FEI_STRETCH_TICKS {
                sums.add(&SpectralSums::of(t, m, fs));
            } else {
                let whole = |v: &[f64]| {
                    let mut c = vec![Complex::new(0.0, 0.0); FEI_STRETCH_TICKS];
                    for (c, v) in c.iter_mut().zip(v) {
                        *c = Complex::new(*v, 0.0);
                    }
                    c
                };
                let (mut i, mut o) = (whole(t), whole(m));
                let mut fft = StretchFft::default();
                let padded = padded_sums(&mut fft, &mut i, &mut o, t.len(), fs);
                // Weighted, the padded stretch's power is the unpadded one's to 1 %, and it sees
                // the delay of 7 ticks, more coarsely (its ends' steps to zero leak into the
                // spectrum) in a stretch this short (1.2 s) of tones that do not fit it.
                let plain = SpectralSums::of(t, m, fs);
                assert!(
                    (padded.p / plain.p - 1.0).abs() < 0.01,
                    "{padded:?} {plain:?}"
                );
                let (dp, du) = (padded.evaluation().delay_s, plain.evaluation().delay_s);
                assert!(
                    (dp * fs - 7.0).abs() < 1.0 && (du * fs - 7.0).abs() < 0.1,
                    "{dp} {du}"
                );
                sums.add(&padded);
            }
        }
        let fe = sums.evaluation();
        // Grown as it goes or preallocated whole at the start: the same bits.
        for mut acc in [Accumulator::new(fs), Accumulator::preallocated(fs)] {
            for k in 0..n {
                acc.add(&TickSignals {
                    x_t: x[k],
                    x_p: y[k],
                    ..TickSignals::default()
                });
            }
            let e = acc.finish();
            assert_eq!(e.ticks, n);
            assert_eq!(e.metrics.tau_d_ms.to_bits(), (1e3 * fe.delay_s).to_bits());
            assert_eq!(e.metrics.fei_amplitude.to_bits(), fe.amplitude.to_bits());
            assert!(
                e.metrics.tau_d_ms > 1.0,
                "a delay of 7 ticks: {}",
                e.metrics.tau_d_ms
            );
        }
    }

    #[test]
    fn a_preallocated_accumulator_evaluates_a_test_shorter_than_a_stretch_over_its_whole_signal() {
        // El Centro's case: one stretch, never filled, planned at its own length at the end.
        let (fs, n) = (4096.0, 40_000);
        let x = band_limited(n, fs);
        let y: Vec<f64> = (0..n).map(|k| 0.8 * x[k.saturating_sub(3)]).collect();
        let mut acc = Accumulator::preallocated(fs);
        for k in 0..n {
            acc.add(&TickSignals {
                x_t: x[k],
                x_p: y[k],
                ..TickSignals::default()
            });
        }
        let fe = frequency_evaluation(&x, &y, fs);
        let e = acc.finish();
        assert_eq!(e.metrics.tau_d_ms.to_bits(), (1e3 * fe.delay_s).to_bits());
        assert_eq!(e.metrics.fei_amplitude.to_bits(), fe.amplitude.to_bits());
    }

    #[test]
    fn nrmse_and_snr() {
        assert!((nrmse_pct(&[1.1, 2.2], &[1.0, 2.0]) - 10.0).abs() < 1e-9);
        assert!((snr_db(&[10.0, -10.0], &[1.0, 1.0]) - 20.0).abs() < 1e-12);
    }
}
