//! The numerical substructure (stories 2-3, Eq 7) and the target-force rule (docs/model.md §2).

use crate::config::{Config, Integrator};
use crate::lti::Discrete;
use crate::structure::Structure;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// Row 1 of the reference equation of motion minus what the specimen provides physically.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetForceRule {
    /// Coefficient of -ẍg (the story-1 mass m1).
    pub m1: f64,
    /// Coefficient of -ẋ_e: C11 - ce.
    pub c_e: f64,
    /// Coefficient of -x_e: K11 - ke.
    pub k_e: f64,
    /// Coefficients of -[ẋ2, ẋ3]: C12, C13.
    pub c_n: [f64; 2],
    /// Coefficients of -[x2, x3]: K12, K13.
    pub k_n: [f64; 2],
}

impl TargetForceRule {
    /// f_t = -m1·ẍg - (C11-ce)·ẋ_e - (K11-ke)·x_e - C12·ẋ2 - C13·ẋ3 - K12·x2 - K13·x3.
    #[inline]
    pub fn force(&self, ag: f64, x_e: f64, v_e: f64, x_n: [f64; 2], v_n: [f64; 2]) -> f64 {
        -self.m1 * ag
            - self.c_e * v_e
            - self.k_e * x_e
            - self.c_n[0] * v_n[0]
            - self.c_n[1] * v_n[1]
            - self.k_n[0] * x_n[0]
            - self.k_n[1] * x_n[1]
    }
}

/// What the numerical substructure emits each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Target {
    /// Target force on the specimen, kN.
    pub f_t: f64,
    /// Displacements of floors 2 and 3 at this tick, mm.
    pub x_n: [f64; 2],
    /// Velocities of floors 2 and 3 at this tick, mm/s.
    pub v_n: [f64; 2],
}

/// Floors 2-3 integrated in real time, driven by the ground and the measured specimen state.
#[derive(Debug, Clone)]
pub struct NumericalSubstructure {
    /// Rows 2-3 of M, C, K (Eq 7): M^N, C^N, K^N and the coupling columns.
    pub m_n: Matrix2<f64>,
    /// Damping of the numerical DOFs.
    pub c_n: Matrix2<f64>,
    /// Stiffness of the numerical DOFs.
    pub k_n: Matrix2<f64>,
    /// Coupling column C[1:, 0].
    pub c_b: Vector2<f64>,
    /// Coupling column K[1:, 0].
    pub k_b: Vector2<f64>,
    /// The target-force rule.
    pub rule: TargetForceRule,
    step: Discrete<4, 3>,
    state: SVector<f64, 4>,
    lead: crate::coupling_lead::CouplingLead,
}

impl NumericalSubstructure {
    /// Splits the configured building at DOF 1 and discretises floors 2-3 at the test's rate.
    pub fn new(config: &Config) -> Self {
        let s = Structure::from_section(&config.structure);
        let mut ns = Self::split(
            &s,
            config.substructure.specimen_damping_kn_s_per_mm,
            config.substructure.specimen_stiffness_kn_per_mm,
            config.dt(),
            config.test.integrator,
        );
        let coupling = &config.substructure.coupling;
        if coupling.enabled {
            ns.lead = crate::coupling_lead::CouplingLead::new(
                coupling.lead_ticks,
                coupling.lowpass_hz,
                config.test.fs_hz,
            );
        }
        ns
    }

    /// Splits `s` at DOF 1, the specimen providing mass m1, damping `ce` and stiffness `ke`.
    pub fn split(s: &Structure, ce: f64, ke: f64, dt: f64, method: Integrator) -> Self {
        let m_n = s.m.fixed_view::<2, 2>(1, 1).into_owned();
        let c_n = s.c.fixed_view::<2, 2>(1, 1).into_owned();
        let k_n = s.k.fixed_view::<2, 2>(1, 1).into_owned();
        let c_b = s.c.fixed_view::<2, 1>(1, 0).into_owned();
        let k_b = s.k.fixed_view::<2, 1>(1, 0).into_owned();
        let load_n = s.load.fixed_rows::<2>(1).into_owned();
        let rule = TargetForceRule {
            m1: s.load[0],
            c_e: s.c[(0, 0)] - ce,
            k_e: s.k[(0, 0)] - ke,
            c_n: [s.c[(0, 1)], s.c[(0, 2)]],
            k_n: [s.k[(0, 1)], s.k[(0, 2)]],
        };
        // State [x2, x3, ẋ2, ẋ3]; inputs [ẍg, x_e, ẋ_e].
        let m_inv = m_n.try_inverse().expect("masses are validated positive");
        let mut a = SMatrix::<f64, 4, 4>::zeros();
        a.fixed_view_mut::<2, 2>(0, 2)
            .copy_from(&Matrix2::identity());
        a.fixed_view_mut::<2, 2>(2, 0).copy_from(&(-m_inv * k_n));
        a.fixed_view_mut::<2, 2>(2, 2).copy_from(&(-m_inv * c_n));
        let mut b = SMatrix::<f64, 4, 3>::zeros();
        b.fixed_view_mut::<2, 1>(2, 0).copy_from(&(-m_inv * load_n));
        b.fixed_view_mut::<2, 1>(2, 1).copy_from(&(-m_inv * k_b));
        b.fixed_view_mut::<2, 1>(2, 2).copy_from(&(-m_inv * c_b));
        NumericalSubstructure {
            m_n,
            c_n,
            k_n,
            c_b,
            k_b,
            rule,
            step: Discrete::new(&a, &b, dt, method),
            state: SVector::zeros(),
            lead: crate::coupling_lead::CouplingLead::none(),
        }
    }

    /// One tick: takes the ground acceleration and the specimen measurement of this tick, emits the
    /// target force from them and the floors' state at this tick, then integrates floors 2-3 over the
    /// tick with the inputs held. The force applied over [k, k+1) so rests on the measurement of
    /// tick k: the coupling delay a lab has too (≈ 4.4 % J4 with a perfect rig, docs/model.md §2). With a
    /// coupling lead L the force emitted is extrapolated L ticks ahead, f + L·(f[k] - f[k-1]).
    #[inline]
    pub fn step(&mut self, ag: f64, x_e: f64, v_e: f64) -> Target {
        let x_n = [self.state[0], self.state[1]];
        let v_n = [self.state[2], self.state[3]];
        let f = self.rule.force(ag, x_e, v_e, x_n, v_n);
        let target = Target {
            f_t: self.lead.step(f),
            x_n,
            v_n,
        };
        self.step
            .step(&mut self.state, &SVector::<f64, 3>::new(ag, x_e, v_e));
        target
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::StructureSection;
    use nalgebra::Matrix3;

    #[test]
    fn split_reassembles_the_reference_matrices() {
        let section = StructureSection {
            mass_kn_s2_per_mm: [98.3e-6; 3],
            stiffness_kn_per_mm: [10.79, 0.686, 0.684],
            damping_ratio: [0.0031, 0.0062, 0.0063],
        };
        let s = Structure::from_section(&section);
        let (ce, ke) = (365.3e-6, 10.79);
        let ns = NumericalSubstructure::split(&s, ce, ke, 1.0 / 4096.0, Integrator::Rk4);
        let r = ns.rule;
        // Row 1 is the specimen (m1, ce, ke) plus the rule; rows 2-3 are Eq 7's matrices.
        let m = Matrix3::new(
            r.m1,
            0.0,
            0.0,
            0.0,
            ns.m_n[(0, 0)],
            ns.m_n[(0, 1)],
            0.0,
            ns.m_n[(1, 0)],
            ns.m_n[(1, 1)],
        );
        let c = Matrix3::new(
            r.c_e + ce,
            r.c_n[0],
            r.c_n[1],
            ns.c_b[0],
            ns.c_n[(0, 0)],
            ns.c_n[(0, 1)],
            ns.c_b[1],
            ns.c_n[(1, 0)],
            ns.c_n[(1, 1)],
        );
        let k = Matrix3::new(
            r.k_e + ke,
            r.k_n[0],
            r.k_n[1],
            ns.k_b[0],
            ns.k_n[(0, 0)],
            ns.k_n[(0, 1)],
            ns.k_b[1],
            ns.k_n[(1, 0)],
            ns.k_n[(1, 1)],
        );
        assert_eq!(m, s.m);
        assert!(
            (c - s.c).amax() <= 1e-18 && (k - s.k).amax() <= 1e-15,
            "{c} vs {}",
            s.c
        );
        // The rule's story-1 coefficients are Eq 8's: K11 - ke = k2, K12 = -k2, K13 = 0.
        assert!((r.k_e - 0.686).abs() < 1e-12 && r.k_n == [-0.686, 0.0]);
    }
}
