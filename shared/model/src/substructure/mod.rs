//! The numerical substructure (every DOF but the interface, Eq 7 for the paper) and the
//! target-force rule (docs/model.md §2), for a structure of any size and any interface DOF.

pub mod coupling_lead;

use crate::config::Config;
use crate::hysteresis::{Element, End, HystereticSystem};
use crate::numerics::dense::{DiscreteDyn, mat_mul};
use crate::numerics::integrators::{Method, state_matrix};
use crate::structure::Structure;
use crate::structure::modal::ModalModel;
use nalgebra::{DMatrix, DVector};

/// The interface row of the reference equation of motion minus what the specimen provides:
/// f_t = -m_i·ẍg - (C_ii - ce)·ẋ_e - (K_ii - ke)·x_e - Σ_j C_ij·ẋ_j - Σ_j K_ij·x_j (j ≠ i).
#[derive(Debug, Clone, PartialEq)]
pub struct TargetForceRule {
    /// Coefficient of -ẍg (the interface DOF's ground load, m_i for M·1).
    pub m1: f64,
    /// Coefficient of -ẋ_e: C_ii - ce.
    pub c_e: f64,
    /// Coefficient of -x_e: K_ii - ke.
    pub k_e: f64,
    /// Coefficients of -ẋ of the numerical DOFs, in their order: C_ij.
    pub c_n: DVector<f64>,
    /// Coefficients of -x of the numerical DOFs: K_ij.
    pub k_n: DVector<f64>,
}

impl TargetForceRule {
    /// f_t from the ground, the specimen and the numerical DOFs' displacements and velocities.
    #[inline]
    pub fn force(&self, ag: f64, x_e: f64, v_e: f64, x_n: &[f64], v_n: &[f64]) -> f64 {
        // Term by term, in the order of docs/model.md §2 (the paper's samples keep their bits).
        let mut f = -self.m1 * ag - self.c_e * v_e - self.k_e * x_e;
        // Over slices: nalgebra's element iterator costs more than the sums on small structures.
        for (c, v) in self.c_n.as_slice().iter().zip(v_n) {
            f -= c * v;
        }
        for (k, x) in self.k_n.as_slice().iter().zip(x_n) {
            f -= k * x;
        }
        f
    }

    /// f_t on a whole structure's state [x; v] (the specimen's DOF `i` included), as the open-loop
    /// tuning evaluates it on the reference's own response.
    pub fn force_on_state(&self, ag: f64, state: &[f64], i: usize) -> f64 {
        let n = state.len() / 2;
        let (x, v) = state.split_at(n);
        let mut f = -self.m1 * ag - self.c_e * v[i] - self.k_e * x[i];
        let others = (0..n).filter(|&j| j != i);
        for (c, j) in self.c_n.iter().zip(others.clone()) {
            f -= c * v[j];
        }
        for (k, j) in self.k_n.iter().zip(others) {
            f -= k * x[j];
        }
        f
    }
}

/// What the numerical substructure emits each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Target {
    /// Target force on the specimen, kN.
    pub f_t: f64,
    /// Displacements of the first two numerical DOFs at this tick (floors 2-3 in the paper's
    /// case; zero in the truncated form, which has no physical state), mm.
    pub x_n: [f64; 2],
    /// Their velocities, mm/s.
    pub v_n: [f64; 2],
    /// The target displacement of the interface DOF, mm (displacement partition; 0 in the force one,
    /// whose x_t the controller makes from f_t).
    pub x_t: f64,
    /// Its velocity, mm/s (displacement partition).
    pub v_t: f64,
    /// Its acceleration relative to the ground, mm/s² (displacement partition).
    pub a_t: f64,
}

/// How the numerical DOFs are stepped.
#[derive(Debug, Clone)]
enum Form {
    /// The dense discretisation of all 2(N-1) states [x; ẋ] (KR-α: 3(N-1), [x; ẋ; ẍ]): (2N)² a tick.
    Exact(DiscreteDyn),
    /// The modes below the cut-off with a static correction, giving the rule's numerical part.
    Truncated(ModalModel),
    /// Every state with the hysteretic stories' Bouc-Wen springs (docs/model.md §10a): RK4, CR or
    /// KR-α, state as in the exact form.
    Hysteretic(Box<HystereticSystem>),
}

/// A structure split at its interface DOF: the numerical DOFs' matrices, the coupling columns and
/// the target-force rule, before any discretisation.
#[derive(Debug, Clone)]
pub struct Split {
    /// The numerical DOFs (0-based), the interface left out.
    pub dofs: Vec<usize>,
    /// M^N.
    pub m_n: DMatrix<f64>,
    /// C^N.
    pub c_n: DMatrix<f64>,
    /// K^N.
    pub k_n: DMatrix<f64>,
    /// Coupling column C[N, i].
    pub c_b: DVector<f64>,
    /// Coupling column K[N, i].
    pub k_b: DVector<f64>,
    /// The numerical DOFs' ground load.
    pub load_n: DVector<f64>,
    /// The target-force rule.
    pub rule: TargetForceRule,
}

impl Split {
    /// How the inputs [ẍg, x_e, ẋ_e] enter the numerical DOFs: the force -[load, K_b, C_b]·u.
    pub fn forcing(&self) -> DMatrix<f64> {
        Self::forcing_of(&self.load_n, &self.k_b, &self.c_b)
    }

    fn forcing_of(load_n: &DVector<f64>, k_b: &DVector<f64>, c_b: &DVector<f64>) -> DMatrix<f64> {
        let mut forcing = DMatrix::<f64>::zeros(load_n.len(), 3);
        forcing.set_column(0, &-load_n);
        forcing.set_column(1, &-k_b);
        forcing.set_column(2, &-c_b);
        forcing
    }

    /// The same split with the numerical substructure's stiffness scaled by `f`: K^N, K_b and the
    /// rule's stiffness terms (the specimen's nominal share of K_ii kept out).
    pub fn with_stiffness(&self, f: f64) -> Self {
        let mut s = self.clone();
        s.k_n *= f;
        s.k_b *= f;
        s.rule.k_n *= f;
        s.rule.k_e *= f;
        s
    }

    /// Splits `s` at DOF `i` (0-based), the specimen providing M_ii, damping `ce` and stiffness `ke`.
    pub fn of(s: &Structure, i: usize, ce: f64, ke: f64) -> Self {
        let n = s.dofs();
        let dofs: Vec<usize> = (0..n).filter(|&j| j != i).collect();
        let sub = |a: &DMatrix<f64>| a.select_rows(&dofs).select_columns(&dofs);
        let col =
            |a: &DMatrix<f64>| DVector::from_iterator(dofs.len(), dofs.iter().map(|&r| a[(r, i)]));
        let row =
            |a: &DMatrix<f64>| DVector::from_iterator(dofs.len(), dofs.iter().map(|&c| a[(i, c)]));
        let (m_n, c_n, k_n) = (sub(&s.m), sub(&s.c), sub(&s.k));
        let (c_b, k_b) = (col(&s.c), col(&s.k));
        let load_n = DVector::from_iterator(dofs.len(), dofs.iter().map(|&r| s.load[r]));
        let rule = TargetForceRule {
            m1: s.load[i],
            c_e: s.c[(i, i)] - ce,
            k_e: s.k[(i, i)] - ke,
            c_n: row(&s.c),
            k_n: row(&s.k),
        };
        Split {
            dofs,
            m_n,
            c_n,
            k_n,
            c_b,
            k_b,
            load_n,
            rule,
        }
    }
}

/// The numerical DOFs integrated in real time, driven by the ground and the measured specimen state.
#[derive(Debug, Clone)]
pub struct NumericalSubstructure {
    /// The numerical DOFs (0-based DOFs of the structure, the interface left out).
    pub dofs: Vec<usize>,
    /// The interface DOF (0-based).
    pub interface: usize,
    /// M^N: the numerical DOFs' rows and columns of M.
    pub m_n: DMatrix<f64>,
    /// C^N.
    pub c_n: DMatrix<f64>,
    /// K^N.
    pub k_n: DMatrix<f64>,
    /// Coupling column C[N, i].
    pub c_b: DVector<f64>,
    /// Coupling column K[N, i].
    pub k_b: DVector<f64>,
    /// The numerical DOFs' ground load.
    pub load_n: DVector<f64>,
    /// The target-force rule.
    pub rule: TargetForceRule,
    form: Form,
    lead: crate::substructure::coupling_lead::CouplingLead,
}

impl NumericalSubstructure {
    /// Splits the configured building at its interface DOF and discretises the rest at the test's
    /// rate by the substructure's integrator (truncated when the config names a cut-off).
    pub fn new(config: &Config) -> Self {
        Self::of_structure(config, &Structure::from_section(&config.structure))
    }

    /// The same for the structure `s` in place of the config's own.
    pub fn of_structure(config: &Config, s: &Structure) -> Self {
        let mut ns = Self::split(
            s,
            config.structure.interface(),
            config.substructure.specimen_damping_kn_s_per_mm,
            config.substructure.specimen_stiffness_kn_per_mm,
            config.dt(),
            config.substructure.method(config.test.integrator),
            config.structure.truncation_hz,
        );
        ns.lead = crate::substructure::coupling_lead::CouplingLead::of_config(config);
        let stories = crate::structure::story_laws(&config.structure, s);
        if !stories.is_empty() {
            // Validated: dense, not ZOH, force-based.
            let method = config.substructure.method(config.test.integrator);
            ns.form = Form::Hysteretic(Box::new(ns.with_stories(&stories, config.dt(), method)));
        }
        ns
    }

    /// The numerical DOFs with Bouc-Wen springs on the stories `stories` (lower and upper DOFs of
    /// the structure, 0-based, and the law), a story on the interface reading the measured x_e.
    pub fn with_stories(
        &self,
        stories: &[(Option<usize>, usize, crate::hysteresis::BoucWen)],
        dt: f64,
        method: Method,
    ) -> HystereticSystem {
        let end = |j: Option<usize>| match j {
            None => End::Ground,
            Some(j) if j == self.interface => End::Interface,
            Some(j) => End::Dof(self.dofs.iter().position(|&d| d == j).unwrap_or(0)),
        };
        let elements = stories
            .iter()
            .map(|&(below, above, law)| Element {
                below: end(below),
                above: end(Some(above)),
                law,
            })
            .collect();
        let forcing = Split::forcing_of(&self.load_n, &self.k_b, &self.c_b);
        HystereticSystem::new(
            [&self.m_n, &self.c_n, &self.k_n, &forcing],
            elements,
            dt,
            method,
            1,
        )
    }

    /// Splits `s` at DOF `i` (0-based), the specimen providing M_ii, damping `ce` and stiffness
    /// `ke`; with `truncation_hz`, only the numerical modes below it are integrated.
    pub fn split(
        s: &Structure,
        i: usize,
        ce: f64,
        ke: f64,
        dt: f64,
        method: impl Into<Method>,
        truncation_hz: Option<f64>,
    ) -> Self {
        let method = method.into();
        let Split {
            dofs,
            m_n,
            c_n,
            k_n,
            c_b,
            k_b,
            load_n,
            rule,
        } = Split::of(s, i, ce, ke);
        let nn = dofs.len();
        let forcing = Split::forcing_of(&load_n, &k_b, &c_b);
        let form = match truncation_hz {
            Some(hz) => Form::Truncated(ModalModel::new(
                &m_n,
                &c_n,
                &k_n,
                &forcing,
                &rule.k_n,
                &rule.c_n,
                2.0 * std::f64::consts::PI * hz,
                dt,
                method,
            )),
            None => Form::Exact(method.discretise([&m_n, &c_n, &k_n, &forcing], dt, || {
                // State [x_N; ẋ_N]; the products keep the order of the paper's fixed-size code.
                let m_inv = m_n
                    .clone()
                    .try_inverse()
                    .expect("M is validated positive definite");
                let a = state_matrix(&m_inv, &k_n, &c_n);
                let mut b = DMatrix::<f64>::zeros(2 * nn, 3);
                let as_col = |v: &DVector<f64>| DMatrix::from_column_slice(nn, 1, v.as_slice());
                b.view_mut((nn, 0), (nn, 1))
                    .copy_from(&mat_mul(&-&m_inv, &as_col(&load_n)));
                b.view_mut((nn, 1), (nn, 1))
                    .copy_from(&mat_mul(&-&m_inv, &as_col(&k_b)));
                b.view_mut((nn, 2), (nn, 1))
                    .copy_from(&mat_mul(&-&m_inv, &as_col(&c_b)));
                (a, b)
            })),
        };
        NumericalSubstructure {
            dofs,
            interface: i,
            m_n,
            c_n,
            k_n,
            c_b,
            k_b,
            load_n,
            rule,
            form,
            lead: crate::substructure::coupling_lead::CouplingLead::none(),
        }
    }

    /// Whether the numerical DOFs step as independent modal blocks (2×2, KR-α 3×3).
    pub fn decoupled(&self) -> bool {
        matches!(&self.form, Form::Truncated(m) if m.decoupled())
    }

    /// Modes integrated: all 2(N-1) states' worth in the exact form, the kept ones when truncated.
    pub fn modes_integrated(&self) -> usize {
        match &self.form {
            Form::Exact(_) | Form::Hysteretic(_) => self.dofs.len(),
            Form::Truncated(m) => m.kept(),
        }
    }

    /// Displacement of the structure's DOF `j` (0-based) now, mm: NaN for the interface DOF, a DOF
    /// beyond the structure, or in the truncated form (which has no physical state).
    pub fn displacement(&self, j: usize) -> f64 {
        let Some(a) = self.dofs.iter().position(|&d| d == j) else {
            return f64::NAN;
        };
        match &self.form {
            Form::Exact(d) => d.x[a],
            Form::Hysteretic(h) => h.state()[a],
            Form::Truncated(_) => f64::NAN,
        }
    }

    /// The substructure as a linear block over inputs [ẍg, x_e, ẋ_e] with the target force (the
    /// coupling lead's included) as its output, the state as it is stepped ([x; ẋ], KR-α [x; ẋ; ẍ],
    /// in the exact form).
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        use crate::numerics::block::LinearBlock;
        let r = &self.rule;
        let direct = DMatrix::from_row_slice(1, 3, &[-r.m1, -r.k_e, -r.c_e]);
        let exact = |phi: DMatrix<f64>, gamma: DMatrix<f64>| {
            let n = phi.nrows();
            let nn = self.dofs.len();
            let mut c = DMatrix::zeros(1, n);
            for j in 0..nn {
                c[(0, j)] = -r.k_n[j];
                c[(0, nn + j)] = -r.c_n[j];
            }
            LinearBlock::new(phi, gamma, c, direct.clone())
        };
        let block = match &self.form {
            Form::Exact(d) => exact(d.phi.clone(), d.gamma.clone()),
            // Linearised at rest (z = d: each story its linear spring, exact for A = 1).
            Form::Hysteretic(h) => {
                let (phi, gamma) = h.linear_step();
                exact(phi, gamma)
            }
            Form::Truncated(m) => {
                let b = m.linear();
                LinearBlock::new(b.phi, b.gamma, -b.c, direct - b.d)
            }
        };
        block.then(&self.lead.linear())
    }

    /// One tick: takes the ground acceleration and the specimen measurement of this tick, emits the
    /// target force from them and the numerical DOFs' state at this tick, then integrates them over
    /// the tick with the inputs held. The force applied over [k, k+1) so rests on the measurement of
    /// tick k: the coupling delay a lab has too (≈ 4.4 % J4 with a perfect rig, docs/model.md §2). With a
    /// coupling lead L the force emitted is extrapolated L ticks ahead, f + L·(f[k] - f[k-1]).
    #[inline]
    pub fn step(&mut self, ag: f64, x_e: f64, v_e: f64) -> Target {
        let u = [ag, x_e, v_e];
        let two = |s: &[f64]| {
            [
                s.first().copied().unwrap_or(0.0),
                s.get(1).copied().unwrap_or(0.0),
            ]
        };
        let (f, x_n, v_n) = match &mut self.form {
            Form::Exact(d) => {
                // [x; ẋ] lead the state (KR-α's accelerations follow).
                let nn = self.dofs.len();
                let (x, rest) = d.x.as_slice().split_at(nn);
                let v = &rest[..nn];
                let f = self.rule.force(ag, x_e, v_e, x, v);
                let kin = (two(x), two(v));
                d.step(&u);
                (f, kin.0, kin.1)
            }
            Form::Truncated(m) => {
                let r = &self.rule;
                let f = -r.m1 * ag - r.c_e * v_e - r.k_e * x_e - m.output(&u);
                m.step(&u);
                (f, [0.0; 2], [0.0; 2])
            }
            Form::Hysteretic(h) => {
                let nn = self.dofs.len();
                let (x, rest) = h.state().as_slice().split_at(nn);
                let v = &rest[..nn];
                // The linear rule, then what the stories on the interface add beyond their springs.
                let f = self.rule.force(ag, x_e, v_e, x, v) + h.interface_force(x_e);
                let kin = (two(x), two(v));
                h.step(&u, x_e, v_e);
                (f, kin.0, kin.1)
            }
        };
        Target {
            f_t: self.lead.step(f),
            x_n,
            v_n,
            ..Target::default()
        }
    }
}

/// The numerical substructure of a displacement-based test (the RTHS benchmark's, docs/model.md §8):
/// the whole structure minus the specimen at the interface DOF i,
/// MN ẍ + CN ẋ + KN x = −M ι ẍg − f e_i with MN = M − me e_i e_iᵀ (CN, KN likewise with the nominal
/// ce, ke), driven by the ground and the measured specimen force f. DOF i's displacement, velocity
/// and acceleration are the target. The benchmark's Simulink model puts f through a Unit Delay because
/// its plant is continuous; here the tick's exchange is that delay: the force read at tick k results
/// from the commands up to k−1, and it is held over [k, k+1) like Simulink's delayed sample.
#[derive(Debug, Clone)]
pub struct DisplacementSubstructure {
    /// The interface DOF (0-based).
    pub interface: usize,
    /// MN.
    pub mn: DMatrix<f64>,
    /// CN.
    pub cn: DMatrix<f64>,
    /// KN.
    pub kn: DMatrix<f64>,
    /// The nominal specimen (me, ce, ke) the target force f_t = me·a_t + ce·v_t + ke·x_t is reckoned with.
    pub specimen: [f64; 3],
    step: DiscreteDyn,
    /// Row n+i of A (over the state) and of B (over [ẍg, f]): the interface's acceleration.
    acc_state: Vec<f64>,
    acc_input: [f64; 2],
    /// The force held over the last tick, kN: the acceleration now answers to it.
    held_force: f64,
}

impl DisplacementSubstructure {
    /// The substructure of a config: its structure at the interface DOF, less the specimen's mass
    /// (`[specimen]`, known) and the nominal damping and stiffness (`[substructure]`).
    pub fn new(config: &Config) -> Self {
        Self::of_structure(config, &Structure::from_section(&config.structure))
    }

    /// The same for the structure `s` in place of the config's own.
    pub fn of_structure(config: &Config, s: &Structure) -> Self {
        let sub = &config.substructure;
        Self::split(
            s,
            config.structure.interface(),
            [
                config.specimen.mass_kn_s2_per_mm,
                sub.specimen_damping_kn_s_per_mm,
                sub.specimen_stiffness_kn_per_mm,
            ],
            config.dt(),
            sub.method(config.test.integrator),
        )
    }

    /// Splits `s` at DOF `i` (0-based), the specimen providing `specimen` = [me, ce, ke] there.
    pub fn split(
        s: &Structure,
        i: usize,
        specimen: [f64; 3],
        dt: f64,
        method: impl Into<Method>,
    ) -> Self {
        let n = s.dofs();
        let at_i = |a: &DMatrix<f64>, v: f64| {
            let mut a = a.clone();
            a[(i, i)] -= v;
            a
        };
        let (mn, cn, kn) = (
            at_i(&s.m, specimen[0]),
            at_i(&s.c, specimen[1]),
            at_i(&s.k, specimen[2]),
        );
        // Validated: a specimen lighter than its floor leaves MN positive definite (Config checks it).
        let mn_inv = mn
            .clone()
            .try_inverse()
            .unwrap_or_else(|| DMatrix::zeros(n, n));
        let a = state_matrix(&mn_inv, &kn, &cn);
        let mut b = DMatrix::<f64>::zeros(2 * n, 2);
        let load = DMatrix::from_column_slice(n, 1, s.load.as_slice());
        b.view_mut((n, 0), (n, 1))
            .copy_from(&mat_mul(&-&mn_inv, &load));
        b.view_mut((n, 1), (n, 1)).copy_from(&(-mn_inv.column(i)));
        // The interface's acceleration from equilibrium reads [x; ẋ] whatever the integrator.
        let acc_state = (0..2 * n).map(|c| a[(n + i, c)]).collect();
        let acc_input = [b[(n + i, 0)], b[(n + i, 1)]];
        let mut forcing = DMatrix::<f64>::zeros(n, 2);
        forcing.set_column(0, &-&s.load);
        forcing[(i, 1)] = -1.0;
        let step = method
            .into()
            .discretise([&mn, &cn, &kn, &forcing], dt, || (a, b));
        DisplacementSubstructure {
            interface: i,
            mn,
            cn,
            kn,
            specimen,
            step,
            acc_state,
            acc_input,
            held_force: 0.0,
        }
    }

    /// Number of DOFs (all of the structure's: the interface DOF keeps its remainder).
    pub fn dofs(&self) -> usize {
        self.mn.nrows()
    }

    /// Displacement of DOF `j` (0-based) now, mm; NaN beyond the structure.
    pub fn displacement(&self, j: usize) -> f64 {
        if j < self.dofs() {
            self.step.x[j]
        } else {
            f64::NAN
        }
    }

    /// The substructure as a linear block over inputs [ẍg, f_m] with outputs [x_t, v_t, a_t, f_t],
    /// the state [x; ẋ] (KR-α [x; ẋ; ẍ]) as it is stepped followed by the force held over the last
    /// tick.
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        use crate::numerics::block::LinearBlock;
        let (n, i) = (self.dofs(), self.interface);
        let s = self.step.x.len();
        let mut phi = DMatrix::zeros(s + 1, s + 1);
        phi.view_mut((0, 0), (s, s)).copy_from(&self.step.phi);
        let mut gamma = DMatrix::zeros(s + 1, 2);
        gamma.view_mut((0, 0), (s, 2)).copy_from(&self.step.gamma);
        gamma[(s, 1)] = 1.0;
        let mut c = DMatrix::zeros(4, s + 1);
        let mut d = DMatrix::zeros(4, 2);
        c[(0, i)] = 1.0;
        c[(1, n + i)] = 1.0;
        for (j, a) in self.acc_state.iter().enumerate() {
            c[(2, j)] = *a;
        }
        c[(2, s)] = self.acc_input[1];
        d[(2, 0)] = self.acc_input[0];
        let [me, ce, ke] = self.specimen;
        let f_row = c.row(0) * ke + c.row(1) * ce + c.row(2) * me;
        c.set_row(3, &f_row);
        let f_d = d.row(2) * me;
        d.set_row(3, &f_d);
        LinearBlock::new(phi, gamma, c, d)
    }

    /// One tick: emits the interface DOF's displacement, velocity and acceleration now (the
    /// target; the acceleration under this tick's ground and the force of the last tick, as the
    /// benchmark's D_ns output sees its delayed force), then integrates over the tick with this
    /// tick's ground acceleration and measured force `f_m` held.
    #[inline]
    pub fn step(&mut self, ag: f64, f_m: f64) -> Target {
        let n = self.dofs();
        let i = self.interface;
        let x = self.step.x.as_slice();
        let u = [ag, self.held_force];
        let mut a_t = self.acc_input[0] * u[0] + self.acc_input[1] * u[1];
        // Over [x; ẋ] only: KR-α's accelerations, stepped after them, do not enter.
        for (c, v) in self.acc_state.iter().zip(x) {
            a_t += c * v;
        }
        let (x_t, v_t) = (x[i], x[n + i]);
        // The first two DOFs besides the interface, as the force partition's x_n, v_n.
        let (mut x_n, mut v_n) = ([0.0; 2], [0.0; 2]);
        for (slot, j) in (0..n).filter(|&j| j != i).take(2).enumerate() {
            x_n[slot] = x[j];
            v_n[slot] = x[n + j];
        }
        self.step.step(&[ag, f_m]);
        self.held_force = f_m;
        let [me, ce, ke] = self.specimen;
        Target {
            f_t: me * a_t + ce * v_t + ke * x_t,
            x_n,
            v_n,
            x_t,
            v_t,
            a_t,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Integrator;
    use crate::config::StructureSection;

    fn building(n: usize) -> Structure {
        Structure::from_section(&StructureSection {
            mass_kn_s2_per_mm: (0..n).map(|j| 98.3e-6 * (1.0 + 0.1 * j as f64)).collect(),
            stiffness_kn_per_mm: (0..n).map(|j| 0.7 + 0.05 * j as f64).collect(),
            damping_ratio: vec![0.02, 0.03],
            interface_dof: 1,
            ..Default::default()
        })
    }

    /// Reassembles M, C, K from the specimen (M_ii, ce, ke), the rule (row i) and the substructure.
    fn reassemble(
        ns: &NumericalSubstructure,
        s: &Structure,
        ce: f64,
        ke: f64,
    ) -> [DMatrix<f64>; 3] {
        let n = s.dofs();
        let i = ns.interface;
        let r = &ns.rule;
        let mut out = [
            DMatrix::zeros(n, n),
            DMatrix::zeros(n, n),
            DMatrix::zeros(n, n),
        ];
        out[0][(i, i)] = s.m[(i, i)];
        out[1][(i, i)] = r.c_e + ce;
        out[2][(i, i)] = r.k_e + ke;
        for (a, &p) in ns.dofs.iter().enumerate() {
            out[1][(i, p)] = r.c_n[a];
            out[2][(i, p)] = r.k_n[a];
            out[1][(p, i)] = ns.c_b[a];
            out[2][(p, i)] = ns.k_b[a];
            for (b, &q) in ns.dofs.iter().enumerate() {
                out[0][(p, q)] = ns.m_n[(a, b)];
                out[1][(p, q)] = ns.c_n[(a, b)];
                out[2][(p, q)] = ns.k_n[(a, b)];
            }
        }
        out
    }

    #[test]
    fn split_reassembles_the_reference_matrices_at_any_interface() {
        let (ce, ke) = (365.3e-6, 0.3);
        for (n, i) in [(3, 0), (3, 1), (6, 3), (6, 5)] {
            let s = building(n);
            let ns =
                NumericalSubstructure::split(&s, i, ce, ke, 1.0 / 4096.0, Integrator::Rk4, None);
            let [m, c, k] = reassemble(&ns, &s, ce, ke);
            assert_eq!(m, s.m);
            assert!(
                (c - &s.c).amax() <= 1e-15 * s.c.amax() && (k - &s.k).amax() <= 1e-15 * s.k.amax()
            );
        }
    }

    #[test]
    fn paper_rule_is_eq_8() {
        let s = Structure::from_section(&StructureSection {
            mass_kn_s2_per_mm: vec![98.3e-6; 3],
            stiffness_kn_per_mm: vec![10.79, 0.686, 0.684],
            damping_ratio: vec![0.0031, 0.0062, 0.0063],
            interface_dof: 1,
            ..Default::default()
        });
        let r = NumericalSubstructure::split(
            &s,
            0,
            365.3e-6,
            10.79,
            1.0 / 4096.0,
            Integrator::Rk4,
            None,
        )
        .rule;
        // K11 - ke = k2, K12 = -k2, K13 = 0.
        assert!((r.k_e - 0.686).abs() < 1e-12 && r.k_n.as_slice() == [-0.686, 0.0]);
    }

    /// With the specimen's DOF driven exactly (the rig delivering f_t with no delay), the hybrid
    /// loop is the reference equation: an interface DOF other than 1, checked against the reference
    /// structure integrated as one.
    #[test]
    fn target_force_rule_closes_the_reference_equation_at_an_inner_dof() {
        let n = 5;
        let s = building(n);
        let i = 2;
        let (ce, ke) = (4.0e-4, 0.35);
        let h = 1.0 / 4096.0;
        let ns = NumericalSubstructure::split(&s, i, ce, ke, h, Integrator::Zoh, None);
        // Reference: M ẍ + C ẋ + K x = -load ẍg. Row i rearranged with f_t: m_i ẍ_i + ce ẋ_i + ke x_i = f_t.
        let (a, b) = s.state_space();
        let ag = |t: f64| 3000.0 * (17.0 * t).sin() * (-t).exp();
        let mut x = DVector::<f64>::zeros(2 * n);
        let deriv = |x: &DVector<f64>, t: f64| &a * x + &b * ag(t);
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            let t = k as f64 * h;
            // f_t from the rule on the current reference state must equal what the specimen row needs.
            let f_t = ns.rule.force_on_state(ag(t), x.as_slice(), i);
            let xd = deriv(&x, t);
            let need = s.m[(i, i)] * xd[n + i] + ce * x[n + i] + ke * x[i];
            worst = worst.max((f_t - need).abs() / (1e-12 + need.abs().max(1e-6)));
            // Integrate the reference by RK4 (an independent integrator).
            let k1 = xd;
            let k2 = deriv(&(&x + &k1 * (h / 2.0)), t + h / 2.0);
            let k3 = deriv(&(&x + &k2 * (h / 2.0)), t + h / 2.0);
            let k4 = deriv(&(&x + &k3 * h), t + h);
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        assert!(worst < 1e-9, "relative mismatch {worst}");
    }

    #[test]
    fn truncation_error_shrinks_as_modes_are_kept() {
        let n = 40;
        let s = building(n);
        let h = 1.0 / 4096.0;
        let run = |cut: Option<f64>| {
            let mut ns = NumericalSubstructure::split(&s, 0, 4e-4, 0.7, h, Integrator::Zoh, cut);
            (0..8192)
                .map(|k| {
                    let t = k as f64 * h;
                    let x_e = 0.05 * (2.0 * std::f64::consts::PI * 3.0 * t).sin();
                    let v_e = 0.05
                        * 2.0
                        * std::f64::consts::PI
                        * 3.0
                        * (2.0 * std::f64::consts::PI * 3.0 * t).cos();
                    ns.step(2000.0 * (9.0 * t).sin(), x_e, v_e).f_t
                })
                .collect::<Vec<f64>>()
        };
        let exact = run(None);
        let probe = NumericalSubstructure::split(&s, 0, 4e-4, 0.7, h, Integrator::Zoh, None);
        let f = crate::structure::modes(&probe.m_n, &probe.k_n).0 / (2.0 * std::f64::consts::PI);
        let mut errors = Vec::new();
        for keep in [2usize, 5, 10, 20] {
            let cut = 0.5 * (f[keep - 1] + f[keep]);
            let approx = run(Some(cut));
            errors.push(crate::evaluation::metrics::nrmse_pct(&approx, &exact));
        }
        eprintln!("truncation error (% of f_t) keeping 2, 5, 10, 20 modes: {errors:?}");
        assert!(errors.windows(2).all(|w| w[1] < w[0]), "{errors:?}");
        assert!(errors[3] < 1.0, "{errors:?}");
        // All modes kept: the modal form is the exact model (to round-off).
        let all = run(Some(1e9));
        assert!(crate::evaluation::metrics::nrmse_pct(&all, &exact) < 1e-6);
    }

    #[test]
    fn with_rayleigh_damping_every_mode_kept_is_the_exact_model_in_blocks() {
        let mut s = building(30);
        s.c = &s.m * 0.8 + &s.k * 2.0e-4;
        let h = 1.0 / 4096.0;
        let mut dense = NumericalSubstructure::split(&s, 0, 4e-4, 0.7, h, Integrator::Zoh, None);
        let mut modal =
            NumericalSubstructure::split(&s, 0, 4e-4, 0.7, h, Integrator::Zoh, Some(1e12));
        assert!(modal.decoupled() && modal.modes_integrated() == 29);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for k in 0..4096 {
            let t = k as f64 * h;
            let (ag, x_e, v_e) = (
                2000.0 * (9.0 * t).sin(),
                0.05 * (19.0 * t).sin(),
                0.95 * (19.0 * t).cos(),
            );
            a.push(dense.step(ag, x_e, v_e).f_t);
            b.push(modal.step(ag, x_e, v_e).f_t);
        }
        let err = crate::evaluation::metrics::nrmse_pct(&b, &a);
        assert!(err < 1e-8, "{err} %");
    }

    /// The f_t of `ns` over one second of a stand-in ground and specimen motion at tick `h`.
    fn target_forces(ns: &mut NumericalSubstructure, h: f64) -> Vec<f64> {
        (0..(1.0 / h).round() as usize)
            .map(|k| {
                let t = k as f64 * h;
                let (ag, x_e, v_e) = (
                    2000.0 * (9.0 * t).sin(),
                    0.05 * (19.0 * t).sin(),
                    0.95 * (19.0 * t).cos(),
                );
                ns.step(ag, x_e, v_e).f_t
            })
            .collect()
    }

    #[test]
    fn kr_alpha_and_cr_step_the_dense_and_the_modal_forms_alike() {
        let mut s = building(10);
        s.c = &s.m * 0.8 + &s.k * 2.0e-4;
        let h = 1.0 / 4096.0;
        for method in [Method::KrAlpha { rho_infinity: 0.5 }, Method::Cr] {
            let mut dense = NumericalSubstructure::split(&s, 0, 4e-4, 0.7, h, method, None);
            let mut modal = NumericalSubstructure::split(&s, 0, 4e-4, 0.7, h, method, Some(1e12));
            assert!(
                modal.decoupled() && modal.modes_integrated() == 9,
                "{method:?}"
            );
            let Form::Exact(d) = &dense.form else {
                panic!("dense")
            };
            assert_eq!(d.x.len(), 9 * method.states_per_dof());
            let a = target_forces(&mut dense, h);
            let b = target_forces(&mut modal, h);
            let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let worst = a
                .iter()
                .zip(&b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(worst < 1e-8 * scale, "{method:?}: {worst:e} of {scale:e}");
        }
    }

    /// CR and KR-α converge on the held-input model that ZOH discretises exactly, at first order:
    /// their displacement step x + Δt ẋ + Δt² α2 ẍ has α2 → (½ + γ) I ≥ I as Δt → 0 where a Taylor
    /// step has ½ I, an O(Δt) offset of phase that does not grow (their frequency and damping are
    /// second-order accurate; docs/model.md §2a).
    #[test]
    fn kr_alpha_and_cr_converge_on_the_exact_discretisation_as_the_tick_shrinks() {
        let mut s = building(10);
        s.c = &s.m * 0.8 + &s.k * 2.0e-4;
        let error = |method: Method, h: f64| {
            let exact = target_forces(
                &mut NumericalSubstructure::split(&s, 0, 4e-4, 0.7, h, Integrator::Zoh, None),
                h,
            );
            let got = target_forces(
                &mut NumericalSubstructure::split(&s, 0, 4e-4, 0.7, h, method, None),
                h,
            );
            crate::evaluation::metrics::nrmse_pct(&got, &exact)
        };
        for method in [Method::KrAlpha { rho_infinity: 0.5 }, Method::Cr] {
            let (coarse, fine) = (error(method, 1.0 / 4096.0), error(method, 1.0 / 8192.0));
            assert!(
                coarse < 0.25 && fine < 0.6 * coarse,
                "{method:?}: {coarse} % at 4096 Hz, {fine} % at 8192 Hz"
            );
        }
        // The displacement partition's targets, likewise.
        let s = building(6);
        let targets = |method: Method, h: f64| {
            let mut d = DisplacementSubstructure::split(&s, 0, [5e-5, 2e-4, 0.3], h, method);
            (0..(1.0 / h).round() as usize)
                .map(|k| {
                    let t = k as f64 * h;
                    let tg = d.step(2000.0 * (9.0 * t).sin(), 0.02 * (13.0 * t).sin());
                    [tg.x_t, tg.v_t, tg.a_t]
                })
                .collect::<Vec<_>>()
        };
        let error = |method: Method, h: f64, j: usize| {
            let (a, b): (Vec<f64>, Vec<f64>) = targets(method, h)
                .iter()
                .zip(&targets(Integrator::Zoh.into(), h))
                .map(|(g, e)| (g[j], e[j]))
                .unzip();
            crate::evaluation::metrics::nrmse_pct(&a, &b)
        };
        for method in [Method::KrAlpha { rho_infinity: 0.5 }, Method::Cr] {
            for j in 0..3 {
                let (coarse, fine) = (
                    error(method, 1.0 / 4096.0, j),
                    error(method, 1.0 / 8192.0, j),
                );
                assert!(
                    coarse < 1.0 && fine < 0.6 * coarse,
                    "{method:?}, target {j}: {coarse} % at 4096 Hz, {fine} % at 8192 Hz"
                );
            }
        }
    }

    #[test]
    fn the_displacement_partition_of_a_benchmark_config_reproduces_the_reference_matrices() {
        use crate::silva2020::{BuildingCase, Partition, Specimen};
        let dir =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/rths-benchmark");
        for case in 1..=4 {
            let c = crate::config::tests_support::benchmark(case);
            let ns = DisplacementSubstructure::new(&c);
            // The same split as the library's own, from the case files read on their own path.
            let bc = BuildingCase::read(&dir, case).unwrap();
            let p = Partition::new(&bc, &Specimen::nominal());
            let rel = |a: &DMatrix<f64>, b: &DMatrix<f64>| (a - b).amax() / b.amax();
            assert!(rel(&ns.mn, &p.mn) < 1e-12, "case {case}");
            assert!(
                rel(&ns.cn, &p.cn) < 1e-9,
                "case {case}: {}",
                rel(&ns.cn, &p.cn)
            );
            assert!(rel(&ns.kn, &p.kn) < 1e-12, "case {case}");
            // And joined to the specimen it is the reference structure.
            let s = Structure::from_section(&c.structure);
            let [me, ce, ke] = ns.specimen;
            assert!((ns.mn[(0, 0)] + me - s.m[(0, 0)]).abs() < 1e-15);
            assert!((ns.cn[(0, 0)] + ce - s.c[(0, 0)]).abs() < 1e-15);
            assert!((ns.kn[(0, 0)] + ke - s.k[(0, 0)]).abs() < 1e-12);
            assert_eq!(ns.mn.view((0, 1), (3, 2)), s.m.view((0, 1), (3, 2)));
            // The stepped block is the state space of F1_input_file.m.
            let (a, b) = p.state_space().unwrap();
            let mut d = DisplacementSubstructure::split(&s, 0, ns.specimen, 1e-4, Integrator::Rk4);
            let mut x = DVector::<f64>::zeros(6);
            for k in 0..50 {
                let u = [100.0 * (k as f64 * 0.3).sin(), 0.2 * (k as f64 * 0.1).cos()];
                // RK4 of the reference state space, one step, inputs held.
                let f = |x: &DVector<f64>| &a * x + &b * DVector::from_row_slice(&u);
                let h = 1e-4;
                let k1 = f(&x);
                let k2 = f(&(&x + &k1 * (h / 2.0)));
                let k3 = f(&(&x + &k2 * (h / 2.0)));
                let k4 = f(&(&x + &k3 * h));
                x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
                d.step(u[0], u[1]);
            }
            let got = DVector::from_fn(3, |j, _| d.displacement(j));
            let want = x.rows(0, 3).into_owned();
            assert!(
                (&got - &want).amax() < 1e-9 * want.amax(),
                "{got} vs {want}"
            );
        }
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

    /// The paper's case with story 2 hysteretic, stepped by `method`.
    fn story_2_config(alpha: f64, method: Option<SubstructureIntegrator>) -> Config {
        let mut c = crate::config::tests_support::paper();
        c.structure.hysteresis = vec![story_2(alpha)];
        c.substructure.integrator = method;
        if method == Some(SubstructureIntegrator::KrAlpha) {
            c.substructure.rho_infinity = Some(0.5);
        }
        c.validate().unwrap();
        c
    }

    use crate::config::SubstructureIntegrator;
    const METHODS: [Option<SubstructureIntegrator>; 3] = [
        None,
        Some(SubstructureIntegrator::Cr),
        Some(SubstructureIntegrator::KrAlpha),
    ];

    #[test]
    fn alpha_one_through_the_hysteretic_step_is_the_linear_substructure() {
        for method in METHODS {
            let c = story_2_config(1.0, method);
            let mut linear = NumericalSubstructure::new(&c);
            assert!(matches!(linear.form, Form::Exact(_)), "α = 1 is linear");
            // The same stories forced through the nonlinear step (the deviation is 0 at α = 1).
            let s = Structure::from_section(&c.structure);
            let laws = (1..=3)
                .map(|j: usize| {
                    let law = crate::hysteresis::BoucWen::new(0.7, &story_2(1.0).law());
                    (j.checked_sub(2), j - 1, law)
                })
                .collect::<Vec<_>>();
            let mut forced = NumericalSubstructure::of_structure(&c, &s);
            forced.form = Form::Hysteretic(Box::new(forced.with_stories(
                &laws,
                c.dt(),
                c.substructure.method(c.test.integrator),
            )));
            let h = c.dt();
            let a = target_forces(&mut linear, h);
            let b = target_forces(&mut forced, h);
            let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let worst = a
                .iter()
                .zip(&b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(worst <= 1e-12 * scale, "{method:?}: {worst:e} of {scale:e}");
        }
    }

    /// The substructure driven at its interface by the hysteretic reference's own interface motion
    /// follows the reference's floors: story 2's law is on the drift x2 − x_e, and its force
    /// reaches the target force. A linear substructure driven the same way does not.
    #[test]
    fn driven_by_the_reference_the_hysteretic_substructure_follows_it() {
        for method in METHODS {
            let c = story_2_config(0.1, method);
            let s = Structure::hybrid_truth(&c);
            let mut reference = crate::structure::hysteretic_reference(
                &s,
                crate::structure::reference_elements(&c, &s),
                c.dt(),
                16,
            );
            let mut ns = NumericalSubstructure::new(&c);
            assert!(matches!(ns.form, Form::Hysteretic(_)));
            let mut linear = NumericalSubstructure::of_structure(
                &story_2_config(1.0, method),
                &Structure::from_section(&c.structure),
            );
            let ag = crate::tick::virtual_test::ground_motion(&c).unwrap();
            let (mut e_h, mut e_l, mut sig, mut f_err, mut f_sig) = (0.0, 0.0, 0.0, 0.0, 0.0);
            let mut peak_drift = 0.0f64;
            let (me, ce, ke) = (98.3e-6, 365.3e-6, 10.79);
            for &a in ag.iter().take(4096 * 10) {
                let st = reference.state().clone();
                let (x_e, v_e, x2) = (st[0], st[3], st[1]);
                let t = ns.step(a, x_e, v_e);
                let tl = linear.step(a, x_e, v_e);
                e_h += (t.x_n[0] - x2).powi(2);
                e_l += (tl.x_n[0] - x2).powi(2);
                sig += x2 * x2;
                peak_drift = peak_drift.max((x2 - x_e).abs());
                reference.step(&[a], 0.0, 0.0);
                // What the specimen's row needed over the tick: m1 ẍ1 + ce ẋ1 + ke x1 at its start.
                let acc = (reference.state()[3] - v_e) * 4096.0;
                let need = me * acc + ce * v_e + ke * x_e;
                f_err += (t.f_t - need).powi(2);
                f_sig += need * need;
            }
            let (h, l) = ((e_h / sig).sqrt(), (e_l / sig).sqrt());
            let f = (f_err / f_sig).sqrt();
            eprintln!(
                "{method:?}: x2 NRMS {h:.2e} (linear {l:.2e}), f_t {f:.2e}, peak drift {peak_drift}"
            );
            assert!(peak_drift > 1.2, "story 2 yields: {peak_drift}");
            assert!(
                h < 0.01 && h < 0.01 * l,
                "{method:?}: {h} against linear {l}"
            );
            assert!(f < 0.02, "{method:?}: f_t NRMS {f}");
        }
    }
}
