//! The reference structure: a building of any number of DOFs, from story arrays (a shear building)
//! or from matrix files, with modal, Rayleigh or given damping (Sec 2.1, Table 1 for the paper).

pub mod modal;

use crate::config::{Config, Integrator};
use crate::config::{Damping, StructureSection};
use crate::hysteresis::{BoucWen, Element, End, HystereticSystem};
use crate::numerics::dense::{DiscreteDyn, mat_mul};
use crate::numerics::integrators::Method;
use crate::structure::modal::ModalModel;
use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// Mass, damping and stiffness matrices of a structure relative to the ground, and its ground load.
#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    /// Mass matrix M.
    pub m: DMatrix<f64>,
    /// Damping matrix C.
    pub c: DMatrix<f64>,
    /// Stiffness matrix K.
    pub k: DMatrix<f64>,
    /// Load vector: p = -load·ẍg (M·ι, M·1 for a shear building).
    pub load: DVector<f64>,
}

/// The story masses (kN·s²/mm) and stiffnesses (kN/mm) of a tapered shear building of `n` ≥ 2
/// stories, the large model the benchmarks and the shipped `configs/models/` use.
///
/// Story 1 is the paper's wall (k1w = 10.79 kN/mm, m1 = 98.3e-6 kN·s²/mm). Above it n - 1 stories
/// carry the paper's two upper floors' mass between them (2 × 98.3e-6), with story stiffness
/// 0.686·(n - 1)/2 kN/mm so that the fundamental mode stays near the paper's; mass tapers from 1.2
/// to 0.8 and stiffness from 1.3 to 0.7 times the mean up the height (a non-uniform model).
pub fn tapered_shear_building(n: usize) -> (Vec<f64>, Vec<f64>) {
    let upper = n.saturating_sub(1).max(1) as f64;
    on_the_wall(n, 2.0 * 98.3e-6 / upper, 0.686 * upper / 2.0)
}

/// Story 1 the paper's wall, the n - 1 stories above it of mean mass `m_story` and stiffness
/// `k_story`, mass tapering from 1.2 to 0.8 and stiffness from 1.3 to 0.7 times the mean up the
/// height.
fn on_the_wall(n: usize, m_story: f64, k_story: f64) -> (Vec<f64>, Vec<f64>) {
    let upper = n.saturating_sub(1).max(1) as f64;
    let rise = |j: usize| {
        if n > 2 {
            (j - 1) as f64 / (upper - 1.0)
        } else {
            0.0
        }
    };
    // Story j's factor runs from `bottom` down by `fall` to the top.
    let story = |j: usize, wall: f64, mean: f64, bottom: f64, fall: f64| {
        if j == 0 {
            wall
        } else {
            mean * (bottom - fall * rise(j))
        }
    };
    let mass = (0..n)
        .map(|j| story(j, 98.3e-6, m_story, 1.2, 0.4))
        .collect();
    let stiffness = (0..n).map(|j| story(j, 10.79, k_story, 1.3, 0.6)).collect();
    (mass, stiffness)
}

/// The story masses (kN·s²/mm) and stiffnesses (kN/mm) of a tall shear building of `n` ≥ 2 stories
/// built from the paper's stories: the model a lab would bring for an exact hybrid test of any size.
///
/// Story 1 is the paper's wall (k1w = 10.79 kN/mm, m1 = 98.3e-6 kN·s²/mm). Each of the n - 1 stories
/// above is one of the paper's upper stories, mass tapering from 1.2 to 0.8 times 98.3e-6 and
/// stiffness from 1.3 to 0.7 times 0.686 up the height. Unlike [`tapered_shear_building`], the first
/// numerical story (0.89 kN/mm) stays an order softer than the wall, so the delayed force loop of a
/// hybrid test keeps the paper's small gain, and the highest mode stays below 28 Hz whatever `n`
/// (the fundamental falls as 1/n: 0.115 Hz for n = 200).
pub fn paper_story_shear_building(n: usize) -> (Vec<f64>, Vec<f64>) {
    on_the_wall(n, 98.3e-6, 0.686)
}

/// Shear-building stiffness matrix from story stiffnesses [k1, k2, ..., kN].
pub fn shear_stiffness(k: &[f64]) -> DMatrix<f64> {
    let n = k.len();
    DMatrix::from_fn(n, n, |r, c| {
        let below = if r + 1 < n { k[r + 1] } else { 0.0 };
        if r == c {
            k[r] + below
        } else if c == r + 1 {
            -k[c]
        } else if r == c + 1 {
            -k[r]
        } else {
            0.0
        }
    })
}

/// Undamped modes of K φ = ω² M φ: ω (rad/s, ascending) and mass-normalised Φ (Φᵀ M Φ = I).
pub fn modes(m: &DMatrix<f64>, k: &DMatrix<f64>) -> (DVector<f64>, DMatrix<f64>) {
    let n = m.nrows();
    let diagonal = (0..n).all(|r| (0..n).all(|c| r == c || m[(r, c)] == 0.0));
    // M = L Lᵀ; the symmetric problem is L⁻¹ K L⁻ᵀ y = ω² y with φ = L⁻ᵀ y.
    let l_inv_t = if diagonal {
        DMatrix::from_diagonal(&m.diagonal().map(|v| 1.0 / v.sqrt()))
    } else {
        let chol = nalgebra::Cholesky::new(m.clone()).expect("M is validated positive definite");
        let l_inv = chol
            .l()
            .solve_lower_triangular(&DMatrix::identity(n, n))
            .expect("a Cholesky factor is invertible");
        l_inv.transpose()
    };
    let sym = mat_mul(&mat_mul(&l_inv_t.transpose(), k), &l_inv_t);
    let eig = SymmetricEigen::new(sym);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let omega = DVector::from_fn(n, |i, _| eig.eigenvalues[order[i]].max(0.0).sqrt());
    let shapes = mat_mul(&l_inv_t, &eig.eigenvectors);
    let phi = DMatrix::from_fn(n, n, |r, c| shapes[(r, order[c])]);
    (omega, phi)
}

/// C = M Φ diag(2ζᵢωᵢ) Φᵀ M (Φ mass-normalised); modes beyond the ratios given take the last.
pub fn modal_damping(m: &DMatrix<f64>, k: &DMatrix<f64>, ratios: &[f64]) -> DMatrix<f64> {
    let (omega, phi) = modes(m, k);
    let last = ratios.last().copied().unwrap_or(0.0);
    let modal = DMatrix::from_diagonal(&DVector::from_fn(omega.len(), |i, _| {
        2.0 * ratios.get(i).copied().unwrap_or(last) * omega[i]
    }));
    mat_mul(
        &mat_mul(&mat_mul(&mat_mul(m, &phi), &modal), &phi.transpose()),
        m,
    )
}

impl Structure {
    /// The structure of a validated `[structure]` section.
    pub fn from_section(s: &StructureSection) -> Structure {
        let (m, k) = match &s.matrices {
            Some(f) => (f.m.clone(), f.k.clone()),
            None => (
                DMatrix::from_diagonal(&DVector::from_column_slice(&s.mass_kn_s2_per_mm)),
                shear_stiffness(&s.stiffness_kn_per_mm),
            ),
        };
        let n = m.nrows();
        let c = match s.damping() {
            Damping::Modal(ratios) => modal_damping(&m, &k, ratios),
            Damping::Rayleigh(alpha, beta) => &m * alpha + &k * beta,
            Damping::Matrix(c) => c.clone(),
        };
        let iota = s
            .matrices
            .as_ref()
            .and_then(|f| f.influence.clone())
            .unwrap_or_else(|| DVector::repeat(n, 1.0));
        let load = mat_mul(&m, &DMatrix::from_column_slice(n, 1, iota.as_slice()));
        Structure {
            m,
            c,
            k,
            load: DVector::from_column_slice(load.as_slice()),
        }
    }

    /// Number of DOFs.
    pub fn dofs(&self) -> usize {
        self.m.nrows()
    }

    /// The structure a hybrid test tries to reproduce: the numerical part of the configured building
    /// joined to the *true* specimen in the rig, at the interface DOF.
    pub fn hybrid_truth(config: &Config) -> Structure {
        let mut s = Structure::from_section(&config.structure);
        let i = config.structure.interface();
        let (nominal, truth) = (&config.substructure, &config.specimen);
        if config.partition.is_displacement() {
            // The specimen is only part of DOF i, its mass known: M and the load stay as they are.
            s.c[(i, i)] += truth.damping_kn_s_per_mm - nominal.specimen_damping_kn_s_per_mm;
            s.k[(i, i)] += truth.stiffness_kn_per_mm - nominal.specimen_stiffness_kn_per_mm;
            return s;
        }
        // The load keeps its influence coefficient ι_i = load_i / M_ii (exactly 1 for M·1).
        s.load[i] = truth.mass_kn_s2_per_mm * (s.load[i] / s.m[(i, i)]);
        s.m[(i, i)] = truth.mass_kn_s2_per_mm;
        s.c[(i, i)] += truth.damping_kn_s_per_mm - nominal.specimen_damping_kn_s_per_mm;
        s.k[(i, i)] += truth.stiffness_kn_per_mm - nominal.specimen_stiffness_kn_per_mm;
        s
    }

    /// Natural frequencies in Hz, ascending.
    pub fn natural_frequencies_hz(&self) -> DVector<f64> {
        modes(&self.m, &self.k).0 / (2.0 * std::f64::consts::PI)
    }

    /// The first-order form ẋ = A x + B ẍg with x = [displacements; velocities].
    pub fn state_space(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let n = self.dofs();
        let m_inv = self
            .m
            .clone()
            .try_inverse()
            .expect("M is validated positive definite");
        let mut a = DMatrix::<f64>::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n))
            .copy_from(&DMatrix::identity(n, n));
        a.view_mut((n, 0), (n, n))
            .copy_from(&mat_mul(&-&m_inv, &self.k));
        a.view_mut((n, n), (n, n))
            .copy_from(&mat_mul(&-&m_inv, &self.c));
        let mut b = DMatrix::<f64>::zeros(2 * n, 1);
        b.view_mut((n, 0), (n, 1)).copy_from(&mat_mul(
            &-&m_inv,
            &DMatrix::from_column_slice(n, 1, self.load.as_slice()),
        ));
        (a, b)
    }
}

/// How the reference is stepped.
#[derive(Debug, Clone)]
enum Form {
    /// Every state, dense, its precomputed linear step.
    Exact(DiscreteDyn),
    /// The modes below the cut-off with a static correction, giving the interface displacement.
    Truncated(ModalModel),
    /// Every state with the Bouc-Wen springs (the specimen's, the stories'), by RK4
    /// (docs/model.md §10, §10a).
    Hysteretic(Box<HystereticSystem>),
}

/// The Bouc-Wen laws of a section's hysteretic stories on the structure `s` (its K, perturbed or
/// not): each story's stiffness k_j read off K (−K[j−1, j−2]; story 1: K[0,0] + K[0,1]), with
/// the story's lower and upper DOFs (0-based; none below story 1: the ground).
pub fn story_laws(
    section: &StructureSection,
    s: &Structure,
) -> Vec<(Option<usize>, usize, BoucWen)> {
    let n = s.dofs();
    section
        .hysteretic_stories()
        .map(|h| {
            let j = h.story - 1; // validated: 1..=n
            let k = match j {
                0 if n > 1 => s.k[(0, 0)] + s.k[(0, 1)],
                0 => s.k[(0, 0)],
                _ => -s.k[(j, j - 1)],
            };
            (j.checked_sub(1), j, BoucWen::new(k, &h.law()))
        })
        .collect()
}

/// The reference's hysteretic elements for a config: the specimen's law on its interface DOF
/// (against the reaction frame) when it has one, first, then the stories' on their drifts.
pub fn reference_elements(c: &Config, s: &Structure) -> Vec<Element> {
    let i = c.structure.interface();
    let specimen = c.specimen.hysteretic().map(|h| Element {
        below: End::Ground,
        above: End::Dof(i),
        law: BoucWen::new(c.specimen.stiffness_kn_per_mm, h),
    });
    let stories = story_laws(&c.structure, s)
        .into_iter()
        .map(|(below, above, law)| Element {
            below: below.map_or(End::Ground, End::Dof),
            above: End::Dof(above),
            law,
        });
    specimen.into_iter().chain(stories).collect()
}

/// `s` with hysteretic `elements` (their springs linear in `s`'s K) at rest, by RK4 in `substeps`
/// steps a tick of `dt`, under the ground load.
pub fn hysteretic_reference(
    s: &Structure,
    elements: Vec<Element>,
    dt: f64,
    substeps: usize,
) -> HystereticSystem {
    let f = DMatrix::from_column_slice(s.dofs(), 1, (-&s.load).as_slice());
    HystereticSystem::new(
        [&s.m, &s.c, &s.k, &f],
        elements,
        dt,
        Method::StateSpace(Integrator::Rk4),
        substeps,
    )
}

/// The reference structure integrated alone under the ground motion: the ground truth for J4.
#[derive(Debug, Clone)]
pub struct ReferenceSimulation {
    form: Form,
    dofs: usize,
    interface: usize,
    /// Whether the first hysteretic element is the specimen's.
    specimen_hysteretic: bool,
}

impl ReferenceSimulation {
    /// A structure at rest, discretised at step `dt`, every state kept.
    pub fn new(s: &Structure, dt: f64, method: Integrator) -> Self {
        let (a, b) = s.state_space();
        ReferenceSimulation {
            form: Form::Exact(DiscreteDyn::new(&a, &b, dt, method)),
            dofs: s.dofs(),
            interface: 0,
            specimen_hysteretic: false,
        }
    }

    /// The hybrid truth of a config (the numerical part with the true specimen), truncated as the
    /// config says, reporting the interface DOF.
    pub fn of_config(c: &Config) -> Self {
        let s = Structure::hybrid_truth(c);
        let i = c.structure.interface();
        let elements = reference_elements(c, &s);
        if !elements.is_empty() {
            // Validated: dense, RK4, force-based.
            return ReferenceSimulation {
                form: Form::Hysteretic(Box::new(hysteretic_reference(&s, elements, c.dt(), 1))),
                dofs: s.dofs(),
                interface: i,
                specimen_hysteretic: c.specimen.hysteretic().is_some(),
            };
        }
        match c.structure.truncation_hz {
            None => ReferenceSimulation {
                interface: i,
                ..Self::new(&s, c.dt(), c.test.integrator)
            },
            Some(hz) => {
                let n = s.dofs();
                let f = DMatrix::from_column_slice(n, 1, (-&s.load).as_slice());
                let mut k_y = DVector::zeros(n);
                k_y[i] = 1.0;
                let model = ModalModel::new(
                    &s.m,
                    &s.c,
                    &s.k,
                    &f,
                    &k_y,
                    &DVector::zeros(n),
                    2.0 * std::f64::consts::PI * hz,
                    c.dt(),
                    c.test.integrator,
                );
                ReferenceSimulation {
                    form: Form::Truncated(model),
                    dofs: n,
                    interface: i,
                    specimen_hysteretic: false,
                }
            }
        }
    }

    /// The whole state now, displacements (mm) then velocities (mm/s); none when truncated.
    pub fn state(&self) -> Option<&DVector<f64>> {
        match &self.form {
            Form::Exact(d) => Some(&d.x),
            Form::Hysteretic(r) => Some(r.state()),
            Form::Truncated(_) => None,
        }
    }

    /// Number of DOFs.
    pub fn dofs(&self) -> usize {
        self.dofs
    }

    /// Displacement of the interface DOF now, mm; `ag` is this tick's ground acceleration, which
    /// the truncated form's static part answers to.
    pub fn interface_displacement(&self, ag: f64) -> f64 {
        match &self.form {
            Form::Exact(d) => d.x[self.interface],
            Form::Hysteretic(r) => r.state()[self.interface],
            Form::Truncated(m) => m.output(&[ag]),
        }
    }

    /// The specimen story's restoring force now, kN, when it is hysteretic; NaN otherwise.
    pub fn restoring_force(&self) -> f64 {
        match &self.form {
            Form::Hysteretic(r) if self.specimen_hysteretic => r.force(0, 0.0),
            _ => f64::NAN,
        }
    }

    /// Displacement of DOF `j` (0-based) now, mm; NaN beyond the structure or when truncated.
    pub fn displacement(&self, j: usize) -> f64 {
        match &self.form {
            Form::Exact(d) if j < self.dofs => d.x[j],
            Form::Hysteretic(r) if j < self.dofs => r.state()[j],
            _ => f64::NAN,
        }
    }

    /// Advances one tick with the ground acceleration (mm/s²) held.
    #[inline]
    pub fn step(&mut self, ag_mm_s2: f64) {
        match &mut self.form {
            Form::Exact(d) => d.step(&[ag_mm_s2]),
            Form::Hysteretic(r) => r.step(&[ag_mm_s2], 0.0, 0.0),
            Form::Truncated(m) => m.step(&[ag_mm_s2]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> StructureSection {
        StructureSection {
            mass_kn_s2_per_mm: vec![98.3e-6; 3],
            stiffness_kn_per_mm: vec![10.79, 0.686, 0.684],
            damping_ratio: vec![0.0031, 0.0062, 0.0063],
            interface_dof: 1,
            ..Default::default()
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
    fn uniform_shear_building_frequencies_match_the_closed_form() {
        // ω_j = 2 sqrt(k/m) sin((2j-1)π / (2(2N+1))) for N equal stories fixed at the base.
        let (m, k) = (2.0e-4, 0.8);
        for n in [3usize, 20, 200] {
            let s = StructureSection {
                mass_kn_s2_per_mm: vec![m; n],
                stiffness_kn_per_mm: vec![k; n],
                damping_ratio: vec![0.02],
                interface_dof: 1,
                ..Default::default()
            };
            let w =
                Structure::from_section(&s).natural_frequencies_hz() * (2.0 * std::f64::consts::PI);
            assert_eq!(w.len(), n);
            for j in 1..=n {
                let exact = 2.0
                    * (k / m).sqrt()
                    * ((2 * j - 1) as f64 * std::f64::consts::PI / (2.0 * (2 * n + 1) as f64))
                        .sin();
                assert!(
                    (w[j - 1] - exact).abs() <= 1e-9 * exact.max(w[n - 1] * 1e-3),
                    "N = {n}, mode {j}: {} vs {exact}",
                    w[j - 1]
                );
            }
        }
    }

    #[test]
    fn the_paper_story_building_is_soft_above_the_wall_and_its_numerical_modes_stay_low() {
        for n in [3usize, 200] {
            let (m, k) = paper_story_shear_building(n);
            assert_eq!((m.len(), k.len()), (n, n));
            assert!(
                k[1] < k[0] / 10.0,
                "first numerical story {} vs wall {}",
                k[1],
                k[0]
            );
            // The numerical part alone (DOFs 2..N on the wall's DOF held): every mode below 28 Hz.
            let mm = DMatrix::from_diagonal(&DVector::from_column_slice(&m[1..]));
            let kk = shear_stiffness(&k)
                .view((1, 1), (n - 1, n - 1))
                .into_owned();
            let top = modes(&mm, &kk).0.max() / (2.0 * std::f64::consts::PI);
            assert!(
                top > 10.0 && top < 28.0,
                "N = {n}: highest numerical mode {top} Hz"
            );
        }
        // The tapered family is the contrast: 89 kN/mm above the wall for N = 200.
        let (_, k) = tapered_shear_building(200);
        assert!(k[1] > 8.0 * k[0], "{}", k[1]);
    }

    #[test]
    fn modal_damping_gives_the_configured_ratios() {
        // Independent check: the modal damping matrix Φᵀ C Φ is diagonal with 2ζω.
        let s = Structure::from_section(&paper());
        let (w, phi) = modes(&s.m, &s.k);
        let modal = phi.transpose() * &s.c * &phi;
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

    #[test]
    fn fewer_ratios_than_modes_extend_the_last_and_a_full_mass_matrix_works() {
        let mut s = paper();
        s.damping_ratio = vec![0.05];
        let st = Structure::from_section(&s);
        let (w, phi) = modes(&st.m, &st.k);
        let modal = phi.transpose() * &st.c * &phi;
        for i in 0..3 {
            assert!((modal[(i, i)] - 0.1 * w[i]).abs() < 1e-9 * w[2]);
        }
        // A non-diagonal (consistent) mass matrix: Φᵀ M Φ = I and K Φ = M Φ Ω².
        let m = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.0, 1.0, 4.0, 1.0, 0.0, 1.0, 2.0]);
        let (w, phi) = modes(&m, &st.k);
        let gram = phi.transpose() * &m * &phi;
        assert!((gram - DMatrix::<f64>::identity(3, 3)).amax() < 1e-12);
        let resid = &st.k * &phi - &m * &phi * DMatrix::from_diagonal(&w.map(|v| v * v));
        assert!(resid.amax() < 1e-9 * st.k.amax());
    }

    /// The NRMS of every DOF of `coarse` (one RK4 step a tick) against `fine` (16) over the first
    /// 10 s of the paper's record, the largest over the DOFs, and the largest |z| of element `j`.
    fn against_16_substeps(c: &Config, j: usize) -> (f64, f64) {
        let s = Structure::hybrid_truth(c);
        let elements = reference_elements(c, &s);
        let mut tick = hysteretic_reference(&s, elements.clone(), c.dt(), 1);
        let mut fine = hysteretic_reference(&s, elements, c.dt(), 16);
        let ag = crate::tick::virtual_test::ground_motion(c).unwrap();
        let n = s.dofs();
        let (mut err, mut sig, mut peak_z) = (vec![0.0; n], vec![0.0; n], 0.0f64);
        for &a in ag.iter().take(4096 * 10) {
            tick.step(&[a], 0.0, 0.0);
            fine.step(&[a], 0.0, 0.0);
            for d in 0..n {
                err[d] += (tick.state()[d] - fine.state()[d]).powi(2);
                sig[d] += fine.state()[d].powi(2);
            }
            peak_z = peak_z.max(fine.z(j).abs());
        }
        let worst = (0..n).map(|d| (err[d] / sig[d]).sqrt()).fold(0.0, f64::max);
        (worst, peak_z)
    }

    fn story_2(alpha: f64) -> crate::config::StoryHysteresis {
        crate::config::StoryHysteresis {
            story: 2,
            alpha,
            a: 1.0,
            beta_per_mm_n: 0.34722,
            gamma_per_mm_n: 0.34722,
            n: 2.0,
        }
    }

    #[test]
    fn the_hysteretic_reference_is_its_16_substep_integration_within_half_a_percent() {
        let mut c = crate::config::tests_support::paper();
        c.specimen.hysteresis = Some(crate::config::HysteresisSection {
            alpha: 0.1,
            a: 1.0,
            beta_per_mm_n: 78.125,
            gamma_per_mm_n: 78.125,
            n: 2.0,
        });
        c.validate().unwrap();
        let (nrms, peak_z) = against_16_substeps(&c, 0);
        eprintln!("specimen: NRMS {nrms:e} against 16 substeps, peak z {peak_z} mm");
        assert!(nrms < 0.005, "{nrms}");
        // The record yields the story: z reaches most of the way to D_y = 0.08 mm.
        assert!(peak_z > 0.05, "{peak_z}");
        // Story 2 hysteretic too (yield drift 1.2 mm), then story 2 alone.
        c.structure.hysteresis = vec![story_2(0.1)];
        c.validate().unwrap();
        let (nrms, _) = against_16_substeps(&c, 0);
        let (nrms2, peak_z2) = against_16_substeps(&c, 1);
        assert!(nrms < 0.005 && nrms2 < 0.005, "{nrms} {nrms2}");
        c.specimen.hysteresis = None;
        c.validate().unwrap();
        let (nrms, peak_z) = against_16_substeps(&c, 0);
        eprintln!("story 2: NRMS {nrms:e} against 16 substeps, peak z {peak_z} mm ({peak_z2})");
        assert!(nrms < 0.005, "{nrms}");
        assert!(peak_z > 0.8, "story 2 yields: {peak_z}");
        // Through the config's reference: the specimen's force is NaN when only a story yields.
        let mut r = ReferenceSimulation::of_config(&c);
        r.step(1000.0);
        assert!(r.restoring_force().is_nan() && r.displacement(1).abs() > 0.0);
    }

    #[test]
    fn alpha_one_on_every_story_through_the_hysteretic_stepper_is_the_linear_reference() {
        // The law's elements present but linear (α = 1: the deviation is 0 whatever z), stepped by
        // the nonlinear RK4 against the precomputed linear RK4 step.
        let c = crate::config::tests_support::paper();
        let s = Structure::hybrid_truth(&c);
        let elements = (1..=3)
            .map(|story| Element {
                below: if story == 1 {
                    End::Ground
                } else {
                    End::Dof(story - 2)
                },
                above: End::Dof(story - 1),
                law: BoucWen::new(1.0, &story_2(1.0).law()),
            })
            .collect();
        let mut nonlinear = hysteretic_reference(&s, elements, c.dt(), 1);
        let mut linear = ReferenceSimulation::new(&s, c.dt(), Integrator::Rk4);
        let ag = crate::tick::virtual_test::ground_motion(&c).unwrap();
        let (mut worst, mut scale) = (0.0f64, 0.0f64);
        for &a in ag.iter().take(4096 * 10) {
            nonlinear.step(&[a], 0.0, 0.0);
            linear.step(a);
            let want = linear.state().unwrap();
            for (g, w) in nonlinear.state().iter().zip(want.iter()) {
                worst = worst.max((g - w).abs());
                scale = scale.max(w.abs());
            }
        }
        assert!(worst <= 1e-12 * scale, "{worst:e} of {scale:e}");
        assert!(nonlinear.z(1).abs() > 0.1, "z still follows the drift");
    }
}
