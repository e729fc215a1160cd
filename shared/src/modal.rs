//! Modal truncation of a second-order structural block with a static correction: the form that lets
//! a large FE model run in the 4096 Hz loop.
//!
//! M ẍ + C ẋ + K x = F u (u: inputs held over the tick), one output y = k_yᵀ x + c_yᵀ ẋ. The kept
//! modes (ω below the cut-off) are integrated exactly as the full model would be, their damping
//! coupling Φᵣᵀ C Φᵣ kept whole (exact for non-proportional damping among them); the truncated modes
//! answer quasi-statically, x_rest = Φₜ Ωₜ⁻² Φₜᵀ F u. A tick costs (2r)² + O(r), whatever N.

use crate::config::Integrator;
use crate::lti_dyn::DiscreteDyn;
use crate::structure::modes;
use nalgebra::{DMatrix, DVector};

/// A truncated modal model stepping one scalar output.
#[derive(Debug, Clone)]
pub struct ModalModel {
    step: DiscreteDyn,
    out_z: DVector<f64>,
    out_u: DVector<f64>,
    kept: usize,
    dofs: usize,
}

impl ModalModel {
    /// Keeps the modes of (M, K) below `cutoff_rad_s` (at least one), discretised at `dt`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        m: &DMatrix<f64>,
        c: &DMatrix<f64>,
        k: &DMatrix<f64>,
        f: &DMatrix<f64>,
        k_y: &DVector<f64>,
        c_y: &DVector<f64>,
        cutoff_rad_s: f64,
        dt: f64,
        method: Integrator,
    ) -> Self {
        let (omega, phi) = modes(m, k);
        let kept = omega.iter().filter(|&&w| w < cutoff_rad_s).count().max(1);
        Self::with_modes(&omega, &phi, kept, c, f, k_y, c_y, dt, method)
    }

    /// The same with the modes given and the first `kept` of them kept.
    #[allow(clippy::too_many_arguments)]
    pub fn with_modes(
        omega: &DVector<f64>,
        phi: &DMatrix<f64>,
        kept: usize,
        c: &DMatrix<f64>,
        f: &DMatrix<f64>,
        k_y: &DVector<f64>,
        c_y: &DVector<f64>,
        dt: f64,
        method: Integrator,
    ) -> Self {
        let (n, r, inputs) = (phi.nrows(), kept.min(phi.ncols()), f.ncols());
        let phi_r = phi.columns(0, r).into_owned();
        let damping = phi_r.transpose() * c * &phi_r;
        let forcing = phi_r.transpose() * f;
        let mut a = DMatrix::<f64>::zeros(2 * r, 2 * r);
        a.view_mut((0, r), (r, r))
            .copy_from(&DMatrix::identity(r, r));
        for i in 0..r {
            a[(r + i, i)] = -omega[i] * omega[i];
        }
        a.view_mut((r, r), (r, r)).copy_from(&(-damping));
        let mut b = DMatrix::<f64>::zeros(2 * r, inputs);
        b.view_mut((r, 0), (r, inputs)).copy_from(&forcing);
        let mut out_z = DVector::<f64>::zeros(2 * r);
        out_z.rows_mut(0, r).copy_from(&(phi_r.transpose() * k_y));
        out_z.rows_mut(r, r).copy_from(&(phi_r.transpose() * c_y));
        // Static response of the truncated modes to the held inputs, seen through k_y.
        let rest = phi.columns(r, n - r);
        let stiff_rest = DVector::from_fn(n - r, |j, _| 1.0 / (omega[r + j] * omega[r + j]));
        let y_rest = rest.transpose() * k_y; // (n - r)
        let f_rest = rest.transpose() * f; // (n - r) × inputs
        let out_u = DVector::from_fn(inputs, |q, _| {
            (0..n - r)
                .map(|j| y_rest[j] * stiff_rest[j] * f_rest[(j, q)])
                .sum()
        });
        ModalModel {
            step: DiscreteDyn::new(&a, &b, dt, method),
            out_z,
            out_u,
            kept: r,
            dofs: n,
        }
    }

    /// Modes kept.
    pub fn kept(&self) -> usize {
        self.kept
    }

    /// DOFs of the full model.
    pub fn dofs(&self) -> usize {
        self.dofs
    }

    /// The output now, with this tick's inputs `u` (for the static part).
    #[inline]
    pub fn output(&self, u: &[f64]) -> f64 {
        let mut y = self.out_z.dot(&self.step.x);
        for (d, v) in self.out_u.iter().zip(u) {
            y += d * v;
        }
        y
    }

    /// Advances one tick with the inputs held.
    #[inline]
    pub fn step(&mut self, u: &[f64]) {
        self.step.step(u);
    }
}
