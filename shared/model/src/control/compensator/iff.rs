//! Inverse feedforward (Eqs 12-16): the inverse of a third-order plant model as a 4-tap FIR.

use super::derivatives::TargetDerivatives;
use crate::numerics::filters::difference_weights;
use crate::numerics::transfer::TransferFunction;

/// x_c[k] = Σᵢ kᵢ x_t[k-i], the taps from a model's inverse with backward differences; or, with
/// low-passed derivatives, x_c = A·[x_t, ẋ_t, ẍ_t, x⃛_t] with the derivatives so taken.
#[derive(Debug, Clone)]
pub struct Iff {
    taps: [f64; 4],
    coefficients: [f64; 4],
    past: [f64; 3],
    derivatives: Option<TargetDerivatives>,
}

impl Iff {
    /// The compensator inverting `model` (gain over a cubic) at sample period `dt`.
    pub fn new(model: &TransferFunction, dt: f64) -> Self {
        let a = super::inverse_coefficients(model);
        let w = difference_weights(dt);
        let taps = std::array::from_fn(|i| (0..4).map(|j| a[j] * w[j][i]).sum());
        Iff {
            taps,
            coefficients: a,
            past: [0.0; 3],
            derivatives: None,
        }
    }

    /// The same inverse applied to the given (low-passed) derivatives instead of the 4-tap FIR.
    pub fn with_derivatives(mut self, d: TargetDerivatives) -> Self {
        self.derivatives = Some(d);
        self
    }

    /// The FIR taps k0..k3.
    pub fn taps(&self) -> [f64; 4] {
        self.taps
    }

    /// The inverse model's coefficients A.
    pub fn parameters(&self) -> [f64; 4] {
        self.coefficients
    }

    /// The compensator as a linear block from x_t to x_c (the FIR's three past samples, or the
    /// filtered derivatives' states).
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        use nalgebra::DMatrix;
        let a = DMatrix::from_row_slice(1, 4, &self.coefficients);
        if let Some(d) = &self.derivatives {
            return d.linear().outputs_as(&a);
        }
        let k = self.taps;
        crate::numerics::block::LinearBlock::new(
            DMatrix::from_row_slice(3, 3, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
            DMatrix::from_column_slice(3, 1, &[1.0, 0.0, 0.0]),
            DMatrix::from_row_slice(1, 3, &[k[1], k[2], k[3]]),
            DMatrix::from_element(1, 1, k[0]),
        )
    }

    /// Filters the next target sample.
    #[inline]
    pub fn step(&mut self, x_t: f64) -> f64 {
        if let Some(d) = &mut self.derivatives {
            let x = d.push(x_t);
            let a = self.coefficients;
            return a[0] * x[0] + a[1] * x[1] + a[2] * x[2] + a[3] * x[3];
        }
        let [x1, x2, x3] = self.past;
        self.past = [x_t, x1, x2];
        let k = self.taps;
        k[0] * x_t + k[1] * x1 + k[2] * x2 + k[3] * x3
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn taps_of(gain: f64, den: [f64; 4]) -> [f64; 4] {
        Iff::new(
            &TransferFunction::new(vec![gain], den.to_vec()),
            1.0 / 4096.0,
        )
        .taps()
    }

    #[test]
    fn eq11_model_gives_model_md_taps() {
        let t = taps_of(4.616e6, [1.0, 423.0, 1.009e5, 4.664e6]);
        for (got, want) in t.iter().zip([1.6515e4, -4.7826e4, 4.6199e4, -1.4887e4]) {
            assert!((got - want).abs() < 0.6, "{t:?}");
        }
        assert!((t.iter().sum::<f64>() - 1.0104).abs() < 1e-4);
    }

    #[test]
    fn paper_iff_model_gives_eq16() {
        let t = taps_of(4.875e6, [1.0, 436.7, 1.083e5, 4.875e6]);
        // Eq 16 is printed to 5 significant digits.
        for (got, want) in t.iter().zip([1.5692e4, -4.5388e4, 4.3794e4, -1.4097e4]) {
            assert!((got / want - 1.0).abs() < 1e-4, "{t:?}");
        }
    }

    #[test]
    fn fir_passes_a_constant_with_the_dc_gain() {
        let mut iff = Iff::new(
            &TransferFunction::new(vec![2.0], vec![1.0, 10.0, 100.0, 4.0]),
            0.001,
        );
        let mut y = 0.0;
        for _ in 0..5 {
            y = iff.step(3.0);
        }
        assert!((y - 6.0).abs() < 1e-6, "{y}");
    }
}
