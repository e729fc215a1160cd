//! Modal truncation of a second-order structural block with a static correction: the form that lets
//! a large FE model run in the 4096 Hz loop.
//!
//! M ẍ + C ẋ + K x = F u (u: inputs held over the tick), one output y = k_yᵀ x + c_yᵀ ẋ. The kept
//! modes (ω below the cut-off) are integrated exactly as the full model would be, their damping
//! coupling Φᵣᵀ C Φᵣ kept whole (exact for non-proportional damping among them); the truncated modes
//! answer quasi-statically, x_rest = Φₜ Ωₜ⁻² Φₜᵀ F u. A tick costs (2r)² + O(r), whatever N; when
//! the damping is diagonal in the modes (Rayleigh or modal damping) each mode is its own 2×2 block
//! and a tick is O(r): with every mode kept, the exact model in O(N).

use crate::config::Integrator;
use crate::lti_dyn::DiscreteDyn;
use crate::structure::modes;
use nalgebra::{DMatrix, DVector};

/// How the kept modes are stepped.
#[derive(Debug, Clone)]
enum Steps {
    /// Damping couples the kept modes: one dense block of 2r states.
    Coupled(DiscreteDyn),
    /// Damping is diagonal in the modes (Rayleigh, modal): a 2×2 block a mode, O(r) a tick.
    /// Per mode: [Φ11, Φ12, Φ21, Φ22] and Γ row-major (2 × inputs); state [η, η̇].
    Decoupled {
        phi: Vec<[f64; 4]>,
        gamma: Vec<f64>,
        z: Vec<[f64; 2]>,
        inputs: usize,
    },
}

/// A truncated modal model stepping one scalar output.
#[derive(Debug, Clone)]
pub struct ModalModel {
    step: Steps,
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
        a.view_mut((r, r), (r, r)).copy_from(&(-&damping));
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
        let scale = (0..r).map(|i| damping[(i, i)].abs()).fold(0.0, f64::max);
        let decoupled = (0..r).all(|i| {
            (0..r).all(|j| i == j || damping[(i, j)].abs() <= 1e-12 * scale.max(f64::MIN_POSITIVE))
        });
        let step = if decoupled {
            let mut phis = Vec::with_capacity(r);
            let mut gammas = Vec::with_capacity(r * 2 * inputs);
            for i in 0..r {
                let a_i = DMatrix::from_row_slice(
                    2,
                    2,
                    &[0.0, 1.0, -omega[i] * omega[i], -damping[(i, i)]],
                );
                let mut b_i = DMatrix::<f64>::zeros(2, inputs);
                b_i.set_row(1, &forcing.row(i));
                let d = DiscreteDyn::new(&a_i, &b_i, dt, method);
                phis.push([d.phi[(0, 0)], d.phi[(0, 1)], d.phi[(1, 0)], d.phi[(1, 1)]]);
                for row in 0..2 {
                    for q in 0..inputs {
                        gammas.push(d.gamma[(row, q)]);
                    }
                }
            }
            // Outputs in the same per-mode order: [k_y·φ_i, c_y·φ_i] pairs.
            Steps::Decoupled {
                phi: phis,
                gamma: gammas,
                z: vec![[0.0; 2]; r],
                inputs,
            }
        } else {
            Steps::Coupled(DiscreteDyn::new(&a, &b, dt, method))
        };
        ModalModel {
            step,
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

    /// Whether the kept modes step as independent 2×2 blocks (damping diagonal in the modes).
    pub fn decoupled(&self) -> bool {
        matches!(self.step, Steps::Decoupled { .. })
    }

    /// The model as a linear block over its inputs, the state in stepping order (per mode [η, η̇]
    /// when decoupled), its one output as [`Self::output`] gives it.
    pub fn linear(&self) -> crate::stability::LinearBlock {
        let r = self.kept;
        let d = DMatrix::from_row_slice(1, self.out_u.len(), self.out_u.as_slice());
        match &self.step {
            Steps::Coupled(dd) => crate::stability::LinearBlock::new(
                dd.phi.clone(),
                dd.gamma.clone(),
                DMatrix::from_row_slice(1, 2 * r, self.out_z.as_slice()),
                d,
            ),
            Steps::Decoupled {
                phi, gamma, inputs, ..
            } => {
                let m = *inputs;
                let mut p = DMatrix::zeros(2 * r, 2 * r);
                let mut g = DMatrix::zeros(2 * r, m);
                let mut c = DMatrix::zeros(1, 2 * r);
                for (i, (pi, gi)) in phi.iter().zip(gamma.chunks_exact(2 * m)).enumerate() {
                    p[(2 * i, 2 * i)] = pi[0];
                    p[(2 * i, 2 * i + 1)] = pi[1];
                    p[(2 * i + 1, 2 * i)] = pi[2];
                    p[(2 * i + 1, 2 * i + 1)] = pi[3];
                    for q in 0..m {
                        g[(2 * i, q)] = gi[q];
                        g[(2 * i + 1, q)] = gi[m + q];
                    }
                    c[(0, 2 * i)] = self.out_z[i];
                    c[(0, 2 * i + 1)] = self.out_z[r + i];
                }
                crate::stability::LinearBlock::new(p, g, c, d)
            }
        }
    }

    /// The output now, with this tick's inputs `u` (for the static part).
    #[inline]
    pub fn output(&self, u: &[f64]) -> f64 {
        let r = self.kept;
        let mut y = match &self.step {
            Steps::Coupled(d) => self.out_z.dot(&d.x),
            Steps::Decoupled { z, .. } => z
                .iter()
                .enumerate()
                .map(|(i, zi)| self.out_z[i] * zi[0] + self.out_z[r + i] * zi[1])
                .sum(),
        };
        for (d, v) in self.out_u.iter().zip(u) {
            y += d * v;
        }
        y
    }

    /// Advances one tick with the inputs held; no allocation.
    #[inline]
    pub fn step(&mut self, u: &[f64]) {
        match &mut self.step {
            Steps::Coupled(d) => d.step(u),
            Steps::Decoupled {
                phi,
                gamma,
                z,
                inputs,
            } => {
                let m = *inputs;
                for ((p, zi), g) in phi.iter().zip(z.iter_mut()).zip(gamma.chunks_exact(2 * m)) {
                    let (mut f0, mut f1) = (0.0, 0.0);
                    for q in 0..m {
                        f0 += g[q] * u[q];
                        f1 += g[m + q] * u[q];
                    }
                    *zi = [
                        p[0] * zi[0] + p[1] * zi[1] + f0,
                        p[2] * zi[0] + p[3] * zi[1] + f1,
                    ];
                }
            }
        }
    }
}
