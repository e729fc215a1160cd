//! Fixed-step discretisation of linear time-invariant blocks with inputs held over each tick.
//!
//! For ẋ = A x + B u with u constant over a step h, fixed-step RK4 is exactly
//! x⁺ = (Σ₀⁴ (hA)ⁱ/i!) x + h (Σ₀³ (hA)ⁱ/(i+1)!) B u, so each block precomputes one step matrix
//! and a tick is a matrix-vector product: no allocation, no branching.

use nalgebra::{DMatrix, SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// How each subsystem's continuous model is turned into a per-tick step.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    Default,
    strum::EnumString,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
pub enum Integrator {
    /// Fixed-step fourth-order Runge-Kutta with inputs held over the step (the paper's solver).
    #[default]
    Rk4,
    /// Exact zero-order-hold discretisation.
    Zoh,
}

/// A discretised block x⁺ = Φ x + Γ u with N states and M inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Discrete<const N: usize, const M: usize> {
    /// State transition over one step.
    pub phi: SMatrix<f64, N, N>,
    /// Input matrix over one step.
    pub gamma: SMatrix<f64, N, M>,
}

impl<const N: usize, const M: usize> Discrete<N, M> {
    /// Discretises ẋ = A x + B u over a step `h` with the given method.
    pub fn new(a: &SMatrix<f64, N, N>, b: &SMatrix<f64, N, M>, h: f64, method: Integrator) -> Self {
        match method {
            Integrator::Rk4 => Self::rk4(a, b, h),
            Integrator::Zoh => Self::zoh(a, b, h),
        }
    }

    fn rk4(a: &SMatrix<f64, N, N>, b: &SMatrix<f64, N, M>, h: f64) -> Self {
        let ha = a * h;
        let id = SMatrix::<f64, N, N>::identity();
        let ha2 = ha * ha;
        let ha3 = ha2 * ha;
        let ha4 = ha3 * ha;
        let phi = id + ha + ha2 / 2.0 + ha3 / 6.0 + ha4 / 24.0;
        let gamma = (id + ha / 2.0 + ha2 / 6.0 + ha3 / 24.0) * b * h;
        Discrete { phi, gamma }
    }

    fn zoh(a: &SMatrix<f64, N, N>, b: &SMatrix<f64, N, M>, h: f64) -> Self {
        // exp([[A, B], [0, 0]] h) = [[Φ, Γ], [0, I]]
        let mut aug = DMatrix::<f64>::zeros(N + M, N + M);
        aug.view_mut((0, 0), (N, N)).copy_from(&(a * h));
        aug.view_mut((0, N), (N, M)).copy_from(&(b * h));
        let e = aug.exp();
        Discrete {
            phi: e.fixed_view::<N, N>(0, 0).into_owned(),
            gamma: e.fixed_view::<N, M>(0, N).into_owned(),
        }
    }

    /// The step as a linear block with the given output matrices (read before the step).
    pub fn linear(
        &self,
        c: nalgebra::DMatrix<f64>,
        d: nalgebra::DMatrix<f64>,
    ) -> crate::numerics::block::LinearBlock {
        let phi = DMatrix::from_fn(N, N, |r, k| self.phi[(r, k)]);
        let gamma = DMatrix::from_fn(N, M, |r, k| self.gamma[(r, k)]);
        crate::numerics::block::LinearBlock::new(phi, gamma, c, d)
    }

    /// Advances `x` by one step with input `u` held.
    #[inline]
    pub fn step(&self, x: &mut SVector<f64, N>, u: &SVector<f64, M>) {
        *x = self.phi * *x + self.gamma * u;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector1, Vector2};

    /// Closed form of x'' + 2ζω x' + ω² x = ω² u (u constant) from x(0), v(0).
    fn oscillator(zeta: f64, w: f64, x0: f64, v0: f64, u: f64, t: f64) -> (f64, f64) {
        let wd = w * (1.0 - zeta * zeta).sqrt();
        let s = zeta * w;
        let y0 = x0 - u; // deviation from the static position
        let c1 = y0;
        let c2 = (v0 + s * y0) / wd;
        let e = (-s * t).exp();
        let y = e * (c1 * (wd * t).cos() + c2 * (wd * t).sin());
        let v = e * ((-s * c1 + wd * c2) * (wd * t).cos() + (-s * c2 - wd * c1) * (wd * t).sin());
        (y + u, v)
    }

    fn oscillator_model(zeta: f64, w: f64) -> (Matrix2<f64>, nalgebra::Matrix2x1<f64>) {
        (
            Matrix2::new(0.0, 1.0, -w * w, -2.0 * zeta * w),
            nalgebra::Matrix2x1::new(0.0, w * w),
        )
    }

    #[test]
    fn rk4_matches_damped_oscillator_closed_form() {
        let (zeta, w, h) = (0.05, 2.0 * std::f64::consts::PI * 8.0, 1.0 / 4096.0);
        let (a, b) = oscillator_model(zeta, w);
        for method in [Integrator::Rk4, Integrator::Zoh] {
            let d = Discrete::new(&a, &b, h, method);
            let mut x = Vector2::new(1.0, -3.0);
            let u = Vector1::new(0.25);
            let mut worst: f64 = 0.0;
            for k in 1..=4096 {
                d.step(&mut x, &u);
                let (xe, ve) = oscillator(zeta, w, 1.0, -3.0, 0.25, k as f64 * h);
                worst = worst.max((x[0] - xe).abs()).max((x[1] - ve).abs() / w);
            }
            // RK4's global error is O(h⁴): (ωh)⁴ ≈ 1.5e-7 per unit of time, well below this bound.
            let bound = if method == Integrator::Rk4 {
                1e-6
            } else {
                1e-10
            };
            assert!(worst < bound, "{method:?}: worst error {worst}");
        }
    }

    #[test]
    fn rk4_and_zoh_differ_at_fifth_order() {
        let (a, b) = oscillator_model(0.02, 1.0);
        let h = 0.488;
        let r = Discrete::new(&a, &b, h, Integrator::Rk4);
        let z = Discrete::new(&a, &b, h, Integrator::Zoh);
        let diff = (r.phi - z.phi).amax();
        let ha: f64 = h;
        assert!(
            diff > 0.1 * ha.powi(5) / 120.0 && diff < 10.0 * ha.powi(5) / 120.0,
            "{diff}"
        );
    }
}
