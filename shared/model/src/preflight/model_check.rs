//! The model checks of docs/model.md, computed from a config: what `rths check-model` prints.

use crate::config::Config;
use crate::control::compensator::{Iff, inverse_coefficients};
use crate::numerics::transfer::TransferFunction;
use crate::rig::{RigModel, bare_actuator, paper_eq10};
use crate::structure::Structure;
use crate::substructure::NumericalSubstructure;
use nalgebra::Complex;
use nalgebra::DMatrix;
use std::fmt::Write;

/// One frequency of the rig's x_p/x_c response against Eq 10.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResponsePoint {
    /// Frequency, Hz.
    pub f_hz: f64,
    /// The block model's response.
    pub model: Complex<f64>,
    /// Eq 10's response.
    pub eq10: Complex<f64>,
}

/// Everything `check-model` reports.
#[derive(Debug, Clone)]
pub struct ModelCheck {
    /// Natural frequencies of the reference structure, Hz, ascending (every mode).
    pub natural_frequencies_hz: Vec<f64>,
    /// The structure's DOFs and its interface DOF (1-based).
    pub dofs: (usize, usize),
    /// Largest mismatch of specimen + numerical substructure + target-force rule against the
    /// reference M, C, K, each relative to the matrix's largest entry.
    pub partition_mismatch: [f64; 3],
    /// The rig's specimen against the structure's interface story, and whether a difference is
    /// intended (`[specimen] unlike_structure`); none for a displacement-based test, whose specimen
    /// is a part of its floor.
    pub specimen: Option<([crate::config::SpecimenDifference; 3], bool)>,
    /// Numerical modes integrated per tick (all of them unless truncated).
    pub modes_integrated: usize,
    /// Whether they step as independent modal blocks.
    pub decoupled: bool,
    /// The rig against Eq 10 from 0.1 to 20 Hz.
    pub response: Vec<ResponsePoint>,
    /// The rig's poles.
    pub rig_poles: Vec<Complex<f64>>,
    /// The bare actuator's model (Eq 18).
    pub bare_actuator: TransferFunction,
    /// A_ini, the inverse of the bare actuator.
    pub a_ini: [f64; 4],
    /// The IFF taps from the configured model.
    pub iff_taps: [f64; 4],
}

/// Frequencies of the response table: 0.1 to 20 Hz, log-spaced, with 1, 8, 10 and 20 Hz among them.
fn table_frequencies() -> Vec<f64> {
    vec![
        0.1, 0.2, 0.5, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0,
    ]
}

impl ModelCheck {
    /// Computes the checks for a config.
    pub fn new(c: &Config) -> Self {
        let structure = Structure::from_section(&c.structure);
        let f = structure.natural_frequencies_hz();
        let ns = NumericalSubstructure::new(c);
        let rig = RigModel::from_config(c);
        let eq10 = paper_eq10();
        let response = table_frequencies()
            .into_iter()
            .map(|f_hz| ResponsePoint {
                f_hz,
                model: rig.piston_response_at_hz(f_hz),
                eq10: eq10.at_hz(f_hz),
            })
            .collect();
        let bare = bare_actuator(&c.actuator);
        let iff = &c.compensator.iff;
        let iff_model = TransferFunction::new(vec![iff.model_gain], iff.model_denominator.to_vec());
        ModelCheck {
            natural_frequencies_hz: f.iter().copied().collect(),
            dofs: (structure.dofs(), c.structure.interface_dof),
            partition_mismatch: partition_mismatch(&structure, &ns, c),
            specimen: c
                .specimen_differences()
                .map(|d| (d, c.specimen.unlike_structure)),
            modes_integrated: ns.modes_integrated(),
            decoupled: ns.decoupled(),
            response,
            rig_poles: rig.poles(),
            a_ini: inverse_coefficients(&bare),
            bare_actuator: bare,
            iff_taps: Iff::new(&iff_model, c.dt()).taps(),
        }
    }

    /// The checks as a text report, with the paper's values beside ours.
    pub fn report(&self) -> String {
        let mut s = String::new();
        let f = &self.natural_frequencies_hz;
        let shown: Vec<String> = f.iter().take(10).map(|v| format!("{v:.3}")).collect();
        let _ = writeln!(
            s,
            "Reference structure: {} DOFs, specimen at DOF {}; natural frequencies [Hz]: {}{}{}",
            self.dofs.0,
            self.dofs.1,
            shown.join(" "),
            if f.len() > 10 {
                format!(" ... ({} modes, highest {:.3})", f.len(), f[f.len() - 1])
            } else {
                String::new()
            },
            if f.len() == 3 {
                "   (paper: 8.02 21.3 54.5)"
            } else {
                ""
            }
        );
        let [dm, dc, dk] = self.partition_mismatch;
        let _ = writeln!(
            s,
            "Specimen + numerical substructure + target-force rule = reference M, C, K: largest relative mismatch {dm:.1e}, {dc:.1e}, {dk:.1e} ({})",
            if dm.max(dc).max(dk) <= 1e-12 {
                "ok"
            } else {
                "MISMATCH"
            }
        );
        let worst = self.specimen.as_ref().and_then(|(differences, intended)| {
            let w = differences
                .iter()
                .max_by(|a, b| a.relative.total_cmp(&b.relative))?;
            Some((w, intended))
        });
        if let Some((w, intended)) = worst {
            let tolerance = crate::config::SPECIMEN_TOLERANCE;
            let _ = writeln!(
                s,
                "Rig's specimen against the structure's interface story (mass, damping, stiffness): largest difference {} ({})",
                w.describe(),
                if w.relative <= tolerance {
                    format!("ok, within {} %", 100.0 * tolerance)
                } else if *intended {
                    "UNLIKE THE STRUCTURE, intended: unlike_structure = true".to_string()
                } else {
                    "MISMATCH".to_string()
                }
            );
        }
        let _ = writeln!(
            s,
            "Numerical substructure: {} DOFs, {} modes integrated per tick{}",
            self.dofs.0 - 1,
            self.modes_integrated,
            if self.decoupled {
                " (modal, one 2x2 block a mode)"
            } else {
                ""
            }
        );
        let _ = writeln!(s, "\nRig x_p/x_c against Eq 10:");
        let _ = writeln!(
            s,
            "{:>8} {:>9} {:>10} {:>9} {:>10} {:>8} {:>9}",
            "f [Hz]", "|G|", "phase [°]", "|Eq10|", "phase [°]", "Δ|G| %", "Δphase °"
        );
        for p in &self.response {
            let dm = 100.0 * (p.model.norm() / p.eq10.norm() - 1.0);
            let dp = (p.model / p.eq10).arg().to_degrees();
            let _ = writeln!(
                s,
                "{:>8.2} {:>9.4} {:>10.2} {:>9.4} {:>10.2} {:>8.2} {:>9.2}",
                p.f_hz,
                p.model.norm(),
                p.model.arg().to_degrees(),
                p.eq10.norm(),
                p.eq10.arg().to_degrees(),
                dm,
                dp
            );
        }
        let _ = writeln!(s, "\nRig poles [1/s]:");
        for p in self.rig_poles.iter().filter(|p| p.im >= 0.0) {
            if p.im == 0.0 {
                let _ = writeln!(s, "  {:.2}", p.re);
            } else {
                let _ = writeln!(
                    s,
                    "  {:.2} ± {:.1}j  ({:.1} Hz)",
                    p.re,
                    p.im,
                    p.norm() / (2.0 * std::f64::consts::PI)
                );
            }
        }
        let d = &self.bare_actuator.den;
        let _ = writeln!(
            s,
            "\nBare actuator (Eq 18): {:.4e} / (s³ + {:.2} s² + {:.4e} s + {:.4e})",
            self.bare_actuator.num[0], d[1], d[2], d[3]
        );
        let a = self.a_ini;
        let _ = writeln!(
            s,
            "A_ini = [{:.5}, {:.4e}, {:.4e}, {:.4e}]   (paper: [1, 1.986e-2, 8.440e-5, 1.986e-7])",
            a[0], a[1], a[2], a[3]
        );
        let k = self.iff_taps;
        let _ = writeln!(
            s,
            "IFF taps = 1e4·[{:.4}, {:.4}, {:.4}, {:.4}]   (paper Eq 16: 1e4·[1.5692, -4.5388, 4.3794, -1.4097])",
            k[0] / 1e4,
            k[1] / 1e4,
            k[2] / 1e4,
            k[3] / 1e4
        );
        s
    }
}

/// Reassembles M, C, K from the nominal specimen (M_ii, ce, ke), the rule's interface row and the
/// substructure's blocks, and returns the largest mismatch against the structure, relative.
fn partition_mismatch(s: &Structure, ns: &NumericalSubstructure, c: &Config) -> [f64; 3] {
    let n = s.dofs();
    let i = ns.interface;
    let r = &ns.rule;
    let (ce, ke) = (
        c.substructure.specimen_damping_kn_s_per_mm,
        c.substructure.specimen_stiffness_kn_per_mm,
    );
    let mut m = DMatrix::zeros(n, n);
    let mut cc = DMatrix::zeros(n, n);
    let mut k = DMatrix::zeros(n, n);
    m[(i, i)] = r.m1 / (s.load[i] / s.m[(i, i)]);
    cc[(i, i)] = r.c_e + ce;
    k[(i, i)] = r.k_e + ke;
    for (a, &p) in ns.dofs.iter().enumerate() {
        cc[(i, p)] = r.c_n[a];
        k[(i, p)] = r.k_n[a];
        cc[(p, i)] = ns.c_b[a];
        k[(p, i)] = ns.k_b[a];
        for (b, &q) in ns.dofs.iter().enumerate() {
            m[(p, q)] = ns.m_n[(a, b)];
            cc[(p, q)] = ns.c_n[(a, b)];
            k[(p, q)] = ns.k_n[(a, b)];
        }
    }
    let rel = |a: &DMatrix<f64>, b: &DMatrix<f64>| (a - b).amax() / b.amax().max(f64::MIN_POSITIVE);
    [rel(&m, &s.m), rel(&cc, &s.c), rel(&k, &s.k)]
}
