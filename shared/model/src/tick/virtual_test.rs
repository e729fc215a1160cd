//! The virtual test in one process: tick by tick in the order the three daemons use
//! (measurement → numerical substructure → controller → rig), with the reference structure beside it.

use crate::config::Config;
use crate::control::Control;
use crate::error::InputError;
use crate::evaluation::metrics::{Accumulator, Metrics, TickSignals};
use crate::ground_motion::Record;
use crate::ground_motion::reading::GroundMotion;
use crate::rig::{Command, Rig, RigFault};
use crate::tick::stages::{ControlStage, PlantStage, SubstructureStage, TargetTick};
use crate::tick::virtual_rig;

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
    /// The numerical substructure's displacements of the structure's DOFs 2 and 3, mm (NaN where
    /// it has none: see [`crate::tick::stages::TargetTick::floors`]).
    pub floors: [f64; 2],
    /// The reference structure's displacements of the same DOFs, mm.
    pub floors_ref: [f64; 2],
    /// How the rig's command over the tick before this measurement was applied: 0 on time, 1 late
    /// (applied when it came), 2 held (the previous command kept); 0 offline.
    pub late: u8,
    /// True spring force (noise-free), kN; kept for SNR, not written.
    pub f_true: f64,
    /// The specimen's restoring force, kN (NaN where the rig does not model it).
    pub f_r: f64,
    /// The specimen's hysteretic displacement z, mm (NaN for a linear specimen).
    pub z: f64,
    /// The reference structure's specimen restoring force, kN, for the energy it dissipates; not
    /// written (NaN when linear).
    pub f_r_ref: f64,
}

impl Sample {
    /// The signals the criteria read.
    #[inline]
    pub fn signals(&self) -> TickSignals {
        TickSignals {
            x_t: self.x_t,
            x_p: self.x_p,
            f_t: self.f_t,
            f_m: self.f_m,
            f_true: self.f_true,
            x_e: self.x_e,
            x1_ref: self.x1_ref,
        }
    }

    /// The row of one tick from what its stages produced.
    #[inline]
    pub fn of(t: &TargetTick, cmd: &Control) -> Self {
        let (ag, target, m, x1_ref, f_true) = (
            t.ag,
            &t.target,
            &t.reading.measurement,
            t.x1_ref,
            t.reading.f_true,
        );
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
            floors: t.floors,
            floors_ref: t.floors_ref,
            late: t.late,
            f_true,
            f_r: t.reading.f_r,
            z: t.reading.z,
            f_r_ref: t.f_r_ref,
        }
    }
}

pub use crate::tick::ending::Ending;
pub use crate::tick::stages::Stop;

/// A finished run: its samples, criteria and how it ended.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The ticks that ran.
    pub samples: Vec<Sample>,
    /// Criteria over those ticks.
    pub metrics: Metrics,
    /// How it ended.
    pub outcome: Ending,
    /// Tick rate.
    pub fs_hz: f64,
    /// The rig's fault, when it ended the run.
    pub fault: Option<RigFault>,
}

/// Loads the config's ground motion onto the tick grid, every tick in memory (for studies).
pub fn ground_motion(c: &Config) -> Result<Vec<f64>, InputError> {
    Ok(ground_reader(c)?.collect())
}

/// The config's ground motion, read tick by tick as a test asks for it.
pub fn ground_reader(c: &Config) -> Result<GroundMotion, InputError> {
    Ok(ground_reader_checked(c)?.0)
}

/// [`ground_reader`], with the warning a record of implausible peak deserves (to be shown).
pub fn ground_reader_checked(c: &Config) -> Result<(GroundMotion, Option<String>), InputError> {
    let r = Record::load(&c.ground_motion.record, c.ground_motion.csv_units)?;
    let warning = r.implausible_pga(c.ground_motion.csv_units);
    let ground = GroundMotion::of_record(
        r,
        c.test.fs_hz,
        c.ground_motion.pga_fraction,
        c.test.duration_s,
        &c.ground_motion.reading,
    )?;
    Ok((ground, warning))
}

/// Every stage of a virtual test, ready to tick: the daemons' three stages in one process.
pub struct VirtualTest {
    /// The rig behind its envelope.
    pub plant: PlantStage,
    /// The numerical substructure and the reference structure.
    pub substructure: SubstructureStage,
    /// Force-to-displacement, compensation and the checks on the command.
    pub control: ControlStage,
}

impl VirtualTest {
    /// The stages of a config with the virtual rig of its partition, at rest.
    pub fn new(c: &Config) -> Self {
        Self::with_rig(c, virtual_rig(c))
    }

    /// The stages of a config around `rig`, at rest.
    pub fn with_rig(c: &Config, rig: Box<dyn Rig>) -> Self {
        VirtualTest {
            plant: PlantStage::new(c, rig),
            substructure: SubstructureStage::new(c),
            control: ControlStage::new(c),
        }
    }

    /// Tick `k` with ground acceleration `ag`: the three stages in the daemons' order.
    #[inline]
    pub fn tick(&mut self, k: u64, ag: f64) -> Result<Sample, Stop> {
        let reading = self.plant.measure(k)?;
        let t = self.substructure.tick(ag, &reading);
        let cmd = self.control.tick(k, &t)?;
        self.plant.apply(&Command {
            tick: k,
            x_c: cmd.x_c,
            f_t: t.target.f_t,
        })?;
        Ok(Sample::of(&t, &cmd))
    }
}

/// Runs a whole virtual test on the virtual rig of its partition over the ground motion `ag` (one
/// value per tick).
pub fn run(c: &Config, ag: &[f64]) -> RunResult {
    run_on(c, ag, virtual_rig(c))
}

/// Runs a whole test on `rig`: armed first, disarmed at the end, stopped at a divergence or a fault.
pub fn run_on(c: &Config, ag: &[f64], rig: Box<dyn Rig>) -> RunResult {
    let mut samples = Vec::with_capacity(ag.len());
    let (outcome, fault) = run_each(
        c,
        rig,
        ag.len(),
        |k| ag[k as usize],
        |s| {
            samples.push(*s);
            true
        },
    );
    let metrics = evaluate(&samples, c.test.fs_hz);
    RunResult {
        samples,
        metrics,
        outcome,
        fs_hz: c.test.fs_hz,
        fault,
    }
}

/// Runs a whole test of `ticks` on `rig`, the ground acceleration of tick k from `ag(k)`, handing each
/// tick's sample to `each` as it comes (which keeps nothing unless it wants to, and returns false to
/// stop the test there); armed first, disarmed at the end, stopped at a divergence or a fault.
pub fn run_each(
    c: &Config,
    rig: Box<dyn Rig>,
    ticks: usize,
    mut ag: impl FnMut(u64) -> f64,
    mut each: impl FnMut(&Sample) -> bool,
) -> (Ending, Option<RigFault>) {
    let mut test = VirtualTest::with_rig(c, rig);
    let mut outcome = Ending::Completed;
    let mut fault = test.plant.rig_mut().arm().err();
    if fault.is_some() {
        outcome = Ending::RigFault { tick: 0 };
    }
    if fault.is_none() {
        for k in 0..ticks {
            match test.tick(k as u64, ag(k as u64)) {
                Ok(s) => {
                    if !each(&s) {
                        break;
                    }
                }
                Err(stop) => {
                    outcome = Ending::of_stop(k as u64, &stop);
                    if let Stop::Rig(e) = stop {
                        fault = Some(e);
                    }
                    break;
                }
            }
        }
    }
    test.plant.rig_mut().disarm();
    (outcome, fault)
}

/// The criteria of a run's samples.
pub fn evaluate(samples: &[Sample], fs_hz: f64) -> Metrics {
    let mut criteria = Accumulator::new(fs_hz);
    for s in samples {
        criteria.add(&s.signals());
    }
    criteria.finish().metrics
}

impl Sample {
    /// The benchmark's signals of this sample: the measured displacement x_p against the target
    /// x_t, the substructure's floors 2-3 and the reference's floors 1-3.
    #[inline]
    pub fn benchmark(&self) -> crate::silva2020::BenchmarkSample {
        crate::silva2020::BenchmarkSample {
            measured: self.x_p,
            target: self.x_t,
            upper: self.floors,
            reference: [self.x1_ref, self.floors_ref[0], self.floors_ref[1]],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::CompensatorKind;
    use crate::config::tests_support::{benchmark, paper};

    /// J4 of the ideal rig (the specimen driven directly by f_t held over each tick), noise off.
    fn perfect_rig_j4(c: &Config) -> f64 {
        let mut c = c.clone();
        c.sensors.silence();
        c.compensator.kind = CompensatorKind::None; // the ideal rig ignores the command
        let ag = ground_motion(&c).unwrap();
        let r = run_on(&c, &ag, Box::new(crate::rig::IdealRig::new(&c)));
        assert_eq!(r.outcome, Ending::Completed);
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
        assert_eq!(r.outcome, Ending::Completed);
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
        let Ending::Diverged { tick } = r.outcome else {
            panic!("gains far above Γ* did not diverge")
        };
        let tick = tick as usize;
        assert_eq!(r.samples.len(), tick);
        assert!(tick < ag.len());
        // With the safety checks on, the same test is stopped by one of them, and sooner.
        c.rig.envelope.enabled = true;
        c.health.enabled = true;
        let safe = run(&c, &ag);
        let Some(t) = safe.outcome.trip() else {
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
                    Ending::Completed,
                    "{kind:?}, force tracking {plus}"
                );
            }
        }
    }

    /// A displacement-based run of building case `case` at `fs_hz`, noise and converters off, on the
    /// perfect rig or the benchmark's plant.
    fn quiet_displacement_run(
        case: u8,
        kind: CompensatorKind,
        ideal: bool,
        fs_hz: f64,
    ) -> RunResult {
        let mut c = benchmark(case);
        c.sensors.silence();
        c.sensors.dac.enabled = false;
        c.compensator.kind = kind;
        c.test.fs_hz = fs_hz;
        let ag = ground_motion(&c).unwrap();
        let rig = if ideal {
            crate::tick::ideal_rig(&c)
        } else {
            crate::tick::virtual_rig(&c)
        };
        run_on(&c, &ag, rig)
    }

    fn benchmark_criteria(r: &RunResult) -> crate::silva2020::Criteria {
        let mut acc = crate::silva2020::CriteriaAccumulator::new(r.fs_hz);
        for s in &r.samples {
            acc.push(&s.benchmark());
        }
        acc.criteria()
    }

    #[test]
    fn a_perfect_displacement_rig_tracks_the_reference_structure_closely() {
        let r = quiet_displacement_run(1, CompensatorKind::None, true, 4096.0);
        assert_eq!(r.outcome, Ending::Completed);
        let j = benchmark_criteria(&r);
        eprintln!("case 1, perfect rig at 4096 Hz: {j:?}");
        // The rig follows the command exactly a tick late (J1 one tick, J2 the tick's lag alone).
        assert!((j.j1_ms - 1000.0 / 4096.0).abs() < 1e-9, "{j:?}");
        assert!(j.j2_pct < 1.0, "{j:?}");
        // What remains is the coupling delay's negative damping (the force read ~1.5 ticks late on a
        // 5 % damped structure): about 2 % on every floor, and it halves with the tick.
        assert!(
            j.j4_floor1_nrms_pct < 2.5 && j.j6_pct < 2.5 && j.j7_pct < 2.5,
            "{j:?}"
        );
        let fine = benchmark_criteria(&quiet_displacement_run(
            1,
            CompensatorKind::None,
            true,
            8192.0,
        ));
        eprintln!("case 1, perfect rig at 8192 Hz: {fine:?}");
        let ratio = fine.j4_floor1_nrms_pct / j.j4_floor1_nrms_pct;
        assert!((0.4..0.6).contains(&ratio), "J4 ratio {ratio}");
    }

    #[test]
    fn the_benchmark_plant_lags_the_target_and_iff_removes_most_of_the_lag() {
        let none = quiet_displacement_run(1, CompensatorKind::Iff, false, 4096.0);
        assert_eq!(none.outcome, Ending::Completed);
        let iff = benchmark_criteria(&none);
        eprintln!("case 1, IFF, noise-free: {iff:?}");
        assert!(iff.j2_pct < 5.0 && iff.j4_floor1_nrms_pct < 5.0, "{iff:?}");
        // Uncompensated, the plant's ~12 ms lag (J1) is far beyond the perfect rig's tick.
        let mut c = benchmark(1);
        c.sensors.silence();
        c.compensator.kind = CompensatorKind::None;
        c.rig.envelope.enabled = false;
        c.health.enabled = false;
        let ag = ground_motion(&c).unwrap();
        let r = run(&c, &ag[..4096 * 9]);
        let j = benchmark_criteria(&r);
        assert!(j.j1_ms > 5.0 && j.j2_pct > 5.0 * iff.j2_pct, "{j:?}");
    }

    #[test]
    fn the_force_fed_back_is_the_measured_actuator_force_a_tick_late() {
        // Perfect rig, noise off: the substructure's target force (what the nominal specimen needs to
        // follow the target) and the force read a tick later agree.
        let r = quiet_displacement_run(1, CompensatorKind::None, true, 4096.0);
        let s = &r.samples;
        let worst = (100..s.len() - 1)
            .map(|k| (s[k + 1].f_m - s[k].f_t).abs())
            .fold(0.0, f64::max);
        let peak = s.iter().map(|s| s.f_t.abs()).fold(0.0, f64::max);
        eprintln!("f_m a tick later against f_t: worst {worst} kN of {peak} kN");
        // Only the rig's backward differences (velocity, acceleration) differ from the exact ones.
        assert!(peak > 0.5 && worst < 0.01 * peak, "{worst} of {peak}");
        assert!(s.iter().all(|s| s.x_p == s.x_e && s.kc.is_nan()));
    }
}
