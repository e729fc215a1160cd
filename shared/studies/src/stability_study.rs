//! Does the prediction agree with the simulation? Variants of the paper's building (stories 2-3
//! stiffer, the true spring softer or stiffer, no compensation and IFF), uniform buildings of the
//! specimen's story, and the shipped configs: each predicted (docs/model.md §9), then run as a lab
//! would (envelope and checks on) and once more unbounded, its free response after the record
//! fitted for the growth rate the prediction gives.

use rths_model::config::{CompensatorKind, Config, RigKind};
use rths_model::error::InputError;
use rths_model::preflight::stability::{Prediction, predict};
use rths_model::tick::virtual_test::{ground_motion, run_each};
use std::path::Path;

/// One variant: a name and its config.
#[derive(Debug, Clone)]
pub struct Variant {
    /// What was changed, e.g. "paper x2 stories, spring x0.5, iff".
    pub name: String,
    /// The config run.
    pub config: Config,
}

/// What the prediction said and what the simulation did.
#[derive(Debug, Clone)]
pub struct Row {
    /// The variant.
    pub name: String,
    /// The prediction.
    pub prediction: Prediction,
    /// Whether the run as a lab would run it completed.
    pub completed: bool,
    /// How it ended.
    pub status: String,
    /// The growth rate (1/s) fitted to the unbounded run's envelope (where it grew).
    pub fitted_rate_per_s: Option<f64>,
}

impl Row {
    /// Stable predicted ⇔ completed, and where unstable the rate within 10 % of the fitted one.
    pub fn agrees(&self) -> bool {
        let p = &self.prediction;
        if p.stable {
            return self.completed;
        }
        !self.completed
            && self.fitted_rate_per_s.is_some_and(|f| {
                (f - p.least_stable.rate_per_s).abs() <= 0.1 * p.least_stable.rate_per_s.abs()
            })
    }
}

/// The paper's building with stories 2-3 × `stories`, the true spring × `spring`, noise off, El
/// Centro at 80 %, compensated by `kind`.
pub fn paper_variant(
    root: &Path,
    stories: f64,
    spring: f64,
    kind: CompensatorKind,
) -> Result<Variant, InputError> {
    let mut c = Config::load(&root.join("configs/paper.toml"))?;
    for k in c.structure.stiffness_kn_per_mm.iter_mut().skip(1) {
        *k *= stories;
    }
    c.spring.kc_true_kn_per_mm *= spring;
    c.compensator.kind = kind;
    c.sensors.silence();
    c.validate()?;
    Ok(Variant {
        name: format!(
            "paper, stories 2-3 x{stories}, spring x{spring}, {}",
            kind.name()
        ),
        config: c,
    })
}

/// A uniform building of `stories` stories of the paper's story-1 wall (10.79 kN/mm, 98.3e-6
/// kN·s²/mm, 2 % damping in every mode) at 2 % of El Centro, noise off, compensated by `kind`.
pub fn uniform_variant(
    root: &Path,
    stories: usize,
    kind: CompensatorKind,
) -> Result<Variant, InputError> {
    let mut c = Config::load(&root.join("configs/paper.toml"))?;
    c.structure.mass_kn_s2_per_mm = vec![98.3e-6; stories];
    c.structure.stiffness_kn_per_mm = vec![10.79; stories];
    c.structure.damping_ratio = vec![0.02];
    c.ground_motion.pga_fraction = 0.02;
    c.compensator.kind = kind;
    c.sensors.silence();
    c.validate()?;
    Ok(Variant {
        name: format!(
            "uniform {stories} stories of the wall, 2 % El Centro, {}",
            kind.name()
        ),
        config: c,
    })
}

/// Every variant of the study: 36 of the paper's building, 4 uniform buildings, and the shipped
/// configs (`shipped`, relative to `root`) with their own compensators.
pub fn variants(root: &Path, shipped: &[&str]) -> Result<Vec<Variant>, InputError> {
    let mut out = Vec::new();
    for kind in [CompensatorKind::None, CompensatorKind::Iff] {
        for stories in [1.0, 1.5, 2.0, 3.0, 4.0, 8.0] {
            for spring in [0.5, 1.0, 1.5] {
                out.push(paper_variant(root, stories, spring, kind)?);
            }
        }
        for stories in [5, 20] {
            out.push(uniform_variant(root, stories, kind)?);
        }
    }
    for name in shipped {
        let mut c = Config::load(&root.join(name))?;
        if c.partition.is_displacement() {
            c.sensors.silence(); // their displacement noise alone is 2.5 % of J2 (docs/model.md §8)
        }
        out.push(Variant {
            name: format!("{name} ({})", c.compensator.kind.name()),
            config: c,
        });
    }
    Ok(out)
}

/// Predicts a variant, runs it as a lab would, and, when it did not complete or is predicted
/// unstable, runs it unbounded for the rate.
pub fn evaluate(v: &Variant) -> Result<Row, InputError> {
    let c = &v.config;
    let prediction = predict(c);
    let ag = ground_motion(c)?;
    let (outcome, _) = run_each(c, rig_of(c), ag.len(), |k| ag[k as usize], |_| true);
    let completed = outcome.is_complete();
    let fitted_rate_per_s = if completed && prediction.stable {
        None
    } else {
        growth_rate(c, &ag, &prediction)
    };
    Ok(Row {
        name: v.name.clone(),
        prediction,
        completed,
        status: format!("{outcome:?}"),
        fitted_rate_per_s,
    })
}

/// The simulated rig of a config: its ideal rig, else its partition's virtual one.
fn rig_of(c: &Config) -> Box<dyn rths_model::rig::Rig> {
    match c.rig.kind {
        RigKind::Ideal => rths_model::tick::ideal_rig(c),
        _ => rths_model::tick::virtual_rig(c),
    }
}

/// The growth rate of the unbounded run's command: the record, then up to 60 s at rest, the
/// envelope's logarithm fitted by least squares over its last rise of e^8 (before it overflows).
fn growth_rate(c: &Config, ag: &[f64], p: &Prediction) -> Option<f64> {
    let mut c = c.clone();
    c.rig.envelope.enabled = false;
    c.health.enabled = false;
    c.sensors.dac.enabled = false;
    c.test.divergence_bound_mm = 1e12;
    let fs = c.test.fs_hz;
    // A window holds two periods of the mode (at least 1/16 s).
    let window = ((2.0 * fs / p.least_stable.frequency_hz.max(1e-3)) as usize).clamp(256, 1 << 16);
    let extra = (60.0 * fs) as usize;
    let mut peaks: Vec<f64> = Vec::new();
    let mut peak = 0.0f64;
    let mut k = 0usize;
    let _ = run_each(
        &c,
        rig_of(&c),
        ag.len() + extra,
        |k| ag.get(k as usize).copied().unwrap_or(0.0),
        |s| {
            peak = peak.max(s.x_c.abs());
            k += 1;
            if k.is_multiple_of(window) {
                peaks.push(peak);
                peak = 0.0;
            }
            s.x_c.is_finite() && s.x_c.abs() < 1e9
        },
    );
    let last = peaks.iter().rposition(|p| p.is_finite() && *p > 0.0)?;
    let top = peaks[last].ln();
    let first = peaks[..last]
        .iter()
        .rposition(|p| p.ln().is_nan() || p.ln() <= top - 8.0)
        .map_or(0, |i| i + 1);
    // The last window may be cut short by the stop: leave it out.
    let pts: Vec<(f64, f64)> = (first..last)
        .map(|i| ((i as f64 + 0.5) * window as f64 / fs, peaks[i].ln()))
        .collect();
    if pts.len() < 4 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The study's table in Markdown.
pub fn table_md(rows: &[Row]) -> String {
    let mut s = String::from(
        "| variant | predicted | spectral radius | mode Hz | predicted rate 1/s | run | fitted rate 1/s | agree |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let p = &r.prediction;
        s += &format!(
            "| {} | {} | {:.6} | {:.1} | {:.3} | {} | {} | {} |\n",
            r.name,
            if p.stable { "stable" } else { "unstable" },
            p.spectral_radius,
            p.least_stable.frequency_hz,
            p.least_stable.rate_per_s,
            if r.completed {
                "completed".to_string()
            } else {
                r.status.clone()
            },
            r.fitted_rate_per_s
                .map_or("-".into(), |f| format!("{f:.3}")),
            if r.agrees() { "yes" } else { "NO" }
        );
    }
    let agree = rows.iter().filter(|r| r.agrees()).count();
    s += &format!("\n{agree} of {} variants agree.\n", rows.len());
    s
}
