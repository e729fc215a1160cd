//! Rational transfer functions in s, for model checks and compensator design.

use nalgebra::{Complex, DMatrix, DVector};

/// num(s)/den(s), coefficients in descending powers of s.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    /// Numerator coefficients.
    pub num: Vec<f64>,
    /// Denominator coefficients.
    pub den: Vec<f64>,
}

/// Product of two polynomials in descending powers.
pub fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// Sum of two polynomials in descending powers.
pub fn poly_add(a: &[f64], b: &[f64]) -> Vec<f64> {
    let n = a.len().max(b.len());
    (0..n)
        .map(|i| {
            let pa = (i + a.len()).checked_sub(n).map_or(0.0, |k| a[k]);
            let pb = (i + b.len()).checked_sub(n).map_or(0.0, |k| b[k]);
            pa + pb
        })
        .collect()
}

fn poly_eval(p: &[f64], s: Complex<f64>) -> Complex<f64> {
    p.iter().fold(Complex::new(0.0, 0.0), |acc, &c| acc * s + c)
}

impl TransferFunction {
    /// num/den.
    pub fn new(num: Vec<f64>, den: Vec<f64>) -> Self {
        TransferFunction { num, den }
    }

    /// The response at s = j·2π·f.
    pub fn at_hz(&self, f_hz: f64) -> Complex<f64> {
        let s = Complex::new(0.0, 2.0 * std::f64::consts::PI * f_hz);
        poly_eval(&self.num, s) / poly_eval(&self.den, s)
    }

    /// The same function with a monic denominator.
    pub fn monic(&self) -> TransferFunction {
        let lead = self.den[0];
        TransferFunction::new(
            self.num.iter().map(|c| c / lead).collect(),
            self.den.iter().map(|c| c / lead).collect(),
        )
    }

    /// Unity negative feedback around this open loop: L/(1+L).
    pub fn unity_feedback(&self) -> TransferFunction {
        TransferFunction::new(self.num.clone(), poly_add(&self.den, &self.num))
    }

    /// The roots of the denominator (companion-matrix eigenvalues).
    pub fn poles(&self) -> Vec<Complex<f64>> {
        let m = self.monic();
        let n = m.den.len() - 1;
        let mut comp = DMatrix::<f64>::zeros(n, n);
        for j in 0..n {
            comp[(0, j)] = -m.den[j + 1];
        }
        for i in 1..n {
            comp[(i, i - 1)] = 1.0;
        }
        sorted(comp.complex_eigenvalues())
    }
}

/// Eigenvalues sorted by imaginary part then real part, for stable printing.
pub fn sorted(v: DVector<Complex<f64>>) -> Vec<Complex<f64>> {
    let mut p: Vec<_> = v.iter().copied().collect();
    p.sort_by(|a, b| {
        a.im.abs()
            .total_cmp(&b.im.abs())
            .then(a.im.total_cmp(&b.im))
            .then(a.re.total_cmp(&b.re))
    });
    p
}

/// Magnitude and phase in degrees of a response.
pub fn mag_phase_deg(g: Complex<f64>) -> (f64, f64) {
    (g.norm(), g.arg().to_degrees())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomials_and_poles() {
        assert_eq!(poly_mul(&[1.0, 2.0], &[1.0, 3.0]), vec![1.0, 5.0, 6.0]);
        assert_eq!(poly_add(&[1.0, 5.0, 6.0], &[2.0]), vec![1.0, 5.0, 8.0]);
        let tf = TransferFunction::new(vec![6.0], vec![1.0, 5.0, 6.0]);
        let poles = tf.poles();
        let mut re: Vec<f64> = poles.iter().map(|p| p.re).collect();
        re.sort_by(f64::total_cmp);
        assert!((re[0] + 3.0).abs() < 1e-12 && (re[1] + 2.0).abs() < 1e-12);
        assert!((tf.at_hz(0.0).re - 1.0).abs() < 1e-15);
        // First-order low-pass 1/(s+1) at ω = 1: |G| = 1/√2, phase -45°.
        let (m, p) = mag_phase_deg(
            TransferFunction::new(vec![1.0], vec![1.0, 1.0])
                .at_hz(1.0 / (2.0 * std::f64::consts::PI)),
        );
        assert!((m - 0.5f64.sqrt()).abs() < 1e-12 && (p + 45.0).abs() < 1e-9);
    }
}
