//! Modal truncation of a second-order structural block with a static correction: the form that lets
//! a large FE model run in the 4096 Hz loop.
//!
//! M ẍ + C ẋ + K x = F u (u: inputs held over the tick), one output y = k_yᵀ x + c_yᵀ ẋ. The kept
//! modes (ω below the cut-off) are integrated exactly as the full model would be, their damping
//! coupling Φᵣᵀ C Φᵣ kept whole (exact for non-proportional damping among them); the truncated modes
//! answer quasi-statically, x_rest = Φₜ Ωₜ⁻² Φₜᵀ F u. A tick costs (2r)² + O(r), whatever N; when
//! the damping is diagonal in the modes (Rayleigh or modal damping) each mode is its own 2×2 block
//! and a tick is O(r): with every mode kept, the exact model in O(N). KR-α (docs/model.md §2a)
//! carries the modal accelerations too: 3r states, 3×3 blocks.

use crate::numerics::dense::DiscreteDyn;
use crate::numerics::integrators::Method;
use crate::structure::modes;
use nalgebra::{DMatrix, DVector};

/// Independent modes of `S` states each ([η, η̇], or [η, η̇, η̈] for KR-α), stepped in O(r).
#[derive(Debug, Clone)]
struct Blocks<const S: usize> {
    /// Per mode, Φ row-major.
    phi: Vec<[[f64; S]; S]>,
    /// Per mode, Γ row-major (S × inputs).
    gamma: Vec<f64>,
    /// Per mode, the state.
    z: Vec<[f64; S]>,
    inputs: usize,
}

impl<const S: usize> Blocks<S> {
    /// The blocks from each mode's (Φ, Γ), at rest.
    fn new(steps: &[(DMatrix<f64>, DMatrix<f64>)], inputs: usize) -> Self {
        let mut phi = Vec::with_capacity(steps.len());
        let mut gamma = Vec::with_capacity(steps.len() * S * inputs);
        for (p, g) in steps {
            phi.push(std::array::from_fn(|row| {
                std::array::from_fn(|col| p[(row, col)])
            }));
            for row in 0..S {
                for q in 0..inputs {
                    gamma.push(g[(row, q)]);
                }
            }
        }
        Blocks {
            phi,
            gamma,
            z: vec![[0.0; S]; steps.len()],
            inputs,
        }
    }

    /// The output Σ out_z[i]·η_i + out_z[r + i]·η̇_i.
    #[inline]
    fn output(&self, out_z: &DVector<f64>) -> f64 {
        let r = self.z.len();
        self.z
            .iter()
            .enumerate()
            .map(|(i, zi)| out_z[i] * zi[0] + out_z[r + i] * zi[1])
            .sum()
    }

    /// One tick with the inputs held.
    #[inline]
    fn step(&mut self, u: &[f64]) {
        let m = self.inputs;
        for ((p, zi), g) in self
            .phi
            .iter()
            .zip(self.z.iter_mut())
            .zip(self.gamma.chunks_exact(S * m))
        {
            let mut f = [0.0; S];
            for (row, fr) in f.iter_mut().enumerate() {
                for q in 0..m {
                    *fr += g[row * m + q] * u[q];
                }
            }
            // Row by row Φ z + f, summed left to right: for S = 2, the very operations of a 2×2
            // product written out (p00 z0 + p01 z1 + f0), so RK4 and ZOH keep their bits.
            *zi = std::array::from_fn(|row| {
                let pr = &p[row];
                let mut acc = pr[0] * zi[0];
                for col in 1..S {
                    acc += pr[col] * zi[col];
                }
                acc + f[row]
            });
        }
    }

    /// The blocks as one block-diagonal (Φ, Γ) over the state in stepping order, and the output row.
    fn linear(&self, out_z: &DVector<f64>) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let (r, m) = (self.z.len(), self.inputs);
        let mut p = DMatrix::zeros(S * r, S * r);
        let mut g = DMatrix::zeros(S * r, m);
        let mut c = DMatrix::zeros(1, S * r);
        for (i, (pi, gi)) in self
            .phi
            .iter()
            .zip(self.gamma.chunks_exact(S * m))
            .enumerate()
        {
            for row in 0..S {
                for col in 0..S {
                    p[(S * i + row, S * i + col)] = pi[row][col];
                }
                for q in 0..m {
                    g[(S * i + row, q)] = gi[row * m + q];
                }
            }
            c[(0, S * i)] = out_z[i];
            c[(0, S * i + 1)] = out_z[r + i];
        }
        (p, g, c)
    }
}

/// How the kept modes are stepped.
#[derive(Debug, Clone)]
enum Steps {
    /// Damping couples the kept modes: one dense block of 2r (KR-α: 3r) states.
    Coupled(DiscreteDyn),
    /// Damping is diagonal in the modes (Rayleigh, modal): a 2×2 block a mode, O(r) a tick.
    Decoupled(Blocks<2>),
    /// The same with KR-α's modal accelerations: a 3×3 block a mode.
    Decoupled3(Blocks<3>),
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
        method: impl Into<Method>,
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
        method: impl Into<Method>,
    ) -> Self {
        let method = method.into();
        let (n, r, inputs) = (phi.nrows(), kept.min(phi.ncols()), f.ncols());
        let phi_r = phi.columns(0, r).into_owned();
        let damping = phi_r.transpose() * c * &phi_r;
        let forcing = phi_r.transpose() * f;
        // Outputs over the state: [k_y·Φᵣ, c_y·Φᵣ] (zeros on KR-α's accelerations).
        let mut out_z = DVector::<f64>::zeros(method.states_per_dof() * r);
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
        // The modal equations: Mᵣ = I, Cᵣ = Φᵣᵀ C Φᵣ, Kᵣ = Ωᵣ², Fᵣ = Φᵣᵀ F.
        let step = if decoupled {
            // Per mode [η, η̇] (KR-α: [η, η̇, η̈]); outputs in the same per-mode order.
            let steps: Vec<(DMatrix<f64>, DMatrix<f64>)> = (0..r)
                .map(|i| {
                    let (w2, c_i) = (omega[i] * omega[i], damping[(i, i)]);
                    let one = |v: f64| DMatrix::from_element(1, 1, v);
                    let f_i = forcing.rows(i, 1).into_owned();
                    let d = method.discretise([&one(1.0), &one(c_i), &one(w2), &f_i], dt, || {
                        let a_i = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -w2, -c_i]);
                        let mut b_i = DMatrix::<f64>::zeros(2, inputs);
                        b_i.set_row(1, &forcing.row(i));
                        (a_i, b_i)
                    });
                    (d.phi, d.gamma)
                })
                .collect();
            match method {
                Method::KrAlpha { .. } => Steps::Decoupled3(Blocks::new(&steps, inputs)),
                Method::StateSpace(_) | Method::Cr => Steps::Decoupled(Blocks::new(&steps, inputs)),
            }
        } else {
            let stiffness =
                DMatrix::from_fn(r, r, |i, j| if i == j { omega[i] * omega[i] } else { 0.0 });
            let identity = DMatrix::identity(r, r);
            Steps::Coupled(method.discretise(
                [&identity, &damping, &stiffness, &forcing],
                dt,
                || {
                    let mut a = DMatrix::<f64>::zeros(2 * r, 2 * r);
                    a.view_mut((0, r), (r, r))
                        .copy_from(&DMatrix::identity(r, r));
                    for i in 0..r {
                        a[(r + i, i)] = -omega[i] * omega[i];
                    }
                    a.view_mut((r, r), (r, r)).copy_from(&(-&damping));
                    let mut b = DMatrix::<f64>::zeros(2 * r, inputs);
                    b.view_mut((r, 0), (r, inputs)).copy_from(&forcing);
                    (a, b)
                },
            ))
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

    /// Whether the kept modes step as independent blocks (damping diagonal in the modes).
    pub fn decoupled(&self) -> bool {
        matches!(self.step, Steps::Decoupled(_) | Steps::Decoupled3(_))
    }

    /// The model as a linear block over its inputs, the state in stepping order (per mode [η, η̇],
    /// KR-α [η, η̇, η̈], when decoupled), its one output as [`Self::output`] gives it.
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        let d = DMatrix::from_row_slice(1, self.out_u.len(), self.out_u.as_slice());
        let (p, g, c) = match &self.step {
            Steps::Coupled(dd) => (
                dd.phi.clone(),
                dd.gamma.clone(),
                DMatrix::from_row_slice(1, self.out_z.len(), self.out_z.as_slice()),
            ),
            Steps::Decoupled(b) => b.linear(&self.out_z),
            Steps::Decoupled3(b) => b.linear(&self.out_z),
        };
        crate::numerics::block::LinearBlock::new(p, g, c, d)
    }

    /// The output now, with this tick's inputs `u` (for the static part).
    #[inline]
    pub fn output(&self, u: &[f64]) -> f64 {
        let mut y = match &self.step {
            Steps::Coupled(d) => self.out_z.dot(&d.x),
            Steps::Decoupled(b) => b.output(&self.out_z),
            Steps::Decoupled3(b) => b.output(&self.out_z),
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
            Steps::Decoupled(b) => b.step(u),
            Steps::Decoupled3(b) => b.step(u),
        }
    }
}
