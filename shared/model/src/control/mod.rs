//! The controller's tick: the target force to a target displacement through the spring (nominal or
//! estimated), an optional outer force loop, then the compensator's command.

pub mod compensator;
pub mod force_tracking;

use crate::config::{CompensatorKind, Config};
use crate::control::compensator::Compensator;
use crate::control::force_tracking::{ForceLoop, SpringEstimator};
use crate::rig::Measurement;
use crate::rig::spring::SpringLaw;
use crate::safety::{Health, Trip};
use crate::substructure::Target;

/// What the controller computes each tick: the target, the command and the compensator's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Control {
    /// Target displacement δ_t + x_e, δ_t the nominal spring's elongation under f_t (f_t/kc when
    /// linear), mm.
    pub x_t: f64,
    /// Compensated command, mm.
    pub x_c: f64,
    /// The compensator's coefficients A at this tick.
    pub a: [f64; 4],
    /// The spring's stiffness at rest in the law the target force was inverted through, kN/mm.
    pub kc: f64,
    /// The outer force loop's correction included in x_t, mm.
    pub force_correction: f64,
}

/// The control law: force to displacement through the spring (nominal or estimated), an optional
/// outer force loop, then compensation (the tick's control stage adds the checks).
#[derive(Debug, Clone)]
pub struct ControlLaw {
    kc_nominal: f64,
    // The nominal law's cubic coefficient, kept beside the (nominal or estimated) kc.
    kc3_nominal: f64,
    spring: Option<SpringEstimator>,
    force_loop: Option<ForceLoop>,
    compensator: Compensator,
    health: Option<Health>,
    adaptive: bool,
    /// Displacement partition: the target displacement comes from the substructure, no spring.
    displacement: bool,
}

impl ControlLaw {
    /// The controller of a config running `kind`.
    pub fn new(c: &Config, kind: CompensatorKind) -> Self {
        let kc_nominal = c.spring.kc_nominal_kn_per_mm;
        let (se, fl) = (&c.compensator.spring_estimate, &c.compensator.force_loop);
        let kc3_nominal = c.spring.kc3_nominal_kn_per_mm3;
        ControlLaw {
            kc_nominal,
            kc3_nominal,
            spring: se.enabled.then(|| {
                SpringEstimator::new(
                    SpringLaw {
                        k: kc_nominal,
                        k3: kc3_nominal,
                    },
                    se,
                )
            }),
            force_loop: fl.enabled.then(|| ForceLoop::new(fl, c.dt())),
            health: c.health.enabled.then(|| {
                Health::new(
                    &c.health,
                    c.test.fs_hz,
                    crate::control::compensator::a_ini_of(c),
                )
            }),
            adaptive: kind == CompensatorKind::Ambc,
            displacement: c.partition.is_displacement(),
            compensator: Compensator::new(kind, c),
        }
    }

    /// The health checks on tick `k`'s command, measurement and target force (none when disabled).
    #[inline]
    pub fn check(&mut self, k: u64, cmd: &Control, m: &Measurement, f_t: f64) -> Result<(), Trip> {
        match &mut self.health {
            Some(h) => h.step(k, [cmd.x_t, m.x_p], [f_t, m.f_m], &cmd.a, self.adaptive),
            None => Ok(()),
        }
    }

    /// The controller as a linear block over [x_t, v_t, a_t, f_t] of the target and the measurement
    /// [x_p, x_e, ẋ_e, f_m], with outputs [x_c, x_t]: the compensator frozen at its parameters now
    /// (the AMBC's), the spring at its estimate now and at rest (a cubic law's tangent there is kc),
    /// the force loop without its clamp.
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        use crate::numerics::block::{LinearBlock, pick};
        use nalgebra::DMatrix;
        const INPUTS: usize = 8;
        let (f_t, x_e, f_m) = (3, 5, 7);
        let x_t = if self.displacement {
            LinearBlock::gain(pick(0, INPUTS))
        } else {
            let kc = self
                .spring
                .as_ref()
                .map_or(self.kc_nominal, |s| s.stiffness());
            let mut w = DMatrix::zeros(1, INPUTS);
            w[(0, f_t)] = 1.0 / kc;
            w[(0, x_e)] = 1.0;
            let direct = LinearBlock::gain(w);
            match &self.force_loop {
                Some(fl) => {
                    let mut sel = DMatrix::zeros(2, INPUTS);
                    sel[(0, f_t)] = 1.0;
                    sel[(1, f_m)] = 1.0;
                    direct
                        .beside(&fl.linear(kc).inputs_as(&sel))
                        .outputs_as(&DMatrix::from_row_slice(1, 2, &[1.0, 1.0]))
                }
                None => direct,
            }
        };
        x_t.then(&self.compensator.linear().beside(&LinearBlock::identity(1)))
    }

    /// The compensator's parameters A now.
    pub fn parameters(&self) -> [f64; 4] {
        self.compensator.parameters()
    }

    /// The same controller with the AMBC's parameters set to `a`.
    pub fn with_parameters(&self, a: [f64; 4]) -> Self {
        let mut out = self.clone();
        out.compensator = self.compensator.with_parameters(a);
        out
    }

    /// x_t = δ_t + x_e (measured) + the force loop's correction, then x_c from the compensator; δ_t
    /// solves kc·δ + kc3·δ³ = f_t (f_t/kc when kc3 = 0) with kc3 the nominal one and kc the nominal
    /// stiffness or, when estimated, the estimate after this tick's measurement.
    /// In a displacement-based test x_t is the substructure's target displacement itself (no spring:
    /// kc reads NaN) and x_p the measured specimen displacement the AMBC adapts on.
    #[inline]
    pub fn step(&mut self, target: &Target, m: &Measurement) -> Control {
        if self.displacement {
            let a = self.compensator.parameters();
            let x_c = self.compensator.step(target.x_t, m.x_p);
            return Control {
                x_t: target.x_t,
                x_c,
                a,
                kc: f64::NAN,
                force_correction: 0.0,
            };
        }
        let kc = match &mut self.spring {
            Some(est) => est.update(m.f_m, m.x_p - m.x_e),
            None => self.kc_nominal,
        };
        let force_correction = match &mut self.force_loop {
            Some(fl) => fl.update(target.f_t, m.f_m, kc),
            None => 0.0,
        };
        let law = SpringLaw {
            k: kc,
            k3: self.kc3_nominal,
        };
        let x_t = law.elongation(target.f_t) + m.x_e + force_correction;
        let a = self.compensator.parameters();
        let x_c = self.compensator.step(x_t, m.x_p);
        Control {
            x_t,
            x_c,
            a,
            kc,
            force_correction,
        }
    }
}

/// Whether a tick stayed within the divergence bound: |x_t|, |x_p|, |x_e| ≤ bound and x_c finite.
/// The command itself may spike (IFF and AMBC difference x_t three times); the rig's motion may not.
#[inline]
pub fn within_bound(bound: f64, cmd: &Control, m: &Measurement) -> bool {
    let within = |v: f64| v.abs() <= bound; // false for NaN too
    within(cmd.x_t) && within(m.x_p) && within(m.x_e) && cmd.x_c.is_finite()
}
