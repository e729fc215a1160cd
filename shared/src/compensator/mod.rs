//! The compensators the controller runs once per tick on the target displacement: none, inverse
//! feedforward (IFF) and adaptive model-based compensation (AMBC).
//!
//! All three have the form x_c = A · [x_t, ẋ_t, ẍ_t, x⃛_t] with backward differences: A is [1, 0, 0, 0]
//! for none, the inverse of a fixed model for IFF, and adapted online for AMBC.

mod ambc;
mod iff;

pub use ambc::Ambc;
pub use iff::Iff;

use crate::config::{CompensatorKind, Config};
use crate::rig::bare_actuator;
use crate::transfer::TransferFunction;

/// The coefficients A of the inverse of gain/(d3 s³ + d2 s² + d1 s + d0): [d0, d1, d2, d3]/gain.
pub fn inverse_coefficients(model: &TransferFunction) -> [f64; 4] {
    assert!(
        model.num.len() == 1 && model.den.len() == 4,
        "a third-order model with no zeros"
    );
    let g = model.num[0];
    let d = &model.den;
    [d[3] / g, d[2] / g, d[1] / g, d[0] / g]
}

/// The compensator of a test, called once per tick.
#[derive(Debug, Clone)]
pub enum Compensator {
    /// x_c = x_t.
    None,
    /// Fixed 4-tap inverse feedforward.
    Iff(Iff),
    /// Adaptive model-based compensation.
    Ambc(Box<Ambc>),
}

impl Compensator {
    /// The compensator of `kind` with the config's settings.
    pub fn new(kind: CompensatorKind, c: &Config) -> Self {
        match kind {
            CompensatorKind::None => Compensator::None,
            CompensatorKind::Iff => {
                let i = &c.compensator.iff;
                Compensator::Iff(Iff::new(
                    &TransferFunction::new(vec![i.model_gain], i.model_denominator.to_vec()),
                    c.dt(),
                ))
            }
            CompensatorKind::Ambc => {
                let a = &c.compensator.ambc;
                let a_ini = inverse_coefficients(&bare_actuator(&c.actuator));
                let gamma = a.log10_gamma.map(|g| 10f64.powf(g));
                Compensator::Ambc(Box::new(Ambc::new(
                    a_ini,
                    gamma,
                    a.filter_cutoff_hz,
                    c.test.fs_hz,
                )))
            }
        }
    }

    /// Turns the target displacement into the command, given this tick's measured piston displacement.
    #[inline]
    pub fn step(&mut self, x_t: f64, x_p_measured: f64) -> f64 {
        match self {
            Compensator::None => x_t,
            Compensator::Iff(iff) => iff.step(x_t),
            Compensator::Ambc(ambc) => ambc.step(x_t, x_p_measured),
        }
    }

    /// The coefficients A the compensator applies now.
    pub fn parameters(&self) -> [f64; 4] {
        match self {
            Compensator::None => [1.0, 0.0, 0.0, 0.0],
            Compensator::Iff(iff) => iff.parameters(),
            Compensator::Ambc(ambc) => ambc.parameters(),
        }
    }
}
