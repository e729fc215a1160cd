//! The target's derivatives [x_t, ẋ_t, ẍ_t, x⃛_t] the compensators weight by A, raw or low-passed.
//!
//! The paper takes them by backward differences of x_t. The third difference multiplies white noise
//! on x_t by √20·fs³ (≈ 3·10¹¹ at 4096 Hz): the 4e-6 mm of transducer noise in x_t becomes ~0.3 mm of
//! command. Each order can instead be the backward difference of x_t low-passed by a 4th-order
//! Butterworth: s^n·LP(s) then falls off above the cut-off, so the noise of order n grows only as
//! fc^(n+1/2). The term a3·x⃛_t is 3 % of the command at the structure's 8 Hz, so its low-pass's lag
//! (2.6/(2π fc) s) costs little tracking; the lower orders carry the lead and are best left raw.

use crate::config::DerivativesSection;
use crate::numerics::filters::{BackwardDifferences, Butterworth4};

/// [x, ẋ, ẍ, x⃛] of the target, each order by raw or low-passed backward differences.
#[derive(Debug, Clone)]
pub struct TargetDerivatives {
    raw: BackwardDifferences,
    filtered: [Option<(Butterworth4, BackwardDifferences)>; 3],
}

impl TargetDerivatives {
    /// Raw backward differences at period `dt` (the paper's).
    pub fn raw(dt: f64) -> Self {
        TargetDerivatives {
            raw: BackwardDifferences::new(dt),
            filtered: [None, None, None],
        }
    }

    /// The differences a section asks for, at rate `fs_hz`.
    pub fn new(s: &DerivativesSection, fs_hz: f64) -> Self {
        let dt = 1.0 / fs_hz;
        TargetDerivatives {
            raw: BackwardDifferences::new(dt),
            filtered: s.lowpass_hz.map(|f| {
                (f > 0.0).then(|| (Butterworth4::new(f, fs_hz), BackwardDifferences::new(dt)))
            }),
        }
    }

    /// The derivatives as a linear block: one input x, outputs [x, ẋ, ẍ, x⃛].
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        use nalgebra::DMatrix;
        let mut block = self.raw.linear();
        // Output rows of the stacked block that carry each order.
        let mut rows = [0usize, 1, 2, 3];
        for (i, f) in self.filtered.iter().enumerate() {
            if let Some((lp, d)) = f {
                let order = lp.linear().then(&d.linear());
                rows[i + 1] = block.outputs() + i + 1;
                block = block.beside(&order);
            }
        }
        let p = block.outputs();
        let select = DMatrix::from_fn(4, p, |r, c| if rows[r] == c { 1.0 } else { 0.0 });
        block.outputs_as(&select)
    }

    /// Takes the next target sample; returns it and its three derivatives.
    #[inline]
    pub fn push(&mut self, x: f64) -> [f64; 4] {
        let mut out = self.raw.push(x);
        for (i, f) in self.filtered.iter_mut().enumerate() {
            if let Some((lp, d)) = f {
                out[i + 1] = d.push(lp.step(x))[i + 1];
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section(f: [f64; 3]) -> DerivativesSection {
        DerivativesSection { lowpass_hz: f }
    }

    #[test]
    fn raw_is_the_backward_difference() {
        let mut t = TargetDerivatives::new(&section([0.0; 3]), 100.0);
        let mut b = BackwardDifferences::new(0.01);
        for k in 0..20 {
            let x = (k as f64 * 0.3).sin();
            assert_eq!(t.push(x), b.push(x));
        }
    }

    #[test]
    fn filtered_derivatives_of_a_slow_sine_are_its_derivatives() {
        // 2 Hz through a 200 Hz low-pass: the derivatives' amplitudes are ω, ω², ω³ within 1 %.
        let fs = 4096.0;
        let w = 2.0 * std::f64::consts::PI * 2.0;
        let mut t = TargetDerivatives::new(&section([200.0; 3]), fs);
        let mut peak = [0.0f64; 4];
        for k in 0..(fs as usize * 3) {
            let d = t.push((w * k as f64 / fs).sin());
            if k > fs as usize {
                for i in 0..4 {
                    peak[i] = peak[i].max(d[i].abs());
                }
            }
        }
        for (i, p) in peak.iter().enumerate() {
            let want = w.powi(i as i32);
            assert!((p / want - 1.0).abs() < 0.01, "order {i}: {p} vs {want}");
        }
    }

    #[test]
    fn low_pass_cuts_the_third_difference_of_white_noise() {
        // Raw: rms √20·σ·fs³. Through a 4th-order low-pass at fc the analogue rms is
        // σ·(2π)³·fc^3.5·sqrt(2·1.026/fs); the discrete filter and differences fall below their
        // analogue forms above fc, so the rms is somewhat less. At 200 Hz: 600 times less than raw.
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let fs = 4096.0;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let (mut raw, mut lp) = (
            TargetDerivatives::raw(1.0 / fs),
            TargetDerivatives::new(&section([0.0, 0.0, 200.0]), fs),
        );
        let (mut sr, mut sl) = (0.0, 0.0);
        let n = 100_000;
        for _ in 0..n {
            let x: f64 = StandardNormal.sample(&mut rng);
            sr += raw.push(x)[3].powi(2);
            sl += lp.push(x)[3].powi(2);
        }
        let (rr, rl) = ((sr / n as f64).sqrt(), (sl / n as f64).sqrt());
        assert!(
            (rr / (20f64.sqrt() * fs.powi(3)) - 1.0).abs() < 0.02,
            "{rr}"
        );
        let tau = 2.0 * std::f64::consts::PI;
        let want = tau.powi(3) * 200f64.powf(3.5) * (2.0 * 1.026 / fs).sqrt();
        assert!((0.6..1.0).contains(&(rl / want)), "{rl} vs {want}");
        assert!(rr / rl > 500.0);
    }

    #[test]
    fn cut_offs_at_or_above_nyquist_are_rejected() {
        assert!(section([0.0, 0.0, 2048.0]).validate(4096.0).is_err());
        assert!(section([-1.0, 0.0, 0.0]).validate(4096.0).is_err());
        assert!(section([0.0, 0.0, 300.0]).validate(4096.0).is_ok());
    }
}
