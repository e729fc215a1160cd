//! `rths-plant-sim`: the host of the rig the config names (virtual, ideal, UDP target), and the
//! test's only clock.
//!
//! Per tick k it wakes at its slot (or at once under free pacing), reads the rig and publishes the
//! measurement y_k, waits for the command x_c,k and hands it to the rig over [k, k+1). It owns the
//! schedule, counts late and skipped ticks, and measures the ring. The rig is armed before the ring
//! starts and disarmed whatever ends the test.

use clap::Parser;
use rths::config::{Overrun, Pacing};
use rths::daemon::{ClockReport, DaemonArgs, DaemonError, LoopStats, SafeHold, Stage, main_of};
use rths::ipc::{
    COMMAND, CommandMsg, Header, Kind, MEASUREMENT, MeasurementMsg, Receiver, Role, Sender,
    StopReason, TARGET, TELEMETRY, TargetMsg, TelemetryMsg, node,
};
use rths::realtime::{CountingAllocator, now_ns, sleep_until_ns};
use rths::rig::{Rig, RigCommand};
use rths::safety::TestState;
use rths::safety::{Envelope, Ramp, Trip};
use rths::timing::{Latency, Misses};
use std::process::ExitCode;
use std::time::Duration;

/// Longest single wait for a command, so that a stop signal is seen while a peer is slow.
const SLICE_NS: u64 = 50_000_000;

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
    telemetry: Sender<TelemetryMsg>,
}

impl Ports {
    /// What the senders allocated inside iceoryx2 so far.
    fn ipc_allocations(&self) -> u64 {
        self.measurement.allocations() + self.telemetry.allocations()
    }
}

/// Sends probes round the ring until `rounds` came back, or names the peer that is missing.
fn start_barrier(stage: &Stage, ports: &Ports) -> Result<(), DaemonError> {
    let deadline = now_ns() + stage.start_timeout().as_nanos() as u64;
    let rounds = u64::from(stage.config.realtime.warmup_rounds.max(1));
    let mut seq = 0;
    while seq < rounds {
        ports.measurement.update_connections()?;
        ports.measurement.send(MeasurementMsg {
            header: Header::new(Kind::Probe, seq, stage.hash),
            ..Default::default()
        })?;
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
            return Err(DaemonError::Peer(format!(
                "start barrier: after {:.1} s, {missing}",
                stage.config.realtime.start_timeout_s
            )));
        }
    }
    Ok(())
}

/// Which peer is silent when the command of tick k does not come.
fn silent_peer(ports: &Ports, k: u64) -> &'static str {
    let mut target_seen = false;
    while let Ok(Some(t)) = ports.target.try_recv() {
        target_seen |= t.header.is(Kind::Data) && t.header.tick >= k;
    }
    if target_seen {
        "controller"
    } else {
        "numerical-substructure"
    }
}

fn run(args: Args) -> Result<(), DaemonError> {
    let stage = Stage::load(Role::PlantSim, &args.daemon)?;
    let node = node(Role::PlantSim.name(), &args.daemon.ipc_prefix)?;
    let ports = Ports {
        measurement: Sender::open(&node, MEASUREMENT)?,
        command: Receiver::open(&node, COMMAND)?,
        target: Receiver::open(&node, TARGET)?,
        telemetry: Sender::open(&node, TELEMETRY)?,
    };
    let mut rig = rths::rig::build(&stage.config)
        .map_err(|e| DaemonError::Peer(format!("rig {}: {e}", stage.config.rig.kind.name())))?;
    rig.arm()
        .map_err(|e| DaemonError::Peer(format!("rig {} failed to arm: {e}", rig.name())))?;
    let result = tick_loop(&stage, &ports, rig.as_mut());
    rig.disarm();
    result
}

/// The 4096 Hz loop: from the start barrier to the stop message.
fn tick_loop(stage: &Stage, ports: &Ports, rig: &mut dyn Rig) -> Result<(), DaemonError> {
    let (mut wake, mut ring, mut round_trip) = (Latency::new(), Latency::new(), Latency::new());
    let c = &stage.config;
    let mut envelope = c
        .rig
        .envelope
        .enabled
        .then(|| Envelope::new(&c.rig.envelope, c.test.fs_hz));
    let mut trip: Option<Trip> = None;
    let mut last_x_p = 0.0;
    let mut stats = LoopStats::default();
    let mut misses = Misses::default();
    let rt = stage.realtime_setup();
    let r = &stage.config.realtime;
    let period = (1e9 / stage.config.test.fs_hz).round() as u64;
    let ticks = stage.ticks() as u64;
    let telemetry_every = stage.telemetry_every();
    let input_timeout = stage.input_timeout().as_nanos() as u64;
    let bounded_wait = r.pacing == Pacing::Realtime && r.overrun != Overrun::Wait;
    tracing::info!(ticks, pacing = ?r.pacing, overrun = ?r.overrun, "waiting for the ring");
    let telemetry =
        |state: TestState, k: u64, m: &Misses, wake: &Latency, ring: &Latency, s: &LoopStats| {
            let (w, g) = (wake.percentiles(), ring.percentiles());
            let _ = ports.telemetry.send(TelemetryMsg {
                role: Role::PlantSim as u32,
                state: state as u32,
                tick: k,
                ticks_total: ticks,
                fs_hz: stage.config.test.fs_hz,
                late_ticks: m.late_ticks,
                skipped_ticks: m.skipped_ticks,
                max_consecutive_misses: m.max_consecutive_misses,
                wake_us: [w.p50, w.p99, w.p999, w.max],
                ring_us: [g.p50, g.p99, g.p999, g.max],
                compute_us: [s.last_compute_ns as f64 / 1e3, s.compute.max_us()],
                running_pct: [f64::NAN; 2],
                compute_hist: s.compute.buckets(),
                wake_hist: wake.buckets(),
                ring_hist: ring.buckets(),
            });
        };
    telemetry(TestState::RampIn, 0, &misses, &wake, &ring, &stats);
    start_barrier(stage, ports)?;
    tracing::info!("ring closed, ticking");

    let t0 = now_ns();
    let mut slot: u64 = 0;
    let mut last_command = RigCommand::default();
    let mut next_dead_check = 0;
    let mut stop_culprit = None;
    let mut last_command_ns = t0;
    let mut reason = StopReason::Completed;
    let mut failure = None;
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
        if stage.interrupted() {
            reason = StopReason::Interrupted;
            break;
        }
        let reading = match rig.measure(k) {
            Ok(r) => r,
            Err(e) => {
                failure = Some(DaemonError::Peer(format!(
                    "rig {} at tick {k}: {e}",
                    rig.name()
                )));
                break;
            }
        };
        let (mut m, f_true) = (reading.measurement, reading.f_true);
        if c.faults.nan_at_tick == Some(k) {
            m.f_m = f64::NAN; // an injected sensor fault
        }
        if let Some(e) = &mut envelope
            && let Err(t) = e.check_measurement(k, &m)
        {
            trip = Some(t);
            break;
        }
        last_x_p = m.x_p;
        let header = Header::new(Kind::Data, k, stage.hash);
        let compute_measure = now_ns() - t_wake;
        ports.measurement.send(MeasurementMsg {
            header,
            x_p: m.x_p,
            x_e: m.x_e,
            v_e: m.v_e,
            f_m: m.f_m,
            f_true,
        })?;

        // Wait for command k: until the next slot under hold/abort, else until the input timeout.
        let deadline = t_slot + period;
        let command = loop {
            let now = now_ns();
            if now - last_command_ns > input_timeout {
                failure = Some(DaemonError::Peer(format!(
                    "no command for tick {k} for {:.1} s: {} is silent",
                    r.input_timeout_s,
                    silent_peer(ports, k)
                )));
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
                    let now = now_ns();
                    // No command for a whole slice: a peer that died is named now, not at the timeout.
                    if now - last_command_ns > SLICE_NS && now >= next_dead_check {
                        next_dead_check = now + SLICE_NS;
                        if let Some(dead) = stage.dead_peer() {
                            failure = Some(DaemonError::Peer(format!(
                                "{dead} died (its process is gone, seen by iceoryx2) before the command of tick {k}"
                            )));
                            break None;
                        }
                    }
                    if bounded_wait && now >= deadline {
                        break None;
                    }
                    if stage.interrupted() {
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
                if let Some(e) = &envelope
                    && let Err(t) = e.check_command(k, c.x_c)
                {
                    trip = Some(t);
                    break;
                }
                let t0_apply = now_ns();
                last_command = RigCommand {
                    tick: k,
                    x_c: c.x_c,
                    f_t: c.f_t,
                };
                let applied = rig.apply(&last_command);
                stats.tick(
                    k,
                    compute_measure + (now_ns() - t0_apply),
                    ports.ipc_allocations(),
                );
                ring.record_ns(t_closed - t_slot);
                round_trip.record_ns(t_closed - header.sent_ns);
                misses.tick(late);
                applied
            }
            None if failure.is_none() && reason == StopReason::Completed && bounded_wait => {
                // Hold: the command missed its slot; the rig keeps the last one.
                misses.tick(true);
                last_command.tick = k;
                rig.apply(&last_command)
            }
            None => break,
        };
        if let Err(e) = applied {
            failure = Some(DaemonError::Peer(format!(
                "rig {} at tick {k}: {e}",
                rig.name()
            )));
            k += 1;
            break;
        }
        if r.overrun == Overrun::Abort && misses.consecutive >= u64::from(r.abort_after_misses) {
            reason = StopReason::Overrun;
            k += 1;
            break;
        }
        stage.inject_fault(k);
        if k.is_multiple_of(telemetry_every) {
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
        stop_culprit = stop_culprit.or(f.culprit());
    }
    if let Some(t) = &trip {
        reason = StopReason::EnvelopeTrip;
        tracing::error!(%t, "envelope left: latched");
        failure = Some(DaemonError::Envelope(format!(
            "the rig left its envelope: {t}; the command ramped to a safe hold"
        )));
    }
    // Whatever ended the test, the command ramps from the last one to where the piston is, and holds.
    let state = if reason.is_fault() {
        TestState::Abort
    } else {
        TestState::RampOut
    };
    telemetry(state, k, &misses, &wake, &ring, &stats);
    let hold = safe_hold(
        stage,
        rig,
        k,
        &last_command,
        last_x_p,
        t0 + slot * period,
        period,
    );
    let mut report = stats.report(Role::PlantSim, k, reason, &rt, ports.ipc_allocations());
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
        rig: rig.name(),
        rig_round_trip_us: rig.round_trip_us(),
        wall_time_s: wall,
    });
    // The report is on disk before the stop goes round, so the controller can merge it.
    stage.write_report(&report)?;
    let final_state = if reason.is_fault() {
        TestState::Latched
    } else {
        TestState::Done
    };
    telemetry(final_state, k, &misses, &wake, &ring, &stats);
    ports.measurement.send(MeasurementMsg {
        header: Header::stop(k, reason, stage.hash).blaming(stop_culprit),
        ..Default::default()
    })?;
    tracing::info!(
        ticks = k,
        reason = reason.name(),
        late = misses.late_ticks,
        skipped = misses.skipped_ticks,
        "stopped"
    );
    match (failure, reason) {
        (Some(e), _) => Err(e),
        (None, StopReason::Overrun) => Err(DaemonError::Overrun(format!(
            "{} consecutive late commands at tick {k}: test aborted",
            misses.consecutive
        ))),
        _ => Ok(()),
    }
}

/// Ramps the command from the last one to the piston's last measured position `hold` (and a force
/// source's target force to zero) over the config's ramp time, on the clock's slots (realtime pacing)
/// from `next_slot`, and returns how it went. Readings taken meanwhile only move the rig; a rig that
/// fails during the ramp ends it where it is.
fn safe_hold(
    stage: &Stage,
    rig: &mut dyn Rig,
    k: u64,
    last: &RigCommand,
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
        let ok = rig.measure(tick).is_ok() && rig.apply(&RigCommand { tick, x_c, f_t }).is_ok();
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
