//! The three stages of a tick, each a struct with its own state and a `tick`:
//!
//! 1. [`PlantStage::measure`]: the rig's sensors at tick k (checked against the envelope);
//! 2. [`SubstructureStage::tick`]: the target force f_t,k from the ground and the measurement, with the
//!    reference structure stepped beside it;
//! 3. [`ControlStage::tick`]: the command x_c,k (checked against the divergence bound and the health
//!    checks);
//! 4. [`PlantStage::apply`]: the command checked against the envelope and held by the rig over [k, k+1).
//!
//! The three daemons each step one of them, and [`crate::tick::virtual_test::VirtualTest`] steps all three in
//! this order: the offline run and the run through the daemons are the same code, tick for tick.

use crate::config::Config;
use crate::control::{Control, ControlLaw, within_bound};
use crate::rig::{Command, Measurement, Reading, Rig, RigFault};
use crate::safety::{Envelope, Trip};
use crate::structure::ReferenceSimulation;
use crate::substructure::{DisplacementSubstructure, NumericalSubstructure, Target};

/// Why a stage could not complete its tick.
#[derive(Debug, Clone, PartialEq)]
pub enum Stop {
    /// A signal left the divergence bound.
    Diverged,
    /// The envelope or a health check tripped.
    Tripped(Trip),
    /// The rig failed.
    Rig(RigFault),
}

/// The plant: the rig the config names behind the envelope, and the test's injected sensor fault.
pub struct PlantStage {
    rig: Box<dyn Rig>,
    envelope: Option<Envelope>,
    nan_at_tick: Option<u64>,
}

impl PlantStage {
    /// The plant stage of a config around `rig` (not armed yet).
    pub fn new(c: &Config, rig: Box<dyn Rig>) -> Self {
        PlantStage {
            rig,
            envelope: c
                .rig
                .envelope
                .enabled
                .then(|| Envelope::new(&c.rig.envelope, c.test.fs_hz)),
            nan_at_tick: c.faults.nan_at_tick,
        }
    }

    /// The rig behind the stage.
    pub fn rig(&self) -> &dyn Rig {
        self.rig.as_ref()
    }

    /// The rig behind the stage, to arm, disarm or ramp it outside the ticks.
    pub fn rig_mut(&mut self) -> &mut dyn Rig {
        self.rig.as_mut()
    }

    /// The sensors at tick `k`, checked against the envelope.
    #[inline]
    pub fn measure(&mut self, k: u64) -> Result<Reading, Stop> {
        let mut reading = self.rig.measure(k).map_err(Stop::Rig)?;
        if self.nan_at_tick == Some(k) {
            reading.measurement.f_m = f64::NAN; // an injected sensor fault
        }
        if let Some(e) = &mut self.envelope {
            e.check_measurement(k, &reading.measurement)
                .map_err(Stop::Tripped)?;
        }
        Ok(reading)
    }

    /// The command of its tick, checked against the envelope, then held by the rig over [k, k+1).
    #[inline]
    pub fn apply(&mut self, command: &Command) -> Result<(), Stop> {
        if let Some(e) = &self.envelope {
            e.check_command(command.tick, command.x_c)
                .map_err(Stop::Tripped)?;
        }
        self.rig.apply(command).map_err(Stop::Rig)
    }

    /// The previous command, held again because the new one missed its slot (already checked).
    #[inline]
    pub fn hold(&mut self, command: &Command) -> Result<(), Stop> {
        self.rig.apply(command).map_err(Stop::Rig)
    }
}

/// What the numerical substructure produced at a tick, with the measurement it was driven by.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TargetTick {
    /// Ground acceleration of the tick, mm/s².
    pub ag: f64,
    /// The target force and the substructure's boundary kinematics.
    pub target: Target,
    /// The reference structure's floor-1 displacement at the tick, mm.
    pub x1_ref: f64,
    /// The reference structure's specimen restoring force at the tick, kN (NaN when linear).
    pub f_r_ref: f64,
    /// The numerical substructure's displacements of the structure's DOFs 2 and 3 (1-based) at the
    /// tick, mm; NaN for a DOF the structure lacks, the interface DOF, or in the truncated form.
    pub floors: [f64; 2],
    /// The reference structure's displacements of the same DOFs at the tick, mm (NaN where
    /// `floors` is, so that the pairs always compare).
    pub floors_ref: [f64; 2],
    /// How the rig's command over the tick before this measurement was applied (0 on time, 1 late,
    /// 2 the previous command held); set by the clock, always 0 offline.
    pub late: u8,
    /// The reading the target was computed from.
    pub reading: Reading,
}

/// The structure's DOFs (0-based) whose displacements `samples.csv` carries beside floor 1: DOFs 2
/// and 3, floors 2-3 of the paper's building.
pub const FLOOR_DOFS: [usize; 2] = [1, 2];

/// Codes of [`TargetTick::late`].
pub mod late {
    /// The command arrived in its slot.
    pub const ON_TIME: u8 = 0;
    /// The command arrived after its slot and was applied when it came (`overrun = "wait"`).
    pub const LATE: u8 = 1;
    /// The command missed its slot; the rig held the previous one (`hold`, `abort`).
    pub const HELD: u8 = 2;
}

/// The numerical substructure of the config's partition.
// One per test, built once: boxing either variant would put an indirection into every tick.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Numerical {
    /// Every DOF but the interface, emitting the target force.
    Force(NumericalSubstructure),
    /// The structure less the specimen, emitting the target displacement.
    Displacement(DisplacementSubstructure),
}

/// The numerical substructure and the reference structure beside it.
#[derive(Debug, Clone)]
pub struct SubstructureStage {
    substructure: Numerical,
    reference: ReferenceSimulation,
}

impl SubstructureStage {
    /// The stage of a config, at rest.
    pub fn new(c: &Config) -> Self {
        SubstructureStage {
            substructure: if c.partition.is_displacement() {
                Numerical::Displacement(DisplacementSubstructure::new(c))
            } else {
                Numerical::Force(NumericalSubstructure::new(c))
            },
            reference: ReferenceSimulation::of_config(c),
        }
    }

    /// Tick k: the target (force or displacement) from ground acceleration `ag` and the specimen's
    /// measurement, then one step of both structures.
    #[inline]
    pub fn tick(&mut self, ag: f64, reading: &Reading) -> TargetTick {
        let m = &reading.measurement;
        // Both structures' states at tick k, read before they step over [k, k+1).
        let ns = &self.substructure;
        let floors = FLOOR_DOFS.map(|j| ns.floor(j));
        let floors_ref = FLOOR_DOFS.map(|j| match ns.shows(j) {
            true => self.reference.displacement(j),
            false => f64::NAN,
        });
        let target = match &mut self.substructure {
            Numerical::Force(ns) => ns.step(ag, m.x_e, m.v_e),
            Numerical::Displacement(ns) => ns.step(ag, m.f_m),
        };
        let x1_ref = self.reference.interface_displacement(ag);
        let f_r_ref = self.reference.restoring_force();
        self.reference.step(ag);
        TargetTick {
            ag,
            target,
            x1_ref,
            f_r_ref,
            floors,
            floors_ref,
            late: late::ON_TIME,
            reading: *reading,
        }
    }
}

impl Numerical {
    /// Whether DOF `j` is one of the numerical substructure's (not the interface, within the
    /// structure).
    #[inline]
    fn shows(&self, j: usize) -> bool {
        match self {
            Numerical::Force(ns) => j != ns.interface && j <= ns.dofs.len(),
            Numerical::Displacement(ns) => j != ns.interface && j < ns.dofs(),
        }
    }

    /// The substructure's displacement of DOF `j` at this tick, mm (NaN where it has none).
    #[inline]
    fn floor(&self, j: usize) -> f64 {
        match self {
            Numerical::Force(ns) => ns.displacement(j),
            Numerical::Displacement(ns) if self.shows(j) => ns.displacement(j),
            Numerical::Displacement(_) => f64::NAN,
        }
    }
}

/// The control stage: the control law (force to displacement, compensation) and the checks on the
/// command.
#[derive(Debug, Clone)]
pub struct ControlStage {
    law: ControlLaw,
    bound: f64,
}

impl ControlStage {
    /// The stage of a config running its compensator, at rest.
    pub fn new(c: &Config) -> Self {
        ControlStage {
            law: ControlLaw::new(c, c.compensator.kind),
            bound: c.test.divergence_bound_mm,
        }
    }

    /// Tick k: the command for the target, checked against the divergence bound and the health checks.
    #[inline]
    pub fn tick(&mut self, k: u64, t: &TargetTick) -> Result<Control, Stop> {
        let m: &Measurement = &t.reading.measurement;
        let cmd = self.law.step(&t.target, m);
        if !within_bound(self.bound, &cmd, m) {
            return Err(Stop::Diverged);
        }
        self.law
            .check(k, &cmd, m, t.target.f_t)
            .map_err(Stop::Tripped)?;
        Ok(cmd)
    }
}
