//! Adaptive model-based compensation (Eqs 17-20): x_c = A·X_t with A adapted online by a normalised
//! gradient law on low-passed command and measurement (docs/model.md §4).

use super::derivatives::TargetDerivatives;
use crate::config::RobustSection;
use crate::numerics::filters::{BackwardDifferences, Butterworth4};

/// The robust modifications of the law, resolved against A_ini.
#[derive(Debug, Clone, Copy)]
struct Robust {
    lower: [f64; 4],
    upper: [f64; 4],
    a_ini: [f64; 4],
    leakage_dt: f64,
    dead_zone: f64,
}

/// The AMBC's state: the adapted parameters and the filters feeding the law.
#[derive(Debug, Clone)]
pub struct Ambc {
    gamma: [f64; 4],
    dt: f64,
    integrator: [f64; 4],
    a: [f64; 4],
    target: TargetDerivatives,
    measured: BackwardDifferences,
    command_filter: Butterworth4,
    measured_filter: Butterworth4,
    robust: Option<Robust>,
    /// dt·Γᵢ/μ_max when the step gain is limited: the normaliser is at least Σ of these times x̃ᵢ².
    step_limit: Option<[f64; 4]>,
    last_error: f64,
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
            target: TargetDerivatives::raw(dt),
            measured: BackwardDifferences::new(dt),
            command_filter: Butterworth4::new(fc_hz, fs_hz),
            measured_filter: Butterworth4::new(fc_hz, fs_hz),
            robust: None,
            step_limit: None,
            last_error: 0.0,
        }
    }

    /// The same law with its step gain μ = dt·x̃ᵀΓx̃/m² kept at most `max_step_gain` (in (0, 2)) by
    /// raising the normaliser m² above 1 + x̃ᵀx̃ where needed; 0 leaves the law as it is.
    pub fn with_step_gain_limit(mut self, max_step_gain: f64) -> Self {
        self.step_limit = (max_step_gain > 0.0).then(|| {
            let (dt, gamma) = (self.dt, self.gamma);
            std::array::from_fn(|i| dt * gamma[i] / max_step_gain)
        });
        self
    }

    /// The same law with projection onto [lower, upper]·A_ini, leakage towards A_ini and a dead zone.
    pub fn robust(mut self, r: &RobustSection) -> Self {
        let a_ini = self.integrator;
        self.robust = Some(Robust {
            lower: a_ini.map(|a| r.projection[0] * a),
            upper: a_ini.map(|a| r.projection[1] * a),
            a_ini,
            leakage_dt: r.leakage_per_s * self.dt,
            dead_zone: r.dead_zone_mm,
        });
        self
    }

    /// The same law with the target's derivatives taken by `d` (low-passed) instead of raw differences.
    pub fn with_derivatives(mut self, d: TargetDerivatives) -> Self {
        self.target = d;
        self
    }

    /// The normalised error ε of the last adaptation step, mm.
    pub fn error(&self) -> f64 {
        self.last_error
    }

    /// The compensator frozen at its parameters now, as a linear block from x_t to x_c
    /// (x_c = A·X_t; the adaptation, which does not act on this tick's command, left out).
    pub fn frozen(&self) -> crate::numerics::block::LinearBlock {
        let a = nalgebra::DMatrix::from_row_slice(1, 4, &self.a);
        self.target.linear().outputs_as(&a)
    }

    /// The same compensator applying `a` from now on.
    pub fn with_parameters(&self, a: [f64; 4]) -> Self {
        let mut out = self.clone();
        out.integrator = a;
        out.a = a.map(|v| v.max(0.0));
        out
    }

    /// The parameters A applied at this tick.
    pub fn parameters(&self) -> [f64; 4] {
        self.a
    }

    /// Commands x_c = A[k]·X_t[k], then adapts: ε = (x̃_c - A·X̃_m)/(1 + X̃_m·X̃_m), I += dt·Γ·ε·X̃_m,
    /// A = max(I, 0) (forward Euler on the unsaturated integrator, as Simulink's Integrator + Saturation).
    /// That step changes A·X̃_m by μ·(x̃_c - A·X̃_m) with μ = dt·X̃_mᵀΓX̃_m/(1 + X̃_m·X̃_m), which the
    /// gains allow up to dt·Γ₁ ≈ 170 (where the filtered jerk crosses zero at speed); from μ = 2 on
    /// each step overshoots by more than it corrects. The step-gain limit divides by
    /// max(1 + X̃_m·X̃_m, dt·X̃_mᵀΓX̃_m/μ_max) instead, the paper's law wherever μ ≤ μ_max.
    /// The robust law skips the gradient inside the dead zone, leaks I towards A_ini and projects I
    /// onto its box, so A = I stays bounded whatever the excitation.
    #[inline]
    #[allow(clippy::needless_range_loop)] // four parallel arrays, indexed alike
    pub fn step(&mut self, x_t: f64, x_p_measured: f64) -> f64 {
        let xt = self.target.push(x_t);
        let x_c = dot(&self.a, &xt);
        let xc_f = self.command_filter.step(x_c);
        let xm = self.measured.push(self.measured_filter.step(x_p_measured));
        let mut norm = 1.0 + dot(&xm, &xm);
        if let Some(w) = &self.step_limit {
            let weighted = w[0] * xm[0] * xm[0]
                + w[1] * xm[1] * xm[1]
                + w[2] * xm[2] * xm[2]
                + w[3] * xm[3] * xm[3];
            norm = norm.max(weighted);
        }
        let eps = (xc_f - dot(&self.a, &xm)) / norm;
        self.last_error = eps;
        match self.robust {
            None => {
                for i in 0..4 {
                    self.integrator[i] += self.dt * self.gamma[i] * eps * xm[i];
                    self.a[i] = self.integrator[i].max(0.0);
                }
            }
            Some(r) => {
                let learn = if eps.abs() > r.dead_zone { eps } else { 0.0 };
                for i in 0..4 {
                    let integ = self.integrator[i];
                    let next = integ + self.dt * self.gamma[i] * learn * xm[i]
                        - r.leakage_dt * (integ - r.a_ini[i]);
                    // A non-finite step (a NaN measurement) leaves the parameter where it was.
                    if next.is_finite() {
                        self.integrator[i] = next.clamp(r.lower[i], r.upper[i]);
                    }
                    self.a[i] = self.integrator[i];
                }
            }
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
    fn robust_law_stays_in_its_box_and_leaks_back_to_a_ini() {
        let a_ini = [1.0, 0.02, 8e-5, 2e-7];
        let r = RobustSection {
            enabled: true,
            projection: [0.5, 2.0],
            leakage_per_s: 1.0,
            dead_zone_mm: 0.0,
        };
        let mut ambc = Ambc::new(a_ini, [1e8; 4], 20.0, 4096.0).robust(&r);
        // A measurement unrelated to the command drives the plain law far away.
        for k in 0..4096 * 2 {
            ambc.step((k as f64 * 0.01).sin(), (k as f64 * 0.05).cos() * 10.0);
            let a = ambc.parameters();
            for i in 0..4 {
                assert!((0.5 * a_ini[i]..=2.0 * a_ini[i]).contains(&a[i]), "{a:?}");
            }
        }
        // With nothing to learn, leakage returns A to A_ini (1/s: e^-10 after 10 s).
        for _ in 0..4096 * 10 {
            ambc.step(0.0, 0.0);
        }
        let a = ambc.parameters();
        for i in 0..4 {
            assert!((a[i] / a_ini[i] - 1.0).abs() < 1e-3, "{a:?}");
        }
    }

    #[test]
    fn dead_zone_ignores_errors_below_it() {
        let a_ini = [1.0, 0.0, 0.0, 0.0];
        let r = RobustSection {
            enabled: true,
            projection: [0.5, 2.0],
            leakage_per_s: 0.0,
            dead_zone_mm: 1.0,
        };
        let mut ambc = Ambc::new(a_ini, [1e5, 0.0, 0.0, 0.0], 20.0, 4096.0).robust(&r);
        let mut x_m = 0.0;
        for k in 0..4096 * 5 {
            let t = k as f64 / 4096.0;
            let x_c = ambc.step(0.01 * (2.0 * std::f64::consts::PI * t).sin(), x_m);
            x_m = 0.5 * x_c; // an error of ~0.005 mm, far inside the 1 mm dead zone
        }
        assert_eq!(ambc.parameters(), a_ini);
    }

    /// Eq 20's gains and the bare actuator's A_ini, as in configs/paper.toml.
    fn paper_law() -> Ambc {
        let a_ini = [1.0, 1.9861e-2, 8.4409e-5, 1.9861e-7];
        let gamma = [4.311, 5.852, 2.373, -1.726].map(|g: f64| 10f64.powf(g));
        Ambc::new(a_ini, gamma, 20.0, 4096.0)
    }

    #[test]
    fn the_step_gain_limit_leaves_the_law_alone_where_its_step_gain_is_small() {
        // At 8 Hz (the structure's mode) μ stays far below 1: both laws take the same steps.
        let (mut plain, mut limited) = (paper_law(), paper_law().with_step_gain_limit(1.0));
        let mut x_m = 0.0;
        for k in 0..4096 * 5 {
            let x_t = 0.5 * (2.0 * std::f64::consts::PI * 8.0 * k as f64 / 4096.0).sin();
            let x_c = plain.step(x_t, x_m);
            assert_eq!(limited.step(x_t, x_m), x_c, "tick {k}");
            x_m = 0.75 * x_c;
        }
        assert_eq!(limited.parameters(), plain.parameters());
        assert_ne!(
            plain.parameters(),
            paper_law().parameters(),
            "nothing adapted"
        );
    }

    #[test]
    fn a_zero_step_gain_limit_is_the_paper_law_even_where_a_limit_would_act() {
        // A slow 1 mm sine measured back unchanged: the filtered jerk is small against the speed,
        // μ runs to about 10, and a limit of 1 changes the steps; a limit of 0 changes none.
        let mut plain = paper_law();
        let (mut off, mut on) = (
            plain.clone().with_step_gain_limit(0.0),
            plain.clone().with_step_gain_limit(1.0),
        );
        let mut differs = false;
        for k in 0..4096 {
            let x = (2.0 * std::f64::consts::PI * 0.3 * k as f64 / 4096.0).sin();
            let x_c = plain.step(x, x);
            assert_eq!(off.step(x, x), x_c, "tick {k}");
            on.step(x, x);
            differs |= on.parameters() != plain.parameters();
        }
        assert_eq!(off.parameters(), plain.parameters());
        assert!(differs, "the limit never acted");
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
