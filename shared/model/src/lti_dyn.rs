//! The discretisation of [`crate::lti`] for blocks whose size is data (a structure of any number of
//! DOFs): the same step matrices, stepped in place with preallocated buffers, so a tick never
//! allocates whatever the size.

use crate::config::Integrator;
use nalgebra::{DMatrix, DVector};

/// Above this size products go through nalgebra's blocked kernel; at or below it they keep the
/// column-by-column order of nalgebra's fixed-size products, so small blocks (the paper's 6 and 4
/// states) get the very bits [`crate::lti::Discrete`] gives.
const SMALL: usize = 16;

/// `a · b`, in the fixed-size summation order for small operands.
pub fn mat_mul(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    if a.nrows().max(a.ncols()).max(b.ncols()) > SMALL {
        return a * b;
    }
    let mut out = DMatrix::zeros(a.nrows(), b.ncols());
    for j in 0..b.ncols() {
        out.column_mut(j).gemv(1.0, a, &b.column(j), 0.0);
    }
    out
}

/// A discretised block x⁺ = Φ x + Γ u of any size, with its state and work buffers.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteDyn {
    /// State transition over one step.
    pub phi: DMatrix<f64>,
    /// Input matrix over one step.
    pub gamma: DMatrix<f64>,
    /// The state.
    pub x: DVector<f64>,
    u: DVector<f64>,
    next: DVector<f64>,
    forced: DVector<f64>,
}

impl DiscreteDyn {
    /// Discretises ẋ = A x + B u over a step `h`, at rest.
    pub fn new(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64, method: Integrator) -> Self {
        let (phi, gamma) = match method {
            Integrator::Rk4 => rk4(a, b, h),
            Integrator::Zoh => zoh(a, b, h),
        };
        Self::from_matrices(phi, gamma)
    }

    /// A block from its step matrices, at rest.
    pub fn from_matrices(phi: DMatrix<f64>, gamma: DMatrix<f64>) -> Self {
        let (n, m) = (phi.nrows(), gamma.ncols());
        DiscreteDyn {
            phi,
            gamma,
            x: DVector::zeros(n),
            u: DVector::zeros(m),
            next: DVector::zeros(n),
            forced: DVector::zeros(n),
        }
    }

    /// Advances the state by one step with the inputs `u` held; no allocation.
    #[inline]
    pub fn step(&mut self, u: &[f64]) {
        self.u.as_mut_slice().copy_from_slice(u);
        // Φx and Γu apart, then summed: the order of `Discrete::step`.
        self.next.gemv(1.0, &self.phi, &self.x, 0.0);
        self.forced.gemv(1.0, &self.gamma, &self.u, 0.0);
        self.next += &self.forced;
        std::mem::swap(&mut self.x, &mut self.next);
    }
}

/// RK4 with held inputs: Φ = Σ₀⁴ (hA)ⁱ/i!, Γ = (Σ₀³ (hA)ⁱ/(i+1)!) h B.
fn rk4(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let ha = a * h;
    let id = DMatrix::<f64>::identity(n, n);
    let ha2 = mat_mul(&ha, &ha);
    let ha3 = mat_mul(&ha2, &ha);
    let ha4 = mat_mul(&ha3, &ha);
    let phi = &id + &ha + &ha2 / 2.0 + &ha3 / 6.0 + &ha4 / 24.0;
    let gamma = mat_mul(&(id + &ha / 2.0 + &ha2 / 6.0 + &ha3 / 24.0), b) * h;
    (phi, gamma)
}

/// Exact zero-order hold: exp([[A, B], [0, 0]] h) = [[Φ, Γ], [0, I]].
fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * h));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * h));
    let e = aug.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::Discrete;
    use nalgebra::{SMatrix, SVector};

    #[test]
    fn small_blocks_step_to_the_same_bits_as_fixed_size_ones() {
        let a = SMatrix::<f64, 6, 6>::from_fn(|r, c| ((r * 7 + c * 3) % 11) as f64 - 5.0);
        let b = SMatrix::<f64, 6, 1>::from_fn(|r, _| r as f64 - 2.5);
        for method in [Integrator::Rk4, Integrator::Zoh] {
            let s = Discrete::new(&a, &b, 1.0 / 4096.0, method);
            let mut d = DiscreteDyn::new(
                &DMatrix::from_column_slice(6, 6, a.as_slice()),
                &DMatrix::from_column_slice(6, 1, b.as_slice()),
                1.0 / 4096.0,
                method,
            );
            assert_eq!(s.phi.as_slice(), d.phi.as_slice());
            assert_eq!(s.gamma.as_slice(), d.gamma.as_slice());
            let mut x = SVector::<f64, 6>::zeros();
            for k in 0..100 {
                let u = (k as f64 * 0.1).sin();
                s.step(&mut x, &SVector::<f64, 1>::new(u));
                d.step(&[u]);
            }
            assert_eq!(x.as_slice(), d.x.as_slice());
        }
    }
}
