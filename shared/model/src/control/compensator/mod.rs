//! The compensators the controller runs once per tick on the target displacement: none, inverse
//! feedforward (IFF) and adaptive model-based compensation (AMBC).
//!
//! All three have the form x_c = A · [x_t, ẋ_t, ẍ_t, x⃛_t] with backward differences: A is [1, 0, 0, 0]
//! for none, the inverse of a fixed model for IFF, and adapted online for AMBC.

mod ambc;
pub mod derivatives;
mod iff;

pub use ambc::Ambc;
pub use derivatives::TargetDerivatives;
pub use iff::Iff;

use crate::config::{CompensatorKind, Config};
use crate::numerics::transfer::TransferFunction;
use crate::rig::bare_actuator;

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

/// The AMBC's starting point A_ini: the inverse of the bare actuator against a unit spring (Eq 18).
pub fn a_ini(act: &crate::config::ActuatorSection) -> [f64; 4] {
    inverse_coefficients(&bare_actuator(act))
}

/// The AMBC's starting point of a config: `[compensator.ambc] a_ini` when given (the inverse of a
/// model of another plant, the benchmark's), else the bare actuator's (Eq 18).
pub fn a_ini_of(c: &Config) -> [f64; 4] {
    c.compensator
        .ambc
        .a_ini
        .unwrap_or_else(|| a_ini(&c.actuator))
}

/// The compensator of a test, called once per tick.
#[derive(Debug, Clone)]
pub enum Compensator {
    /// x_c = x_t.
    None,
    /// Fixed 4-tap inverse feedforward.
    Iff(Box<Iff>),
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
                let iff = Iff::new(
                    &TransferFunction::new(vec![i.model_gain], i.model_denominator.to_vec()),
                    c.dt(),
                );
                let d = &c.compensator.derivatives;
                Compensator::Iff(Box::new(if d.filtered() {
                    iff.with_derivatives(TargetDerivatives::new(d, c.test.fs_hz))
                } else {
                    iff
                }))
            }
            CompensatorKind::Ambc => {
                let a = &c.compensator.ambc;
                let a_ini = a_ini_of(c);
                let gamma = a.log10_gamma.map(|g| 10f64.powf(g));
                let mut ambc = Ambc::new(a_ini, gamma, a.filter_cutoff_hz, c.test.fs_hz)
                    .with_step_gain_limit(a.max_step_gain);
                let d = &c.compensator.derivatives;
                if d.filtered() {
                    ambc = ambc.with_derivatives(TargetDerivatives::new(d, c.test.fs_hz));
                }
                Compensator::Ambc(Box::new(if a.robust.enabled {
                    ambc.robust(&a.robust)
                } else {
                    ambc
                }))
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

    /// The compensator as a linear block from x_t to x_c, the AMBC frozen at its parameters now.
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        match self {
            Compensator::None => crate::numerics::block::LinearBlock::identity(1),
            Compensator::Iff(iff) => iff.linear(),
            Compensator::Ambc(ambc) => ambc.frozen(),
        }
    }

    /// The same compensator with the AMBC's parameters set to `a` (for the frozen verdict at the
    /// parameters a test ended with); other compensators are returned unchanged.
    pub fn with_parameters(&self, a: [f64; 4]) -> Self {
        match self {
            Compensator::Ambc(ambc) => Compensator::Ambc(Box::new(ambc.with_parameters(a))),
            other => other.clone(),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::tests_support::paper;

    #[test]
    fn a_ini_is_the_inverse_of_the_bare_actuator() {
        // Eq 18 prints A_ini from 5.035e6 (1.9861e-2, 8.4409e-5, 1.9861e-7); the blocks give
        // a1β0/a2 = 5.0355e6, 1e-4 apart: the values `rths check-model` prints and the docs quote.
        let a = inverse_coefficients(&bare_actuator(&paper().actuator));
        for (got, want) in a.iter().zip([1.0, 1.9859e-2, 8.4401e-5, 1.9859e-7]) {
            assert!((got / want - 1.0).abs() < 3e-5, "{a:?}");
        }
    }

    /// The AMBC of `c` on its virtual rig (noise on), tracking a slow 1 mm motion (0.3 Hz, from
    /// rest) for `seconds`: the largest |A_i/A_ini_i| on the way and A/A_ini at the end.
    fn ambc_on_slow_motion(c: &Config, seconds: u64) -> (f64, [f64; 4]) {
        use crate::rig::{Command, Rig, VirtualRig};
        let mut comp = Compensator::new(CompensatorKind::Ambc, c);
        let a_ini = comp.parameters();
        let mut rig = VirtualRig::new(c);
        Rig::arm(&mut rig).unwrap();
        let mut growth = 0.0f64;
        for k in 0..4096 * seconds {
            let x_t = 1.0 - (2.0 * std::f64::consts::PI * 0.3 * k as f64 / 4096.0).cos();
            let m = Rig::measure(&mut rig, k).unwrap().measurement;
            let x_c = comp.step(x_t, m.x_p);
            Rig::apply(
                &mut rig,
                &Command {
                    tick: k,
                    x_c,
                    f_t: 0.0,
                },
            )
            .unwrap();
            for (a, a0) in comp.parameters().iter().zip(a_ini) {
                let r = (a / a0).abs();
                growth = if r.is_finite() {
                    growth.max(r)
                } else {
                    f64::INFINITY
                };
            }
            if growth > 1e3 {
                break; // gone: no need to run on
            }
        }
        let a = comp.parameters();
        (growth, std::array::from_fn(|i| a[i] / a_ini[i]))
    }

    #[test]
    fn slow_motion_on_the_rig_blows_the_paper_law_up_and_the_step_gain_limit_holds_it() {
        // Slow motion makes the gradient step's gain μ = dt·x̃ᵀΓx̃/(1 + x̃ᵀx̃) about 10 (dt·Γ₁ ≈ 170
        // on the speed, the normaliser small): each step overshoots, as where the one-hour test
        // tripped the growth check (the paper's law passes 10 × A_ini within a second). Limited to
        // 1, no step overshoots and A stays within a few A_ini (a2 and a3, hardly excited at
        // 0.3 Hz, wander below A_ini: the limit bounds the steps, not the excitation).
        let mut c = paper();
        let (plain, _) = ambc_on_slow_motion(&c, 10);
        assert!(
            plain > 10.0,
            "the paper's law stayed within {plain} × A_ini"
        );
        c.compensator.ambc.max_step_gain = 1.0;
        let (limited, a) = ambc_on_slow_motion(&c, 10);
        assert!(
            limited < 5.0,
            "the limited law reached {limited} × A_ini ({a:?} at the end)"
        );
    }

    #[test]
    fn every_compensator_is_x_c_equal_a_dot_differences_of_x_t() {
        // With no adaptation (a constant target, so nothing to learn) all three apply x_c = A·X_t.
        let c = paper();
        for kind in [
            CompensatorKind::None,
            CompensatorKind::Iff,
            CompensatorKind::Ambc,
        ] {
            let mut comp = Compensator::new(kind, &c);
            let a = comp.parameters();
            let mut x_c = 0.0;
            for _ in 0..4 {
                x_c = comp.step(0.5, 0.0);
            }
            assert!(
                (x_c - 0.5 * a[0]).abs() < 1e-9,
                "{kind:?}: {x_c} vs {}",
                0.5 * a[0]
            );
        }
    }
}
