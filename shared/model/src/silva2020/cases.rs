//! The benchmark's four building cases (3 DOF, condensed frame, full K and C). Their
//! displacement-based partition is `substructure::DisplacementSubstructure`'s; the tests keep the
//! benchmark's own way of writing it (ME, CE, KE and F1_input_file.m's state space) to check it.
//!
//! The case files are `caseN_M.csv`, `caseN_K.csv`, `caseN_C.csv` and `caseN_zetas.csv` in SI
//! (kg, N/m, N·s/m), as in `data/rths-benchmark/`; they are converted to kN, mm, s on reading.

use super::plant::SI_TO_KN_MM;
#[cfg(test)]
use super::plant::Specimen;
use crate::config::matrix_file;
use crate::error::InputError;
use crate::structure::modes;
use nalgebra::{DMatrix, DVector};
use std::path::Path;

/// The benchmark's building cases: 1…4.
pub const CASES: std::ops::RangeInclusive<u8> = 1..=4;

/// The benchmark's number of DOFs.
pub const DOFS: usize = 3;

/// One reference structure, in kN, mm, s.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildingCase {
    /// The case number, 1…4.
    pub case: u8,
    /// Mass matrix M, kN·s²/mm.
    pub m: DMatrix<f64>,
    /// Stiffness matrix K, kN/mm.
    pub k: DMatrix<f64>,
    /// Damping matrix C, kN·s/mm.
    pub c: DMatrix<f64>,
    /// The modal damping ratios C was built from.
    pub zetas: Vec<f64>,
}

impl BuildingCase {
    /// Reads case `case` from the directory `dir` and converts it to kN, mm, s.
    pub fn read(dir: &Path, case: u8) -> Result<Self, InputError> {
        if !CASES.contains(&case) {
            return Err(InputError::Invalid {
                key: "benchmark case".into(),
                value: case.to_string(),
                reason: "the benchmark's building cases are 1 to 4".into(),
            });
        }
        let read = |name: &str, rows: usize| -> Result<DMatrix<f64>, InputError> {
            let path = dir.join(format!("case{case}_{name}.csv"));
            let m = matrix_file::read(&path)?;
            if m.nrows() != rows || m.ncols() != DOFS {
                return Err(InputError::Matrix {
                    path,
                    line: None,
                    message: format!(
                        "is {} x {}, the benchmark's is {rows} x {DOFS}",
                        m.nrows(),
                        m.ncols()
                    ),
                });
            }
            Ok(m)
        };
        Ok(BuildingCase {
            case,
            m: read("M", DOFS)? * SI_TO_KN_MM,
            k: read("K", DOFS)? * SI_TO_KN_MM,
            c: read("C", DOFS)? * SI_TO_KN_MM,
            zetas: read("zetas", 1)?.iter().copied().collect(),
        })
    }

    /// The undamped natural frequencies of M, K, Hz, ascending.
    pub fn natural_frequencies_hz(&self) -> DVector<f64> {
        modes(&self.m, &self.k).0 / (2.0 * std::f64::consts::PI)
    }
}

/// A case split for a displacement-based test as the benchmark writes it: the specimen at DOF 1, the
/// numerical remainder. Test-only: the reference `DisplacementSubstructure::split` is checked on.
#[cfg(test)]
#[derive(Debug, Clone, PartialEq)]
pub struct Partition {
    /// The physical substructure (ME, CE, KE are zero but for their (1, 1) entry, the specimen's).
    pub specimen: Specimen,
    /// MN = M − ME, kN·s²/mm.
    pub mn: DMatrix<f64>,
    /// CN = C − CE, kN·s/mm.
    pub cn: DMatrix<f64>,
    /// KN = K − KE, kN/mm.
    pub kn: DMatrix<f64>,
    /// The reference structure's M, for the ground-motion load −M·ι·ẍg.
    pub m: DMatrix<f64>,
}

#[cfg(test)]
impl Partition {
    /// The partition of `case` with `specimen` as the physical substructure.
    pub fn new(case: &BuildingCase, specimen: &Specimen) -> Self {
        let (me, ce, ke) = physical_matrices(specimen, case.m.nrows());
        Partition {
            specimen: *specimen,
            mn: &case.m - me,
            cn: &case.c - ce,
            kn: &case.k - ke,
            m: case.m.clone(),
        }
    }

    /// The physical substructure as full matrices (ME, CE, KE).
    pub fn physical(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        physical_matrices(&self.specimen, self.mn.nrows())
    }

    /// The numerical substructure's state equation (F1_input_file.m) for the state [x; ẋ] and the
    /// inputs [ẍg (mm/s²); f_m (kN)]: A = [0 I; −MN⁻¹KN −MN⁻¹CN], B = [0 0; −MN⁻¹M·ι −MN⁻¹e₁].
    /// None when MN is singular (a specimen as heavy as floor 1).
    pub fn state_space(&self) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        let n = self.mn.nrows();
        let mn_inv = self.mn.clone().try_inverse()?;
        let mut a = DMatrix::zeros(2 * n, 2 * n);
        a.view_mut((0, n), (n, n)).fill_with_identity();
        a.view_mut((n, 0), (n, n))
            .copy_from(&(-(&mn_inv * &self.kn)));
        a.view_mut((n, n), (n, n))
            .copy_from(&(-(&mn_inv * &self.cn)));
        let mut b = DMatrix::zeros(2 * n, 2);
        let ground = -(&mn_inv * &self.m * DVector::from_element(n, 1.0));
        b.view_mut((n, 0), (n, 1)).copy_from(&ground);
        b.view_mut((n, 1), (n, 1)).copy_from(&(-mn_inv.column(0)));
        Some((a, b))
    }
}

/// ME, CE, KE of `dofs` DOFs with the specimen at DOF 1.
#[cfg(test)]
fn physical_matrices(s: &Specimen, dofs: usize) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let at_dof1 = |v: f64| {
        let mut m = DMatrix::zeros(dofs, dofs);
        m[(0, 0)] = v;
        m
    };
    (
        at_dof1(s.mass_kn_s2_per_mm),
        at_dof1(s.damping_kn_s_per_mm),
        at_dof1(s.stiffness_kn_per_mm),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::modal_damping;
    use std::path::PathBuf;

    fn data_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/rths-benchmark")
    }

    fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
        (a - b).amax() / b.amax()
    }

    #[test]
    fn the_cases_natural_frequencies_are_the_benchmarks_table() {
        let table = [
            [3.612, 15.997, 38.086],
            [3.444, 15.252, 36.314],
            [3.168, 14.030, 33.404],
            [3.612, 15.997, 38.086],
        ];
        for case in CASES {
            let c = BuildingCase::read(&data_dir(), case).unwrap();
            let f = c.natural_frequencies_hz();
            for (got, want) in f.iter().zip(table[case as usize - 1]) {
                assert!((got - want).abs() < 0.01, "case {case}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn the_cases_are_read_in_kn_mm_s_and_their_damping_is_modal() {
        for case in CASES {
            let c = BuildingCase::read(&data_dir(), case).unwrap();
            // Floor masses 1000, 1100, 1300, 1000 kg.
            let kg = [1000.0, 1100.0, 1300.0, 1000.0][case as usize - 1];
            assert!((c.m[(1, 1)] - kg * 1e-6).abs() < 1e-15);
            assert!((c.k[(0, 0)] - 26.05488388).abs() < 1e-9, "{}", c.k[(0, 0)]);
            // C is the modal damping of M, K at the listed ratios: to 2.5e-5 entry by entry, not to the
            // files' 10 digits (the benchmark built it from values a little different from these).
            let modal = modal_damping(&c.m, &c.k, &c.zetas);
            assert!(
                rel(&modal, &c.c) < 1e-4,
                "case {case}: {}",
                rel(&modal, &c.c)
            );
        }
    }

    #[test]
    fn the_numerical_part_joined_to_the_physical_one_is_the_reference() {
        let specimen = Specimen::nominal();
        for case in CASES {
            let c = BuildingCase::read(&data_dir(), case).unwrap();
            let p = Partition::new(&c, &specimen);
            let (me, ce, ke) = p.physical();
            assert!(rel(&(&p.mn + me), &c.m) < 1e-14);
            assert!(rel(&(&p.cn + ce), &c.c) < 1e-14);
            assert!(rel(&(&p.kn + ke), &c.k) < 1e-14);
            // Only DOF 1 is split: MN(1,1) = 1000 − 29.13 kg in case 1.
            assert!(p.mn[(1, 1)] == c.m[(1, 1)] && p.kn[(2, 1)] == c.k[(2, 1)]);
            assert!((p.mn[(0, 0)] - (c.m[(0, 0)] - 29.13e-6)).abs() < 1e-15);
        }
    }

    #[test]
    fn the_numerical_substructure_at_rest_under_the_specimens_force_is_the_structures_static_state()
    {
        let c = BuildingCase::read(&data_dir(), 1).unwrap();
        let p = Partition::new(&c, &Specimen::nominal());
        let (a, b) = p.state_space().unwrap();
        // The whole structure under a constant ground acceleration: K x = −M ι ẍg.
        let ag = 981.0;
        let x =
            c.k.clone()
                .lu()
                .solve(&(-(&c.m * DVector::from_element(DOFS, ag))))
                .unwrap();
        // The specimen resists with k_e x₁; with it the numerical substructure is at rest at x too.
        let f = p.specimen.stiffness_kn_per_mm * x[0];
        let mut state = DVector::zeros(2 * DOFS);
        state.rows_mut(0, DOFS).copy_from(&x);
        let rate = &a * state + &b * DVector::from_vec(vec![ag, f]);
        assert!(rate.amax() < 1e-9 * (ag + x.amax()), "{rate}");
        // Without the specimen's force it is not.
        let free = &a * DVector::from_fn(2 * DOFS, |i, _| if i < DOFS { x[i] } else { 0.0 })
            + &b * DVector::from_vec(vec![ag, 0.0]);
        assert!(free.amax() > 1.0);
    }

    #[test]
    fn a_missing_case_or_a_wrong_size_is_a_one_line_error() {
        let e = BuildingCase::read(&data_dir(), 5).unwrap_err().to_string();
        assert!(e.contains('5') && !e.contains('\n'), "{e}");
        let dir = tempfile::tempdir().unwrap();
        for name in ["M", "K", "C"] {
            std::fs::write(dir.path().join(format!("case1_{name}.csv")), "1,0\n0,1\n").unwrap();
        }
        let e = BuildingCase::read(dir.path(), 1).unwrap_err().to_string();
        assert!(e.contains("case1_M.csv") && e.contains("2 x 2"), "{e}");
        let e = BuildingCase::read(dir.path(), 2).unwrap_err().to_string();
        assert!(e.contains("case2_M.csv"), "{e}");
    }

    #[test]
    fn uncompensated_the_continuous_benchmark_loop_is_unstable_in_every_case() {
        // The numerical substructure driven by the actuator force, the plant by DOF 1's displacement:
        // no compensator, no sampling. The ~12 ms lag of the plant destabilises every case.
        let plant = super::super::plant::PlantParameters::nominal();
        let (ap, bp) = plant.state_space(false);
        for case in CASES {
            let c = BuildingCase::read(&data_dir(), case).unwrap();
            let (a, b) = Partition::new(&c, &Specimen::nominal())
                .state_space()
                .unwrap();
            let (n, m) = (a.nrows(), ap.nrows());
            let mut cl = DMatrix::<f64>::zeros(n + m, n + m);
            cl.view_mut((0, 0), (n, n)).copy_from(&a);
            for r in 0..n {
                cl[(r, n + 2)] = b[(r, 1)]; // f = F, the plant's force state
            }
            for r in 0..m {
                for k in 0..m {
                    cl[(n + r, n + k)] = ap[(r, k)];
                }
                cl[(n + r, 0)] = bp[(r, 0)]; // u = x_1 of the substructure
            }
            let growth = cl
                .complex_eigenvalues()
                .iter()
                .map(|l| l.re)
                .fold(f64::NEG_INFINITY, f64::max);
            eprintln!("case {case}: largest real part {growth:.3} 1/s");
            assert!(growth > 0.0, "case {case}: {growth}");
            // Without the plant's lag (x = x_t exactly, f = the specimen's ce·ẋ + ke·x) it is close to
            // the reference structure, which is stable.
            let sp = Specimen::nominal();
            let (ce, ke) = (sp.damping_kn_s_per_mm, sp.stiffness_kn_per_mm);
            let mut exact = a.clone();
            for r in 0..n {
                exact[(r, 0)] += b[(r, 1)] * ke;
                exact[(r, DOFS)] += b[(r, 1)] * ce;
            }
            // me·ẍ1 is left out here (it would make the system implicit); its share is small.
            let stable = exact
                .complex_eigenvalues()
                .iter()
                .map(|l| l.re)
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(stable < 0.0, "case {case}: {stable}");
        }
    }
}
