//! The discretisation of [`crate::numerics::lti`] for blocks whose size is data (a structure of any number of
//! DOFs): the same step matrices, stepped in place with preallocated buffers, so a tick never
//! allocates whatever the size.

use crate::numerics::lti::Integrator;
use nalgebra::{DMatrix, DVector};

/// Above this size products go through nalgebra's blocked kernel; at or below it they keep the
/// column-by-column order of nalgebra's fixed-size products, so small blocks (the paper's 6 and 4
/// states) get the very bits [`crate::numerics::lti::Discrete`] gives.
const SMALL: usize = 16;

/// `y = A x` for a column-major `a` of `y.len()` rows and `x.len()` columns, in the order of
/// nalgebra's `gemv` with β = 0 (y = x₀·a₀, then y += xⱼ·aⱼ column by column), so the bits are
/// the same; without its per-call overhead, which dominates for the paper's 4- and 6-state blocks.
#[inline]
pub fn mat_vec(a: &[f64], x: &[f64], y: &mut [f64]) {
    assert_eq!(a.len(), y.len() * x.len(), "mat_vec: dimensions mismatch");
    // One kernel; the arms only hand LLVM small row counts as constants to unroll.
    macro_rules! rows {
        ($($r:literal)*) => {
            match y.len() {
                $($r => {
                    let y: &mut [f64; $r] = y.try_into().expect("length matched");
                    columns(a, x, y)
                })*
                _ => columns(a, x, y),
            }
        };
    }
    rows!(1 2 3 4 5 6 7 8)
}

/// The body of [`mat_vec`].
#[inline(always)]
fn columns(a: &[f64], x: &[f64], y: &mut [f64]) {
    let n = y.len();
    let Some((&x0, rest)) = x.split_first() else {
        y.fill(0.0);
        return;
    };
    let mut cols = a.chunks_exact(n);
    if let Some(c) = cols.next() {
        for (y, a) in y.iter_mut().zip(c) {
            *y = a * x0;
        }
    }
    for (c, &xj) in cols.zip(rest) {
        for (y, a) in y.iter_mut().zip(c) {
            *y += a * xj;
        }
    }
}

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
        let n = phi.nrows();
        DiscreteDyn {
            phi,
            gamma,
            x: DVector::zeros(n),
            next: DVector::zeros(n),
            forced: DVector::zeros(n),
        }
    }

    /// Advances the state by one step with the inputs `u` held; no allocation.
    #[inline]
    pub fn step(&mut self, u: &[f64]) {
        // Φx and Γu apart, then summed: the order of `Discrete::step`.
        let next = self.next.as_mut_slice();
        mat_vec(self.phi.as_slice(), self.x.as_slice(), next);
        mat_vec(self.gamma.as_slice(), u, self.forced.as_mut_slice());
        for (y, f) in next.iter_mut().zip(self.forced.as_slice()) {
            *y += f;
        }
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
    use crate::numerics::lti::Discrete;
    use nalgebra::{SMatrix, SVector};
    use proptest::prelude::*;

    /// A column-major matrix of `rows` × `cols` and a vector of `cols`, entries of mixed sign and scale.
    fn matrix_and_vector() -> impl Strategy<Value = (usize, Vec<f64>, Vec<f64>)> {
        (1usize..=24, 0usize..=24).prop_flat_map(|(rows, cols)| {
            let entry = prop_oneof![-1e3..1e3f64, -1e-6..1e-6f64, Just(0.0), Just(-0.0)];
            (
                Just(rows),
                prop::collection::vec(entry.clone(), rows * cols),
                prop::collection::vec(entry, cols),
            )
        })
    }

    proptest! {
        #[test]
        fn mat_vec_gives_the_bits_of_nalgebras_gemv((rows, a, x) in matrix_and_vector()) {
            let cols = x.len();
            let mut want = DVector::from_element(rows, f64::NAN);
            want.gemv(
                1.0,
                &DMatrix::from_column_slice(rows, cols, &a),
                &DVector::from_column_slice(&x),
                0.0,
            );
            let mut got = vec![f64::NAN; rows];
            mat_vec(&a, &x, &mut got);
            let bits = |v: &[f64]| v.iter().map(|e| e.to_bits()).collect::<Vec<u64>>();
            prop_assert_eq!(bits(&got), bits(want.as_slice()));
        }
    }

    #[test]
    fn mat_vec_matches_gemv_on_large_blocks() {
        for (rows, cols) in [(100, 100), (398, 3), (37, 61)] {
            let a = DMatrix::from_fn(rows, cols, |r, c| {
                ((r * 31 + c * 17) % 97) as f64 / 7.0 - 6.5
            });
            let x = DVector::from_fn(cols, |c, _| (c as f64 * 0.37).sin());
            let mut want = DVector::zeros(rows);
            want.gemv(1.0, &a, &x, 0.0);
            let mut got = vec![0.0; rows];
            mat_vec(a.as_slice(), x.as_slice(), &mut got);
            assert!(
                got.iter()
                    .zip(want.iter())
                    .all(|(g, w)| g.to_bits() == w.to_bits())
            );
        }
    }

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
