//! The prediction: the closed loop's eigenvalues, its least stable mode and the margins.

use super::{Layout, LoopMap, Stages};
use crate::config::Config;
use crate::control::ControlLaw;
use nalgebra::{Complex, DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The stage a closed-loop mode lives in (the largest share of its eigenvector).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Part {
    /// The rig: actuator, piston, spring, specimen.
    Rig,
    /// The numerical substructure.
    Substructure,
    /// The controller: compensator, its filters, the force loop.
    Controller,
    /// The added delay (margins only).
    Delay,
}

/// One closed-loop mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mode {
    /// |λ| of the one-tick map.
    pub radius: f64,
    /// Its frequency, Hz: arg λ · fs / 2π.
    pub frequency_hz: f64,
    /// Its growth (positive) or decay rate, 1/s: ln|λ| · fs.
    pub rate_per_s: f64,
    /// The stage with the largest share of the mode.
    pub part: Part,
    /// Shares of the mode's eigenvector in [rig, substructure, controller, delay] (sum 1).
    pub shares: [f64; 4],
    /// Where the substructure holds it: the numerical mode (1-based, by frequency) nearest to it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub numerical_mode: Option<usize>,
    /// That numerical mode's own frequency, Hz.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub numerical_mode_hz: Option<f64>,
}

impl Mode {
    /// "numerical mode 7 (312.4 Hz)", "the rig", "the controller".
    pub fn location(&self) -> String {
        match (self.part, self.numerical_mode, self.numerical_mode_hz) {
            (Part::Substructure, Some(j), Some(f)) => format!("numerical mode {j} ({f:.1} Hz)"),
            (Part::Substructure, _, _) => "the numerical substructure".into(),
            (Part::Rig, ..) => "the rig".into(),
            (Part::Controller, ..) => "the controller".into(),
            (Part::Delay, ..) => "the added delay".into(),
        }
    }
}

/// The factors and delays that bring the loop to the edge of stability, nearest to the nominal
/// point each way (None: no edge within the range searched, or not applicable).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Margins {
    /// Factor below 1 on the spring's true stiffness where the loop reaches the edge.
    pub spring_factor_below: Option<f64>,
    /// Factor above 1 on the spring's true stiffness.
    pub spring_factor_above: Option<f64>,
    /// Factor below 1 on the numerical substructure's stiffness (every story but the specimen).
    pub stiffness_factor_below: Option<f64>,
    /// Factor above 1 on the numerical substructure's stiffness.
    pub stiffness_factor_above: Option<f64>,
    /// Delay added before the rig, ticks (fractional), that brings a stable loop to the edge.
    pub delay_ticks: Option<f64>,
}

/// What the model predicts of a test before it is armed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// Whether every closed-loop mode decays (spectral radius below 1).
    pub stable: bool,
    /// The spectral radius of the one-tick map.
    pub spectral_radius: f64,
    /// The least stable closed-loop mode.
    pub least_stable: Mode,
    /// The margins (absent from a verdict alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margins: Option<Margins>,
    /// States of the closed loop.
    pub states: usize,
    /// The compensator's parameters A the prediction froze.
    pub parameters: [f64; 4],
}

impl Prediction {
    /// One line: the verdict, the mode and the margins.
    pub fn line(&self) -> String {
        let m = &self.least_stable;
        let fmt = |v: Option<f64>, unit: &str| match v {
            Some(x) => format!("{x:.3}{unit}"),
            None => "none found".into(),
        };
        let margins = self.margins.as_ref().map_or(String::new(), |g| {
            format!(
                "; margins (to the edge): spring x{} below / x{} above, numerical stiffness x{} \
                 below / x{} above, added delay {}",
                fmt(g.spring_factor_below, ""),
                fmt(g.spring_factor_above, ""),
                fmt(g.stiffness_factor_below, ""),
                fmt(g.stiffness_factor_above, ""),
                fmt(g.delay_ticks, " ticks"),
            )
        });
        let trend = if m.rate_per_s > 0.0 {
            "growing"
        } else {
            "decaying"
        };
        format!(
            "{}: spectral radius {:.6}; least stable mode {:.1} Hz, {trend} {:.3} 1/s, in {}{margins}",
            if self.stable { "stable" } else { "UNSTABLE" },
            self.spectral_radius,
            m.frequency_hz,
            m.rate_per_s.abs(),
            m.location(),
        )
    }
}

/// The eigenvalues of a square matrix, group by group where its states fall into groups that do
/// not act on one another (a decoupled modal substructure: its 2 × 2 blocks, not one dense problem
/// of hundreds of states).
fn eigenvalues(phi: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let groups = independent_groups(phi);
    if groups.len() <= 1 {
        return dense_eigenvalues(phi);
    }
    groups
        .iter()
        .flat_map(|g| dense_eigenvalues(&phi.select_rows(g).select_columns(g)))
        .collect()
}

/// The states of `phi` split into groups with no entry between any two (the connected components
/// of its sparsity pattern), each ascending; one group when everything is coupled.
fn independent_groups(phi: &DMatrix<f64>) -> Vec<Vec<usize>> {
    let n = phi.nrows();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for c in 0..n {
        for r in 0..n {
            if r != c && phi[(r, c)] != 0.0 {
                let (a, b) = (root(&mut parent, r), root(&mut parent, c));
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut slot = vec![usize::MAX; n];
    for i in 0..n {
        let r = root(&mut parent, i);
        if slot[r] == usize::MAX {
            slot[r] = groups.len();
            groups.push(Vec::new());
        }
        groups[slot[r]].push(i);
    }
    groups
}

/// The eigenvalues of a square matrix as one dense problem.
fn dense_eigenvalues(phi: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let n = phi.nrows();
    if n == 0 {
        return Vec::new();
    }
    let m = faer::Mat::<f64>::from_fn(n, n, |r, c| phi[(r, c)]);
    match m.eigenvalues() {
        Ok(e) => e.iter().map(|z| Complex::new(z.re, z.im)).collect(),
        // Not converged (it does not happen on these matrices): nalgebra's Schur instead.
        Err(_) => phi.complex_eigenvalues().iter().copied().collect(),
    }
}

/// The eigenvalue of largest modulus (0 for none); among equal radii the one with the higher
/// frequency (of conjugates, the positive one).
fn top(eig: &[Complex<f64>]) -> Complex<f64> {
    eig.iter()
        .copied()
        .max_by(|a, b| a.norm().total_cmp(&b.norm()).then(a.im.total_cmp(&b.im)))
        .unwrap_or(Complex::new(0.0, 0.0))
}

/// The spectral radius of the one-tick map (0 for no states).
fn radius(phi: &DMatrix<f64>) -> f64 {
    top(&eigenvalues(phi)).norm()
}

/// The right eigenvector of `phi` for its eigenvalue `lambda` (of `phiᵀ` for the left one), by
/// inverse iteration (faer's blocked LU: nalgebra's took a tenth of the prediction at 400 states).
fn eigenvector(phi: &DMatrix<f64>, lambda: Complex<f64>, left: bool) -> DVector<Complex<f64>> {
    use faer::linalg::solvers::Solve;
    let n = phi.nrows();
    let shift = lambda * (1.0 + 1e-10) + Complex::new(1e-14, 1e-14);
    let m = faer::Mat::<Complex<f64>>::from_fn(n, n, |r, c| {
        let v = Complex::new(if left { phi[(c, r)] } else { phi[(r, c)] }, 0.0);
        if r == c { v - shift } else { v }
    });
    let lu = m.partial_piv_lu();
    let mut v = faer::Mat::<Complex<f64>>::from_fn(n, 1, |_, _| Complex::new(1.0, 0.0));
    for _ in 0..3 {
        let w = lu.solve(&v);
        if !w
            .col(0)
            .iter()
            .all(|x| x.re.is_finite() && x.im.is_finite())
        {
            break;
        }
        let norm = w.norm_l2();
        v = if norm > 0.0 {
            w * faer::Scale(Complex::new(1.0 / norm, 0.0))
        } else {
            w
        };
    }
    DVector::from_fn(n, |r, _| v[(r, 0)])
}

/// The participation of each part of the layout in a mode: Σ |wᵢ vᵢ| over the part's states, w and
/// v the left and right eigenvectors (unlike the eigenvector's own entries, independent of the
/// states' units), as shares summing to 1.
fn shares(v: &DVector<Complex<f64>>, w: &DVector<Complex<f64>>, l: &Layout) -> [f64; 4] {
    let part =
        |(at, len): (usize, usize)| (at..at + len).map(|i| (w[i] * v[i]).norm()).sum::<f64>();
    let s = [
        part(l.rig),
        part(l.substructure),
        part(l.controller),
        part(l.delay),
    ];
    let total: f64 = s.iter().sum();
    if total > 0.0 && total.is_finite() {
        s.map(|x| x / total)
    } else {
        [0.0; 4]
    }
}

/// The diagonal block of `phi` over the states `at .. at + len`.
fn block(phi: &DMatrix<f64>, (at, len): (usize, usize)) -> DMatrix<f64> {
    phi.view((at, at), (len, len)).into_owned()
}

/// The least stable mode of a closed loop, located: `eig` its map's eigenvalues.
fn least_stable(map: &LoopMap, eig: &[Complex<f64>], substructure: &DMatrix<f64>, fs: f64) -> Mode {
    let top = top(eig);
    let rho = top.norm();
    let v = eigenvector(&map.phi, top, false);
    let w = eigenvector(&map.phi, top, true);
    let sh = shares(&v, &w, &map.layout);
    // The part whose own (open-loop) pole lies nearest in the s-plane: a closed-loop mode is the
    // perturbation of one of them. Participation shares alone would credit the controller's
    // delay-line states, which carry every signal's frequency.
    let s_of = |z: Complex<f64>| Complex::new(z.norm().max(1e-300).ln(), z.arg()) * fs;
    let target = s_of(top);
    let own_ns = eigenvalues(substructure);
    let nearest = |poles: &[Complex<f64>]| {
        poles
            .iter()
            .map(|&p| (s_of(p) - target).norm())
            .fold(f64::INFINITY, f64::min)
    };
    let distances = [
        nearest(&eigenvalues(&block(&map.phi, map.layout.rig))),
        nearest(&own_ns),
        nearest(&eigenvalues(&block(&map.phi, map.layout.controller))),
        nearest(&eigenvalues(&block(&map.phi, map.layout.delay))),
    ];
    let part = [Part::Rig, Part::Substructure, Part::Controller, Part::Delay][(0..4)
        .min_by(|&a, &b| distances[a].total_cmp(&distances[b]))
        .unwrap_or(0)];
    let frequency_hz = top.arg().abs() * fs / (2.0 * std::f64::consts::PI);
    let (mut numerical_mode, mut numerical_mode_hz) = (None, None);
    if part == Part::Substructure {
        let mut own: Vec<Complex<f64>> = own_ns.iter().copied().filter(|l| l.im > 0.0).collect();
        own.sort_by(|a, b| a.arg().total_cmp(&b.arg()));
        if let Some((j, p)) = own.iter().enumerate().min_by(|a, b| {
            (s_of(*a.1) - target)
                .norm()
                .total_cmp(&(s_of(*b.1) - target).norm())
        }) {
            numerical_mode = Some(j + 1);
            numerical_mode_hz = Some(p.arg() * fs / (2.0 * std::f64::consts::PI));
        }
    }
    Mode {
        radius: rho,
        frequency_hz,
        rate_per_s: rho.ln() * fs,
        part,
        shares: sh,
        numerical_mode,
        numerical_mode_hz,
    }
}

/// One margin's search: the loop's eigenvalues at a parameter, the nominal point's parameter, the
/// steps to bracket the edge from it, and whether it is wanted.
type Search<'a> = (
    &'a (dyn Fn(f64) -> Vec<Complex<f64>> + Sync),
    f64,
    &'a [f64],
    bool,
);

/// One point of a search: the parameter, the value regula falsi interpolates, and ln ρ there.
#[derive(Clone, Copy)]
struct Point {
    p: f64,
    h: f64,
    g: f64,
}

/// The nearest parameter value from `start` along `steps` (factors or delays) where the loop's
/// spectral radius crosses 1: the first step across brackets it, then regula falsi (Illinois) to a
/// relative width of `tol`; `spectrum(p)` gives the loop's eigenvalues at p, `at_start` those at
/// `start` (the nominal point's, already known).
fn edge(
    spectrum: &dyn Fn(f64) -> Vec<Complex<f64>>,
    (start, at_start): (f64, &[Complex<f64>]),
    steps: &[f64],
    tol: f64,
) -> Option<f64> {
    let mut a = (start, at_start.to_vec());
    for &p in steps {
        let b = (p, spectrum(p));
        if (top(&a.1).norm() < 1.0) != (top(&b.1).norm() < 1.0) {
            return Some(illinois(spectrum, a, b, tol));
        }
        a = b;
    }
    None
}

/// Regula falsi with the Illinois modification on a bracket of the edge, each end given with its
/// eigenvalues. On the unstable side it interpolates ln ρ; on the stable side ln |λ| of the mode
/// nearest to the one that is unstable at the bracket's unstable end: ρ there is mostly another
/// mode's, flat in the parameter until the crossing one overtakes it, which would stall the
/// interpolation at that end. Both are negative on the stable side, so the bracket is the same.
fn illinois(
    spectrum: &dyn Fn(f64) -> Vec<Complex<f64>>,
    a: (f64, Vec<Complex<f64>>),
    b: (f64, Vec<Complex<f64>>),
    tol: f64,
) -> f64 {
    let ln_rho = |e: &[Complex<f64>]| top(e).norm().ln();
    let crossing = |e: &[Complex<f64>], unstable: Complex<f64>| {
        e.iter()
            .map(|l| ((l - unstable).norm(), l.norm().ln()))
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .map(|(_, h)| h)
    };
    // The unstable end's least stable mode: the one that crosses.
    let mut unstable = if ln_rho(&a.1) < 0.0 {
        top(&b.1)
    } else {
        top(&a.1)
    };
    let point = |p: f64, e: &[Complex<f64>], unstable: Complex<f64>| {
        let g = ln_rho(e);
        let h = if g < 0.0 {
            crossing(e, unstable).unwrap_or(g)
        } else {
            g
        };
        Point { p, h, g }
    };
    let mut a = point(a.0, &a.1, unstable);
    let mut b = point(b.0, &b.1, unstable);
    let mut side = 0i8;
    for _ in 0..30 {
        if (b.p - a.p).abs() <= tol * a.p.abs().max(b.p.abs()).max(1e-3) {
            break;
        }
        let p = (a.p * b.h - b.p * a.h) / (b.h - a.h);
        let e = spectrum(p);
        if ln_rho(&e) >= 0.0 {
            unstable = top(&e);
        }
        let x = point(p, &e, unstable);
        if (x.g < 0.0) == (b.g < 0.0) {
            b = x;
            if side == -1 {
                a.h /= 2.0;
            }
            side = -1;
        } else {
            a = x;
            if side == 1 {
                b.h /= 2.0;
            }
            side = 1;
        }
    }
    let (ha, hb) = (a.h.abs(), b.h.abs());
    if ha + hb > 0.0 {
        (a.p * hb + b.p * ha) / (ha + hb)
    } else {
        0.5 * (a.p + b.p)
    }
}

/// The prediction for a config's test, the compensator frozen at its initial parameters.
pub fn predict(c: &Config) -> Prediction {
    predict_with(c, &ControlLaw::new(c, c.compensator.kind))
}

/// The prediction with the controller given (an AMBC at other parameters).
pub fn predict_with(c: &Config, controller: &ControlLaw) -> Prediction {
    prediction(c, controller, true)
}

/// The verdict alone, without the margins: the loop frozen at the AMBC parameters `a` (the ones a
/// test ended with), its spectral radius and least stable mode.
pub fn verdict_at(c: &Config, a: [f64; 4]) -> Prediction {
    let controller = ControlLaw::new(c, c.compensator.kind).with_parameters(a);
    prediction(c, &controller, false)
}

fn prediction(c: &Config, controller: &ControlLaw, with_margins: bool) -> Prediction {
    const TOL: f64 = 5e-3;
    let fs = c.test.fs_hz;
    let scaled = if with_margins {
        Scaled::new(c)
    } else {
        Scaled::Rebuild(c)
    };
    let stages = Stages {
        rig: super::rig_of(c),
        substructure: scaled.at(1.0),
        controller: controller.linear(),
    };
    let map = LoopMap::close(&stages, 0.0);
    let nominal = eigenvalues(&map.phi);
    let rho = top(&nominal).norm();
    let up = [1.5, 3.0, 16.0];
    let down = [0.67, 0.33, 0.0625];
    let by_spring = |f: f64| {
        let mut cf = c.clone();
        cf.spring.kc_true_kn_per_mm *= f;
        let s = Stages {
            rig: super::rig_of(&cf),
            ..stages.clone()
        };
        eigenvalues(&LoopMap::close(&s, 0.0).phi)
    };
    let by_stiffness = |f: f64| {
        let s = Stages {
            substructure: scaled.at(f),
            ..stages.clone()
        };
        eigenvalues(&LoopMap::close(&s, 0.0).phi)
    };
    let by_delay = |d: f64| eigenvalues(&LoopMap::close(&stages, d).phi);
    let spring_matters = with_margins
        && !c.partition.is_displacement()
        && c.rig.kind != crate::config::RigKind::Ideal;
    // Five independent searches from the nominal point (factor 1, no delay), on threads of their
    // own beside the nominal mode's location.
    let searches: [Search; 5] = [
        (&by_spring, 1.0, &up, spring_matters),
        (&by_spring, 1.0, &down, spring_matters),
        (&by_stiffness, 1.0, &up, with_margins),
        (&by_stiffness, 1.0, &down, with_margins),
        (
            &by_delay,
            0.0,
            &[0.5, 1.0, 2.0, 4.0, 8.0, 16.0],
            with_margins && rho < 1.0,
        ),
    ];
    let (mode, found) = std::thread::scope(|scope| {
        let handles: Vec<_> = searches
            .iter()
            .map(|&(f, start, steps, on)| {
                let nominal = &nominal;
                on.then(|| scope.spawn(move || edge(f, (start, nominal), steps, TOL)))
            })
            .collect();
        let mode = least_stable(&map, &nominal, &stages.substructure.phi, fs);
        let found: Vec<Option<f64>> = handles
            .into_iter()
            .map(|h| h.and_then(|h| h.join().unwrap_or(None)))
            .collect();
        (mode, found)
    });
    let margins = with_margins.then_some(Margins {
        spring_factor_above: found[0],
        spring_factor_below: found[1],
        stiffness_factor_above: found[2],
        stiffness_factor_below: found[3],
        delay_ticks: found[4],
    });
    Prediction {
        stable: rho < 1.0,
        spectral_radius: rho,
        least_stable: mode,
        margins,
        states: map.states(),
        parameters: controller.parameters(),
    }
}

/// The numerical substructure's block with its stiffness scaled, made once per factor: rebuilt from
/// the structure for the dense form, from the nominal modes (ω·√f, the same shapes) for the
/// truncated one, whose decomposition would otherwise dominate on a large model.
enum Scaled<'a> {
    /// Built again from the scaled structure.
    Rebuild(&'a Config),
    /// The truncated form from the nominal modes.
    Modal {
        config: &'a Config,
        split: Box<crate::substructure::Split>,
        kept: usize,
        omega: DVector<f64>,
        phi: DMatrix<f64>,
    },
}

impl<'a> Scaled<'a> {
    fn new(c: &'a Config) -> Self {
        let Some(hz) = c.structure.truncation_hz else {
            return Scaled::Rebuild(c);
        };
        if c.partition.is_displacement() {
            return Scaled::Rebuild(c);
        }
        let s = crate::structure::Structure::from_section(&c.structure);
        let split = crate::substructure::Split::of(
            &s,
            c.structure.interface(),
            c.substructure.specimen_damping_kn_s_per_mm,
            c.substructure.specimen_stiffness_kn_per_mm,
        );
        // One decomposition for the nominal point and every scaled one (faer's: the 2,000-DOF
        // model's takes seconds, not the minutes of repeating it).
        let (omega, phi) = modes(&split.m_n, &split.k_n);
        let cutoff = 2.0 * std::f64::consts::PI * hz;
        let kept = omega.iter().filter(|&&w| w < cutoff).count().max(1);
        Scaled::Modal {
            config: c,
            split: Box::new(split),
            kept,
            omega,
            phi,
        }
    }

    /// The block over [ẍg, measurement] with the target as outputs, stiffness × `f`.
    fn at(&self, f: f64) -> crate::numerics::block::LinearBlock {
        match self {
            Scaled::Rebuild(c) => super::substructure_scaled(c, f),
            Scaled::Modal {
                config,
                split,
                kept,
                omega,
                phi,
            } => super::modal_substructure(config, split, *kept, omega, phi, f),
        }
    }
}

/// The modes of (M, K) by faer's symmetric eigensolver, ascending: ω (rad/s) and mass-normalised
/// shapes. For the scaled variants of the margins only (the substructure run keeps its own modes).
fn modes(m: &DMatrix<f64>, k: &DMatrix<f64>) -> (DVector<f64>, DMatrix<f64>) {
    let n = m.nrows();
    // M = L Lᵀ; the symmetric problem is L⁻¹ K L⁻ᵀ y = ω² y with φ = L⁻ᵀ y.
    let l_inv_t = match nalgebra::Cholesky::new(m.clone()) {
        Some(ch) => ch
            .l()
            .solve_lower_triangular(&DMatrix::identity(n, n))
            .map_or_else(|| DMatrix::identity(n, n), |l| l.transpose()),
        None => DMatrix::identity(n, n),
    };
    let sym = l_inv_t.transpose() * k * &l_inv_t;
    let f = faer::Mat::<f64>::from_fn(n, n, |r, c| 0.5 * (sym[(r, c)] + sym[(c, r)]));
    let Ok(eig) = f.self_adjoint_eigen(faer::Side::Lower) else {
        return crate::structure::modes(m, k);
    };
    let (vals, vecs) = (eig.S(), eig.U());
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]));
    let omega = DVector::from_fn(n, |i, _| vals[order[i]].max(0.0).sqrt());
    let y = DMatrix::from_fn(n, n, |r, c| vecs[(r, order[c])]);
    (omega, l_inv_t * y)
}

/// The spectral radius of a config's loop with the numerical substructure's stiffness × `stiffness`
/// and the true spring × `spring` (the compensator frozen at its initial parameters).
pub fn radius_at(c: &Config, stiffness: f64, spring: f64) -> f64 {
    let mut cf = c.clone();
    cf.spring.kc_true_kn_per_mm *= spring;
    let s = Stages {
        rig: super::rig_of(&cf),
        substructure: super::substructure_scaled(c, stiffness),
        controller: ControlLaw::new(c, c.compensator.kind).linear(),
    };
    radius(&LoopMap::close(&s, 0.0).phi)
}
