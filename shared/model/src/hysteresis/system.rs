//! A second-order system M ẍ + C ẋ + K x = F u + E e whose springs on some drifts follow the
//! Bouc-Wen law (docs/model.md §10a): the reference structure's specimen and stories, the numerical
//! substructure's stories. K holds every spring linear (k); each element j adds the deviation of
//! its law from it, e_j = (1 − α)·k·(d_j − z_j), on its upper end (−e_j on its lower), so that the
//! element's restoring force is α·k·d + (1 − α)·k·z.
//!
//! One step a tick (or `substeps`), the inputs u held, by
//! - RK4 on [x; ẋ; z], every stage evaluating e and ż (the state matrix sparse: O(N) a stage for a
//!   shear building);
//! - CR: the linear step precomputed, e at the tick's start entering as an input (one evaluation a
//!   tick); z then follows each drift's increment over the tick;
//! - KR-α: the same, e entering the acceleration update as (1 − αf)·e⁺ + αf·e (KR-α's weighting
//!   of the restoring force), e⁺ from the displacements the explicit step gives first: one
//!   evaluation a tick.

use crate::hysteresis::BoucWen;
use crate::numerics::dense::{DiscreteDyn, mat_vec};
use crate::numerics::integrators::{Method, kr_alpha_parameters, state_matrix};
use crate::numerics::lti::Integrator;
use crate::numerics::sparse::Sparse;
use nalgebra::{DMatrix, DVector};

/// Where one end of a hysteretic element sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// The ground (or the reaction frame): at rest.
    Ground,
    /// DOF j (0-based) of the stepped system.
    Dof(usize),
    /// The measured interface: x_e, ẋ_e, inputs of the numerical substructure.
    Interface,
}

/// A Bouc-Wen spring on the drift d = x(above) − x(below).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Element {
    /// The lower end.
    pub below: End,
    /// The upper end.
    pub above: End,
    /// The law, with the spring's elastic stiffness k.
    pub law: BoucWen,
}

impl Element {
    #[inline]
    fn at(end: End, x: &[f64], x_e: f64) -> f64 {
        match end {
            End::Ground => 0.0,
            End::Dof(j) => x[j],
            End::Interface => x_e,
        }
    }

    /// The drift of positions `x` (the interface at `x_e`), or of velocities likewise, mm (mm/s).
    #[inline]
    pub fn drift(&self, x: &[f64], x_e: f64) -> f64 {
        Self::at(self.above, x, x_e) - Self::at(self.below, x, x_e)
    }

    /// The law's force less the linear spring's, on the upper end: (1 − α)·k·(d − z), kN.
    #[inline]
    pub fn deviation(&self, d: f64, z: f64) -> f64 {
        (1.0 - self.law.alpha) * self.law.k * (d - z)
    }

    /// The share of the deviation on the interface: +1 above it, −1 below it, else 0.
    fn on_interface(&self) -> f64 {
        (self.above == End::Interface) as i32 as f64 - (self.below == End::Interface) as i32 as f64
    }
}

/// E: column j is +1 at element j's upper DOF, −1 at its lower one.
fn distribution(elements: &[Element], n: usize) -> DMatrix<f64> {
    let mut e = DMatrix::zeros(n, elements.len());
    for (j, el) in elements.iter().enumerate() {
        if let End::Dof(r) = el.above {
            e[(r, j)] += 1.0;
        }
        if let End::Dof(r) = el.below {
            e[(r, j)] -= 1.0;
        }
    }
    e
}

/// RK4 on [x; ẋ] and z.
#[derive(Debug, Clone)]
struct Rk4 {
    /// The linear system's A and B, dense, for its linear block.
    a_dense: DMatrix<f64>,
    b_dense: DMatrix<f64>,
    a: Sparse,
    b: Sparse,
    /// [0; M⁻¹ E].
    g: Sparse,
    h: f64,
    substeps: usize,
    x: DVector<f64>,
    k: [Vec<f64>; 4],
    kz: [Vec<f64>; 4],
    trial: Vec<f64>,
    trial_z: Vec<f64>,
    e: Vec<f64>,
}

/// CR or KR-α: the linear step precomputed, the deviations added.
#[derive(Debug, Clone)]
struct Explicit {
    step: DiscreteDyn,
    /// The rows of Γ over e that are not zero (CR: all 2n; KR-α: the n accelerations), from `row0`.
    gamma_e: DMatrix<f64>,
    row0: usize,
    /// KR-α's αf; CR: none (e at the tick's start).
    alpha_f: Option<f64>,
    /// The deviations at the last tick's end (KR-α) and their weighted sum (scratch).
    e_prev: Vec<f64>,
    e_in: Vec<f64>,
    add: Vec<f64>,
    /// The drifts z last followed.
    d: Vec<f64>,
}

#[derive(Debug, Clone)]
enum Stepper {
    Rk4(Box<Rk4>),
    Explicit(Box<Explicit>),
}

/// The system and its elements' hysteretic displacements z, at rest to start.
#[derive(Debug, Clone)]
pub struct HystereticSystem {
    elements: Vec<Element>,
    z: Vec<f64>,
    n: usize,
    stepper: Stepper,
}

impl HystereticSystem {
    /// M ẍ + C ẋ + K x = F u + E e at rest (`f`: n × inputs), stepped at `dt` by `method` (ZOH is
    /// not a method for it: validated away, taken as RK4), RK4 in `substeps` steps a tick.
    pub fn new(
        [m, c, k, f]: [&DMatrix<f64>; 4],
        elements: Vec<Element>,
        dt: f64,
        method: Method,
        substeps: usize,
    ) -> Self {
        let n = m.nrows();
        let ne = elements.len();
        let e = distribution(&elements, n);
        let stepper = match method {
            Method::StateSpace(_) => {
                let m_inv = m
                    .clone()
                    .try_inverse()
                    .expect("M is validated positive definite");
                let a = state_matrix(&m_inv, k, c);
                let lift = |f: &DMatrix<f64>| {
                    let mut b = DMatrix::zeros(2 * n, f.ncols());
                    b.view_mut((n, 0), (n, f.ncols())).copy_from(&(&m_inv * f));
                    b
                };
                let (b, g) = (lift(f), lift(&e));
                let zeros = |len: usize| vec![0.0; len];
                Stepper::Rk4(Box::new(Rk4 {
                    a: Sparse::from_dense(&a),
                    b: Sparse::from_dense(&b),
                    g: Sparse::from_dense(&g),
                    a_dense: a,
                    b_dense: b,
                    h: dt / substeps as f64,
                    substeps,
                    x: DVector::zeros(2 * n),
                    k: [zeros(2 * n), zeros(2 * n), zeros(2 * n), zeros(2 * n)],
                    kz: [zeros(ne), zeros(ne), zeros(ne), zeros(ne)],
                    trial: zeros(2 * n),
                    trial_z: zeros(ne),
                    e: zeros(ne),
                }))
            }
            Method::Cr | Method::KrAlpha { .. } => {
                let nu = f.ncols();
                let mut fe = DMatrix::zeros(n, nu + ne);
                fe.view_mut((0, 0), (n, nu)).copy_from(f);
                fe.view_mut((0, nu), (n, ne)).copy_from(&e);
                let full = method.discretise([m, c, k, &fe], dt, || unreachable!("CR, KR-α"));
                let (alpha_f, row0) = match method {
                    Method::KrAlpha { rho_infinity } => {
                        (Some(kr_alpha_parameters(rho_infinity)[1]), 2 * n)
                    }
                    _ => (None, 0),
                };
                let rows = full.phi.nrows() - row0;
                let gamma_e = full.gamma.view((row0, nu), (rows, ne)).into_owned();
                let step = DiscreteDyn::from_matrices(
                    full.phi.clone(),
                    full.gamma.columns(0, nu).into_owned(),
                );
                Stepper::Explicit(Box::new(Explicit {
                    step,
                    gamma_e,
                    row0,
                    alpha_f,
                    e_prev: vec![0.0; ne],
                    e_in: vec![0.0; ne],
                    add: vec![0.0; rows],
                    d: vec![0.0; ne],
                }))
            }
        };
        HystereticSystem {
            z: vec![0.0; ne],
            elements,
            n,
            stepper,
        }
    }

    /// The state now: displacements (mm), velocities (mm/s), and for KR-α accelerations (mm/s²).
    pub fn state(&self) -> &DVector<f64> {
        match &self.stepper {
            Stepper::Rk4(r) => &r.x,
            Stepper::Explicit(e) => &e.step.x,
        }
    }

    /// The elements.
    pub fn elements(&self) -> &[Element] {
        &self.elements
    }

    /// Element `j`'s hysteretic displacement z now, mm.
    pub fn z(&self, j: usize) -> f64 {
        self.z[j]
    }

    /// Element `j`'s drift now (the interface at `x_e`), mm.
    pub fn drift(&self, j: usize, x_e: f64) -> f64 {
        self.elements[j].drift(&self.state().as_slice()[..self.n], x_e)
    }

    /// Element `j`'s restoring force now, α·k·d + (1 − α)·k·z, kN.
    pub fn force(&self, j: usize, x_e: f64) -> f64 {
        self.elements[j].law.force(self.drift(j, x_e), self.z[j])
    }

    /// The deviations' force on the interface now (the interface at `x_e`), kN: what the
    /// elements on it add to the target force beyond their linear springs.
    #[inline]
    pub fn interface_force(&self, x_e: f64) -> f64 {
        let x = &self.state().as_slice()[..self.n];
        let mut f = 0.0;
        for (el, z) in self.elements.iter().zip(&self.z) {
            let s = el.on_interface();
            if s != 0.0 {
                f += s * el.deviation(el.drift(x, x_e), *z);
            }
        }
        f
    }

    /// The linear system's step (Φ, Γ over u), the elements linear (z = d: their tangent at rest
    /// for A = 1).
    pub fn linear_step(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        match &self.stepper {
            Stepper::Rk4(r) => {
                let d = DiscreteDyn::new(
                    &r.a_dense,
                    &r.b_dense,
                    r.h * r.substeps as f64,
                    Integrator::Rk4,
                );
                (d.phi, d.gamma)
            }
            Stepper::Explicit(e) => (e.step.phi.clone(), e.step.gamma.clone()),
        }
    }

    /// One tick with the inputs `u` held and the interface at (`x_e`, `v_e`); no allocation.
    #[inline]
    pub fn step(&mut self, u: &[f64], x_e: f64, v_e: f64) {
        let n = self.n;
        let (elements, z) = (&self.elements, &mut self.z);
        match &mut self.stepper {
            Stepper::Rk4(r) => {
                for _ in 0..r.substeps {
                    r.substep(elements, z, u, x_e, v_e, n);
                }
            }
            Stepper::Explicit(s) => {
                let x0 = &s.step.x.as_slice()[..n];
                if s.alpha_f.is_none() {
                    // CR: the deviations at the tick's start.
                    for ((el, z), e) in elements.iter().zip(z.iter()).zip(&mut s.e_in) {
                        *e = el.deviation(el.drift(x0, x_e), *z);
                    }
                }
                s.step.step(u);
                let x1 = &s.step.x.as_slice()[..n];
                for (j, el) in elements.iter().enumerate() {
                    let d = el.drift(x1, x_e);
                    z[j] = el.law.z_after(z[j], d - s.d[j]);
                    s.d[j] = d;
                    if let Some(af) = s.alpha_f {
                        let e1 = el.deviation(d, z[j]);
                        s.e_in[j] = (1.0 - af) * e1 + af * s.e_prev[j];
                        s.e_prev[j] = e1;
                    }
                }
                mat_vec(s.gamma_e.as_slice(), &s.e_in, &mut s.add);
                for (x, a) in s.step.x.as_mut_slice()[s.row0..].iter_mut().zip(&s.add) {
                    *x += a;
                }
            }
        }
    }
}

impl Rk4 {
    /// The rates at (`trial`, `trial_z`) into stage `i`.
    #[inline]
    fn rates(&mut self, i: usize, elements: &[Element], u: &[f64], x_e: f64, v_e: f64, n: usize) {
        let (x, v) = self.trial.split_at(n);
        for (j, el) in elements.iter().enumerate() {
            let zj = self.trial_z[j];
            self.e[j] = el.deviation(el.drift(x, x_e), zj);
            self.kz[i][j] = el.law.z_rate(el.drift(v, v_e), zj);
        }
        let out = &mut self.k[i];
        out.fill(0.0);
        self.a.mul_add(&self.trial, out);
        self.b.mul_add(u, out);
        self.g.mul_add(&self.e, out);
    }

    /// `trial` = x + c·k[i], `trial_z` = z + c·kz[i].
    #[inline]
    fn trial_at(&mut self, z: &[f64], i: usize, c: f64) {
        for ((t, x), k) in self.trial.iter_mut().zip(self.x.as_slice()).zip(&self.k[i]) {
            *t = x + c * k;
        }
        for ((t, z), k) in self.trial_z.iter_mut().zip(z).zip(&self.kz[i]) {
            *t = z + c * k;
        }
    }

    #[inline]
    fn substep(
        &mut self,
        elements: &[Element],
        z: &mut [f64],
        u: &[f64],
        x_e: f64,
        v_e: f64,
        n: usize,
    ) {
        let h = self.h;
        self.trial.copy_from_slice(self.x.as_slice());
        self.trial_z.copy_from_slice(z);
        self.rates(0, elements, u, x_e, v_e, n);
        self.trial_at(z, 0, h / 2.0);
        self.rates(1, elements, u, x_e, v_e, n);
        self.trial_at(z, 1, h / 2.0);
        self.rates(2, elements, u, x_e, v_e, n);
        self.trial_at(z, 2, h);
        self.rates(3, elements, u, x_e, v_e, n);
        let [k1, k2, k3, k4] = &self.k;
        for (r, x) in self.x.as_mut_slice().iter_mut().enumerate() {
            *x += h / 6.0 * (k1[r] + 2.0 * k2[r] + 2.0 * k3[r] + k4[r]);
        }
        let [l1, l2, l3, l4] = &self.kz;
        for (j, z) in z.iter_mut().enumerate() {
            *z += h / 6.0 * (l1[j] + 2.0 * l2[j] + 2.0 * l3[j] + l4[j]);
        }
    }
}
