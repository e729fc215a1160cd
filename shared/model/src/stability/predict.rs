//! The prediction: the closed loop's eigenvalues, its least stable mode and the margins.

use super::{Layout, LoopMap, Stages};
use crate::config::Config;
use crate::controller::Controller;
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
    /// The margins.
    pub margins: Margins,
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
        let g = &self.margins;
        format!(
            "{}: spectral radius {:.6}; least stable mode {:.1} Hz, {} {:.3} 1/s, in {}; margins: \
             spring x{} / x{}, numerical stiffness x{} / x{}, added delay {}",
            if self.stable { "stable" } else { "UNSTABLE" },
            self.spectral_radius,
            m.frequency_hz,
            if m.rate_per_s > 0.0 {
                "growing"
            } else {
                "decaying"
            },
            m.rate_per_s.abs(),
            m.location(),
            fmt(g.spring_factor_below, ""),
            fmt(g.spring_factor_above, ""),
            fmt(g.stiffness_factor_below, ""),
            fmt(g.stiffness_factor_above, ""),
            fmt(g.delay_ticks, " ticks"),
        )
    }
}

/// The eigenvalues of a square matrix.
fn eigenvalues(phi: &DMatrix<f64>) -> Vec<Complex<f64>> {
    if phi.nrows() == 0 {
        return Vec::new();
    }
    phi.complex_eigenvalues().iter().copied().collect()
}

/// The spectral radius of the one-tick map (0 for no states).
fn radius(phi: &DMatrix<f64>) -> f64 {
    eigenvalues(phi)
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max)
}

/// The eigenvector of `phi` for its eigenvalue `lambda`, by inverse iteration.
fn eigenvector(phi: &DMatrix<f64>, lambda: Complex<f64>) -> DVector<Complex<f64>> {
    let n = phi.nrows();
    let shift = lambda * (1.0 + 1e-10) + Complex::new(1e-14, 1e-14);
    let m = DMatrix::from_fn(n, n, |r, c| {
        let v = Complex::new(phi[(r, c)], 0.0);
        if r == c { v - shift } else { v }
    });
    let lu = m.lu();
    let mut v = DVector::from_element(n, Complex::new(1.0, 0.0));
    for _ in 0..3 {
        match lu.solve(&v) {
            Some(w) if w.iter().all(|x| x.re.is_finite() && x.im.is_finite()) => {
                let norm = w.norm();
                v = if norm > 0.0 {
                    w / Complex::new(norm, 0.0)
                } else {
                    w
                };
            }
            _ => break,
        }
    }
    v
}

/// The shares of an eigenvector's energy in each part of the layout.
fn shares(v: &DVector<Complex<f64>>, l: &Layout) -> [f64; 4] {
    let part = |(at, len): (usize, usize)| (at..at + len).map(|i| v[i].norm_sqr()).sum::<f64>();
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

/// The least stable mode of a closed loop, located.
fn least_stable(map: &LoopMap, substructure: &DMatrix<f64>, fs: f64) -> (f64, Mode) {
    let eig = eigenvalues(&map.phi);
    let top = eig
        .iter()
        .copied()
        .max_by(|a, b| {
            // Among equal radii, the one with the higher frequency (conjugates: the positive one).
            a.norm().total_cmp(&b.norm()).then(a.im.total_cmp(&b.im))
        })
        .unwrap_or(Complex::new(0.0, 0.0));
    let rho = top.norm();
    let v = eigenvector(&map.phi, top);
    let sh = shares(&v, &map.layout);
    let part = [Part::Rig, Part::Substructure, Part::Controller, Part::Delay]
        [(0..4).max_by(|&a, &b| sh[a].total_cmp(&sh[b])).unwrap_or(0)];
    let frequency_hz = top.arg().abs() * fs / (2.0 * std::f64::consts::PI);
    let (mut numerical_mode, mut numerical_mode_hz) = (None, None);
    if part == Part::Substructure {
        let mut own: Vec<f64> = eigenvalues(substructure)
            .iter()
            .filter(|l| l.im > 0.0)
            .map(|l| l.arg() * fs / (2.0 * std::f64::consts::PI))
            .collect();
        own.sort_by(f64::total_cmp);
        if let Some((j, f)) = own.iter().enumerate().min_by(|a, b| {
            (a.1 - frequency_hz)
                .abs()
                .total_cmp(&(b.1 - frequency_hz).abs())
        }) {
            numerical_mode = Some(j + 1);
            numerical_mode_hz = Some(*f);
        }
    }
    (
        rho,
        Mode {
            radius: rho,
            frequency_hz,
            rate_per_s: rho.ln() * fs,
            part,
            shares: sh,
            numerical_mode,
            numerical_mode_hz,
        },
    )
}

/// The nearest parameter value from `start` towards `end` (a factor or a delay) where the loop's
/// stability changes, by stepping then bisecting; `rho(p)` gives the spectral radius at p.
fn edge(
    rho: &mut dyn FnMut(f64) -> f64,
    start: f64,
    steps: &[f64],
    bisections: usize,
) -> Option<f64> {
    let stable_at = |r: f64| r < 1.0;
    let nominal = stable_at(rho(start));
    let mut lo = start;
    for &p in steps {
        if stable_at(rho(p)) != nominal {
            let mut hi = p;
            for _ in 0..bisections {
                // Geometric midpoints for factors, arithmetic for delays (which start at 0).
                let mid = if lo > 0.0 && hi > 0.0 {
                    (lo * hi).sqrt()
                } else {
                    0.5 * (lo + hi)
                };
                if stable_at(rho(mid)) == nominal {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return Some(0.5 * (lo + hi));
        }
        lo = p;
    }
    None
}

/// The prediction for a config's test, the compensator frozen at its initial parameters.
pub fn predict(c: &Config) -> Prediction {
    predict_with(c, &Controller::new(c, c.compensator.kind))
}

/// The prediction with the controller given (an AMBC at the parameters a test ended with).
pub fn predict_with(c: &Config, controller: &Controller) -> Prediction {
    const BISECTIONS: usize = 8;
    let fs = c.test.fs_hz;
    let stages = Stages::with_controller(c, controller);
    let map = LoopMap::close(&stages, 0.0);
    let (rho, mode) = least_stable(&map, &stages.substructure.phi, fs);
    let up = [1.25, 1.5, 2.0, 3.0, 4.0, 8.0, 16.0];
    let down = [0.8, 0.67, 0.5, 0.33, 0.25, 0.125, 0.0625];
    let mut margins = Margins::default();
    let spring_matters = !c.partition.is_displacement();
    if spring_matters {
        let mut by_spring = |f: f64| {
            let mut cf = c.clone();
            cf.spring.kc_true_kn_per_mm *= f;
            let s = Stages {
                rig: super::rig_of(&cf),
                ..stages.clone()
            };
            radius(&LoopMap::close(&s, 0.0).phi)
        };
        margins.spring_factor_above = edge(&mut by_spring, 1.0, &up, BISECTIONS);
        margins.spring_factor_below = edge(&mut by_spring, 1.0, &down, BISECTIONS);
    }
    let mut by_stiffness = |f: f64| {
        let s = Stages {
            substructure: super::substructure_scaled(c, f),
            ..stages.clone()
        };
        radius(&LoopMap::close(&s, 0.0).phi)
    };
    margins.stiffness_factor_above = edge(&mut by_stiffness, 1.0, &up, BISECTIONS);
    margins.stiffness_factor_below = edge(&mut by_stiffness, 1.0, &down, BISECTIONS);
    if rho < 1.0 {
        let mut by_delay = |d: f64| radius(&LoopMap::close(&stages, d).phi);
        margins.delay_ticks = edge(
            &mut by_delay,
            0.0,
            &[0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0],
            BISECTIONS,
        );
    }
    Prediction {
        stable: rho < 1.0,
        spectral_radius: rho,
        least_stable: mode,
        margins,
        states: map.states(),
        parameters: controller.parameters(),
    }
}
