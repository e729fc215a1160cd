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
use crate::numerics::banded::{BandCholesky, half_bandwidth};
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

/// CR or KR-α: the linear step, the deviations added.
#[derive(Debug, Clone)]
struct Explicit {
    linear: Linear,
    /// KR-α's αf; CR: none (e at the tick's start).
    alpha_f: Option<f64>,
    /// The deviations at the last tick's end (KR-α) and the ones entering this tick's step.
    e_prev: Vec<f64>,
    e_in: Vec<f64>,
    /// The drifts z last followed.
    d: Vec<f64>,
}

/// How CR's or KR-α's linear step is applied. Both hold the same step; they differ in rounding.
#[derive(Debug, Clone)]
enum Linear {
    /// The precomputed Φ, Γ: full matrices (α's inverses are full), O(N²) a tick.
    Dense(Box<Dense>),
    /// The algorithm as written, each inverse a band solve: O(N·b) a tick for M, C, K of
    /// half-bandwidth b (a shear building's are tridiagonal).
    Banded(Box<Banded>),
}

/// The precomputed step and the deviations' columns of Γ.
#[derive(Debug, Clone)]
struct Dense {
    step: DiscreteDyn,
    /// The rows of Γ over e that are not zero (CR: all 2n; KR-α: the n accelerations), from `row0`.
    gamma_e: DMatrix<f64>,
    row0: usize,
    add: Vec<f64>,
}

/// CR or KR-α stepped from the factored matrices their α's invert.
#[derive(Debug, Clone)]
struct Banded {
    n: usize,
    dt: f64,
    /// [x; ẋ] (CR) or [x; ẋ; ẍ] (KR-α).
    x: DVector<f64>,
    neg_k: Sparse,
    neg_c: Sparse,
    f: Sparse,
    /// E, the deviations' distribution.
    e: Sparse,
    scheme: Scheme,
    /// Scratch of n: right-hand sides, solved in place.
    r: Vec<f64>,
    s: Vec<f64>,
    /// M, C, K, F and the method: the step's matrices on demand (not in the tick).
    matrices: Box<[DMatrix<f64>; 4]>,
    method: Method,
}

#[derive(Debug, Clone)]
enum Scheme {
    /// CR: α M⁻¹ = 4(4M + 2Δt C + Δt² K)⁻¹, applied as the solve with M + Δt C/2 + Δt² K/4.
    Cr(BandCholesky),
    /// KR-α.
    KrAlpha(Box<KrAlphaBand>),
}

/// KR-α's factors: α1 = A⁻¹M, and with B3 = αm M + αf γΔt C + αf βΔt² K (α3 = A⁻¹B3),
/// I − α3 = A⁻¹L for L = A − B3, so the acceleration update M(I − α3) ẍ⁺ = r − M α3 ẍ is
/// ẍ⁺ = L⁻¹(A M⁻¹ r − B3 ẍ).
#[derive(Debug, Clone)]
struct KrAlphaBand {
    alpha_f: f64,
    /// ½ + γ: α2 = (½ + γ) α1.
    half_plus_gamma: f64,
    m: Sparse,
    a: Sparse,
    neg_b3: Sparse,
    m_factor: BandCholesky,
    a_factor: BandCholesky,
    l_factor: BandCholesky,
    /// The αf-weighted displacements and velocities, (1 − αf)·x⁺ + αf·x (scratch).
    wx: Vec<f64>,
    wv: Vec<f64>,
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
        matrices: [&DMatrix<f64>; 4],
        elements: Vec<Element>,
        dt: f64,
        method: Method,
        substeps: usize,
    ) -> Self {
        Self::build(matrices, elements, dt, method, substeps, true)
    }

    /// As [`HystereticSystem::new`]; CR and KR-α by band solves when `banded` and M, C, K allow
    /// it (symmetric, positive definite, narrow bands), else by their precomputed dense step.
    fn build(
        [m, c, k, f]: [&DMatrix<f64>; 4],
        elements: Vec<Element>,
        dt: f64,
        method: Method,
        substeps: usize,
        banded: bool,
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
                let alpha_f = match method {
                    Method::KrAlpha { rho_infinity } => Some(kr_alpha_parameters(rho_infinity)[1]),
                    _ => None,
                };
                let banded = if banded {
                    Banded::new([m, c, k, f], &e, dt, method)
                } else {
                    None
                };
                let linear = match banded {
                    Some(b) => Linear::Banded(Box::new(b)),
                    None => Linear::Dense(Box::new(Dense::new([m, c, k, f], &e, dt, method))),
                };
                Stepper::Explicit(Box::new(Explicit {
                    linear,
                    alpha_f,
                    e_prev: vec![0.0; ne],
                    e_in: vec![0.0; ne],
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
            Stepper::Explicit(e) => e.linear.state(),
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
            Stepper::Explicit(e) => e.linear.step_matrices(),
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
                if s.alpha_f.is_none() {
                    // CR: the deviations at the tick's start.
                    let x0 = &s.linear.state().as_slice()[..n];
                    for ((el, z), e) in elements.iter().zip(z.iter()).zip(&mut s.e_in) {
                        *e = el.deviation(el.drift(x0, x_e), *z);
                    }
                }
                s.linear.advance(u);
                let x1 = &s.linear.state().as_slice()[..n];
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
                s.linear.finish(&s.e_in);
            }
        }
    }
}

impl Linear {
    /// The state now.
    #[inline]
    fn state(&self) -> &DVector<f64> {
        match self {
            Linear::Dense(d) => &d.step.x,
            Linear::Banded(b) => &b.x,
        }
    }

    /// The linear step's Φ and Γ over the inputs u.
    fn step_matrices(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        match self {
            Linear::Dense(d) => (d.step.phi.clone(), d.step.gamma.clone()),
            Linear::Banded(b) => {
                let [m, c, k, f] = &*b.matrices;
                let d = b
                    .method
                    .discretise([m, c, k, f], b.dt, || unreachable!("CR, KR-α"));
                (d.phi, d.gamma)
            }
        }
    }

    /// The step under the inputs `u` without the deviations: x⁺ and ẋ⁺ (CR: their linear part).
    #[inline]
    fn advance(&mut self, u: &[f64]) {
        match self {
            Linear::Dense(d) => d.step.step(u),
            Linear::Banded(b) => b.advance(u),
        }
    }

    /// The deviations `e` added: CR's x⁺, ẋ⁺ through α, KR-α's ẍ⁺.
    #[inline]
    fn finish(&mut self, e: &[f64]) {
        match self {
            Linear::Dense(d) => {
                mat_vec(d.gamma_e.as_slice(), e, &mut d.add);
                for (x, a) in d.step.x.as_mut_slice()[d.row0..].iter_mut().zip(&d.add) {
                    *x += a;
                }
            }
            Linear::Banded(b) => b.finish(e),
        }
    }
}

impl Dense {
    /// The precomputed step of M, C, K over [F, E] (`e`: E).
    fn new([m, c, k, f]: [&DMatrix<f64>; 4], e: &DMatrix<f64>, dt: f64, method: Method) -> Self {
        let (n, nu, ne) = (m.nrows(), f.ncols(), e.ncols());
        let mut fe = DMatrix::zeros(n, nu + ne);
        fe.view_mut((0, 0), (n, nu)).copy_from(f);
        fe.view_mut((0, nu), (n, ne)).copy_from(e);
        let full = method.discretise([m, c, k, &fe], dt, || unreachable!("CR, KR-α"));
        let row0 = match method {
            Method::KrAlpha { .. } => 2 * n,
            _ => 0,
        };
        let rows = full.phi.nrows() - row0;
        let gamma_e = full.gamma.view((row0, nu), (rows, ne)).into_owned();
        let step =
            DiscreteDyn::from_matrices(full.phi.clone(), full.gamma.columns(0, nu).into_owned());
        Dense {
            step,
            gamma_e,
            row0,
            add: vec![0.0; rows],
        }
    }
}

impl Banded {
    /// The banded step of M, C, K, F (`e`: E), or none when a matrix it factors is not
    /// symmetric positive definite or the bands are too wide to beat the dense step.
    fn new(
        [m, c, k, f]: [&DMatrix<f64>; 4],
        e: &DMatrix<f64>,
        dt: f64,
        method: Method,
    ) -> Option<Self> {
        let n = m.nrows();
        let b = half_bandwidth(m)
            .max(half_bandwidth(c))
            .max(half_bandwidth(k));
        // A solve costs ≈ 4n(b + 1) against the dense step's (2n)² or (3n)² products.
        if 4 * (b + 1) > n {
            return None;
        }
        let scheme = match method {
            Method::Cr => Scheme::Cr(BandCholesky::new(
                &(m + c * (dt / 2.0) + k * (dt * dt / 4.0)),
                b,
            )?),
            Method::KrAlpha { rho_infinity } => {
                let [am, af, gamma, beta] = kr_alpha_parameters(rho_infinity);
                let (gc, bk) = (gamma * dt, beta * dt * dt);
                let a = m + c * gc + k * bk;
                let b3 = m * am + c * (af * gc) + k * (af * bk);
                let l = m * (1.0 - am) + c * ((1.0 - af) * gc) + k * ((1.0 - af) * bk);
                Scheme::KrAlpha(Box::new(KrAlphaBand {
                    alpha_f: af,
                    half_plus_gamma: 0.5 + gamma,
                    m_factor: BandCholesky::new(m, b)?,
                    a_factor: BandCholesky::new(&a, b)?,
                    l_factor: BandCholesky::new(&l, b)?,
                    m: Sparse::from_dense(m),
                    a: Sparse::from_dense(&a),
                    neg_b3: Sparse::from_dense(&-b3),
                    wx: vec![0.0; n],
                    wv: vec![0.0; n],
                }))
            }
            Method::StateSpace(_) => return None,
        };
        Some(Banded {
            n,
            dt,
            x: DVector::zeros(method.states_per_dof() * n),
            neg_k: Sparse::from_dense(&-k),
            neg_c: Sparse::from_dense(&-c),
            f: Sparse::from_dense(f),
            e: Sparse::from_dense(e),
            scheme,
            r: vec![0.0; n],
            s: vec![0.0; n],
            matrices: Box::new([m.clone(), c.clone(), k.clone(), f.clone()]),
            method,
        })
    }

    /// See [`Linear::advance`].
    #[inline]
    fn advance(&mut self, u: &[f64]) {
        let (n, dt) = (self.n, self.dt);
        let (x, rest) = self.x.as_mut_slice().split_at_mut(n);
        let (v, a) = rest.split_at_mut(n);
        let r = &mut self.r;
        match &mut self.scheme {
            Scheme::Cr(w) => {
                // α ẍ = W (F u − C ẋ − K x), W = α M⁻¹.
                r.fill(0.0);
                self.f.mul_add(u, r);
                self.neg_c.mul_add(v, r);
                self.neg_k.mul_add(x, r);
                w.solve_in_place(r);
                for ((x, v), s) in x.iter_mut().zip(v.iter_mut()).zip(r.iter()) {
                    *x += dt * *v + dt * dt * s;
                    *v += dt * s;
                }
            }
            Scheme::KrAlpha(kr) => {
                // α1 ẍ = A⁻¹ M ẍ.
                r.fill(0.0);
                kr.m.mul_add(a, r);
                kr.a_factor.solve_in_place(r);
                let (af, c2) = (kr.alpha_f, dt * dt * kr.half_plus_gamma);
                for i in 0..n {
                    let x1 = x[i] + dt * v[i] + c2 * r[i];
                    let v1 = v[i] + dt * r[i];
                    kr.wx[i] = (1.0 - af) * x1 + af * x[i];
                    kr.wv[i] = (1.0 - af) * v1 + af * v[i];
                    x[i] = x1;
                    v[i] = v1;
                }
                // The acceleration update's right-hand side less the deviations:
                // F u − K((1 − αf) x⁺ + αf x) − C((1 − αf) ẋ⁺ + αf ẋ).
                r.fill(0.0);
                self.f.mul_add(u, r);
                self.neg_k.mul_add(&kr.wx, r);
                self.neg_c.mul_add(&kr.wv, r);
            }
        }
    }

    /// See [`Linear::finish`].
    #[inline]
    fn finish(&mut self, e: &[f64]) {
        let (n, dt) = (self.n, self.dt);
        let (x, rest) = self.x.as_mut_slice().split_at_mut(n);
        let (v, a) = rest.split_at_mut(n);
        let s = &mut self.s;
        match &mut self.scheme {
            Scheme::Cr(w) => {
                s.fill(0.0);
                self.e.mul_add(e, s);
                w.solve_in_place(s);
                for ((x, v), s) in x.iter_mut().zip(v.iter_mut()).zip(s.iter()) {
                    *x += dt * dt * s;
                    *v += dt * s;
                }
            }
            Scheme::KrAlpha(kr) => {
                let r = &mut self.r;
                self.e.mul_add(e, r);
                kr.m_factor.solve_in_place(r);
                s.fill(0.0);
                kr.a.mul_add(r, s);
                kr.neg_b3.mul_add(a, s);
                kr.l_factor.solve_in_place(s);
                a.copy_from_slice(s);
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

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1.0 / 4096.0;

    /// A 10-DOF shear building (M diagonal, K and Rayleigh C tridiagonal) under the ground load,
    /// every story Bouc-Wen with D_y = 0.2 mm, story 1 on the interface (x_e below it).
    fn building() -> ([DMatrix<f64>; 4], Vec<Element>) {
        let n = 10;
        let m = DMatrix::from_diagonal(&DVector::from_fn(n, |i, _| {
            1.0e-4 * (1.0 + 0.05 * i as f64)
        }));
        let story = |j: usize| 1.2 - 0.04 * j as f64;
        let mut k = DMatrix::zeros(n, n);
        for j in 0..n {
            k[(j, j)] += story(j);
            if j > 0 {
                k[(j - 1, j - 1)] += story(j);
                k[(j - 1, j)] -= story(j);
                k[(j, j - 1)] -= story(j);
            }
        }
        let c = &m * 0.6 + &k * 1.5e-4;
        let f = -(&m * DMatrix::from_element(n, 1, 1.0));
        let law = |j: usize| BoucWen {
            k: story(j),
            alpha: 0.1,
            a: 1.0,
            beta: 12.5,
            gamma: 12.5,
            n: 2.0,
        };
        let elements = (0..n)
            .map(|j| Element {
                below: if j == 0 {
                    End::Interface
                } else {
                    End::Dof(j - 1)
                },
                above: End::Dof(j),
                law: law(j),
            })
            .collect();
        ([m, c, k, f], elements)
    }

    #[test]
    fn the_banded_step_is_the_dense_one_to_rounding_over_a_yielding_response() {
        let ([m, c, k, f], elements) = building();
        let stiffness_per_mass = m.clone().try_inverse().expect("diagonal M") * &k;
        for method in [Method::Cr, Method::KrAlpha { rho_infinity: 0.5 }] {
            let build = |banded| {
                HystereticSystem::build([&m, &c, &k, &f], elements.clone(), DT, method, 1, banded)
            };
            let (mut dense, mut fast) = (build(false), build(true));
            let linear = |h: &HystereticSystem| match &h.stepper {
                Stepper::Explicit(e) => matches!(e.linear, Linear::Banded(_)),
                Stepper::Rk4(_) => unreachable!("CR, KR-α"),
            };
            assert!(
                !linear(&dense) && linear(&fast),
                "{method:?}: one dense, one banded"
            );
            let n = m.nrows();
            // The largest difference and the largest value of x, ẋ, (KR-α) ẍ and z; z_peak: z's.
            let (mut err, mut peak, mut z_peak) = ([0.0f64; 4], [0.0f64; 4], 0.0f64);
            for tick in 0..4 * 4096 {
                let t = tick as f64 * DT;
                let w = 2.0 * std::f64::consts::PI * 1.5;
                let (ag, x_e, v_e) = (
                    400.0 * (w * t).sin(),
                    0.3 * (w * t).sin(),
                    0.3 * w * (w * t).cos(),
                );
                dense.step(&[ag], x_e, v_e);
                fast.step(&[ag], x_e, v_e);
                let (a, b) = (fast.state(), dense.state());
                for (i, (a, b)) in a.iter().zip(b.iter()).enumerate() {
                    err[i / n] = err[i / n].max((a - b).abs());
                    peak[i / n] = peak[i / n].max(b.abs());
                }
                if method.states_per_dof() == 3 {
                    // ẍ is M⁻¹ times a sum of forces as large as K x: x's rounding reaches it
                    // scaled by M⁻¹K (ω² of the highest mode, 500 times the forcing's), so its
                    // rounding is relative to M⁻¹K x, not to ẍ.
                    let kx = &stiffness_per_mass * b.rows(0, n);
                    peak[2] = peak[2].max(kx.amax());
                }
                for j in 0..elements.len() {
                    // z follows the drift's increments: its rounding is the drift's.
                    err[3] = err[3].max((fast.z(j) - dense.z(j)).abs());
                    peak[3] = peak[3].max(dense.drift(j, x_e).abs());
                    z_peak = z_peak.max(dense.z(j).abs());
                }
            }
            for p in 0..4 {
                assert!(
                    err[p] <= 1e-12 * peak[p],
                    "{method:?} part {p}: {} of {}",
                    err[p],
                    peak[p]
                );
            }
            // The response yields: z reaches D_y = (1/25)^(1/2) = 0.2 mm, the drifts several
            // times more (x peaks above 14 mm over 10 stories).
            assert!(
                z_peak > 0.19 && z_peak <= 0.2 + 1e-12,
                "{method:?}: peak |z| {z_peak}"
            );
            assert!(peak[3] > 1.0, "{method:?}: peak drift {}", peak[3]);
        }
    }

    #[test]
    fn a_full_damping_matrix_keeps_the_dense_step() {
        let ([m, mut c, k, f], elements) = building();
        // Modal damping couples every DOF: the bands are the whole matrix.
        c.iter_mut().for_each(|v| *v += 1e-9);
        let h = HystereticSystem::new([&m, &c, &k, &f], elements, DT, Method::Cr, 1);
        let Stepper::Explicit(e) = &h.stepper else {
            unreachable!("CR")
        };
        assert!(matches!(e.linear, Linear::Dense(_)));
    }
}
