//! Discrete filters of the compensators: backward differences and the Butterworth low-pass.

use crate::numerics::block::LinearBlock;
use nalgebra::DMatrix;
use std::f64::consts::PI;

/// [x, ẋ, ẍ, x⃛] of a sampled signal by backward differences (samples before the first are zero).
#[derive(Debug, Clone, Default)]
pub struct BackwardDifferences {
    past: [f64; 3],
    inv_dt: f64,
}

impl BackwardDifferences {
    /// Differences at sample period `dt`.
    pub fn new(dt: f64) -> Self {
        BackwardDifferences {
            past: [0.0; 3],
            inv_dt: 1.0 / dt,
        }
    }

    /// Takes the next sample and returns the signal and its first three derivatives.
    #[inline]
    pub fn push(&mut self, x: f64) -> [f64; 4] {
        let [x1, x2, x3] = self.past;
        self.past = [x, x1, x2];
        let h = self.inv_dt;
        [
            x,
            (x - x1) * h,
            (x - 2.0 * x1 + x2) * h * h,
            (x - 3.0 * x1 + 3.0 * x2 - x3) * h * h * h,
        ]
    }
}

impl BackwardDifferences {
    /// The differences as a linear block: state [x[k-1], x[k-2], x[k-3]], outputs [x, ẋ, ẍ, x⃛].
    pub fn linear(&self) -> LinearBlock {
        let h = self.inv_dt;
        let phi = DMatrix::from_row_slice(3, 3, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let gamma = DMatrix::from_column_slice(3, 1, &[1.0, 0.0, 0.0]);
        #[rustfmt::skip]
        let c = DMatrix::from_row_slice(4, 3, &[
            0.0, 0.0, 0.0,
            -h, 0.0, 0.0,
            -2.0 * h * h, h * h, 0.0,
            -3.0 * h * h * h, 3.0 * h * h * h, -h * h * h,
        ]);
        let d = DMatrix::from_column_slice(4, 1, &[1.0, h, h * h, h * h * h]);
        LinearBlock::new(phi, gamma, c, d)
    }
}

/// The weights w such that [x, ẋ, ẍ, x⃛] · A = Σᵢ (Σⱼ Aⱼ w[j][i]) x[k-i] for backward differences.
pub fn difference_weights(dt: f64) -> [[f64; 4]; 4] {
    let h = 1.0 / dt;
    [
        [1.0, 0.0, 0.0, 0.0],
        [h, -h, 0.0, 0.0],
        [h * h, -2.0 * h * h, h * h, 0.0],
        [h * h * h, -3.0 * h * h * h, 3.0 * h * h * h, -h * h * h],
    ]
}

/// One second-order section in transposed direct form II.
#[derive(Debug, Clone, Copy, Default)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
}

impl Biquad {
    /// The section as a linear block: state [z0, z1].
    fn linear(&self) -> LinearBlock {
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        // y = b0 x + z0; z0⁺ = b1 x - a1 y + z1; z1⁺ = b2 x - a2 y.
        let phi = DMatrix::from_row_slice(2, 2, &[-a1, 1.0, -a2, 0.0]);
        let gamma = DMatrix::from_column_slice(2, 1, &[b1 - a1 * b0, b2 - a2 * b0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let d = DMatrix::from_element(1, 1, b0);
        LinearBlock::new(phi, gamma, c, d)
    }

    #[inline]
    fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.z[0];
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        self.z[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// Fourth-order Butterworth low-pass by the bilinear transform with pre-warping (as Matlab's `butter`),
/// run as two second-order sections.
#[derive(Debug, Clone, Default)]
pub struct Butterworth4 {
    sections: [Biquad; 2],
}

impl Butterworth4 {
    /// A low-pass with cut-off `fc_hz` at sampling rate `fs_hz`.
    pub fn new(fc_hz: f64, fs_hz: f64) -> Self {
        let k = (PI * fc_hz / fs_hz).tan();
        let section = |q: f64| {
            let norm = 1.0 / (1.0 + k / q + k * k);
            let b0 = k * k * norm;
            Biquad {
                b: [b0, 2.0 * b0, b0],
                a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
                z: [0.0; 2],
            }
        };
        // The analogue prototype's pole pairs sit at ±67.5° and ±22.5° from the negative real axis.
        let q1 = 1.0 / (2.0 * (PI / 8.0).cos());
        let q2 = 1.0 / (2.0 * (3.0 * PI / 8.0).cos());
        Butterworth4 {
            sections: [section(q1), section(q2)],
        }
    }

    /// The low-pass as a linear block (four states, one input, one output).
    pub fn linear(&self) -> LinearBlock {
        self.sections[0].linear().then(&self.sections[1].linear())
    }

    /// Filters the next sample.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.sections[0].step(x);
        self.sections[1].step(y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gain_at(fc: f64, fs: f64, f: f64) -> f64 {
        let mut lp = Butterworth4::new(fc, fs);
        let n = (fs * 4.0) as usize;
        let mut peak: f64 = 0.0;
        for k in 0..n {
            let y = lp.step((2.0 * PI * f * k as f64 / fs).sin());
            if k > n / 2 {
                peak = peak.max(y.abs());
            }
        }
        peak
    }

    #[test]
    fn butterworth_has_unit_dc_gain_and_minus_3db_at_cutoff() {
        let mut lp = Butterworth4::new(20.0, 4096.0);
        let mut y = 0.0;
        for _ in 0..20_000 {
            y = lp.step(1.0);
        }
        assert!((y - 1.0).abs() < 1e-9);
        assert!((gain_at(20.0, 4096.0, 20.0) - 0.5f64.sqrt()).abs() < 2e-3);
        // 4th order: −24 dB per octave well above cut-off, so 160 Hz is down by about 1/8⁴.
        let g = gain_at(20.0, 4096.0, 160.0);
        assert!(g < 1.2 / 8f64.powi(4) && g > 0.8 / 8f64.powi(4), "{g}");
    }

    #[test]
    fn the_linear_blocks_step_as_the_filters_do() {
        let u: Vec<f64> = (0..200)
            .map(|k| (0.37 * k as f64).sin() + 0.01 * k as f64)
            .collect();
        let inputs: Vec<Vec<f64>> = u.iter().map(|&x| vec![x]).collect();
        let mut lp = Butterworth4::new(300.0, 4096.0);
        let lin = lp.linear().simulate(&inputs);
        let mut d = BackwardDifferences::new(1.0 / 4096.0);
        let dlin = d.linear().simulate(&inputs);
        for (k, &x) in u.iter().enumerate() {
            let y = lp.step(x);
            assert!((y - lin[k][0]).abs() <= 1e-12 * (1.0 + y.abs()), "tick {k}");
            let out = d.push(x);
            for j in 0..4 {
                assert!(
                    (out[j] - dlin[k][j]).abs() <= 1e-9 * (1.0 + out[j].abs()),
                    "{k} {j}"
                );
            }
        }
    }

    #[test]
    fn differences_of_a_cubic_are_exact_in_the_third_derivative() {
        let dt = 0.01;
        let mut d = BackwardDifferences::new(dt);
        let mut out = [0.0; 4];
        for k in 0..10 {
            let t = k as f64 * dt;
            out = d.push(2.0 * t * t * t);
        }
        assert!((out[3] - 12.0).abs() < 1e-6, "{out:?}");
        let w = difference_weights(dt);
        let direct: f64 = (0..4)
            .map(|i| w[3][i] * 2.0 * ((9 - i) as f64 * dt).powi(3))
            .sum();
        assert!((direct - out[3]).abs() < 1e-6);
    }
}
