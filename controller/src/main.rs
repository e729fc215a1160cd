//! `rths-controller`: turns the target force into the target displacement, compensates it (none, IFF,
//! AMBC) and sends the command; it also records the test, since it is the one stage that sees the
//! measurement, the target and the command of every tick.
//!
//! The loop, the recording and the summary are the runtime's [`run`]; the tick is the model's
//! [`ControlStage`].

use clap::Parser;
use rths_model::control::Control;
use rths_model::tick::stages::{ControlStage, Stop, TargetTick};
use rths_model::tick::virtual_test::Sample;
use rths_runtime::daemon::{Daemon, DaemonArgs, main_of};
use rths_runtime::error::DaemonError;
use rths_runtime::follower::{Follow, Follower};
use rths_runtime::ipc::{CommandMsg, RingMessage, Role, TargetMsg};
use rths_runtime::realtime::CountingAllocator;
use rths_runtime::tick_loop::run;
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Command line of the controller daemon.
#[derive(Parser)]
#[command(
    version,
    about = "RTHS controller: force to displacement through the nominal spring, then none / IFF / AMBC"
)]
struct Args {
    #[command(flatten)]
    daemon: DaemonArgs,
}

/// The controller stage, with this tick's input and output kept for the sample.
struct Controlling {
    stage: ControlStage,
    tick: TargetTick,
    last: Control,
}

impl Follower for Controlling {
    type In = TargetMsg;
    type Out = CommandMsg;
    const RECORDS: bool = true;

    #[inline]
    fn tick(&mut self, k: u64, t: &TargetMsg) -> Result<CommandMsg, Stop> {
        self.tick = t.tick();
        self.last = self.stage.tick(k, &self.tick)?;
        Ok(CommandMsg::of(*t.header(), &self.tick, &self.last))
    }

    #[inline]
    fn sample(&self) -> Sample {
        Sample::of(&self.tick, &self.last)
    }
}

fn run_controller(args: Args) -> Result<(), DaemonError> {
    let d = Daemon::load(Role::Controller, &args.daemon)?;
    let stage = Controlling {
        stage: ControlStage::new(&d.config),
        tick: TargetTick::default(),
        last: Control::default(),
    };
    run(&d, &mut Follow::new(stage))
}

fn main() -> ExitCode {
    let args = Args::parse();
    main_of(Role::Controller, || run_controller(args))
}
