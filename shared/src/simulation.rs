//! The virtual test in one process: tick by tick in the order the three daemons use
//! (measurement → numerical substructure → controller → rig), with the reference structure beside it.

use crate::compensator::Compensator;
use crate::config::{CompensatorKind, Config};
use crate::error::InputError;
use crate::force_tracking::{ForceLoop, SpringEstimator};
use crate::metrics::{Metrics, frequency_evaluation, nrmse_pct, snr_db};
use crate::record::Record;
use crate::rig::{Measurement, Rig, RigCommand, RigFault, VirtualRig};
use crate::safety::{Envelope, Health, Trip};
use crate::structure::ReferenceSimulation;
use crate::substructure::{NumericalSubstructure, Target};

/// What the controller sends the rig each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Target displacement f_t/kc_nominal + x_e, mm.
    pub x_t: f64,
    /// Compensated command, mm.
    pub x_c: f64,
    /// The compensator's coefficients A at this tick.
    pub a: [f64; 4],
    /// The spring stiffness the target force was divided by, kN/mm.
    pub kc: f64,
    /// The outer force loop's correction included in x_t, mm.
    pub force_correction: f64,
}

/// The controller stage: force to displacement through the spring (nominal or estimated), an
/// optional outer force loop, then compensation.
#[derive(Debug, Clone)]
pub struct Controller {
    kc_nominal: f64,
    spring: Option<SpringEstimator>,
    force_loop: Option<ForceLoop>,
    compensator: Compensator,
    health: Option<Health>,
    adaptive: bool,
}

impl Controller {
    /// The controller of a config running `kind`.
    pub fn new(c: &Config, kind: CompensatorKind) -> Self {
        let kc_nominal = c.spring.kc_nominal_kn_per_mm;
        let (se, fl) = (&c.compensator.spring_estimate, &c.compensator.force_loop);
        Controller {
            kc_nominal,
            spring: se.enabled.then(|| SpringEstimator::new(kc_nominal, se)),
            force_loop: fl.enabled.then(|| ForceLoop::new(fl, c.dt())),
            health: c.health.enabled.then(|| {
                Health::new(
                    &c.health,
                    c.test.fs_hz,
                    crate::compensator::a_ini(&c.actuator),
                )
            }),
            adaptive: kind == CompensatorKind::Ambc,
            compensator: Compensator::new(kind, c),
        }
    }

    /// The health checks on tick `k`'s command, measurement and target force (none when disabled).
    #[inline]
    pub fn check(&mut self, k: u64, cmd: &Command, m: &Measurement, f_t: f64) -> Result<(), Trip> {
        match &mut self.health {
            Some(h) => h.step(k, [cmd.x_t, m.x_p], [f_t, m.f_m], &cmd.a, self.adaptive),
            None => Ok(()),
        }
    }

    /// x_t = f_t/kc + x_e (measured) + the force loop's correction, then x_c from the compensator;
    /// kc is the nominal stiffness or, when estimated, the estimate after this tick's measurement.
    #[inline]
    pub fn step(&mut self, target: &Target, m: &Measurement) -> Command {
        let kc = match &mut self.spring {
            Some(est) => est.update(m.f_m, m.x_p - m.x_e),
            None => self.kc_nominal,
        };
        let force_correction = match &mut self.force_loop {
            Some(fl) => fl.update(target.f_t, m.f_m, kc),
            None => 0.0,
        };
        let x_t = target.f_t / kc + m.x_e + force_correction;
        let a = self.compensator.parameters();
        let x_c = self.compensator.step(x_t, m.x_p);
        Command {
            x_t,
            x_c,
            a,
            kc,
            force_correction,
        }
    }
}

/// One row of `samples.csv`: everything a tick produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Ground acceleration, mm/s².
    pub ag: f64,
    /// Target force, kN.
    pub f_t: f64,
    /// Measured force, kN.
    pub f_m: f64,
    /// Target displacement, mm.
    pub x_t: f64,
    /// Command, mm.
    pub x_c: f64,
    /// Measured piston displacement, mm.
    pub x_p: f64,
    /// Measured specimen displacement, mm.
    pub x_e: f64,
    /// Compensator coefficients.
    pub a: [f64; 4],
    /// Reference structure's floor-1 displacement, mm.
    pub x1_ref: f64,
    /// Spring stiffness used for x_t, kN/mm.
    pub kc: f64,
    /// Force-loop correction in x_t, mm.
    pub force_correction: f64,
    /// True spring force (noise-free), kN; kept for SNR, not written.
    pub f_true: f64,
}

impl Sample {
    /// The row of one tick from what its three stages produced.
    #[inline]
    pub fn new(
        ag: f64,
        target: &Target,
        m: &Measurement,
        cmd: &Command,
        x1_ref: f64,
        f_true: f64,
    ) -> Self {
        Sample {
            ag,
            f_t: target.f_t,
            f_m: m.f_m,
            x_t: cmd.x_t,
            x_c: cmd.x_c,
            x_p: m.x_p,
            x_e: m.x_e,
            a: cmd.a,
            x1_ref,
            kc: cmd.kc,
            force_correction: cmd.force_correction,
            f_true,
        }
    }
}

/// Whether a tick stayed within the divergence bound: |x_t|, |x_p|, |x_e| ≤ bound and x_c finite.
/// The command itself may spike (IFF and AMBC difference x_t three times); the rig's motion may not.
#[inline]
pub fn within_bound(bound: f64, cmd: &Command, m: &Measurement) -> bool {
    let within = |v: f64| v.abs() <= bound; // false for NaN too
    within(cmd.x_t) && within(m.x_p) && within(m.x_e) && cmd.x_c.is_finite()
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Every tick of the record ran.
    Completed,
    /// A signal left the divergence bound (or went non-finite) at this tick; the test stopped there.
    Diverged { tick: usize },
    /// The rig reported a fault at this tick; the test stopped there.
    RigFault { tick: usize },
    /// The envelope or a health check tripped; the test stopped there.
    Tripped(Trip),
}

/// Why a tick did not complete.
#[derive(Debug, Clone, PartialEq)]
pub enum Stop {
    /// A signal left the divergence bound.
    Diverged,
    /// The envelope or a health check tripped.
    Tripped(Trip),
    /// The rig failed.
    Rig(RigFault),
}

/// A finished run: its samples, criteria and how it ended.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The ticks that ran.
    pub samples: Vec<Sample>,
    /// Criteria over those ticks.
    pub metrics: Metrics,
    /// Completed or diverged.
    pub outcome: Outcome,
    /// Tick rate.
    pub fs_hz: f64,
    /// The rig's fault, when it ended the run.
    pub fault: Option<RigFault>,
}

/// Loads the config's ground motion onto the tick grid.
pub fn ground_motion(c: &Config) -> Result<Vec<f64>, InputError> {
    let r = Record::load(&c.ground_motion.record, c.ground_motion.csv_units)?;
    Ok(r.on_tick_grid(
        c.test.fs_hz,
        c.ground_motion.pga_fraction,
        c.test.duration_s,
    ))
}

/// Every stage of a virtual test, ready to tick.
pub struct VirtualTest {
    /// The rig and its sensors.
    pub rig: Box<dyn Rig>,
    /// Floors 2-3.
    pub substructure: NumericalSubstructure,
    /// Force-to-displacement and compensation.
    pub controller: Controller,
    /// The ground truth.
    pub reference: ReferenceSimulation,
    envelope: Option<Envelope>,
    bound: f64,
}

impl VirtualTest {
    /// The stages of a config with the virtual rig, at rest.
    pub fn new(c: &Config) -> Self {
        Self::with_rig(c, Box::new(VirtualRig::new(c)))
    }

    /// The stages of a config around `rig`, at rest.
    pub fn with_rig(c: &Config, rig: Box<dyn Rig>) -> Self {
        VirtualTest {
            rig,
            substructure: NumericalSubstructure::new(c),
            controller: Controller::new(c, c.compensator.kind),
            reference: ReferenceSimulation::of_config(c),
            envelope: c
                .rig
                .envelope
                .enabled
                .then(|| Envelope::new(&c.rig.envelope, c.test.fs_hz)),
            bound: c.test.divergence_bound_mm,
        }
    }

    /// Tick `k` with ground acceleration `ag`, in the daemons' order and with their checks: the
    /// envelope on the measurement, the divergence bound and the health checks on the command, the
    /// envelope on the command, then the rig.
    #[inline]
    pub fn tick(&mut self, k: u64, ag: f64) -> Result<Sample, Stop> {
        let reading = self.rig.measure(k).map_err(Stop::Rig)?;
        let m = reading.measurement;
        if let Some(e) = &mut self.envelope {
            e.check_measurement(k, &m).map_err(Stop::Tripped)?;
        }
        let target = self.substructure.step(ag, m.x_e, m.v_e);
        let cmd = self.controller.step(&target, &m);
        let x1_ref = self.reference.interface_displacement(ag);
        if !within_bound(self.bound, &cmd, &m) {
            return Err(Stop::Diverged);
        }
        self.controller
            .check(k, &cmd, &m, target.f_t)
            .map_err(Stop::Tripped)?;
        if let Some(e) = &self.envelope {
            e.check_command(k, cmd.x_c).map_err(Stop::Tripped)?;
        }
        self.rig
            .apply(&RigCommand {
                tick: k,
                x_c: cmd.x_c,
                f_t: target.f_t,
            })
            .map_err(Stop::Rig)?;
        self.reference.step(ag);
        Ok(Sample::new(ag, &target, &m, &cmd, x1_ref, reading.f_true))
    }
}

/// Runs a whole virtual test on the virtual rig over the ground motion `ag` (one value per tick).
pub fn run(c: &Config, ag: &[f64]) -> RunResult {
    run_on(c, ag, Box::new(VirtualRig::new(c)))
}

/// Runs a whole test on `rig`: armed first, disarmed at the end, stopped at a divergence or a fault.
pub fn run_on(c: &Config, ag: &[f64], rig: Box<dyn Rig>) -> RunResult {
    let mut test = VirtualTest::with_rig(c, rig);
    let mut samples = Vec::with_capacity(ag.len());
    let mut outcome = Outcome::Completed;
    let mut fault = test.rig.arm().err();
    if fault.is_some() {
        outcome = Outcome::RigFault { tick: 0 };
    }
    if fault.is_none() {
        for (k, &a) in ag.iter().enumerate() {
            match test.tick(k as u64, a) {
                Ok(s) => samples.push(s),
                Err(stop) => {
                    outcome = match stop {
                        Stop::Diverged => Outcome::Diverged { tick: k },
                        Stop::Tripped(t) => Outcome::Tripped(t),
                        Stop::Rig(e) => {
                            fault = Some(e);
                            Outcome::RigFault { tick: k }
                        }
                    };
                    break;
                }
            }
        }
    }
    test.rig.disarm();
    let metrics = evaluate(&samples, c.test.fs_hz);
    RunResult {
        samples,
        metrics,
        outcome,
        fs_hz: c.test.fs_hz,
        fault,
    }
}

/// The criteria of a run's samples.
pub fn evaluate(samples: &[Sample], fs_hz: f64) -> Metrics {
    let col = |f: fn(&Sample) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
    let (x_t, x_p, f_t, f_m) = (
        col(|s| s.x_t),
        col(|s| s.x_p),
        col(|s| s.f_t),
        col(|s| s.f_m),
    );
    let (f_true, x_e, x1) = (col(|s| s.f_true), col(|s| s.x_e), col(|s| s.x1_ref));
    let noise: Vec<f64> = f_m.iter().zip(&f_true).map(|(m, t)| m - t).collect();
    let fe = frequency_evaluation(&x_t, &x_p, fs_hz);
    Metrics {
        j2_pct: nrmse_pct(&x_p, &x_t),
        a2_pct: nrmse_pct(&f_m, &f_t),
        tau_d_ms: 1e3 * fe.delay_s,
        fei_amplitude: fe.amplitude,
        snr_db: snr_db(&f_true, &noise),
        j4_pct: nrmse_pct(&x_e, &x1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::tests_support::paper;

    /// J4 of the ideal rig (the specimen driven directly by f_t held over each tick), noise off.
    fn perfect_rig_j4(c: &Config) -> f64 {
        let mut c = c.clone();
        c.sensors.silence();
        c.compensator.kind = CompensatorKind::None; // the ideal rig ignores the command
        let ag = ground_motion(&c).unwrap();
        let r = run_on(&c, &ag, Box::new(crate::rig::IdealRig::new(&c)));
        assert_eq!(r.outcome, Outcome::Completed);
        r.metrics.j4_pct
    }

    #[test]
    fn a_perfect_rig_leaves_model_md_coupling_error() {
        let j4 = perfect_rig_j4(&paper());
        assert!((4.0..4.9).contains(&j4), "J4 = {j4} %");
    }

    #[test]
    fn the_coupling_lead_reduces_the_perfect_rig_error() {
        let mut c = paper();
        c.substructure.coupling.enabled = true;
        let mut j4 = Vec::new();
        for lead in [0.0, 0.25, 0.5, 1.0] {
            c.substructure.coupling.lead_ticks = lead;
            j4.push(perfect_rig_j4(&c));
        }
        eprintln!("perfect-rig J4 for leads 0, 0.25, 0.5, 1 tick: {j4:?}");
        // A held force lags by about a tick; a one-tick lead removes most of that error.
        assert!(j4.windows(2).all(|w| w[1] < w[0]), "{j4:?}");
        assert!(j4[3] < 0.25 * j4[0], "{j4:?}");
    }

    #[test]
    fn zero_ground_motion_and_no_noise_stay_at_rest() {
        let mut c = paper();
        c.sensors.silence();
        let r = run(&c, &[0.0; 1000]);
        assert_eq!(r.outcome, Outcome::Completed);
        assert!(
            r.samples
                .iter()
                .all(|s| s.x_p == 0.0 && s.f_t == 0.0 && s.x_c == 0.0)
        );
    }

    #[test]
    fn divergence_is_detected_and_stops_the_run() {
        let mut c = paper();
        c.compensator.kind = CompensatorKind::Ambc;
        c.compensator.ambc.log10_gamma = [9.0, 9.0, 9.0, 5.0];
        c.rig.envelope.enabled = false;
        c.health.enabled = false;
        let ag = ground_motion(&c).unwrap();
        let r = run(&c, &ag);
        let Outcome::Diverged { tick } = r.outcome else {
            panic!("gains far above Γ* did not diverge")
        };
        assert_eq!(r.samples.len(), tick);
        assert!(tick < ag.len());
        // With the safety checks on, the same test is stopped by one of them, and sooner.
        c.rig.envelope.enabled = true;
        c.health.enabled = true;
        let safe = run(&c, &ag);
        let Outcome::Tripped(t) = safe.outcome else {
            panic!("no trip: {:?}", safe.outcome)
        };
        assert!((t.tick as usize) < tick, "{t} after divergence at {tick}");
        assert_eq!(safe.samples.len(), t.tick as usize);
    }

    #[test]
    fn the_paper_cases_run_clear_of_every_safety_check() {
        let mut c = paper();
        let ag = ground_motion(&c).unwrap();
        for kind in [
            CompensatorKind::None,
            CompensatorKind::Iff,
            CompensatorKind::Ambc,
        ] {
            for plus in [false, true] {
                c.compensator.kind = kind;
                c.enable_force_tracking(plus);
                let r = run(&c, &ag);
                assert_eq!(
                    r.outcome,
                    Outcome::Completed,
                    "{kind:?}, force tracking {plus}"
                );
            }
        }
    }
}
