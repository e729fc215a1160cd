//! Evaluation criteria (Sec 2.4, docs/model.md §5): J2, A2, τ_d, SNR and J4.

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;
use serde::{Deserialize, Serialize};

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

/// FEI = Σ (O/I)|I|² / Σ|I|² = Σ O·conj(I) / Σ|I|² over the one-sided spectra, and the delay it implies.
pub fn frequency_evaluation(target: &[f64], measured: &[f64], fs_hz: f64) -> FrequencyEvaluation {
    let n = target.len().min(measured.len());
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    let spectrum = |x: &[f64]| {
        let mut buf: Vec<Complex<f64>> = x[..n].iter().map(|&v| Complex::new(v, 0.0)).collect();
        fft.process(&mut buf);
        buf
    };
    let (i_spec, o_spec) = (spectrum(target), spectrum(measured));
    let (mut p, mut pf, mut cross) = (0.0, 0.0, Complex::new(0.0, 0.0));
    for k in 1..=n / 2 {
        let f = k as f64 * fs_hz / n as f64;
        let pi = i_spec[k].norm_sqr();
        p += pi;
        pf += pi * f;
        cross += o_spec[k] * i_spec[k].conj();
    }
    let fei = cross / p;
    let f_eq_hz = pf / p;
    let phase_rad = fei.im.atan2(fei.re);
    FrequencyEvaluation {
        f_eq_hz,
        amplitude: fei.norm(),
        phase_rad,
        delay_s: -phase_rad / (2.0 * std::f64::consts::PI * f_eq_hz),
    }
}

/// The criteria of one test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Displacement tracking x_p vs x_t, %.
    #[serde(deserialize_with = "crate::output::f64_or_nan")]
    pub j2_pct: f64,
    /// Force tracking f_m vs f_t, %.
    #[serde(deserialize_with = "crate::output::f64_or_nan")]
    pub a2_pct: f64,
    /// Delay of x_p behind x_t by the frequency evaluation index, ms.
    #[serde(deserialize_with = "crate::output::f64_or_nan")]
    pub tau_d_ms: f64,
    /// Amplitude |FEI| of x_p against x_t.
    #[serde(deserialize_with = "crate::output::f64_or_nan")]
    pub fei_amplitude: f64,
    /// Signal-to-noise ratio of the measured force, dB.
    #[serde(deserialize_with = "crate::output::f64_or_nan")]
    pub snr_db: f64,
    /// End-to-end error of the hybrid x_e against the reference structure's x1, %.
    #[serde(deserialize_with = "crate::output::f64_or_nan")]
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
    fn nrmse_and_snr() {
        assert!((nrmse_pct(&[1.1, 2.2], &[1.0, 2.0]) - 10.0).abs() < 1e-9);
        assert!((snr_db(&[10.0, -10.0], &[1.0, 1.0]) - 20.0).abs() < 1e-12);
    }
}
