//! Gain tuning of the AMBC (Sec 4.3): the open-loop calibration set-up of Fig 8 scored over a
//! Latin hypercube of the Table 3 uncertainties, and a particle swarm over log10 Γ.

use crate::StudiesError;
use crate::cluster::Workers;
use crate::montecarlo::latin_hypercube;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use rths_model::config::{CompensatorKind, Config};
use rths_model::control::ControlLaw;
use rths_model::evaluation::metrics::nrmse_pct;
use rths_model::rig::VirtualRig;
use rths_model::structure::{ReferenceSimulation, Structure};
use rths_model::substructure::{NumericalSubstructure, Target};
use serde::{Deserialize, Serialize};

/// J2 assigned to a run that diverged, so the swarm moves away from it.
pub const DIVERGED_J2_PCT: f64 = 1000.0;

/// One draw of the Table 3 uncertainties.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSample {
    /// Factor on the reference structure's masses (±5 %).
    pub mass_factor: f64,
    /// Factor on its stiffnesses (±5 %).
    pub stiffness_factor: f64,
    /// Factor on the true spring stiffness (±5 %).
    pub kc_factor: f64,
    /// Fraction of the record's PGA (70-90 %).
    pub pga_fraction: f64,
    /// Damping ratio of every mode (2-5 %).
    pub zeta: f64,
    /// Specimen mass, kN·s²/mm (90-110e-6).
    pub me: f64,
    /// Specimen damping, kN·s/mm (340-380e-6).
    pub ce: f64,
    /// Specimen stiffness, kN/mm (9-13).
    pub ke: f64,
}

/// `n` Latin hypercube draws of Table 3's ranges.
pub fn table3_samples(n: usize, seed: u64) -> Vec<CalibrationSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let lerp = |u: f64, a: f64, b: f64| a + (b - a) * u;
    latin_hypercube::<8>(n, &mut rng)
        .into_iter()
        .map(|u| CalibrationSample {
            mass_factor: lerp(u[0], 0.95, 1.05),
            stiffness_factor: lerp(u[1], 0.95, 1.05),
            kc_factor: lerp(u[2], 0.95, 1.05),
            pga_fraction: lerp(u[3], 0.70, 0.90),
            zeta: lerp(u[4], 0.02, 0.05),
            me: lerp(u[5], 90e-6, 110e-6),
            ce: lerp(u[6], 340e-6, 380e-6),
            ke: lerp(u[7], 9.0, 13.0),
        })
        .collect()
}

/// The config of one calibration sample.
pub fn apply(base: &Config, s: &CalibrationSample) -> Config {
    let mut c = base.clone();
    for m in &mut c.structure.mass_kn_s2_per_mm {
        *m *= s.mass_factor;
    }
    for k in &mut c.structure.stiffness_kn_per_mm {
        *k *= s.stiffness_factor;
    }
    if !c.structure.damping_ratio.is_empty() {
        c.structure.damping_ratio = vec![s.zeta; c.structure.damping_ratio.len()];
    }
    c.spring.kc_true_kn_per_mm *= s.kc_factor;
    c.ground_motion.pga_fraction = s.pga_fraction;
    c.specimen.mass_kn_s2_per_mm = s.me;
    c.specimen.damping_kn_s_per_mm = s.ce;
    c.specimen.stiffness_kn_per_mm = s.ke;
    c.compensator.kind = CompensatorKind::Ambc;
    c
}

/// J2 of the AMBC in the open loop of Fig 8 over ticks `window` of `ag` (already scaled): the
/// reference structure, run from rest at tick 0, gives the target force; the rig and the controller
/// start from rest at the window's first tick.
pub fn open_loop_j2(c: &Config, ag: &[f64], window: (usize, usize)) -> f64 {
    let reference_structure = Structure::hybrid_truth(c);
    let mut reference = ReferenceSimulation::new(&reference_structure, c.dt(), c.test.integrator);
    let i = c.structure.interface();
    let kin = |s: &[f64], j: usize| if j < s.len() { s[j] } else { 0.0 };
    // The rule of row 1 evaluated on the reference's own states.
    let rule = NumericalSubstructure::new(c).rule;
    let mut rig = VirtualRig::new(c);
    let mut controller = ControlLaw::new(c, CompensatorKind::Ambc);
    let (start, end) = (window.0.min(ag.len()), window.1.min(ag.len()));
    for &a in &ag[..start] {
        reference.step(a);
    }
    let (mut x_t, mut x_p) = (
        Vec::with_capacity(end - start),
        Vec::with_capacity(end - start),
    );
    for &a in &ag[start..end] {
        let s = reference
            .state()
            .expect("the exact reference keeps its state")
            .as_slice();
        let f_t = rule.force_on_state(a, s, i);
        let n = s.len() / 2;
        let m = rig.measure();
        let cmd = controller.step(
            &Target {
                f_t,
                x_n: [kin(s, 1), kin(s, 2)],
                v_n: [kin(s, n + 1), kin(s, n + 2)],
                ..Target::default()
            },
            &m,
        );
        if !(cmd.x_c.is_finite() && m.x_p.abs() <= c.test.divergence_bound_mm) {
            return DIVERGED_J2_PCT;
        }
        x_t.push(cmd.x_t);
        x_p.push(m.x_p);
        rig.apply(cmd.x_c);
        reference.step(a);
    }
    nrmse_pct(&x_p, &x_t).min(DIVERGED_J2_PCT)
}

/// The open-loop J2 of calibration sample `i` for gains 10^log10_gamma: one term of R2.
pub fn sample_j2(
    base: &Config,
    ag: &[f64],
    samples: &[CalibrationSample],
    window: (usize, usize),
    log10_gamma: [f64; 4],
    i: usize,
) -> f64 {
    let s = &samples[i];
    let mut c = apply(base, s);
    c.compensator.ambc.log10_gamma = log10_gamma;
    c.test.seed = base.test.seed.wrapping_add(i as u64);
    let scale = s.pga_fraction / base.ground_motion.pga_fraction;
    let scaled: Vec<f64> = ag[..window.1.min(ag.len())]
        .iter()
        .map(|a| a * scale)
        .collect();
    open_loop_j2(&c, &scaled, window)
}

/// R2 from the J2 of every sample, summed in sample order (a parallel float sum would depend on
/// the thread count).
pub fn mean_j2(j2: &[f64]) -> f64 {
    j2.iter().sum::<f64>() / j2.len() as f64
}

/// R2 (Eq 19): the mean open-loop J2 over the samples, for gains 10^log10_gamma, on the caller's
/// rayon pool.
pub fn r2(
    base: &Config,
    ag: &[f64],
    samples: &[CalibrationSample],
    window: (usize, usize),
    log10_gamma: [f64; 4],
) -> f64 {
    let j2: Vec<f64> = (0..samples.len())
        .into_par_iter()
        .map(|i| sample_j2(base, ag, samples, window, log10_gamma, i))
        .collect();
    mean_j2(&j2)
}

/// The open-loop calibration of Fig 8 that R2 is scored on: the base config, its record on the tick
/// grid, the samples and the scored window of ticks.
#[derive(Debug, Clone, Copy)]
pub struct Calibration<'a> {
    /// The base test config.
    pub base: &'a Config,
    /// The record on the tick grid, unscaled.
    pub ag: &'a [f64],
    /// The Table 3 samples.
    pub samples: &'a [CalibrationSample],
    /// The scored ticks, [start, end).
    pub window: (usize, usize),
}

/// R2 of each of `points` over every sample of `set`, as one batch on `workers` (every rank gets
/// them all); `progress` is called once a simulation, `what` names the batch in a message.
pub fn r2_batch(
    workers: &Workers,
    set: &Calibration<'_>,
    points: &[[f64; 4]],
    progress: &dyn Fn(),
    what: &str,
) -> Result<Vec<f64>, StudiesError> {
    let n = set.samples.len();
    if n == 0 {
        return Ok(vec![f64::NAN; points.len()]);
    }
    let j2 = workers.evaluate(
        points.len() * n,
        &|k| {
            sample_j2(
                set.base,
                set.ag,
                set.samples,
                set.window,
                points[k / n],
                k % n,
            )
        },
        progress,
        what,
    )?;
    Ok(j2.chunks(n).map(mean_j2).collect())
}

/// Settings of the particle swarm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Swarm {
    /// Particles.
    pub particles: usize,
    /// Generations.
    pub generations: usize,
    /// Calibration samples per particle.
    pub samples: usize,
    /// Lower bounds of log10 Γ.
    pub lower: [f64; 4],
    /// Upper bounds of log10 Γ.
    pub upper: [f64; 4],
    /// Inertia weight.
    pub inertia: f64,
    /// Acceleration towards the particle's own best.
    pub cognitive: f64,
    /// Acceleration towards the swarm's best.
    pub social: f64,
    /// Scored window of the record, s.
    pub window_s: (f64, f64),
    /// Seed of the samples and of the swarm.
    pub seed: u64,
}

impl Default for Swarm {
    fn default() -> Self {
        Swarm {
            particles: 20,
            generations: 50,
            samples: 100,
            lower: [2.0, 0.0, -2.0, -4.0],
            upper: [10.0, 8.0, 6.0, 4.0],
            inertia: 0.5,
            cognitive: 0.5,
            social: 0.5,
            window_s: (5.0, 12.0),
            seed: 0,
        }
    }
}

/// The swarm's state after a generation: enough to resume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SwarmState {
    /// The settings it runs with.
    pub settings: Swarm,
    /// Generations done.
    pub generation: usize,
    /// Positions (log10 Γ).
    pub position: Vec<[f64; 4]>,
    /// Velocities.
    pub velocity: Vec<[f64; 4]>,
    /// Each particle's best position and its R2.
    pub best: Vec<([f64; 4], f64)>,
    /// The swarm's best position and its R2.
    pub global: ([f64; 4], f64),
    /// Per generation: best R2 so far, mean R2 of the generation.
    pub history: Vec<(f64, f64)>,
}

impl SwarmState {
    /// A swarm spread uniformly over the bounds, not yet scored.
    pub fn new(settings: Swarm) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(settings.seed ^ 0x5157_4152_4d00);
        let span: [f64; 4] = std::array::from_fn(|d| settings.upper[d] - settings.lower[d]);
        let position = (0..settings.particles)
            .map(|_| std::array::from_fn(|d| settings.lower[d] + span[d] * rng.random::<f64>()))
            .collect();
        let velocity = (0..settings.particles)
            .map(|_| std::array::from_fn(|d| 0.1 * span[d] * (2.0 * rng.random::<f64>() - 1.0)))
            .collect();
        SwarmState {
            best: vec![([0.0; 4], f64::INFINITY); settings.particles],
            global: ([0.0; 4], f64::INFINITY),
            settings,
            generation: 0,
            position,
            velocity,
            history: Vec::new(),
        }
    }

    /// Scores every particle (each R2 over the same samples), updates the bests, then moves the
    /// swarm; the random numbers of a move depend only on the seed and the generation.
    pub fn step(&mut self, cost: &mut dyn FnMut(&[f64; 4]) -> f64) {
        let scores: Vec<f64> = self.position.iter().map(cost).collect();
        self.step_scored(&scores);
    }

    /// [`SwarmState::step`] with the particles' scores already computed, in particle order.
    pub fn step_scored(&mut self, scores: &[f64]) {
        for (i, &r) in scores.iter().enumerate() {
            if r < self.best[i].1 {
                self.best[i] = (self.position[i], r);
            }
            if r < self.global.1 {
                self.global = (self.position[i], r);
            }
        }
        self.history.push((
            self.global.1,
            scores.iter().sum::<f64>() / scores.len() as f64,
        ));
        let s = &self.settings;
        let mut rng = ChaCha8Rng::seed_from_u64(s.seed.wrapping_add(1 + self.generation as u64));
        for i in 0..self.position.len() {
            for d in 0..4 {
                let (r1, r2): (f64, f64) = (rng.random(), rng.random());
                let v = s.inertia * self.velocity[i][d]
                    + s.cognitive * r1 * (self.best[i].0[d] - self.position[i][d])
                    + s.social * r2 * (self.global.0[d] - self.position[i][d]);
                self.velocity[i][d] = v;
                self.position[i][d] = (self.position[i][d] + v).clamp(s.lower[d], s.upper[d]);
            }
        }
        self.generation += 1;
    }
}

impl SwarmState {
    /// Whether a run with `settings` may resume from this state: only the number of generations
    /// may differ.
    pub fn resumable_with(&self, settings: &Swarm) -> bool {
        Swarm {
            generations: self.settings.generations,
            ..settings.clone()
        } == self.settings
    }

    /// The convergence history as CSV: `generation,best_r2_pct,mean_r2_pct`.
    pub fn history_csv(&self) -> String {
        let mut history = String::from("generation,best_r2_pct,mean_r2_pct\n");
        for (g, (best, mean)) in self.history.iter().enumerate() {
            history += &format!("{},{best},{mean}\n", g + 1);
        }
        history
    }

    /// The best gains as a `[compensator.ambc]` section of a config, with how they were found.
    pub fn best_toml(&self) -> String {
        let (g, r) = self.global;
        let s = &self.settings;
        format!(
            "# Best gains of rths tune ({} particles x {} generations x {} samples, seed {}): R2 = {r:.4} %\n[compensator.ambc]\nlog10_gamma = [{:.3}, {:.3}, {:.3}, {:.3}]\n",
            s.particles, s.generations, s.samples, s.seed, g[0], g[1], g[2], g[3]
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn swarm_finds_the_minimum_of_a_bowl_and_is_reproducible() {
        let settings = Swarm {
            particles: 12,
            generations: 40,
            seed: 9,
            ..Swarm::default()
        };
        let run = || {
            let mut s = SwarmState::new(settings.clone());
            let target = [5.0, 4.0, 1.0, 0.5];
            let mut bowl = |p: &[f64; 4]| (0..4).map(|d| (p[d] - target[d]).powi(2)).sum::<f64>();
            for _ in 0..settings.generations {
                s.step(&mut bowl);
            }
            s
        };
        let (a, b) = (run(), run());
        assert_eq!(a, b);
        assert!(a.global.1 < 0.05, "{:?}", a.global);
        assert!(
            a.history.windows(2).all(|w| w[1].0 <= w[0].0),
            "the best never gets worse"
        );
    }

    #[test]
    fn table3_samples_stay_in_their_ranges() {
        for s in table3_samples(50, 2) {
            assert!((0.95..1.05).contains(&s.mass_factor) && (0.7..0.9).contains(&s.pga_fraction));
            assert!(
                (0.02..0.05).contains(&s.zeta)
                    && (9.0..13.0).contains(&s.ke)
                    && (90e-6..110e-6).contains(&s.me)
            );
        }
    }
}
