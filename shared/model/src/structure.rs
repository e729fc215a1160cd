//! The reference structure: a three-story shear building with modal damping (Sec 2.1, Table 1).

use crate::config::{Config, Integrator, StructureSection};
use crate::lti::Discrete;
use nalgebra::{Matrix3, SMatrix, SVector, SymmetricEigen, Vector3};

/// Mass, damping and stiffness matrices of a three-DOF structure relative to the ground.
#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    /// Mass matrix M (diagonal).
    pub m: Matrix3<f64>,
    /// Damping matrix C (modal, full).
    pub c: Matrix3<f64>,
    /// Stiffness matrix K.
    pub k: Matrix3<f64>,
    /// Load vector: p = -load·ẍg (M·1 for the building itself).
    pub load: Vector3<f64>,
}

/// Shear-building stiffness matrix from story stiffnesses [k1w, k2, k3].
pub fn shear_stiffness(k: [f64; 3]) -> Matrix3<f64> {
    Matrix3::new(
        k[0] + k[1],
        -k[1],
        0.0,
        -k[1],
        k[1] + k[2],
        -k[2],
        0.0,
        -k[2],
        k[2],
    )
}

/// Undamped modes of K φ = ω² M φ for diagonal M: ω (rad/s, ascending) and mass-normalised Φ.
pub fn modes(m: &Matrix3<f64>, k: &Matrix3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
    let m_isqrt = Matrix3::from_diagonal(&m.diagonal().map(|v| 1.0 / v.sqrt()));
    let eig = SymmetricEigen::new(m_isqrt * k * m_isqrt);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let omega = Vector3::from_fn(|i, _| eig.eigenvalues[order[i]].sqrt());
    let phi = Matrix3::from_fn(|r, c| (m_isqrt * eig.eigenvectors)[(r, order[c])]);
    (omega, phi)
}

impl Structure {
    /// The building of the config's `[structure]` section, with C = Φ⁻ᵀ diag(2ζᵢωᵢmᵢ*) Φ⁻¹.
    pub fn from_section(s: &StructureSection) -> Structure {
        let m = Matrix3::from_diagonal(&Vector3::from(s.mass_kn_s2_per_mm));
        let k = shear_stiffness(s.stiffness_kn_per_mm);
        let (omega, phi) = modes(&m, &k);
        // With Φᵀ M Φ = I, Φ⁻¹ = Φᵀ M and every modal mass is 1.
        let modal = Matrix3::from_diagonal(&Vector3::from_fn(|i, _| {
            2.0 * s.damping_ratio[i] * omega[i]
        }));
        let c = m * phi * modal * phi.transpose() * m;
        Structure {
            m,
            c,
            k,
            load: m * Vector3::repeat(1.0),
        }
    }

    /// The structure a hybrid test tries to reproduce: the numerical part of the configured building
    /// joined to the *true* specimen in the rig.
    pub fn hybrid_truth(config: &Config) -> Structure {
        let mut s = Structure::from_section(&config.structure);
        let (nominal, truth) = (&config.substructure, &config.specimen);
        s.m[(0, 0)] = truth.mass_kn_s2_per_mm;
        s.c[(0, 0)] += truth.damping_kn_s_per_mm - nominal.specimen_damping_kn_s_per_mm;
        s.k[(0, 0)] += truth.stiffness_kn_per_mm - nominal.specimen_stiffness_kn_per_mm;
        s.load[0] = truth.mass_kn_s2_per_mm;
        s
    }

    /// Natural frequencies in Hz, ascending.
    pub fn natural_frequencies_hz(&self) -> Vector3<f64> {
        modes(&self.m, &self.k).0 / (2.0 * std::f64::consts::PI)
    }
}

/// The reference structure integrated alone under the ground motion: the ground truth for J4.
#[derive(Debug, Clone)]
pub struct ReferenceSimulation {
    step: Discrete<6, 1>,
    state: SVector<f64, 6>,
}

impl ReferenceSimulation {
    /// A structure at rest, discretised at step `dt`.
    pub fn new(s: &Structure, dt: f64, method: Integrator) -> Self {
        let m_inv = s.m.try_inverse().expect("masses are validated positive");
        let mut a = SMatrix::<f64, 6, 6>::zeros();
        a.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        a.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-m_inv * s.k));
        a.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-m_inv * s.c));
        let mut b = SMatrix::<f64, 6, 1>::zeros();
        b.fixed_view_mut::<3, 1>(3, 0).copy_from(&(-m_inv * s.load));
        ReferenceSimulation {
            step: Discrete::new(&a, &b, dt, method),
            state: SVector::zeros(),
        }
    }

    /// The state now: displacements of floors 1-3 (mm), then their velocities (mm/s).
    pub fn state(&self) -> &SVector<f64, 6> {
        &self.state
    }

    /// Displacement of floor `i` (0-based) now, mm.
    pub fn displacement(&self, i: usize) -> f64 {
        self.state[i]
    }

    /// Advances one tick with the ground acceleration (mm/s²) held.
    #[inline]
    pub fn step(&mut self, ag_mm_s2: f64) {
        self.step
            .step(&mut self.state, &SVector::<f64, 1>::new(ag_mm_s2));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> StructureSection {
        StructureSection {
            mass_kn_s2_per_mm: [98.3e-6; 3],
            stiffness_kn_per_mm: [10.79, 0.686, 0.684],
            damping_ratio: [0.0031, 0.0062, 0.0063],
        }
    }

    #[test]
    fn natural_frequencies_match_the_paper() {
        let f = Structure::from_section(&paper()).natural_frequencies_hz();
        for (got, want) in f.iter().zip([8.027, 21.28, 54.49]) {
            assert!((got - want).abs() < 0.005, "{f}");
        }
    }

    #[test]
    fn modal_damping_gives_the_configured_ratios() {
        // Independent check: the modal damping matrix Φᵀ C Φ is diagonal with 2ζω.
        let s = Structure::from_section(&paper());
        let (w, phi) = modes(&s.m, &s.k);
        let modal = phi.transpose() * s.c * phi;
        for i in 0..3 {
            for j in 0..3 {
                let want = if i == j {
                    2.0 * paper().damping_ratio[i] * w[i]
                } else {
                    0.0
                };
                assert!((modal[(i, j)] - want).abs() < 1e-9 * w[2], "{modal}");
            }
        }
        assert!((s.c[(0, 0)] - 4.227e-4).abs() < 1e-6, "{}", s.c);
        assert!(
            (s.c[(0, 1)] + 1.995e-5).abs() < 1e-7 && (s.c[(0, 2)] + 2.54e-6).abs() < 1e-7,
            "{}",
            s.c
        );
    }
}
