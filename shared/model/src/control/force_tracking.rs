//! Force tracking under an uncertain spring: an online estimate of the compliance spring's stiffness
//! and a slow outer loop on the measured force. Both are options of every compensator, bounded so that
//! neither can drive the test away: the estimate stays in a box around the nominal stiffness and the
//! loop's correction has a fixed authority in mm.

use crate::config::{ForceLoopSection, SpringEstimateSection};
use crate::rig::spring::SpringLaw;

/// Recursive least squares with exponential forgetting on f_m - kc3·δ³ = kc·δ, δ = x_p - x_e: the
/// linear stiffness of the spring's law with its nominal cubic term kc3 (0: f_m = kc·δ).
///
/// The regressor (the measured elongation) carries only the displacement transducers' noise, four
/// orders below the load cell's relative noise, so the estimate is practically unbiased; updates pause
/// while the elongation is too small to excite it, which also keeps the covariance from winding up.
#[derive(Debug, Clone)]
pub struct SpringEstimator {
    kc: f64,
    p: f64,
    p_max: f64,
    lambda: f64,
    min_elongation: f64,
    lower: f64,
    upper: f64,
    kc3: f64,
}

impl SpringEstimator {
    /// Starts at the nominal law's stiffness with the section's forgetting, gate and bounds; the
    /// nominal law's cubic coefficient is taken as known (the estimate is of the linear stiffness).
    pub fn new(nominal: SpringLaw, s: &SpringEstimateSection) -> Self {
        let kc_nominal = nominal.k;
        // Initial covariance: a prior of "nominal ± 100 %" seen through a 1 mm elongation.
        let p0 = kc_nominal * kc_nominal;
        SpringEstimator {
            kc: kc_nominal,
            p: p0,
            p_max: p0,
            lambda: s.forgetting_factor,
            min_elongation: s.min_elongation_mm,
            lower: s.bounds[0] * kc_nominal,
            upper: s.bounds[1] * kc_nominal,
            kc3: nominal.k3,
        }
    }

    /// The stiffness estimate now, kN/mm.
    #[inline]
    pub fn stiffness(&self) -> f64 {
        self.kc
    }

    /// One measurement: load-cell force `f_m` (kN) over elongation `dx` = x_p - x_e (mm).
    #[inline]
    pub fn update(&mut self, f_m: f64, dx: f64) -> f64 {
        // The force less the law's known cubic term (for a linear law f_m − 0, the force bit for bit).
        let f_m = f_m - self.kc3 * dx * dx * dx;
        if dx.abs() >= self.min_elongation && f_m.is_finite() && dx.is_finite() {
            let gain = self.p * dx / (self.lambda + self.p * dx * dx);
            self.kc = (self.kc + gain * (f_m - self.kc * dx)).clamp(self.lower, self.upper);
            self.p = ((1.0 - gain * dx) * self.p / self.lambda).min(self.p_max);
        }
        self.kc
    }
}

/// Integral action on the force error, as a bounded correction of the target displacement.
#[derive(Debug, Clone)]
pub struct ForceLoop {
    gain_dt: f64,
    limit: f64,
    correction: f64,
}

impl ForceLoop {
    /// The loop of a section at tick period `dt`.
    pub fn new(s: &ForceLoopSection, dt: f64) -> Self {
        ForceLoop {
            gain_dt: s.gain_per_s * dt,
            limit: s.limit_mm,
            correction: 0.0,
        }
    }

    /// The correction now, mm.
    #[inline]
    pub fn correction(&self) -> f64 {
        self.correction
    }

    /// The loop as a linear block over inputs [f_t, f_m] at stiffness `kc` (its clamp left out):
    /// state the correction, output the correction after this tick's step.
    pub fn linear(&self, kc: f64) -> crate::numerics::block::LinearBlock {
        use nalgebra::DMatrix;
        let g = self.gain_dt / kc;
        crate::numerics::block::LinearBlock::new(
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::from_row_slice(1, 2, &[g, -g]),
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::from_row_slice(1, 2, &[g, -g]),
        )
    }

    /// Integrates the force error (f_t - f_m) through stiffness `kc` and returns the correction, mm.
    #[inline]
    pub fn update(&mut self, f_t: f64, f_m: f64, kc: f64) -> f64 {
        let step = self.gain_dt * (f_t - f_m) / kc;
        if step.is_finite() {
            self.correction = (self.correction + step).clamp(-self.limit, self.limit);
        }
        self.correction
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn section() -> SpringEstimateSection {
        SpringEstimateSection {
            enabled: true,
            ..SpringEstimateSection::default()
        }
    }

    fn law(k: f64, k3: f64) -> SpringLaw {
        SpringLaw { k, k3 }
    }

    #[test]
    fn estimate_converges_to_the_true_stiffness_through_load_cell_noise() {
        let (nominal, truth) = (0.5397, 0.85 * 0.5397);
        let mut est = SpringEstimator::new(law(nominal, 0.0), &section());
        let noise = Normal::new(0.0, 2.18e-3).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for k in 0..4096 * 4 {
            let dx = (k as f64 * 0.01).sin();
            est.update(truth * dx + noise.sample(&mut rng), dx);
        }
        let rel = est.stiffness() / truth - 1.0;
        assert!(rel.abs() < 1e-3, "off by {:.3} %", 100.0 * rel);
    }

    #[test]
    fn estimate_of_a_cubic_spring_is_its_linear_stiffness_given_the_cubic_term() {
        let (nominal, truth, kc3) = (0.5397, 0.9 * 0.5397, 0.01054);
        let mut with = SpringEstimator::new(law(nominal, kc3), &section());
        let mut without = SpringEstimator::new(law(nominal, 0.0), &section());
        let (mut lo, mut hi) = (f64::INFINITY, 0.0_f64);
        for k in 0..4096 * 4 {
            let dx = 3.2 * (k as f64 * 0.01).sin();
            let f = truth * dx + kc3 * dx * dx * dx;
            with.update(f, dx);
            if k > 4096 * 2 {
                let s = without.update(f, dx);
                (lo, hi) = (lo.min(s), hi.max(s));
            } else {
                without.update(f, dx);
            }
        }
        let rel = with.stiffness() / truth - 1.0;
        assert!(rel.abs() < 1e-6, "off by {:.3} %", 100.0 * rel);
        // Without the cubic term the estimate stays above the linear stiffness: the law's secant.
        assert!(lo > truth * 1.01 && hi < truth * 1.25, "[{lo}, {hi}]");
    }

    #[test]
    fn estimate_holds_without_excitation_and_stays_in_its_bounds() {
        let mut est = SpringEstimator::new(law(1.0, 0.0), &section());
        for _ in 0..100_000 {
            est.update(5.0, 1e-4); // elongation below the gate: nothing learned
        }
        assert_eq!(est.stiffness(), 1.0);
        for _ in 0..10_000 {
            est.update(10.0, 1.0); // a "stiffness" of 10 against bounds [0.5, 2]
        }
        assert_eq!(est.stiffness(), 2.0);
        est.update(f64::NAN, 1.0);
        assert_eq!(est.stiffness(), 2.0);
    }

    #[test]
    fn force_loop_removes_a_constant_force_bias_within_its_authority() {
        let s = ForceLoopSection {
            enabled: true,
            gain_per_s: 5.0,
            limit_mm: 0.5,
        };
        let mut fl = ForceLoop::new(&s, 1.0 / 4096.0);
        // Plant: f_m = kc·(x + correction) with a spring 10 % stiffer than believed.
        let (kc, f_t) = (0.5, 0.1);
        let x = f_t / kc;
        let mut f_m = 1.1 * kc * x;
        for _ in 0..4096 * 5 {
            let c = fl.update(f_t, f_m, kc);
            f_m = 1.1 * kc * (x + c);
        }
        assert!((f_m - f_t).abs() < 1e-6, "{f_m}");
        // A bias it cannot remove saturates at the limit instead of growing.
        for _ in 0..4096 * 100 {
            fl.update(10.0, 0.0, kc);
        }
        assert_eq!(fl.correction(), 0.5);
    }
}
