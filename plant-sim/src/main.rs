//! `rths-plant-sim`: the host of the rig the config names (virtual, ideal, UDP target), and the
//! test's only clock.
//!
//! Per tick k it wakes at its slot (or at once under free pacing), reads the rig and publishes the
//! measurement y_k, waits for the command x_c,k and hands it to the rig over [k, k+1). The loop is
//! the runtime's [`run`], paced by the [`Clock`]; the tick is the model's [`PlantStage`].

use clap::Parser;
use rths_model::tick::stages::PlantStage;
use rths_runtime::clock::Clock;
use rths_runtime::daemon::{Daemon, DaemonArgs, main_of};
use rths_runtime::error::DaemonError;
use rths_runtime::ipc::Role;
use rths_runtime::realtime::CountingAllocator;
use rths_runtime::tick_loop::run;
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Command line of the plant daemon.
#[derive(Parser)]
#[command(
    version,
    about = "RTHS virtual rig and clock: servo-valve, actuator, piston, compliance spring, specimen"
)]
struct Args {
    #[command(flatten)]
    daemon: DaemonArgs,
}

fn run_plant(args: Args) -> Result<(), DaemonError> {
    let d = Daemon::load(Role::PlantSim, &args.daemon)?;
    let c = &d.config;
    let rig = rths_runtime::rigs::build(c).map_err(|fault| DaemonError::Rig {
        rig: c.rig.kind.name(),
        tick: None,
        fault,
    })?;
    let plant = PlantStage::new(c, rig);
    run(&d, &mut Clock::new(&d, plant)?)
}

fn main() -> ExitCode {
    let args = Args::parse();
    main_of(Role::PlantSim, || run_plant(args))
}
