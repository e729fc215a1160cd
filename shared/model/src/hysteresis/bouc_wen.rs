//! The Bouc-Wen hysteretic restoring force, in exactly the form other codes use (docs/model.md §10):
//!
//! f_r = α·k·x + (1 − α)·k·z,  ż = A·ẋ − β·|ẋ|·|z|^(n−1)·z − γ·ẋ·|z|^n,
//!
//! with z the hysteretic displacement in mm. On loading z saturates at the yield displacement
//! D_y = (A/(β+γ))^(1/n), where the force's tangent falls from k to α·k. The law gives the rate of
//! z; its owner integrates z with its other states, one step a tick.

use crate::config::HysteresisSection;

/// One Bouc-Wen element of elastic stiffness k (kN/mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoucWen {
    /// Elastic stiffness k, kN/mm.
    pub k: f64,
    /// Post-yield stiffness ratio α.
    pub alpha: f64,
    /// A, dimensionless.
    pub a: f64,
    /// β, mm^−n.
    pub beta: f64,
    /// γ, mm^−n.
    pub gamma: f64,
    /// The exponent n.
    pub n: f64,
}

impl BoucWen {
    /// The law of a checked section on an element of stiffness `k` (kN/mm).
    pub fn new(k: f64, s: &HysteresisSection) -> Self {
        BoucWen {
            k,
            alpha: s.alpha,
            a: s.a,
            beta: s.beta_per_mm_n,
            gamma: s.gamma_per_mm_n,
            n: s.n,
        }
    }

    /// The restoring force at displacement `x` (mm) and hysteretic displacement `z` (mm), kN.
    #[inline]
    pub fn force(&self, x: f64, z: f64) -> f64 {
        self.alpha * self.k * x + (1.0 - self.alpha) * self.k * z
    }

    /// ż at velocity `v` (mm/s) and hysteretic displacement `z` (mm), mm/s.
    #[inline]
    pub fn z_rate(&self, v: f64, z: f64) -> f64 {
        let az = z.abs();
        // |z|^(n−1)·z and |z|^n from one power: n = 2 (the common case) costs two products.
        let azn = if self.n == 2.0 {
            az * az
        } else {
            az.powf(self.n)
        };
        let azn1_z = if az > 0.0 { azn / az * z } else { 0.0 };
        self.a * v - self.beta * v.abs() * azn1_z - self.gamma * v * azn
    }

    /// z after a displacement increment `dd` (mm) from `z`: the law is rate-independent
    /// (ż = ẋ·h(z, sign ẋ)), so one RK4 step of dz/dx over the increment, mm.
    #[inline]
    pub fn z_after(&self, z: f64, dd: f64) -> f64 {
        let k1 = self.z_rate(dd, z);
        let k2 = self.z_rate(dd, z + 0.5 * k1);
        let k3 = self.z_rate(dd, z + 0.5 * k2);
        let k4 = self.z_rate(dd, z + k3);
        z + (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
    }

    /// The yield displacement D_y = (A/(β+γ))^(1/n), mm: where z saturates on monotonic loading.
    pub fn yield_displacement(&self) -> f64 {
        (self.a / (self.beta + self.gamma)).powf(1.0 / self.n)
    }

    /// ∂ż/∂z and ∂ż/∂v at (v, z): the law's tangent, for a linearisation about a state.
    pub fn z_rate_gradient(&self, v: f64, z: f64) -> (f64, f64) {
        let az = z.abs();
        let n = self.n;
        // d(|z|^(n−1)·z)/dz = n·|z|^(n−1); d(|z|^n)/dz = n·|z|^(n−1)·sign(z).
        let d = if az > 0.0 {
            n * az.powf(n - 1.0)
        } else if n == 1.0 {
            1.0
        } else {
            0.0
        };
        let dz = -self.beta * v.abs() * d - self.gamma * v * d * z.signum();
        let azn = az.powf(n);
        let dv = self.a - self.beta * v.signum() * az.powf(n - 1.0) * z - self.gamma * azn;
        (dz, dv)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(n: f64) -> BoucWen {
        // The paper's wall with yield at 0.08 mm for n = 2.
        let k = 10.79;
        let bg = 1.0 / 0.08f64.powf(n);
        BoucWen {
            k,
            alpha: 0.1,
            a: 1.0,
            beta: bg / 2.0,
            gamma: bg / 2.0,
            n,
        }
    }

    /// z driven by the displacement history x(t) (fine RK4 on ż with ẋ from x'), the forces out.
    fn drive(
        law: &BoucWen,
        x: impl Fn(f64) -> (f64, f64),
        t_end: f64,
        steps: usize,
    ) -> Vec<(f64, f64)> {
        let h = t_end / steps as f64;
        let mut z = 0.0;
        let mut out = Vec::with_capacity(steps + 1);
        out.push((x(0.0).0, law.force(x(0.0).0, z)));
        for i in 0..steps {
            let t = i as f64 * h;
            let v = |t: f64| x(t).1;
            let k1 = law.z_rate(v(t), z);
            let k2 = law.z_rate(v(t + h / 2.0), z + h / 2.0 * k1);
            let k3 = law.z_rate(v(t + h / 2.0), z + h / 2.0 * k2);
            let k4 = law.z_rate(v(t + h), z + h * k3);
            z += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            let xt = x(t + h).0;
            out.push((xt, law.force(xt, z)));
        }
        out
    }

    fn cycle(amp: f64) -> impl Fn(f64) -> (f64, f64) {
        // One slow cycle a second.
        let w = 2.0 * std::f64::consts::PI;
        move |t| (amp * (w * t).sin(), amp * w * (w * t).cos())
    }

    #[test]
    fn at_large_amplitude_the_force_tends_to_the_post_yield_line_through_the_yield_force() {
        let law = wall(2.0);
        let dy = law.yield_displacement();
        assert!((dy - 0.08).abs() < 1e-12);
        // At the peak of a cycle of 20 D_y, z has saturated at D_y.
        let loop_ = drive(&law, cycle(20.0 * dy), 1.25, 200_000);
        let (x, f) = loop_[loop_.len() / 5]; // t = 0.25 s: the first peak
        let expected = law.alpha * law.k * x + (1.0 - law.alpha) * law.k * dy;
        assert!((x - 20.0 * dy).abs() < 1e-6, "{x}");
        assert!((f - expected).abs() < 1e-4 * expected, "{f} vs {expected}");
    }

    #[test]
    fn the_energy_dissipated_in_a_cycle_is_the_loops_area() {
        // Dissipated energy: ∫ (1 − α) k z ẋ dt over a cycle (the elastic part returns what it
        // stores); the loop's area: the trapezoid ∮ f dx over the samples. Independent sums.
        let law = wall(2.0);
        let dy = law.yield_displacement();
        let x = cycle(5.0 * dy);
        // Settle one cycle, then measure the second.
        let steps = 400_000;
        let loop_ = drive(&law, &x, 2.0, steps);
        let second = &loop_[steps / 2..];
        let area: f64 = second
            .windows(2)
            .map(|w| 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0))
            .sum();
        let h = 2.0 / steps as f64;
        let mut dissipated = 0.0;
        for (i, w) in second.windows(2).enumerate() {
            let t = (steps / 2 + i) as f64 * h;
            let z0 = (w[0].1 - law.alpha * law.k * w[0].0) / ((1.0 - law.alpha) * law.k);
            let z1 = (w[1].1 - law.alpha * law.k * w[1].0) / ((1.0 - law.alpha) * law.k);
            let v = 0.5 * (x(t).1 + x(t + h).1);
            dissipated += (1.0 - law.alpha) * law.k * 0.5 * (z0 + z1) * v * h;
        }
        assert!(area > 0.0);
        assert!(
            (area - dissipated).abs() < 1e-3 * area,
            "{area} vs {dissipated}"
        );
    }

    #[test]
    fn as_n_grows_the_loop_tends_to_elastic_perfectly_plastic() {
        // EPP: z follows x, clamped to |z| ≤ D_y; measure the largest distance of z from the EPP rule
        // after the first reversal, for growing n.
        let dy = 0.08;
        let mut previous = f64::INFINITY;
        for n in [2.0, 8.0, 32.0] {
            let law = wall(n);
            let x = cycle(3.0 * dy);
            let loop_ = drive(&law, &x, 1.0, 100_000);
            let mut z_epp: f64 = 0.0;
            let mut worst = 0.0f64;
            let mut last_x = 0.0;
            for &(xi, fi) in &loop_ {
                z_epp = (z_epp + (xi - last_x)).clamp(-dy, dy);
                last_x = xi;
                let z = (fi - law.alpha * law.k * xi) / ((1.0 - law.alpha) * law.k);
                worst = worst.max((z - z_epp).abs());
            }
            assert!(worst < previous, "n = {n}: {worst} not below {previous}");
            previous = worst;
        }
        assert!(previous < 0.05 * dy, "n = 32 still {previous} mm from EPP");
    }

    #[test]
    fn the_gradient_agrees_with_finite_differences() {
        let law = wall(2.0);
        for (v, z) in [(3.0, 0.05), (-2.0, 0.07), (1.5, -0.03), (-4.0, -0.06)] {
            let (dz, dv) = law.z_rate_gradient(v, z);
            let e = 1e-7;
            let fz = (law.z_rate(v, z + e) - law.z_rate(v, z - e)) / (2.0 * e);
            let fv = (law.z_rate(v + e, z) - law.z_rate(v - e, z)) / (2.0 * e);
            assert!((dz - fz).abs() < 1e-5 * fz.abs().max(1.0), "{dz} vs {fz}");
            assert!((dv - fv).abs() < 1e-5 * fv.abs().max(1.0), "{dv} vs {fv}");
        }
    }
}
