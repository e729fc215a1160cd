//! The benchmark's control plant for a displacement-based test: servo-valve, actuator with
//! control-structure interaction (CSI), force saturation and the specimen, in kN, mm, s.
//!
//! State [q, q̇, F, x, ẋ], inputs [u, f_held] (both held over the tick):
//!
//! ```text
//! q̈ + β1 q̇ + β2 q = a1β0 (u - x)       servo-valve on the true displacement error
//! Ḟ + a3 F = q - a2 ẋ                   actuator, a2 ẋ the CSI on the true velocity
//! me ẍ + ce ẋ + ke x = sat(F)           specimen, sat = ±8.9 kN
//! ```
//!
//! A hysteretic specimen (`[specimen.hysteresis]`, docs/model.md §10) replaces ke x by the Bouc-Wen
//! force α ke x + (1 − α) ke z, the states and z stepped by RK4 with the inputs held.
//!
//! Dimensions (F in kN, x in mm): Ḟ and q are kN/s, so a2 = q/ẋ is kN/mm and a1β0 = q̈/e is
//! kN/(mm·s³); the benchmark's SI values (N/m and N/(m·s³)) scale by 1e-6, as the project's
//! `[actuator]` does (a1β0 = 2.13e7, a2 = 4.23 in configs/paper.toml).

use crate::config::Integrator;
use crate::hysteresis::{BlockSpecimen, BoucWen};
use crate::numerics::lti::Discrete;
use crate::numerics::transfer::{TransferFunction, poly_add, poly_mul};
use nalgebra::{Complex, DMatrix, SMatrix, SVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The factor from SI to kN, mm, s shared by mass (kg), stiffness (N/m) and damping (N·s/m).
pub const SI_TO_KN_MM: f64 = 1e-6;

/// Number of plant states [q, q̇, F, x, ẋ].
pub const PLANT_STATES: usize = 5;
const F: usize = 2;
const X: usize = 3;
const V: usize = 4;

/// The physical substructure: DOF 1's mass, damping and stiffness (kN, mm, s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Specimen {
    /// m_e, kN·s²/mm (29.13 kg).
    pub mass_kn_s2_per_mm: f64,
    /// c_e = 2 ζ_e m_e sqrt(k_e/m_e), kN·s/mm.
    pub damping_kn_s_per_mm: f64,
    /// k_e, kN/mm (1190e3 N/m).
    pub stiffness_kn_per_mm: f64,
}

/// The specimen's damping ratio ζ_e.
pub const SPECIMEN_DAMPING_RATIO: f64 = 0.0097;

impl Specimen {
    /// A specimen of mass `me` and stiffness `ke` with the benchmark's damping ratio ζ_e.
    pub fn with_ratio(me: f64, ke: f64) -> Self {
        Specimen {
            mass_kn_s2_per_mm: me,
            damping_kn_s_per_mm: 2.0 * SPECIMEN_DAMPING_RATIO * me * (ke / me).sqrt(),
            stiffness_kn_per_mm: ke,
        }
    }

    /// The benchmark's nominal specimen: m_e = 29.13 kg, k_e = 1190e3 N/m, ζ_e = 0.0097.
    pub fn nominal() -> Self {
        Self::with_ratio(29.13 * SI_TO_KN_MM, 1190e3 * SI_TO_KN_MM)
    }
}

/// The benchmark's transfer-system parameters in kN, mm, s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParameters {
    /// Servo-valve gain a1β0, kN/(mm·s³) (2.1283e13 N/(m·s³)).
    pub a1_beta0: f64,
    /// CSI gain a2, kN/mm (4.2297e6 N/m: a2·ẋ is a force rate).
    pub a2_kn_per_mm: f64,
    /// Actuator pole a3, 1/s.
    pub a3_per_s: f64,
    /// Servo-valve β1, 1/s.
    pub beta1_per_s: f64,
    /// Servo-valve β2, 1/s².
    pub beta2_per_s2: f64,
    /// The specimen.
    pub specimen: Specimen,
    /// The actuator's force capacity, kN (8900 N).
    pub force_limit_kn: f64,
    /// The design model's scale `gain` (only in [`PlantParameters::design_model`], not in the loop).
    pub gain: f64,
}

/// Standard deviations of the perturbed runs: β1, β2, a3 (1/s, 1/s², 1/s) and k_e (kN/mm).
pub const PERTURBATION_SIGMA: [f64; 4] = [3.3, 3.3e3, 1.3, 50e3 * SI_TO_KN_MM];

impl PlantParameters {
    /// The benchmark's nominal plant.
    pub fn nominal() -> Self {
        PlantParameters {
            a1_beta0: 2.1283e13 * SI_TO_KN_MM,
            a2_kn_per_mm: 4.2297e6 * SI_TO_KN_MM,
            a3_per_s: 3.3,
            beta1_per_s: 425.0,
            beta2_per_s2: 9.9976e4,
            specimen: Specimen::nominal(),
            force_limit_kn: 8900.0 * 1e-3,
            gain: 1.0261,
        }
    }

    /// The nominal plant moved by `z` standard deviations of [`PERTURBATION_SIGMA`] in β1, β2, a3 and
    /// k_e; c_e follows k_e at the same ζ_e.
    pub fn with_deviations(z: [f64; 4]) -> Self {
        let mut p = Self::nominal();
        let s = PERTURBATION_SIGMA;
        p.beta1_per_s += s[0] * z[0];
        p.beta2_per_s2 += s[1] * z[1];
        p.a3_per_s += s[2] * z[2];
        let me = p.specimen.mass_kn_s2_per_mm;
        p.specimen = Specimen::with_ratio(me, p.specimen.stiffness_kn_per_mm + s[3] * z[3]);
        p
    }

    /// A perturbed plant, the deviations drawn N(0, 1) from a ChaCha8 stream seeded with `seed` (in the
    /// order β1, β2, a3, k_e), so a seed names one plant.
    pub fn perturbed(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut z = [0.0; 4];
        for v in &mut z {
            *v = StandardNormal.sample(&mut rng);
        }
        Self::with_deviations(z)
    }

    /// The continuous loop ẋ = A x + B [u, f_held]: with `saturated` the specimen is driven by the
    /// held force input instead of the state F.
    pub fn state_space(
        &self,
        saturated: bool,
    ) -> (
        SMatrix<f64, PLANT_STATES, PLANT_STATES>,
        SMatrix<f64, PLANT_STATES, 2>,
    ) {
        let s = &self.specimen;
        let me = s.mass_kn_s2_per_mm;
        let mut a = SMatrix::<f64, PLANT_STATES, PLANT_STATES>::zeros();
        a[(0, 1)] = 1.0;
        a[(1, 0)] = -self.beta2_per_s2;
        a[(1, 1)] = -self.beta1_per_s;
        a[(1, X)] = -self.a1_beta0;
        a[(F, 0)] = 1.0;
        a[(F, F)] = -self.a3_per_s;
        a[(F, V)] = -self.a2_kn_per_mm;
        a[(X, V)] = 1.0;
        a[(V, X)] = -s.stiffness_kn_per_mm / me;
        a[(V, V)] = -s.damping_kn_s_per_mm / me;
        if !saturated {
            a[(V, F)] = 1.0 / me;
        }
        let mut b = SMatrix::<f64, PLANT_STATES, 2>::zeros();
        b[(1, 0)] = self.a1_beta0;
        b[(V, 1)] = 1.0 / me;
        (a, b)
    }

    /// x/u of the loop as wired, feedback(Gs·G0, 1) with G0 = feedback(Ga·Gest, Gcsi): no `gain`.
    pub fn transfer_function(&self) -> TransferFunction {
        let s = &self.specimen;
        let valve = [1.0, self.beta1_per_s, self.beta2_per_s2];
        let specimen = [
            s.mass_kn_s2_per_mm,
            s.damping_kn_s_per_mm,
            s.stiffness_kn_per_mm,
        ];
        // G0 = Ga·Gest / (1 + Ga·Gest·a2 s) = 1 / ((s + a3)(me s² + ce s + ke) + a2 s).
        let g0_den = poly_add(
            &poly_mul(&[1.0, self.a3_per_s], &specimen),
            &[self.a2_kn_per_mm, 0.0],
        );
        TransferFunction::new(vec![self.a1_beta0], poly_mul(&valve, &g0_den))
            .unity_feedback()
            .monic()
    }

    /// The benchmark's design model G_plant = gain · feedback(Gs·G0, 1).
    pub fn design_model(&self) -> TransferFunction {
        let tf = self.transfer_function();
        TransferFunction::new(tf.num.iter().map(|c| c * self.gain).collect(), tf.den)
    }

    /// The loop's x/u response at `f_hz` from its continuous state space (no `gain`).
    pub fn response_at_hz(&self, f_hz: f64) -> Complex<f64> {
        let (a, b) = self.state_space(false);
        let s = Complex::new(0.0, 2.0 * std::f64::consts::PI * f_hz);
        solve_x(&a, &b, s)
    }
}

/// The displacement response X of (sI - A) x = B[:, 0] at `s`.
fn solve_x(
    a: &SMatrix<f64, PLANT_STATES, PLANT_STATES>,
    b: &SMatrix<f64, PLANT_STATES, 2>,
    s: Complex<f64>,
) -> Complex<f64> {
    let n = PLANT_STATES;
    let m = DMatrix::from_fn(n, n, |r, c| {
        let diagonal = if r == c { s } else { Complex::new(0.0, 0.0) };
        diagonal - a[(r, c)]
    });
    let rhs = DMatrix::from_fn(n, 1, |r, _| Complex::new(b[(r, 0)], 0.0));
    m.lu()
        .solve(&rhs)
        .map_or(Complex::new(f64::NAN, f64::NAN), |x| x[(X, 0)])
}

/// One tick's plant outputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantOutput {
    /// The specimen's true displacement x, mm.
    pub x_mm: f64,
    /// Its velocity ẋ, mm/s.
    pub v_mm_per_s: f64,
    /// The actuator force on the specimen (saturated), kN.
    pub force_kn: f64,
}

/// The displacement-based plant stepped once per tick, the command held over the tick.
///
/// Below the force limit the whole loop is one linear block; while |F| exceeds the limit at a tick's
/// start the specimen is driven by the limit force, held over that tick, and the actuator runs on.
#[derive(Debug, Clone)]
pub struct DisplacementPlant {
    /// The linear loop's step; for a hysteretic specimen the loop linearised at rest.
    linear: Discrete<PLANT_STATES, 2>,
    saturated: Discrete<PLANT_STATES, 2>,
    /// A hysteretic specimen's step, used instead of `linear` and `saturated`.
    hysteretic: Option<Box<HystereticPlant>>,
    state: SVector<f64, PLANT_STATES>,
    limit: f64,
    dt: f64,
}

/// The loop with the specimen's elastic part α ke (below the limit and saturated), and the law.
#[derive(Debug, Clone)]
struct HystereticPlant {
    a: SMatrix<f64, PLANT_STATES, PLANT_STATES>,
    b: SMatrix<f64, PLANT_STATES, 2>,
    a_saturated: SMatrix<f64, PLANT_STATES, PLANT_STATES>,
    b_saturated: SMatrix<f64, PLANT_STATES, 2>,
    specimen: BlockSpecimen,
}

impl DisplacementPlant {
    /// The plant of `p` at rest, stepped at `dt` s with `method`.
    pub fn new(p: &PlantParameters, dt: f64, method: Integrator) -> Self {
        Self::with_law(p, dt, method, None)
    }

    /// The plant of `p` at rest with the specimen's Bouc-Wen law `law` (none: linear, stepped by
    /// `method`; a law: by RK4, its linear model at rest the tangent ke (α + (1 − α) A)).
    pub fn with_law(
        p: &PlantParameters,
        dt: f64,
        method: Integrator,
        law: Option<BoucWen>,
    ) -> Self {
        let with_stiffness = |k: f64| {
            let mut q = *p;
            q.specimen.stiffness_kn_per_mm = k;
            q
        };
        let at_rest = law.map_or(*p, |l| {
            with_stiffness(l.k * (l.alpha + (1.0 - l.alpha) * l.a))
        });
        let (a, b) = at_rest.state_space(false);
        let (a_sat, b_sat) = at_rest.state_space(true);
        let hysteretic = law.map(|l| {
            let elastic = with_stiffness(l.alpha * l.k);
            let (a, b) = elastic.state_space(false);
            let (a_saturated, b_saturated) = elastic.state_space(true);
            Box::new(HystereticPlant {
                a,
                b,
                a_saturated,
                b_saturated,
                specimen: BlockSpecimen::new(l, p.specimen.mass_kn_s2_per_mm, V),
            })
        });
        DisplacementPlant {
            linear: Discrete::new(&a, &b, dt, method),
            saturated: Discrete::new(&a_sat, &b_sat, dt, method),
            hysteretic,
            state: SVector::zeros(),
            limit: p.force_limit_kn,
            dt,
        }
    }

    /// A hysteretic specimen's restoring force (kN) and z (mm) now; none for a linear one.
    pub fn hysteresis(&self) -> Option<(f64, f64)> {
        self.hysteretic
            .as_ref()
            .map(|h| (h.specimen.force(self.state[X]), h.specimen.z()))
    }

    /// The force on the specimen now: F clamped to the capacity.
    pub fn force_kn(&self) -> f64 {
        self.state[F].clamp(-self.limit, self.limit)
    }

    /// The outputs of the current state.
    pub fn output(&self) -> PlantOutput {
        PlantOutput {
            x_mm: self.state[X],
            v_mm_per_s: self.state[V],
            force_kn: self.force_kn(),
        }
    }

    /// Advances one tick under the command `u_mm` and returns the outputs at the tick's end.
    pub fn tick(&mut self, u_mm: f64) -> PlantOutput {
        let f = self.state[F];
        let held = if f.abs() <= self.limit {
            None
        } else {
            Some(self.limit.copysign(f))
        };
        let u = SVector::<f64, 2>::new(u_mm, held.unwrap_or(0.0));
        match (&mut self.hysteretic, held) {
            (None, None) => self.linear.step(&mut self.state, &u),
            (None, Some(_)) => self.saturated.step(&mut self.state, &u),
            (Some(h), None) => h.specimen.step(&h.a, &h.b, &mut self.state, &u, self.dt),
            (Some(h), Some(_)) => {
                h.specimen
                    .step(&h.a_saturated, &h.b_saturated, &mut self.state, &u, self.dt)
            }
        }
        self.output()
    }

    /// The unsaturated plant as a linear block from the command to [x, ẋ, force] (read before the
    /// step).
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        let mut c = nalgebra::DMatrix::zeros(3, PLANT_STATES);
        c[(0, X)] = 1.0;
        c[(1, V)] = 1.0;
        c[(2, F)] = 1.0;
        let two = self.linear.linear(c, nalgebra::DMatrix::zeros(3, 2));
        two.inputs_as(&nalgebra::DMatrix::from_row_slice(2, 1, &[1.0, 0.0]))
    }

    /// The stepped (unsaturated) loop's x/u response to a command sampled at the tick, at `f_hz`:
    /// X(z)/U(z) of the discrete block at z = e^{jωT}.
    pub fn response_at_hz(&self, f_hz: f64) -> Complex<f64> {
        let z = Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * f_hz * self.dt);
        solve_x(&self.linear.phi, &self.linear.gamma, z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 4096.0;

    #[test]
    fn parameters_in_kn_mm_s_match_the_projects_actuator() {
        // configs/paper.toml's [actuator] is this actuator rounded to three digits.
        let p = PlantParameters::nominal();
        for (got, paper) in [
            (p.a1_beta0, 2.13e7),
            (p.a2_kn_per_mm, 4.23),
            (p.a3_per_s, 3.3),
            (p.beta1_per_s, 425.0),
            (p.beta2_per_s2, 1.0e5),
        ] {
            assert!((got / paper - 1.0).abs() < 2e-3, "{got} vs {paper}");
        }
        let s = p.specimen;
        assert!((s.mass_kn_s2_per_mm - 2.913e-5).abs() < 1e-12);
        assert!((s.stiffness_kn_per_mm - 1.19).abs() < 1e-12);
        // c_e = 2·0.0097·sqrt(1.19e6 N/m · 29.13 kg) = 114.2 N·s/m.
        assert!((s.damping_kn_s_per_mm / 1.1422e-4 - 1.0).abs() < 1e-3);
    }

    #[test]
    fn the_loops_static_gain_is_its_loop_gain_closed_by_unity_feedback() {
        let p = PlantParameters::nominal();
        let dc = p.transfer_function().at_hz(0.0).re;
        let loop_gain = p.a1_beta0 / (p.beta2_per_s2 * p.a3_per_s * p.specimen.stiffness_kn_per_mm);
        assert!((dc - loop_gain / (1.0 + loop_gain)).abs() < 1e-12, "{dc}");
        // The design model is the same loop scaled by `gain`.
        let f = 7.0;
        let ratio = p.design_model().at_hz(f) / p.transfer_function().at_hz(f);
        assert!((ratio - Complex::new(p.gain, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn the_stepped_plant_agrees_with_the_transfer_function_within_one_percent_to_20_hz() {
        for p in [PlantParameters::nominal(), PlantParameters::perturbed(7)] {
            let plant = DisplacementPlant::new(&p, DT, Integrator::Rk4);
            let tf = p.transfer_function();
            let (mut worst_complex, mut worst_mag) = (0.0f64, 0.0f64);
            for i in 1..=200 {
                let f = 0.1 * i as f64;
                let g = tf.at_hz(f);
                // The state space and the TF form are the same loop to rounding.
                assert!((p.response_at_hz(f) - g).norm() < 1e-9 * g.norm(), "{f} Hz");
                let d = plant.response_at_hz(f);
                // Holding the command over a tick delays it by half a tick on average.
                let half_tick = Complex::from_polar(1.0, -std::f64::consts::PI * f * DT);
                worst_complex = worst_complex.max((d - g * half_tick).norm() / g.norm());
                worst_mag = worst_mag.max((d.norm() / g.norm() - 1.0).abs());
            }
            assert!(worst_complex < 0.01, "complex error {worst_complex}");
            assert!(worst_mag < 0.01, "magnitude error {worst_mag}");
        }
    }

    #[test]
    fn a_simulated_sine_has_the_discrete_response() {
        let p = PlantParameters::nominal();
        let mut plant = DisplacementPlant::new(&p, DT, Integrator::Rk4);
        let f = 10.0;
        let w = 2.0 * std::f64::consts::PI * f;
        let n = 4096 * 4;
        // Settle for 4 s, then project one second of x onto the command's sine and cosine.
        let (mut c, mut s) = (0.0, 0.0);
        for k in 0..2 * n {
            let t = k as f64 * DT;
            let out = plant.tick(0.5 * (w * t).sin());
            if k >= n {
                let te = (k + 1) as f64 * DT;
                s += out.x_mm * (w * te).sin();
                c += out.x_mm * (w * te).cos();
            }
        }
        // x = 0.5|H| sin(ωt + φ) ⇒ Σ x sin = 0.5 n/2 |H| cos φ, Σ x cos = 0.5 n/2 |H| sin φ.
        let h = Complex::new(s, c) / (0.25 * n as f64);
        let want = plant.response_at_hz(f);
        assert!((h - want).norm() < 2e-3 * want.norm(), "{h} vs {want}");
    }

    #[test]
    fn a_large_command_is_held_to_the_force_capacity() {
        let p = PlantParameters::nominal();
        let mut plant = DisplacementPlant::new(&p, DT, Integrator::Rk4);
        let mut peak: f64 = 0.0;
        let mut out = PlantOutput::default();
        for _ in 0..5 * 4096 {
            out = plant.tick(100.0);
            peak = peak.max(out.force_kn.abs());
        }
        assert!(peak <= p.force_limit_kn, "{peak}");
        // Held at 8.9 kN the specimen settles at 8.9 / k_e = 7.479 mm, far short of the command.
        let settled = p.force_limit_kn / p.specimen.stiffness_kn_per_mm;
        assert!(
            (out.x_mm - settled).abs() < 1e-3,
            "{} vs {settled}",
            out.x_mm
        );
    }

    #[test]
    fn a_seed_names_one_perturbed_plant_and_draws_have_the_benchmarks_spread() {
        assert_eq!(PlantParameters::perturbed(3), PlantParameters::perturbed(3));
        assert_ne!(PlantParameters::perturbed(3), PlantParameters::perturbed(4));
        let nominal = PlantParameters::nominal();
        let n = 4000;
        let mut sq = [0.0; 4];
        for seed in 0..n {
            let p = PlantParameters::perturbed(seed);
            let d = [
                p.beta1_per_s - nominal.beta1_per_s,
                p.beta2_per_s2 - nominal.beta2_per_s2,
                p.a3_per_s - nominal.a3_per_s,
                p.specimen.stiffness_kn_per_mm - nominal.specimen.stiffness_kn_per_mm,
            ];
            for i in 0..4 {
                sq[i] += d[i] * d[i];
            }
            assert_eq!(p.a1_beta0, nominal.a1_beta0);
        }
        for i in 0..4 {
            let sd = (sq[i] / n as f64).sqrt();
            assert!((sd / PERTURBATION_SIGMA[i] - 1.0).abs() < 0.05, "{i}: {sd}");
        }
    }

    /// A Bouc-Wen law on the nominal specimen: D_y = (1/(0.5 + 0.5))^(1/2) = 1 mm.
    fn law(alpha: f64) -> BoucWen {
        BoucWen {
            k: PlantParameters::nominal().specimen.stiffness_kn_per_mm,
            alpha,
            a: 1.0,
            beta: 0.5,
            gamma: 0.5,
            n: 2.0,
        }
    }

    #[test]
    fn alpha_one_through_the_hysteretic_step_is_the_linear_plant() {
        let p = PlantParameters::nominal();
        let mut linear = DisplacementPlant::new(&p, DT, Integrator::Rk4);
        let mut forced = DisplacementPlant::with_law(&p, DT, Integrator::Rk4, Some(law(1.0)));
        let (mut err, mut peak) = ([0.0f64; 3], [0.0f64; 3]);
        for k in 0..3 * 4096 {
            let t = k as f64 * DT;
            // A sine, then a step far beyond the force capacity (12 mm · 1.19 kN/mm > 8.9 kN).
            let u = if t < 2.0 {
                3.0 * (2.0 * std::f64::consts::PI * 2.0 * t).sin()
            } else {
                12.0
            };
            let (a, b) = (forced.tick(u), linear.tick(u));
            for (i, (a, b)) in [
                (a.x_mm, b.x_mm),
                (a.v_mm_per_s, b.v_mm_per_s),
                (a.force_kn, b.force_kn),
            ]
            .into_iter()
            .enumerate()
            {
                err[i] = err[i].max((a - b).abs());
                peak[i] = peak[i].max(b.abs());
            }
        }
        assert_eq!(
            peak[2], p.force_limit_kn,
            "the saturated branch was stepped too"
        );
        for i in 0..3 {
            assert!(
                err[i] <= 1e-12 * peak[i],
                "output {i}: {} of {}",
                err[i],
                peak[i]
            );
        }
    }

    #[test]
    fn a_hysteretic_specimen_yields_and_dissipates_energy() {
        let p = PlantParameters::nominal();
        let l = law(0.1);
        let d_y = l.yield_displacement();
        assert!((d_y - 1.0).abs() < 1e-12);
        let mut plant = DisplacementPlant::with_law(&p, DT, Integrator::Rk4, Some(l));
        let (mut z_peak, mut x_peak, mut energy) = (0.0f64, 0.0f64, 0.0);
        let (mut x0, mut f0) = (0.0, 0.0);
        let cycles = 3;
        for k in 0..cycles * 4096 {
            let t = (k + 1) as f64 * DT;
            // 4 mm at 1 Hz: 4 D_y, the force far below the capacity (≈ 1.5 kN).
            let out = plant.tick(4.0 * (2.0 * std::f64::consts::PI * t).sin());
            let (f_r, z) = plant.hysteresis().expect("a hysteretic specimen");
            energy += 0.5 * (f_r + f0) * (out.x_mm - x0);
            (x0, f0) = (out.x_mm, f_r);
            z_peak = z_peak.max(z.abs());
            x_peak = x_peak.max(out.x_mm.abs());
        }
        // z saturates at D_y on loading, never beyond it.
        assert!(
            z_peak > 0.97 * d_y && z_peak <= d_y + 1e-9,
            "peak |z| {z_peak}"
        );
        assert!(x_peak > 3.0 * d_y, "peak x {x_peak}");
        // The loop's area: positive, and within the elastic-perfectly-plastic loop of the same
        // yield force (1 − α)·k·D_y, 4·(1 − α)·k·D_y·(X − D_y) a cycle (the smooth law's knee
        // cuts its corners).
        let epp = 4.0 * (1.0 - l.alpha) * l.k * d_y * (x_peak - d_y) * cycles as f64;
        assert!(
            energy > 0.5 * epp && energy < epp,
            "{energy} kN·mm of {epp}"
        );
        assert!(
            DisplacementPlant::new(&p, DT, Integrator::Rk4)
                .hysteresis()
                .is_none()
        );
    }
}
