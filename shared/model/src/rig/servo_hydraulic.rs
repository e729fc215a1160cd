//! The virtual servo-hydraulic rig: servo-valve, actuator with control-structure interaction, piston,
//! compliance spring and specimen (docs/model.md §3), with its sensors.
//!
//! State [q, q̇, F, x_p, ẋ_p, x_e, ẋ_e], input the command x_c (held over the tick):
//!
//! ```text
//! q̈ + β1 q̇ + β2 q = a1β0 (x_c - x_p)        servo-valve under the unity P-loop
//! Ḟ + a3 F = q - a2 ẋ_p                       actuator, a2 ẋ_p the natural velocity feedback
//! mp ẍ_p = F - kc (x_p - x_e)                 piston
//! me ẍ_e + ce ẋ_e + ke x_e = kc (x_p - x_e)   specimen
//! ```
//!
//! with kc (x_p - x_e) the linear spring. A cubic spring (kc3 ≠ 0) adds kc3 (x_p - x_e)³ to both
//! spring forces; a hysteretic specimen (docs/model.md §10) replaces ke x_e by the Bouc-Wen force
//! α ke x_e + (1 − α) ke z and adds z to the states. Either is stepped by one RK4 step a tick on the
//! whole right-hand side with the command held ([`NonlinearStep`]); a linear rig keeps the
//! precomputed step matrix.

use super::{Command, Measurement, Reading, Rig, RigFault};
use crate::config::{ActuatorSection, Config};
use crate::hysteresis::specimen::rk4_with_z;
use crate::hysteresis::{BlockSpecimen, BoucWen};
use crate::numerics::lti::Discrete;
use crate::numerics::transfer::{TransferFunction, poly_mul};
use crate::rig::sensors::{Dac, Sensors};
use crate::rig::spring::SpringLaw;
use nalgebra::{Complex, DMatrix, SMatrix, SVector};

/// Number of rig states.
pub const RIG_STATES: usize = 7;
const XP: usize = 3;
const XE: usize = 5;
const VE: usize = 6;

/// The rig's continuous model ẋ = A x + B x_c.
#[derive(Debug, Clone, PartialEq)]
pub struct RigModel {
    /// State matrix.
    pub a: SMatrix<f64, RIG_STATES, RIG_STATES>,
    /// Input matrix.
    pub b: SMatrix<f64, RIG_STATES, 1>,
}

impl RigModel {
    /// The rig of a config, with the *true* spring and specimen.
    pub fn from_config(c: &Config) -> Self {
        let s = &c.specimen;
        Self::new(
            &c.actuator,
            c.spring.kc_true_kn_per_mm,
            s.mass_kn_s2_per_mm,
            s.damping_kn_s_per_mm,
            s.stiffness_kn_per_mm,
        )
    }

    /// The rig from its parts: actuator, spring kc and specimen (me, ce, ke).
    pub fn new(act: &ActuatorSection, kc: f64, me: f64, ce: f64, ke: f64) -> Self {
        let mp = act.piston_mass_kn_s2_per_mm;
        let mut a = SMatrix::<f64, RIG_STATES, RIG_STATES>::zeros();
        a[(0, 1)] = 1.0;
        a[(1, 0)] = -act.beta2_per_s2;
        a[(1, 1)] = -act.beta1_per_s;
        a[(1, XP)] = -act.a1_beta0;
        a[(2, 0)] = 1.0;
        a[(2, 2)] = -act.a3_per_s;
        a[(2, 4)] = -act.a2_kn_s_per_mm;
        a[(XP, 4)] = 1.0;
        a[(4, 2)] = 1.0 / mp;
        a[(4, XP)] = -kc / mp;
        a[(4, XE)] = kc / mp;
        a[(XE, VE)] = 1.0;
        a[(VE, XP)] = kc / me;
        a[(VE, XE)] = -(kc + ke) / me;
        a[(VE, VE)] = -ce / me;
        let mut b = SMatrix::<f64, RIG_STATES, 1>::zeros();
        b[1] = act.a1_beta0;
        RigModel { a, b }
    }

    /// Frequency response from the command x_c to state `output` (3 = x_p, 5 = x_e) at `f_hz`.
    pub fn response_at_hz(&self, output: usize, f_hz: f64) -> Complex<f64> {
        let jw = Complex::new(0.0, 2.0 * std::f64::consts::PI * f_hz);
        let n = RIG_STATES;
        let m = DMatrix::from_fn(
            n,
            n,
            |r, c| if r == c { jw } else { Complex::new(0.0, 0.0) } - self.a[(r, c)],
        );
        let b = DMatrix::from_fn(n, 1, |r, _| Complex::new(self.b[r], 0.0));
        let x = m
            .lu()
            .solve(&b)
            .expect("jωI - A is regular on the imaginary axis of a stable rig");
        x[(output, 0)]
    }

    /// x_p/x_c response.
    pub fn piston_response_at_hz(&self, f_hz: f64) -> Complex<f64> {
        self.response_at_hz(XP, f_hz)
    }

    /// The rig's poles.
    pub fn poles(&self) -> Vec<Complex<f64>> {
        crate::numerics::transfer::sorted(nalgebra::DVector::from_iterator(
            RIG_STATES,
            self.a.complex_eigenvalues().iter().copied(),
        ))
    }
}

/// The actuator under its P-loop pushing a massless spring of stiffness `k`: x_p/x_c.
pub fn actuator_against_spring(act: &ActuatorSection, k: f64) -> TransferFunction {
    let valve = [1.0, act.beta1_per_s, act.beta2_per_s2];
    // F (s + a3) = q - a2 s x_p with x_p = F / k, so x_p / q = 1 / ((k + a2) s + a3 k).
    let actuator = [k + act.a2_kn_s_per_mm, act.a3_per_s * k];
    let open = TransferFunction::new(vec![act.a1_beta0], poly_mul(&valve, &actuator));
    open.unity_feedback().monic()
}

/// The bare actuator against a unit spring in SI units, 1 N/m = 1e-6 kN/mm (docs/model.md §3, Eq 18):
/// the model the AMBC starts from.
pub fn bare_actuator(act: &ActuatorSection) -> TransferFunction {
    const UNIT_SPRING_KN_PER_MM: f64 = 1e-6;
    actuator_against_spring(act, UNIT_SPRING_KN_PER_MM)
}

/// The paper's 5th-order x_p/x_c model of the rig with specimen and spring (Eq 10), for comparison.
pub fn paper_eq10() -> TransferFunction {
    TransferFunction::new(
        vec![2.13e13],
        vec![1.0, 428.3, 4.764e6, 1.983e9, 4.670e11, 2.152e13],
    )
}

/// One RK4 step of the rig with its nonlinear terms, the command held: ẋ = A x + B x_c +
/// s·kc3·(x_p − x_e)³ − e_VE·(1 − α)·ke·z/me, with ż from the Bouc-Wen law when the specimen is
/// hysteretic (A then holds α·ke in place of ke) and s the spring force's entries in the piston's
/// and the specimen's equations.
#[derive(Debug, Clone)]
pub struct NonlinearStep {
    a: SMatrix<f64, RIG_STATES, RIG_STATES>,
    b: SVector<f64, RIG_STATES>,
    s: SVector<f64, RIG_STATES>,
    kc3: f64,
    h: f64,
    hysteresis: Option<BlockSpecimen>,
}

impl NonlinearStep {
    /// The step of `model` with cubic coefficient `kc3` over `h`, piston mass `mp`, specimen mass
    /// `me`; `model` must hold α·ke as the specimen's stiffness when `law` is given.
    pub fn new(model: &RigModel, kc3: f64, law: Option<BoucWen>, mp: f64, me: f64, h: f64) -> Self {
        let mut s = SVector::<f64, RIG_STATES>::zeros();
        s[4] = -1.0 / mp;
        s[VE] = 1.0 / me;
        NonlinearStep {
            a: model.a,
            b: model.b.column(0).into_owned(),
            s,
            kc3,
            h,
            hysteresis: law.map(|law| BlockSpecimen::new(law, me, VE)),
        }
    }

    /// The rates of the rig's states and of z at (x, z) under the command u.
    #[inline]
    fn rates(
        &self,
        x: &SVector<f64, RIG_STATES>,
        z: f64,
        u: f64,
    ) -> (SVector<f64, RIG_STATES>, f64) {
        let d = x[XP] - x[XE];
        let mut dx = self.a * x + self.b * u + self.s * (self.kc3 * d * d * d);
        let dz = match &self.hysteresis {
            Some(hy) => hy.add_rates(&mut dx, x, z),
            None => 0.0,
        };
        (dx, dz)
    }

    /// Advances `x` (and z) by one step with the command `u` held.
    #[inline]
    pub fn step(&mut self, x: &mut SVector<f64, RIG_STATES>, u: f64) {
        let z = rk4_with_z(x, self.z(), self.h, |x, z| self.rates(x, z, u));
        if let Some(hy) = &mut self.hysteresis {
            hy.set_z(z);
        }
    }

    /// The specimen's hysteretic displacement z, mm (0 for a linear specimen).
    #[inline]
    fn z(&self) -> f64 {
        self.hysteresis.as_ref().map_or(0.0, BlockSpecimen::z)
    }
}

/// The virtual rig: the rig model stepped once per tick, with its sensors and optional D/A stage.
#[derive(Debug, Clone)]
pub struct VirtualRig {
    /// The linear rig's exact step, or the one linearised at rest for a hysteretic specimen.
    step: Discrete<RIG_STATES, 1>,
    // The nonlinear step, used instead of `step` for a cubic spring or a hysteretic specimen (the
    // linear one stays exact).
    nonlinear: Option<NonlinearStep>,
    state: SVector<f64, RIG_STATES>,
    spring: SpringLaw,
    ke: f64,
    sensors: Sensors,
    dac: Option<Dac>,
}

impl VirtualRig {
    /// The rig of a config at rest.
    pub fn new(c: &Config) -> Self {
        let law = c
            .specimen
            .hysteretic()
            .map(|h| BoucWen::new(c.specimen.stiffness_kn_per_mm, h));
        Self::with_law(c, law)
    }

    /// The rig of a config at rest with the specimen's law `law` (none: linear).
    fn with_law(c: &Config, law: Option<BoucWen>) -> Self {
        let s = &c.specimen;
        let (me, ce, ke) = (
            s.mass_kn_s2_per_mm,
            s.damping_kn_s_per_mm,
            s.stiffness_kn_per_mm,
        );
        let kc = c.spring.kc_true_kn_per_mm;
        let kc3 = c.spring.kc3_true_kn_per_mm3;
        // The linear model has the specimen's tangent at rest: ke (α + (1 − α) A) for a hysteretic one.
        let tangent = law.map_or(ke, |l| l.k * (l.alpha + (1.0 - l.alpha) * l.a));
        let at_rest = RigModel::new(&c.actuator, kc, me, ce, tangent);
        let nonlinear = (kc3 != 0.0 || law.is_some()).then(|| {
            // Under hysteresis the linear part holds α ke; the rest of the force is (1 − α) ke z.
            let elastic = RigModel::new(&c.actuator, kc, me, ce, law.map_or(ke, |l| l.alpha * l.k));
            let mp = c.actuator.piston_mass_kn_s2_per_mm;
            NonlinearStep::new(&elastic, kc3, law, mp, me, c.dt())
        });
        VirtualRig {
            step: Discrete::new(&at_rest.a, &at_rest.b, c.dt(), c.test.integrator),
            nonlinear,
            state: SVector::zeros(),
            spring: SpringLaw { k: kc, k3: kc3 },
            ke,
            sensors: Sensors::new(c),
            dac: c
                .sensors
                .dac
                .enabled
                .then(|| Dac::of_section(&c.sensors.dac)),
        }
    }

    /// Reads every sensor at the current tick (one noise sample per channel).
    #[inline]
    pub fn measure(&mut self) -> Measurement {
        let force = self.spring_force();
        self.sensors
            .read(self.state[XP], self.state[XE], self.state[VE], force)
    }

    /// The true force in the spring now, kN (what the load cell would read without noise).
    #[inline]
    pub fn spring_force(&self) -> f64 {
        self.spring.force(self.state[XP] - self.state[XE])
    }

    /// The specimen's restoring force now, kN: ke x_e, or the Bouc-Wen force of a hysteretic one.
    #[inline]
    pub fn restoring_force(&self) -> f64 {
        match self.specimen_hysteresis() {
            Some(hy) => hy.force(self.state[XE]),
            None => self.ke * self.state[XE],
        }
    }

    /// The specimen's hysteretic displacement z now, mm; NaN for a linear specimen.
    #[inline]
    pub fn hysteretic_displacement(&self) -> f64 {
        self.specimen_hysteresis()
            .map_or(f64::NAN, BlockSpecimen::z)
    }

    /// The hysteretic specimen's law and z, if it is one.
    fn specimen_hysteresis(&self) -> Option<&BlockSpecimen> {
        self.nonlinear.as_ref().and_then(|n| n.hysteresis.as_ref())
    }

    /// The rig as a linear block over inputs [x_c, f_t] (the D/A and the noise left out) with the
    /// measurement [x_p, x_e, ẋ_e, f_m] as its outputs; a hysteretic specimen linearised at rest
    /// (z = 0), where its tangent stiffness is ke·(α + (1 − α)·A), and a cubic spring at rest
    /// (tangent kc).
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        let step = &self.step;
        let mut c = DMatrix::zeros(4, RIG_STATES);
        c[(0, XP)] = 1.0;
        c[(1, XE)] = 1.0;
        c[(2, VE)] = 1.0;
        c[(3, XP)] = self.spring.k;
        c[(3, XE)] = -self.spring.k;
        let one_input = step.linear(c, DMatrix::zeros(4, 1));
        // f_t reaches the virtual rig only through the command.
        one_input.inputs_as(&DMatrix::from_row_slice(1, 2, &[1.0, 0.0]))
    }

    /// The true state [q, q̇, F, x_p, ẋ_p, x_e, ẋ_e].
    pub fn state(&self) -> &SVector<f64, RIG_STATES> {
        &self.state
    }

    /// Applies the command over one tick: through the D/A stage, then held while the rig moves.
    #[inline]
    pub fn apply(&mut self, x_c: f64) {
        let u = self.dac.map_or(x_c, |d| d.convert(x_c));
        match &mut self.nonlinear {
            Some(n) => n.step(&mut self.state, u),
            None => self.step.step(&mut self.state, &SVector::<f64, 1>::new(u)),
        }
    }
}

impl Rig for VirtualRig {
    fn name(&self) -> &'static str {
        "virtual"
    }

    fn arm(&mut self) -> Result<(), RigFault> {
        Ok(())
    }

    #[inline]
    fn measure(&mut self, _tick: u64) -> Result<Reading, RigFault> {
        let f_true = self.spring_force();
        Ok(Reading {
            measurement: VirtualRig::measure(self),
            f_true,
            f_r: self.restoring_force(),
            z: self.hysteretic_displacement(),
        })
    }

    #[inline]
    fn apply(&mut self, command: &Command) -> Result<(), RigFault> {
        VirtualRig::apply(self, command.x_c);
        Ok(())
    }

    fn disarm(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    fn actuator() -> ActuatorSection {
        ActuatorSection {
            a1_beta0: 2.13e7,
            a2_kn_s_per_mm: 4.23,
            a3_per_s: 3.3,
            beta1_per_s: 425.0,
            beta2_per_s2: 1e5,
            piston_mass_kn_s2_per_mm: 1e-6,
        }
    }

    fn paper_rig() -> RigModel {
        RigModel::new(&actuator(), 0.5397, 98.3e-6, 365.3e-6, 10.79)
    }

    #[test]
    fn piston_response_matches_eq10() {
        let rig = paper_rig();
        let eq10 = paper_eq10();
        let mut f = 0.1;
        while f <= 20.0 + 1e-9 {
            let (g, p) = (rig.piston_response_at_hz(f), eq10.at_hz(f));
            let mag_err = (g.norm() / p.norm() - 1.0).abs();
            let phase_err = (g / p).arg().to_degrees().abs();
            let mag_tol = if f <= 10.0 { 0.015 } else { 0.02 };
            assert!(
                mag_err < mag_tol,
                "{f} Hz: magnitude off by {:.2} %",
                100.0 * mag_err
            );
            assert!(phase_err < 1.0, "{f} Hz: phase off by {phase_err:.2}°");
            f *= 1.05;
        }
        // docs/model.md's spot values at 10 Hz.
        let g = rig.piston_response_at_hz(10.0);
        assert!(
            (g.norm() - 0.673).abs() < 0.002 && (g.arg().to_degrees() + 64.8).abs() < 0.2,
            "{g}"
        );
    }

    #[test]
    fn rig_poles_sit_where_model_md_says() {
        let poles = paper_rig().poles();
        let near = |re: f64, im: f64| {
            poles
                .iter()
                .any(|p| (p.re - re).abs() < 1.0 && (p.im - im).abs() < 2.0)
        };
        assert!(
            near(-57.2, 0.0)
                || poles
                    .iter()
                    .any(|p| p.im == 0.0 && (p.re + 57.2).abs() < 3.0),
            "{poles:?}"
        );
        assert!(near(-1.88, 338.5) && near(-1.92, 2184.0), "{poles:?}");
        assert!(poles.iter().all(|p| p.re < 0.0));
    }

    #[test]
    fn bare_actuator_gives_eq18_and_a_ini() {
        let g = bare_actuator(&actuator());
        assert_eq!(g.den.len(), 4);
        let want = [1.0, 425.0, 1e5, 5.035e6];
        for (got, w) in g.den.iter().zip(want) {
            assert!((got / w - 1.0).abs() < 2e-4, "{:?}", g.den);
        }
        assert!((g.num[0] / 5.035e6 - 1.0).abs() < 2e-4);
    }

    #[test]
    fn cubic_step_is_the_linear_rk4_step_at_kc3_zero_and_stiffens_the_spring() {
        let c = crate::config::tests_support::paper();
        let model = RigModel::from_config(&c);
        let (mp, me, h) = (1e-6, c.specimen.mass_kn_s2_per_mm, c.dt());
        let linear = Discrete::new(&model.a, &model.b, h, crate::numerics::lti::Integrator::Rk4);
        let mut zero = NonlinearStep::new(&model, 0.0, None, mp, me, h);
        let mut hard = NonlinearStep::new(&model, 0.01054, None, mp, me, h);
        let (mut x, mut y, mut z) = (SVector::zeros(), SVector::zeros(), SVector::zeros());
        for k in 0..4096 {
            let u = 3.0 * (k as f64 * 0.005).sin();
            linear.step(&mut x, &SVector::<f64, 1>::new(u));
            zero.step(&mut y, u);
            hard.step(&mut z, u);
        }
        assert!((x - y).amax() < 1e-12 * x.amax(), "{x} vs {y}");
        // A stiffer spring under the same actuator: the elongation shrinks, the specimen moves more.
        let (dx, dz) = (x[XP] - x[XE], z[XP] - z[XE]);
        assert!(
            dz.abs() < dx.abs() && z[XE].abs() > x[XE].abs(),
            "{x} vs {z}"
        );
    }

    #[test]
    fn rig_at_rest_stays_at_rest_and_static_gain_is_one() {
        let mut c = crate::config::tests_support::paper();
        c.sensors.silence();
        let mut rig = VirtualRig::new(&c);
        for _ in 0..100 {
            rig.apply(0.0);
        }
        assert_eq!(rig.measure(), Measurement::default());
        // A held command of 1 mm settles the piston near 1 mm (unity P-loop, a3 leaks a little).
        for _ in 0..4096 * 6 {
            rig.apply(1.0);
        }
        let g0 = paper_rig().piston_response_at_hz(0.0).re;
        let x_p = rig.measure().x_p;
        assert!(
            (x_p - g0).abs() < 1e-7 && (g0 - 1.0).abs() < 0.01,
            "{x_p} vs {g0}"
        );
    }

    fn hysteretic(alpha: f64) -> crate::config::HysteresisSection {
        crate::config::HysteresisSection {
            alpha,
            a: 1.0,
            beta_per_mm_n: 78.125,
            gamma_per_mm_n: 78.125,
            n: 2.0,
        }
    }

    #[test]
    fn the_rk4_step_with_alpha_one_is_the_linear_rigs_step_to_rounding() {
        let mut c = crate::config::tests_support::paper();
        c.sensors.silence();
        let mut linear = VirtualRig::new(&c);
        // α = 1 is the linear path in a config; forced through the hysteretic step here.
        let law = BoucWen::new(c.specimen.stiffness_kn_per_mm, &hysteretic(1.0));
        let mut stepped = VirtualRig::with_law(&c, Some(law));
        let mut worst = 0.0f64;
        for k in 0..8192 {
            let u = 0.2 * (k as f64 * 0.01).sin();
            linear.apply(u);
            stepped.apply(u);
            let (a, b) = (linear.state(), stepped.state());
            worst = worst.max((a - b).norm() / a.norm().max(1e-300));
        }
        assert!(worst < 1e-12, "{worst}");
        assert!(linear.hysteretic_displacement().is_nan());
        assert_eq!(linear.restoring_force(), 10.79 * linear.state()[XE]);
    }

    #[test]
    fn a_hysteretic_specimen_yields_and_its_prediction_is_the_loop_at_rest() {
        let mut c = crate::config::tests_support::paper();
        c.sensors.silence();
        c.specimen.hysteresis = Some(hysteretic(0.1));
        let mut rig = VirtualRig::new(&c);
        // A slow 2 mm ramp loads the specimen monotonically past its 0.08 mm yield: with n = 2 and
        // β = γ, dz/dx = 1 − (z/D_y)², so z = D_y·tanh(x_e/D_y) on the virgin curve.
        for k in 0..4096 * 3 {
            rig.apply(2.0 * (k as f64 / 4096.0 / 3.0).min(1.0));
        }
        let (z, x_e) = (rig.hysteretic_displacement(), rig.state()[XE]);
        let virgin = 0.08 * (x_e / 0.08).tanh();
        assert!(
            x_e > 0.15 && (z - virgin).abs() < 1e-4,
            "x_e {x_e}, z {z} vs {virgin}"
        );
        let f = rig.restoring_force();
        assert!((f - (0.1 * 10.79 * x_e + 0.9 * 10.79 * z)).abs() < 1e-12);
        // At rest (z = 0) the tangent is ke (α + (1 − α) A) = ke here: the linear rig's block.
        let mut linear = c.clone();
        linear.specimen.hysteresis = None;
        let (a, b) = (rig.linear(), VirtualRig::new(&linear).linear());
        assert!(
            (&a.phi - &b.phi).amax() < 1e-12,
            "{}",
            (&a.phi - &b.phi).amax()
        );
    }

    proptest::proptest! {
        /// Any numbers in the section are refused naming a key, or give a rig that steps a second
        /// of loading without a panic.
        #[test]
        fn any_hysteresis_section_is_refused_or_steps(
            alpha in proptest::num::f64::ANY,
            a in -2.0f64..1e3,
            beta in proptest::num::f64::ANY,
            gamma in -1e6f64..1e6,
            n in -1.0f64..40.0,
        ) {
            let h = crate::config::HysteresisSection { alpha, a, beta_per_mm_n: beta, gamma_per_mm_n: gamma, n };
            let mut c = crate::config::tests_support::paper();
            c.specimen.hysteresis = Some(h);
            match c.validate() {
                Err(e) => proptest::prop_assert!(e.to_string().contains("specimen.hysteresis."), "{}", e),
                Ok(()) => {
                    let mut rig = VirtualRig::new(&c);
                    for k in 0..512 {
                        rig.apply((k as f64 * 0.05).sin());
                        let _ = rig.measure();
                    }
                }
            }
        }
    }
}
