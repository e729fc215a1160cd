//! `rths-numerical-substructure`: floors 2-3 of the building, and the reference structure beside them.
//!
//! Per tick k it takes the measurement y_k, emits the target force f_t,k with the boundary kinematics,
//! and integrates one step. It has no timer: it blocks on its input. The loop is the runtime's
//! [`run`], paced by its input; the tick is the model's [`SubstructureStage`].

use clap::Parser;
use rths_model::ground_motion::reading::GroundMotion;
use rths_model::tick::stages::{Stop, SubstructureStage};
use rths_runtime::daemon::{Daemon, DaemonArgs, main_of};
use rths_runtime::error::DaemonError;
use rths_runtime::follower::{Follow, Follower};
use rths_runtime::ipc::{MeasurementMsg, RingMessage, Role, TargetMsg};
use rths_runtime::realtime::CountingAllocator;
use rths_runtime::tick_loop::run;
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Command line of the numerical-substructure daemon.
#[derive(Parser)]
#[command(
    version,
    about = "RTHS numerical substructure: stories 2-3 and the target-force rule"
)]
struct Args {
    #[command(flatten)]
    daemon: DaemonArgs,
}

/// The substructure stage and the ground motion it is driven by.
struct Substructure {
    stage: SubstructureStage,
    ground: GroundMotion,
}

impl Follower for Substructure {
    type In = MeasurementMsg;
    type Out = TargetMsg;

    #[inline]
    fn tick(&mut self, k: u64, m: &MeasurementMsg) -> Result<TargetMsg, Stop> {
        // The skeleton only hands over ticks of the record (a later one is a lost-tick error).
        let mut t = self.stage.tick(self.ground.at(k), &m.reading());
        t.late = m.late();
        Ok(TargetMsg::of(*m.header(), &t))
    }
}

fn run_substructure(args: Args) -> Result<(), DaemonError> {
    let mut d = Daemon::load(Role::NumericalSubstructure, &args.daemon)?;
    // Taken, not cloned: the record is held once (load keeps it for this role; read again if not).
    let ground = match d.ground.take() {
        Some(g) => g,
        None => rths_model::tick::virtual_test::ground_reader(&d.config)?,
    };
    let stage = Substructure {
        stage: SubstructureStage::new(&d.config),
        ground,
    };
    run(&d, &mut Follow::new(stage))
}

fn main() -> ExitCode {
    let args = Args::parse();
    main_of(Role::NumericalSubstructure, || run_substructure(args))
}
