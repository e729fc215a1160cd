//! The ideal rig: the target force applied exactly to the specimen, held over the tick. No actuator,
//! no spring dynamics, no delay but the one tick every hybrid test has: what remains of J4 is the
//! numerical coupling error alone (≈ 4.4 % for the paper's case, docs/model.md §2).

use super::{Command, Reading, Rig, RigFault};
use crate::config::Config;
use crate::numerics::lti::Discrete;
use crate::rig::sensors::Sensors;
use crate::rig::spring::SpringLaw;
use nalgebra::{Matrix2, Matrix2x1, Vector1, Vector2};

/// The specimen (me, ce, ke) driven by the held target force, read by the configured sensors.
#[derive(Debug, Clone)]
pub struct IdealRig {
    step: Discrete<2, 1>,
    state: Vector2<f64>,
    force: f64,
    spring: SpringLaw,
    sensors: Sensors,
}

impl IdealRig {
    /// The ideal rig of a config at rest (its true specimen and spring, its sensor noise and seed).
    pub fn new(c: &Config) -> Self {
        let s = &c.specimen;
        let (me, ce, ke) = (
            s.mass_kn_s2_per_mm,
            s.damping_kn_s_per_mm,
            s.stiffness_kn_per_mm,
        );
        let a = Matrix2::new(0.0, 1.0, -ke / me, -ce / me);
        let b = Matrix2x1::new(0.0, 1.0 / me);
        IdealRig {
            step: Discrete::new(&a, &b, c.dt(), c.test.integrator),
            state: Vector2::zeros(),
            force: 0.0,
            spring: SpringLaw {
                k: c.spring.kc_true_kn_per_mm,
                k3: c.spring.kc3_true_kn_per_mm3,
            },
            sensors: Sensors::new(c),
        }
    }
}

impl IdealRig {
    /// The rig as a linear block over inputs [x_c, f_t], state [x_e, ẋ_e, the force held], outputs
    /// the measurement [x_p, x_e, ẋ_e, f_m] (noise left out); a cubic spring at rest (tangent kc).
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        use nalgebra::DMatrix;
        let mut phi = DMatrix::zeros(3, 3);
        let mut gamma = DMatrix::zeros(3, 2);
        for r in 0..2 {
            for k in 0..2 {
                phi[(r, k)] = self.step.phi[(r, k)];
            }
            gamma[(r, 1)] = self.step.gamma[(r, 0)];
        }
        gamma[(2, 1)] = 1.0;
        #[rustfmt::skip]
        let c = DMatrix::from_row_slice(4, 3, &[
            1.0, 0.0, 1.0 / self.spring.k,
            1.0, 0.0, 0.0,
            0.0, 1.0, 0.0,
            0.0, 0.0, 1.0,
        ]);
        crate::numerics::block::LinearBlock::new(phi, gamma, c, DMatrix::zeros(4, 2))
    }
}

impl Rig for IdealRig {
    fn name(&self) -> &'static str {
        "ideal"
    }

    fn arm(&mut self) -> Result<(), RigFault> {
        Ok(())
    }

    /// The force read is the one that acted over the last tick; the piston sits where the true spring
    /// would put it under that force.
    #[inline]
    fn measure(&mut self, _tick: u64) -> Result<Reading, RigFault> {
        let (x_e, v_e) = (self.state[0], self.state[1]);
        let x_p = x_e + self.spring.elongation(self.force);
        Ok(Reading {
            measurement: self.sensors.read(x_p, x_e, v_e, self.force),
            f_true: self.force,
            f_r: f64::NAN,
            z: f64::NAN,
        })
    }

    #[inline]
    fn apply(&mut self, command: &Command) -> Result<(), RigFault> {
        // A non-finite target is refused, as a real force source's interlock would.
        if !command.f_t.is_finite() {
            return Err(RigFault::Tripped(format!(
                "target force {} kN at tick {}",
                command.f_t, command.tick
            )));
        }
        self.force = command.f_t;
        self.step.step(&mut self.state, &Vector1::new(command.f_t));
        Ok(())
    }

    fn disarm(&mut self) {
        self.force = 0.0;
    }
}
