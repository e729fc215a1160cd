//! Adaptive model-based compensation (Eqs 17-20): x_c = A·X_t with A adapted online by a normalised
//! gradient law on low-passed command and measurement (MODEL.md §4).

use crate::filters::{BackwardDifferences, Butterworth4};

/// The AMBC's state: the adapted parameters and the filters feeding the law.
#[derive(Debug, Clone)]
pub struct Ambc {
    gamma: [f64; 4],
    dt: f64,
    integrator: [f64; 4],
    a: [f64; 4],
    target: BackwardDifferences,
    measured: BackwardDifferences,
    command_filter: Butterworth4,
    measured_filter: Butterworth4,
}

#[inline]
fn dot(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

impl Ambc {
    /// Starts from `a_ini` with diagonal gains `gamma` and the law's low-pass at `fc_hz`.
    pub fn new(a_ini: [f64; 4], gamma: [f64; 4], fc_hz: f64, fs_hz: f64) -> Self {
        let dt = 1.0 / fs_hz;
        Ambc {
            gamma,
            dt,
            integrator: a_ini,
            a: a_ini.map(|v| v.max(0.0)),
            target: BackwardDifferences::new(dt),
            measured: BackwardDifferences::new(dt),
            command_filter: Butterworth4::new(fc_hz, fs_hz),
            measured_filter: Butterworth4::new(fc_hz, fs_hz),
        }
    }

    /// The parameters A applied at this tick.
    pub fn parameters(&self) -> [f64; 4] {
        self.a
    }

    /// Commands x_c = A[k]·X_t[k], then adapts: ε = (x̃_c - A·X̃_m)/(1 + X̃_m·X̃_m), I += dt·Γ·ε·X̃_m,
    /// A = max(I, 0) (forward Euler on the unsaturated integrator, as Simulink's Integrator + Saturation).
    #[inline]
    pub fn step(&mut self, x_t: f64, x_p_measured: f64) -> f64 {
        let xt = self.target.push(x_t);
        let x_c = dot(&self.a, &xt);
        let xc_f = self.command_filter.step(x_c);
        let xm = self.measured.push(self.measured_filter.step(x_p_measured));
        let eps = (xc_f - dot(&self.a, &xm)) / (1.0 + dot(&xm, &xm));
        for ((integ, a), (g, x)) in self
            .integrator
            .iter_mut()
            .zip(&mut self.a)
            .zip(self.gamma.iter().zip(&xm))
        {
            *integ += self.dt * g * eps * x;
            *a = integ.max(0.0);
        }
        x_c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_gain_keeps_a_ini_and_acts_as_a_fixed_inverse() {
        let a_ini = [1.0, 0.02, 8e-5, 2e-7];
        let mut ambc = Ambc::new(a_ini, [0.0; 4], 20.0, 4096.0);
        for k in 0..100 {
            ambc.step((k as f64 * 0.01).sin(), 0.0);
        }
        assert_eq!(ambc.parameters(), a_ini);
    }

    #[test]
    fn adapts_towards_the_inverse_of_a_pure_gain_plant() {
        // Plant x_m = 0.5 x_c: the ideal compensator is A = [2, 0, 0, 0].
        let mut ambc = Ambc::new([1.0, 0.0, 0.0, 0.0], [1e5, 0.0, 0.0, 0.0], 20.0, 4096.0);
        let mut x_m = 0.0;
        for k in 0..4096 * 20 {
            let t = k as f64 / 4096.0;
            let x_c = ambc.step((2.0 * std::f64::consts::PI * 1.0 * t).sin(), x_m);
            x_m = 0.5 * x_c;
        }
        let a = ambc.parameters();
        assert!((a[0] - 2.0).abs() < 0.02, "{a:?}");
    }

    #[test]
    fn parameters_never_go_negative() {
        let mut ambc = Ambc::new([1.0, 0.0, 0.0, 0.0], [1e3; 4], 20.0, 4096.0);
        for k in 0..4096 {
            ambc.step(0.0, (k as f64 * 0.05).sin() * 10.0);
            assert!(ambc.parameters().iter().all(|&v| v >= 0.0));
        }
    }
}
