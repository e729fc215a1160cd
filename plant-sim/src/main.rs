//! `rths-plant-sim`: the host of the rig the config names (virtual, ideal, UDP target), and the
//! test's only clock.
//!
//! Per tick k it wakes at its slot (or at once under free pacing), reads the rig and publishes the
//! measurement y_k, waits for the command x_c,k and hands it to the rig over [k, k+1). It owns the
//! schedule, counts late and skipped ticks, and measures the ring. The rig is armed before the ring
//! starts and disarmed whatever ends the test.

use clap::Parser;
use rths_model::config::{Overrun, Pacing};
use rths_model::rig::{Command, Rig};
use rths_model::safety::{Ramp, TestState, Trip};
use rths_model::stages::{PlantStage, Stop, late};
use rths_runtime::daemon::{
    ClockReport, Daemon, DaemonArgs, LoopStats, SafeHold, Telemetry, main_of,
};
use rths_runtime::error::{DaemonError, PeerCause};
use rths_runtime::ipc::{
    CommandMsg, Header, Kind, MeasurementMsg, Receiver, RingMessage, Role, Sender, StopReason,
    TARGET, TargetMsg,
};
use rths_runtime::realtime::{CountingAllocator, now_ns, sleep_until_ns};
use rths_runtime::timing::{Latency, Misses};
use std::process::ExitCode;
use std::time::Duration;

/// Longest single wait for a command, so that a stop signal is seen while a peer is slow.
const SLICE_NS: u64 = 10_000_000;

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

/// The ports of the clock.
struct Ports {
    measurement: Sender<MeasurementMsg>,
    command: Receiver<CommandMsg>,
    /// Only read when a command is missing, to tell which peer is silent.
    target: Receiver<TargetMsg>,
    telemetry: Telemetry,
}

impl Ports {
    /// What the senders allocated inside iceoryx2 so far.
    fn ipc_allocations(&self) -> u64 {
        self.measurement.allocations() + self.telemetry.allocations()
    }
}

/// Sends probes round the ring until `rounds` came back, or names the peer that is missing.
fn start_barrier(stage: &Daemon, ports: &Ports) -> Result<(), DaemonError> {
    let deadline = now_ns() + stage.start_timeout().as_nanos() as u64;
    let rounds = u64::from(stage.config.realtime.warmup_rounds.max(1));
    let mut seq = 0;
    while seq < rounds {
        ports.measurement.update_connections()?;
        ports.measurement.send(MeasurementMsg::only(Header::new(
            Kind::Probe,
            seq,
            stage.hash,
        )))?;
        while let Some(c) = ports
            .command
            .recv_timeout(Duration::from_millis(if seq == 0 { 20 } else { 200 }))?
        {
            if c.header.is(Kind::Probe) && c.header.tick == seq {
                stage.check_hash(Role::Controller, c.header.config_hash)?;
                seq += 1;
                break;
            }
        }
        if stage.interrupted() {
            return Err(DaemonError::Interrupted);
        }
        if now_ns() > deadline {
            let missing = if ports.measurement.subscribers() == 0 {
                "numerical-substructure is not running (nobody subscribes to the measurements)"
            } else if ports.command.publishers() == 0 {
                "controller is not running (nobody publishes commands)"
            } else {
                "the ring does not close (a peer does not answer the start probes)"
            };
            return Err(DaemonError::Peer {
                reporter: Role::PlantSim,
                culprit: None,
                cause: PeerCause::NeverCame {
                    seconds: stage.config.realtime.start_timeout_s,
                    missing,
                },
            });
        }
    }
    Ok(())
}

/// Which peer is silent when the command of tick k does not come.
fn silent_peer(ports: &Ports, k: u64) -> Role {
    let mut target_seen = false;
    while let Ok(Some(t)) = ports.target.try_recv() {
        target_seen |= t.header.is(Kind::Data) && t.header.tick >= k;
    }
    if target_seen {
        Role::Controller
    } else {
        Role::NumericalSubstructure
    }
}

fn run(args: Args) -> Result<(), DaemonError> {
    let d = Daemon::load(Role::PlantSim, &args.daemon)?;
    let ports = Ports {
        measurement: Sender::open(&d.node, Role::PlantSim.output_service())?,
        command: Receiver::open(&d.node, Role::PlantSim.upstream().output_service())?,
        target: Receiver::open(&d.node, TARGET)?,
        telemetry: Telemetry::open(&d)?,
    };
    let c = &d.config;
    let rig_failed = |rig: &'static str| {
        move |fault| DaemonError::Rig {
            rig,
            tick: None,
            fault,
        }
    };
    let rig = rths_runtime::rigs::build(c).map_err(rig_failed(c.rig.kind.name()))?;
    let mut plant = PlantStage::new(c, rig);
    let name = plant.rig().name();
    plant.rig_mut().arm().map_err(rig_failed(name))?;
    let result = tick_loop(&d, &ports, &mut plant);
    plant.rig_mut().disarm();
    result
}

/// The 4096 Hz loop: from the start barrier to the stop message.
fn tick_loop(d: &Daemon, ports: &Ports, plant: &mut PlantStage) -> Result<(), DaemonError> {
    let (mut wake, mut ring, mut round_trip) = (Latency::new(), Latency::new(), Latency::new());
    let mut trip: Option<Trip> = None;
    let mut last_x_p = 0.0;
    let mut stats = LoopStats::default();
    let mut misses = Misses::default();
    let rt = d.realtime_setup();
    let r = &d.config.realtime;
    let period = (1e9 / d.config.test.fs_hz).round() as u64;
    let ticks = d.ticks() as u64;
    let input_timeout = d.input_timeout().as_nanos() as u64;
    let bounded_wait = r.pacing == Pacing::Realtime && r.overrun != Overrun::Wait;
    tracing::info!(ticks, pacing = ?r.pacing, overrun = ?r.overrun, "waiting for the ring");
    let telemetry =
        |state: TestState, k: u64, m: &Misses, wake: &Latency, ring: &Latency, s: &LoopStats| {
            let (w, g) = (wake.percentiles(), ring.percentiles());
            ports.telemetry.send(state, k, s, |t| {
                t.late_ticks = m.late_ticks;
                t.skipped_ticks = m.skipped_ticks;
                t.max_consecutive_misses = m.max_consecutive_misses;
                t.wake_us = [w.p50, w.p99, w.p999, w.max];
                t.ring_us = [g.p50, g.p99, g.p999, g.max];
                t.wake_hist = wake.buckets();
                t.ring_hist = ring.buckets();
            });
        };
    telemetry(TestState::RampIn, 0, &misses, &wake, &ring, &stats);
    start_barrier(d, ports)?;
    tracing::info!("ring closed, ticking");

    let t0 = now_ns();
    let mut slot: u64 = 0;
    let mut last_command = Command::default();
    let mut next_dead_check = 0;
    let mut stop_culprit = None;
    let mut last_command_ns = t0;
    let mut reason = StopReason::Completed;
    let mut failure = None;
    let rig_name = plant.rig().name();
    let rig_failed = |tick, fault| DaemonError::Rig {
        rig: rig_name,
        tick: Some(tick),
        fault,
    };
    // How the last tick's command was applied, told with the next measurement.
    let mut late_code = late::ON_TIME;
    let mut k: u64 = 0;
    while k < ticks {
        // Wake at this tick's slot; a wake-up later than a whole period skips slots and re-anchors.
        let mut t_slot = t0 + slot * period;
        if r.pacing == Pacing::Realtime {
            sleep_until_ns(t_slot);
        }
        let t_wake = now_ns();
        if r.pacing == Pacing::Realtime {
            let behind = (t_wake - t_slot) / period;
            if behind > 0 {
                misses.skipped_ticks += behind;
                slot += behind;
                t_slot += behind * period;
            }
            wake.record_ns(t_wake - t_slot);
        } else {
            t_slot = t_wake;
        }
        if d.interrupted() {
            reason = StopReason::Interrupted;
            break;
        }
        let reading = match plant.measure(k) {
            Ok(r) => r,
            Err(Stop::Tripped(t)) => {
                trip = Some(t);
                break;
            }
            Err(Stop::Rig(e)) => {
                failure = Some(rig_failed(k, e));
                break;
            }
            Err(Stop::Diverged) => unreachable!("the plant stage never diverges"),
        };
        last_x_p = reading.measurement.x_p;
        let header = Header::new(Kind::Data, k, d.hash);
        let compute_measure = now_ns() - t_wake;
        ports
            .measurement
            .send(MeasurementMsg::of(header, &reading, late_code))?;

        // Wait for command k: until the next slot under hold/abort, else until the input timeout.
        let deadline = t_slot + period;
        // The timeout is judged after a look at the input: a clock that was itself stopped a while
        // finds the command waiting rather than blaming a peer.
        let mut looked = false;
        let command = loop {
            let now = now_ns();
            if looked && now - last_command_ns > input_timeout {
                let culprit = silent_peer(ports, k);
                failure = Some(DaemonError::Peer {
                    reporter: Role::PlantSim,
                    culprit: Some(culprit),
                    cause: PeerCause::Silent {
                        seconds: r.input_timeout_s,
                        tick: k,
                    },
                });
                break None;
            }
            let limit = if bounded_wait {
                deadline.saturating_sub(now)
            } else {
                input_timeout
            };
            match ports
                .command
                .recv_timeout(Duration::from_nanos(limit.min(input_timeout).min(SLICE_NS)))?
            {
                Some(c) if c.header.is(Kind::Data) && c.header.tick == k => break Some(c),
                Some(c) if c.header.is(Kind::Stop) => {
                    reason = StopReason::from_code(c.header.reason);
                    stop_culprit = c.header.culprit();
                    break None;
                }
                Some(_) => continue, // a stale command of an earlier tick, or a leftover probe
                None => {
                    looked = true;
                    let now = now_ns();
                    // No command for a whole slice: a peer that died is named now, not at the timeout.
                    if now - last_command_ns > SLICE_NS && now >= next_dead_check {
                        next_dead_check = now + SLICE_NS;
                        if let Some(dead) = d.dead_peer() {
                            failure = Some(DaemonError::Peer {
                                reporter: Role::PlantSim,
                                culprit: Some(dead),
                                cause: PeerCause::Died { tick: k },
                            });
                            break None;
                        }
                    }
                    if bounded_wait && now >= deadline {
                        break None;
                    }
                    if d.interrupted() {
                        reason = StopReason::Interrupted;
                        break None;
                    }
                }
            }
        };
        let t_closed = now_ns();
        let late = r.pacing == Pacing::Realtime && t_closed > deadline;
        let applied = match command {
            Some(c) => {
                last_command_ns = t_closed;
                let t0_apply = now_ns();
                last_command = c.command();
                let applied = plant.apply(&last_command);
                if let Err(Stop::Tripped(t)) = applied {
                    trip = Some(t);
                    break;
                }
                stats.tick(
                    k,
                    compute_measure + (now_ns() - t0_apply),
                    ports.ipc_allocations(),
                );
                ring.record_ns(t_closed - t_slot);
                round_trip.record_ns(t_closed - header.sent_ns);
                misses.tick(late);
                late_code = if late { late::LATE } else { late::ON_TIME };
                applied
            }
            None if failure.is_none() && reason == StopReason::Completed && bounded_wait => {
                // Hold: the command missed its slot; the rig keeps the last one.
                misses.tick(true);
                late_code = late::HELD;
                last_command.tick = k;
                plant.hold(&last_command)
            }
            None => break,
        };
        if let Err(Stop::Rig(e)) = applied {
            failure = Some(rig_failed(k, e));
            k += 1;
            break;
        }
        if r.overrun == Overrun::Abort && misses.consecutive >= u64::from(r.abort_after_misses) {
            reason = StopReason::Overrun;
            k += 1;
            break;
        }
        d.inject_fault(k);
        if ports.telemetry.due(k) {
            telemetry(TestState::Running, k, &misses, &wake, &ring, &stats);
        }
        k += 1;
        slot += 1;
    }
    let wall = (now_ns() - t0) as f64 / 1e9;
    if reason == StopReason::PeerFailed && failure.is_none() {
        failure = Some(DaemonError::stopped_by(stop_culprit, Role::PlantSim));
    }
    if let Some(f) = &failure {
        reason = StopReason::PeerFailed;
        // A failure of plant-sim's own (its rig) blames plant-sim, so the others name it too.
        let own = (!matches!(f, DaemonError::Peer { .. })).then_some(Role::PlantSim);
        stop_culprit = stop_culprit.or(f.culprit()).or(own);
    }
    if let Some(t) = trip {
        reason = StopReason::EnvelopeTrip;
        tracing::error!(%t, "envelope left: latched");
        failure = Some(DaemonError::Envelope(t));
    }
    // Whatever ended the test, the command ramps from the last one to where the piston is, and holds.
    let state = if reason.is_fault() {
        TestState::Abort
    } else {
        TestState::RampOut
    };
    telemetry(state, k, &misses, &wake, &ring, &stats);
    let hold = safe_hold(
        d,
        plant.rig_mut(),
        k,
        &last_command,
        last_x_p,
        t0 + slot * period,
        period,
    );
    let ipc_allocations = ports.ipc_allocations();
    let mut report = stats.report(Role::PlantSim, k, reason, &rt, ipc_allocations);
    report.error = failure.as_ref().map(|e| e.to_string());
    report.safe_hold = Some(hold);
    report.clock = Some(ClockReport {
        expected_ticks: if r.pacing == Pacing::Realtime {
            slot.min(k + misses.skipped_ticks)
        } else {
            k
        },
        late_ticks: misses.late_ticks,
        skipped_ticks: misses.skipped_ticks,
        max_consecutive_misses: misses.max_consecutive_misses,
        wake_us: wake.percentiles(),
        ring_us: ring.percentiles(),
        round_trip_us: round_trip.percentiles(),
        rig: plant.rig().name().into(),
        rig_round_trip_us: plant.rig().round_trip_us(),
        rig_refused_datagrams: plant.rig().refused_datagrams(),
        wall_time_s: wall,
    });
    // The report is on disk before the stop goes round, so the controller can merge it; one that
    // cannot be written (a full disk) fails plant-sim after the stop went round.
    let report_error = d.write_report(&report).err();
    let final_state = if reason.is_fault() {
        TestState::Latched
    } else {
        TestState::Done
    };
    telemetry(final_state, k, &misses, &wake, &ring, &stats);
    ports.measurement.send(MeasurementMsg::only(
        Header::stop(k, reason, d.hash).blaming(stop_culprit),
    ))?;
    if let Some(n) = plant.rig().refused_datagrams() {
        tracing::info!(refused = n, "rig datagrams refused as not this test's own");
    }
    tracing::info!(
        ticks = k,
        reason = reason.name(),
        late = misses.late_ticks,
        skipped = misses.skipped_ticks,
        "stopped"
    );
    match (failure.or(report_error), reason) {
        (Some(e), _) => Err(e),
        (None, StopReason::Overrun) => Err(DaemonError::Overrun {
            misses: misses.consecutive,
            tick: k,
        }),
        _ => Ok(()),
    }
}

/// Ramps the command from the last one to the piston's last measured position `hold` (and a force
/// source's target force to zero) over the config's ramp time, on the clock's slots (realtime pacing)
/// from `next_slot`, and returns how it went. Readings taken meanwhile only move the rig; a rig that
/// fails during the ramp ends it where it is.
fn safe_hold(
    stage: &Daemon,
    rig: &mut dyn Rig,
    k: u64,
    last: &Command,
    hold: f64,
    next_slot: u64,
    period: u64,
) -> SafeHold {
    let from = last.x_c;
    let c = &stage.config;
    let t_start = now_ns();
    let ticks = (c.rig.envelope.ramp_s * c.test.fs_hz).round().max(1.0) as u64;
    let (mut ramp, mut force) = (
        Ramp::new(from, hold, ticks),
        Ramp::new(last.f_t, 0.0, ticks),
    );
    let mut n = 0;
    loop {
        if c.realtime.pacing == Pacing::Realtime {
            sleep_until_ns(next_slot + n * period);
        }
        let (x_c, f_t) = (ramp.step().0, force.step().0);
        let tick = k + n;
        let ok = rig.measure(tick).is_ok() && rig.apply(&Command { tick, x_c, f_t }).is_ok();
        n += 1;
        if !ok || n >= ticks {
            break;
        }
    }
    SafeHold {
        from_tick: k,
        ramp_ticks: n,
        from_mm: from,
        hold_mm: hold,
        seconds: (now_ns() - t_start) as f64 / 1e9,
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    main_of(Role::PlantSim, || run(args))
}
