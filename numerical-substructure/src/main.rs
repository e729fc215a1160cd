//! `rths-numerical-substructure`: the building's numerical DOFs, and the reference structure beside them.
//!
//! Per tick k it takes the measurement y_k, emits the target force f_t,k with the boundary kinematics,
//! and integrates one step. It has no timer: it blocks on its input.

use clap::Parser;
use rths::daemon::{DaemonArgs, DaemonError, Input, LoopStats, Stage, main_of};
use rths::ipc::{
    Header, Kind, MEASUREMENT, MeasurementMsg, Receiver, Role, Sender, StopReason, TARGET,
    TELEMETRY, TargetMsg, TelemetryMsg, node,
};
use rths::realtime::{CountingAllocator, now_ns};
use rths::safety::TestState;
use rths::structure::ReferenceSimulation;
use rths::substructure::NumericalSubstructure;
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Command line of the numerical-substructure daemon.
#[derive(Parser)]
#[command(
    version,
    about = "RTHS numerical substructure: every DOF but the interface, and the target-force rule"
)]
struct Args {
    #[command(flatten)]
    daemon: DaemonArgs,
}

fn run(args: Args) -> Result<(), DaemonError> {
    let stage = Stage::load(Role::NumericalSubstructure, &args.daemon)?;
    let c = &stage.config;
    let node = node(Role::NumericalSubstructure.name(), &args.daemon.ipc_prefix)?;
    let measurement: Receiver<MeasurementMsg> = Receiver::open(&node, MEASUREMENT)?;
    let target: Sender<TargetMsg> = Sender::open(&node, TARGET)?;
    let telemetry: Sender<TelemetryMsg> = Sender::open(&node, TELEMETRY)?;
    let mut ns = NumericalSubstructure::new(c);
    let mut reference = ReferenceSimulation::of_config(c);
    let mut stats = LoopStats::default();
    let rt = stage.realtime_setup();
    let ticks = stage.ticks() as u64;
    let every = stage.telemetry_every();
    let send_telemetry = |state: TestState, k: u64, s: &LoopStats| {
        let _ = telemetry.send(TelemetryMsg {
            role: Role::NumericalSubstructure as u32,
            state: state as u32,
            tick: k,
            ticks_total: ticks,
            fs_hz: c.test.fs_hz,
            compute_us: [s.last_compute_ns as f64 / 1e3, s.compute.max_us()],
            ..Default::default()
        });
    };
    send_telemetry(TestState::RampIn, 0, &stats);
    tracing::info!(ticks, "waiting for plant-sim");

    let mut k: u64 = 0;
    let mut stop_sent = false;
    let (reason, culprit) = loop {
        let probe = |seq| {
            Ok(target.send(TargetMsg {
                header: Header::new(Kind::Probe, seq, stage.hash),
                ..Default::default()
            })?)
        };
        let m = match stage.next_input(&measurement, Role::PlantSim, k, probe) {
            Ok(Input::Data(m)) => m,
            Ok(Input::Stop(reason, culprit)) => break (reason, culprit),
            Err(e) => {
                // The controller hears of it at once, not at its own timeout.
                let _ = target.send(TargetMsg {
                    header: Header::stop(k, StopReason::PeerFailed, stage.hash)
                        .blaming(e.culprit()),
                    ..Default::default()
                });
                send_telemetry(TestState::Latched, k, &stats);
                return Err(e);
            }
        };
        let t_recv = now_ns();
        if stage.interrupted() && !stop_sent {
            // Replace this tick's output by a stop; the plant ends the ring and we hear of it.
            target.send(TargetMsg {
                header: Header::stop(k, StopReason::Interrupted, stage.hash),
                ..Default::default()
            })?;
            stop_sent = true;
            continue;
        }
        let ag = stage.ground[k as usize];
        let t = ns.step(ag, m.x_e, m.v_e);
        let x1_ref = reference.interface_displacement(ag);
        reference.step(ag);
        let header = Header::new(Kind::Data, k, stage.hash);
        let t_ready = now_ns();
        stage.inject_fault(k);
        target.send(TargetMsg {
            header,
            ag,
            f_t: t.f_t,
            x_e: m.x_e,
            v_e: m.v_e,
            x_n: t.x_n,
            v_n: t.v_n,
            x1_ref,
        })?;
        stats.tick(
            k,
            t_ready - t_recv,
            target.allocations() + telemetry.allocations(),
        );
        if k.is_multiple_of(every) {
            send_telemetry(TestState::Running, k, &stats);
        }
        k += 1;
    };
    // The report is on disk before the stop goes on, so the controller can merge it.
    let report = stats.report(
        Role::NumericalSubstructure,
        k,
        reason,
        &rt,
        target.allocations() + telemetry.allocations(),
    );
    stage.write_report(&report)?;
    target.send(TargetMsg {
        header: Header::stop(k, reason, stage.hash).blaming(culprit),
        ..Default::default()
    })?;
    let state = if reason.is_fault() {
        TestState::Latched
    } else {
        TestState::Done
    };
    send_telemetry(state, k, &stats);
    tracing::info!(ticks = k, reason = reason.name(), "stopped");
    match reason {
        StopReason::PeerFailed => Err(DaemonError::stopped_by(
            culprit,
            Role::NumericalSubstructure,
        )),
        _ => Ok(()),
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    main_of(Role::NumericalSubstructure, || run(args))
}
