//! The loop of the test's only clock (plant-sim), the stage skeleton's counterpart of
//! [`crate::daemon::run_follower`] for the one daemon with a timer.
//!
//! Per tick k it wakes at its slot (or at once under free pacing), has the [`PlantStage`] read the
//! rig and publishes the measurement y_k, waits for the command x_c,k and hands it to the rig over
//! [k, k+1). It owns the schedule, counts late and skipped ticks, and measures the ring. The rig is
//! armed before the ring starts and disarmed whatever ends the test; whatever ends it, the command
//! first ramps to a safe hold, and the stop goes round the ring after the report is on disk.

use crate::daemon::{Daemon, Outputs, Telemetry, final_state};
use crate::error::{DaemonError, PeerCause};
use crate::ipc::{
    CommandMsg, Header, Kind, MeasurementMsg, Receiver, Role, Sender, StopReason, TARGET,
    TargetMsg, TelemetryMsg,
};
use crate::realtime::{now_ns, sleep_until_ns};
use crate::report::{ClockReport, ClockTiming, SafeHold};
use crate::timing::{Latency, Misses};
use rths_model::config::{Overrun, Pacing};
use rths_model::rig::{Command, Rig, RigFault};
use rths_model::safety::{Ramp, TestState, Trip};
use rths_model::tick::stages::{PlantStage, Stop, late};
use std::time::Duration;

/// The target of the clock's log lines: plant-sim's own, as when this loop was in its binary, so
/// that log filters (`RUST_LOG=rths_plant_sim=...`) and readers of its log see the same lines.
const LOG: &str = "rths_plant_sim";

/// Longest single wait for a command, so that a stop signal is seen while a peer is slow.
const SLICE_NS: u64 = 10_000_000;

/// The ports of the clock.
struct Ports {
    /// The measurements out, with telemetry and the loop's statistics.
    out: Outputs<MeasurementMsg>,
    command: Receiver<CommandMsg>,
    /// Only read when a command is missing, to tell which peer is silent.
    target: Receiver<TargetMsg>,
}

impl Ports {
    fn open(d: &Daemon) -> Result<Ports, DaemonError> {
        let measurement = Sender::open(&d.node, Role::PlantSim.output_service())?;
        let command = Receiver::open(&d.node, Role::PlantSim.upstream().output_service())?;
        let target = Receiver::open(&d.node, TARGET)?;
        Ok(Ports {
            out: Outputs::of(measurement, Telemetry::open(d)?),
            command,
            target,
        })
    }
}

/// The clock's view of the ring so far: wake-ups, ring closures and round trips, misses.
#[derive(Default)]
struct Timing {
    wake: Latency,
    ring: Latency,
    round_trip: Latency,
    misses: Misses,
}

impl Timing {
    /// The clock's fields of a telemetry message.
    #[inline]
    fn fill(&self, t: &mut TelemetryMsg) {
        let (w, g) = (self.wake.percentiles(), self.ring.percentiles());
        let m = &self.misses;
        t.late_ticks = m.late_ticks;
        t.skipped_ticks = m.skipped_ticks;
        t.max_consecutive_misses = m.max_consecutive_misses;
        t.wake_us = [w.p50, w.p99, w.p999, w.max];
        t.ring_us = [g.p50, g.p99, g.p999, g.max];
        t.wake_hist = self.wake.buckets();
        t.ring_hist = self.ring.buckets();
    }
}

/// The tick slots of the wall clock: t0 + slot · period under realtime pacing; under free pacing a
/// tick's slot is its wake-up.
struct Schedule {
    t0: u64,
    period: u64,
    /// The current slot, counting skipped ones.
    slot: u64,
    realtime: bool,
}

impl Schedule {
    /// Wakes at the current slot and returns it with the wake-up time, ns; a wake-up later than a
    /// whole period skips slots (counted in `timing`) and re-anchors.
    #[inline]
    fn wake(&mut self, timing: &mut Timing) -> (u64, u64) {
        if self.realtime {
            sleep_until_ns(self.next_slot_ns());
        }
        let t_wake = now_ns();
        let (t_slot, skipped) = self.land(t_wake);
        if self.realtime {
            timing.misses.skipped_ticks += skipped;
            timing.wake.record_ns(t_wake - t_slot);
        }
        (t_slot, t_wake)
    }

    /// The slot a wake-up at `t_wake` (not before the current slot) lands in, and how many whole
    /// slots it skipped: under realtime pacing the current slot re-anchored past the skipped ones,
    /// under free pacing the wake-up itself and none.
    #[inline]
    fn land(&mut self, t_wake: u64) -> (u64, u64) {
        if !self.realtime {
            return (t_wake, 0);
        }
        let t_slot = self.next_slot_ns();
        let behind = (t_wake - t_slot) / self.period;
        self.slot += behind;
        (t_slot + behind * self.period, behind)
    }

    /// Whether a tick of the slot starting at `t_slot` that closed at `t_closed` is late: closed
    /// after its slot ended, under realtime pacing (free pacing has no late ticks).
    #[inline]
    fn late(&self, t_slot: u64, t_closed: u64) -> bool {
        self.realtime && t_closed > t_slot + self.period
    }

    /// The start of the current slot, ns.
    #[inline]
    fn next_slot_ns(&self) -> u64 {
        self.t0 + self.slot * self.period
    }
}

/// How the test is ending, as the loop finds out.
struct End {
    reason: StopReason,
    /// The daemon blamed by the stop that came round, or by this one's failure.
    culprit: Option<Role>,
    failure: Option<DaemonError>,
    trip: Option<Trip>,
}

/// When the clock last saw a command, and when it next asks which peers died.
struct Watch {
    last_command_ns: u64,
    next_dead_check: u64,
}

/// The limits of a wait for a command, from the config.
struct Limits {
    input_timeout: u64,
    input_timeout_s: f64,
    /// Realtime pacing that holds or aborts on a miss: a command waits until the next slot only.
    bounded_wait: bool,
}

/// The clock's loop around `plant`, from arming the rig to disarming it: the start barrier, the
/// ticks, the safe hold, the report and the stop that goes round the ring.
pub fn run_clock(d: &Daemon, plant: &mut PlantStage) -> Result<(), DaemonError> {
    let mut ports = Ports::open(d)?;
    let rig = plant.rig().name();
    let rig_failed = |fault| DaemonError::Rig {
        rig,
        tick: None,
        fault,
    };
    plant.rig_mut().arm().map_err(rig_failed)?;
    let result = tick_loop(d, &mut ports, plant);
    plant.rig_mut().disarm();
    result
}

/// Sends probes round the ring until `rounds` came back, or names the peer that is missing.
fn start_barrier(d: &Daemon, ports: &Ports) -> Result<(), DaemonError> {
    let deadline = now_ns() + d.start_timeout().as_nanos() as u64;
    let rounds = u64::from(d.config.realtime.warmup_rounds.max(1));
    let mut seq = 0;
    while seq < rounds {
        ports.out.tx.update_connections()?;
        ports.out.probe(d, seq)?;
        while let Some(c) = ports
            .command
            .recv_timeout(Duration::from_millis(if seq == 0 { 20 } else { 200 }))?
        {
            if c.header.is(Kind::Probe) && c.header.tick == seq {
                d.check_hash(Role::Controller, c.header.config_hash)?;
                seq += 1;
                break;
            }
        }
        if d.interrupted() {
            return Err(DaemonError::Interrupted);
        }
        if now_ns() > deadline {
            let missing = if ports.out.tx.subscribers() == 0 {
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
                    seconds: d.config.realtime.start_timeout_s,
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

/// Waits for command k: until the slot's `deadline` under a bounded wait, else until the input
/// timeout. None if it did not come: a stop, a failure or a signal is in `end`; with none of them
/// the command missed its slot.
#[inline]
fn wait_command(
    d: &Daemon,
    ports: &Ports,
    k: u64,
    deadline: u64,
    limits: &Limits,
    watch: &mut Watch,
    end: &mut End,
) -> Result<Option<CommandMsg>, DaemonError> {
    // The timeout is judged after a look at the input: a clock that was itself stopped a while
    // finds the command waiting rather than blaming a peer.
    let mut looked = false;
    loop {
        let now = now_ns();
        if looked && now - watch.last_command_ns > limits.input_timeout {
            let culprit = silent_peer(ports, k);
            end.failure = Some(DaemonError::Peer {
                reporter: Role::PlantSim,
                culprit: Some(culprit),
                cause: PeerCause::Silent {
                    seconds: limits.input_timeout_s,
                    tick: k,
                },
            });
            return Ok(None);
        }
        let limit = if limits.bounded_wait {
            deadline.saturating_sub(now)
        } else {
            limits.input_timeout
        };
        let slice = limit.min(limits.input_timeout).min(SLICE_NS);
        match ports.command.recv_timeout(Duration::from_nanos(slice))? {
            Some(c) if c.header.is(Kind::Data) && c.header.tick == k => return Ok(Some(c)),
            Some(c) if c.header.is(Kind::Stop) => {
                end.reason = StopReason::from_code(c.header.reason);
                end.culprit = c.header.culprit();
                return Ok(None);
            }
            Some(_) => continue, // a stale command of an earlier tick, or a leftover probe
            None => {
                looked = true;
                let now = now_ns();
                // No command for a whole slice: a peer that died is named now, not at the timeout.
                if now - watch.last_command_ns > SLICE_NS && now >= watch.next_dead_check {
                    watch.next_dead_check = now + SLICE_NS;
                    if let Some(dead) = d.dead_peer() {
                        end.failure = Some(DaemonError::Peer {
                            reporter: Role::PlantSim,
                            culprit: Some(dead),
                            cause: PeerCause::Died { tick: k },
                        });
                        return Ok(None);
                    }
                }
                if limits.bounded_wait && now >= deadline {
                    return Ok(None);
                }
                if d.interrupted() {
                    end.reason = StopReason::Interrupted;
                    return Ok(None);
                }
            }
        }
    }
}

/// The 4096 Hz loop: from the start barrier to the stop message.
fn tick_loop(d: &Daemon, ports: &mut Ports, plant: &mut PlantStage) -> Result<(), DaemonError> {
    let mut timing = Timing::default();
    let mut last_x_p = 0.0;
    let rt = d.realtime_setup();
    let r = &d.config.realtime;
    let period = (1e9 / d.config.test.fs_hz).round() as u64;
    let ticks = d.ticks() as u64;
    let limits = Limits {
        input_timeout: d.input_timeout().as_nanos() as u64,
        input_timeout_s: r.input_timeout_s,
        bounded_wait: r.pacing == Pacing::Realtime && r.overrun != Overrun::Wait,
    };
    tracing::info!(
        target: LOG,
        ticks,
        pacing = ?r.pacing,
        overrun = ?r.overrun,
        "waiting for the ring"
    );
    ports
        .out
        .send_telemetry(TestState::RampIn, 0, |t| timing.fill(t));
    start_barrier(d, ports)?;
    tracing::info!(target: LOG, "ring closed, ticking");

    let t0 = now_ns();
    let mut schedule = Schedule {
        t0,
        period,
        slot: 0,
        realtime: r.pacing == Pacing::Realtime,
    };
    let mut last_command = Command::default();
    let mut watch = Watch {
        last_command_ns: t0,
        next_dead_check: 0,
    };
    let mut end = End {
        reason: StopReason::Completed,
        culprit: None,
        failure: None,
        trip: None,
    };
    let rig_name = plant.rig().name();
    let rig_failed = |tick, fault: RigFault| DaemonError::Rig {
        rig: rig_name,
        tick: Some(tick),
        fault,
    };
    // How the last tick's command was applied, told with the next measurement.
    let mut late_code = late::ON_TIME;
    // Ticks up to the last one the controller commanded (holds after it do not count).
    let mut commanded: u64 = 0;
    let mut k: u64 = 0;
    while k < ticks {
        let (t_slot, t_wake) = schedule.wake(&mut timing);
        if d.interrupted() {
            end.reason = StopReason::Interrupted;
            break;
        }
        let reading = match plant.measure(k) {
            Ok(r) => r,
            Err(Stop::Tripped(t)) => {
                end.trip = Some(t);
                break;
            }
            Err(Stop::Rig(e)) => {
                end.failure = Some(rig_failed(k, e));
                break;
            }
            Err(Stop::Diverged) => unreachable!("the plant stage never diverges"),
        };
        last_x_p = reading.measurement.x_p;
        let header = Header::new(Kind::Data, k, d.hash);
        let compute_measure = now_ns() - t_wake;
        ports
            .out
            .tx
            .send(MeasurementMsg::of(header, &reading, late_code))?;

        let deadline = t_slot + period;
        let command = wait_command(d, ports, k, deadline, &limits, &mut watch, &mut end)?;
        let t_closed = now_ns();
        let late = schedule.late(t_slot, t_closed);
        let applied = match command {
            Some(c) => {
                watch.last_command_ns = t_closed;
                let t0_apply = now_ns();
                last_command = c.command();
                let applied = plant.apply(&last_command);
                if let Err(Stop::Tripped(t)) = applied {
                    end.trip = Some(t);
                    break;
                }
                commanded = k + 1;
                ports.out.tick(k, compute_measure + (now_ns() - t0_apply));
                timing.ring.record_ns(t_closed - t_slot);
                timing.round_trip.record_ns(t_closed - header.sent_ns);
                timing.misses.tick(late);
                late_code = if late { late::LATE } else { late::ON_TIME };
                applied
            }
            None if end.failure.is_none()
                && end.reason == StopReason::Completed
                && limits.bounded_wait =>
            {
                // Hold: the command missed its slot; the rig keeps the last one.
                timing.misses.tick(true);
                late_code = late::HELD;
                last_command.tick = k;
                plant.hold(&last_command)
            }
            None => break,
        };
        if let Err(Stop::Rig(e)) = applied {
            end.failure = Some(rig_failed(k, e));
            k += 1;
            break;
        }
        if r.overrun == Overrun::Abort
            && timing.misses.consecutive >= u64::from(r.abort_after_misses)
        {
            end.reason = StopReason::Overrun;
            k += 1;
            break;
        }
        d.inject_fault(k);
        if ports.out.telemetry.due(k) {
            ports
                .out
                .send_telemetry(TestState::Running, k, |t| timing.fill(t));
        }
        k += 1;
        schedule.slot += 1;
    }
    let wall = (now_ns() - t0) as f64 / 1e9;
    let End {
        mut reason,
        culprit: mut stop_culprit,
        mut failure,
        trip,
    } = end;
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
        tracing::error!(target: LOG, %t, "envelope left: latched");
        failure = Some(DaemonError::Envelope(t));
    }
    // Whatever ended the test, the command ramps from the last one to where the piston is, and holds.
    let state = if reason.is_fault() {
        TestState::Abort
    } else {
        TestState::RampOut
    };
    ports.out.send_telemetry(state, k, |t| timing.fill(t));
    let hold = safe_hold(
        d,
        plant.rig_mut(),
        k,
        &last_command,
        last_x_p,
        schedule.next_slot_ns(),
        period,
    );
    let mut report = ports.out.report(d, k, reason, &rt, failure.as_ref());
    report.safe_hold = Some(hold);
    let misses = &timing.misses;
    report.clock = Some(ClockReport {
        timing: ClockTiming {
            expected_ticks: if schedule.realtime {
                schedule.slot.min(k + misses.skipped_ticks)
            } else {
                k
            },
            late_ticks: misses.late_ticks,
            skipped_ticks: misses.skipped_ticks,
            max_consecutive_misses: misses.max_consecutive_misses,
            wake_us: timing.wake.percentiles(),
            ring_us: timing.ring.percentiles(),
            round_trip_us: timing.round_trip.percentiles(),
            rig_round_trip_us: plant.rig().round_trip_us(),
            rig_refused_datagrams: plant.rig().refused_datagrams(),
            rig_lost_readings: plant.rig().lost_readings().map(|l| l.total),
            rig_longest_lost_run: plant.rig().lost_readings().map(|l| l.longest_run),
        },
        rig: plant.rig().name().into(),
        wall_time_s: wall,
        commanded_ticks: Some(commanded),
    });
    // The report is on disk before the stop goes round, so the controller can merge it; one that
    // cannot be written (a full disk) fails plant-sim after the stop went round.
    let report_error = d.write_report(&report).err();
    ports
        .out
        .send_telemetry(final_state(reason), k, |t| timing.fill(t));
    ports.out.stop(d, k, reason, stop_culprit)?;
    if let Some(n) = plant.rig().refused_datagrams() {
        tracing::info!(target: LOG, refused = n, "rig datagrams refused as not this test's own");
    }
    tracing::info!(
        target: LOG,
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
    d: &Daemon,
    rig: &mut dyn Rig,
    k: u64,
    last: &Command,
    hold: f64,
    next_slot: u64,
    period: u64,
) -> SafeHold {
    let from = last.x_c;
    let c = &d.config;
    let t_start = now_ns();
    let ticks = (c.rig.envelope.ramp_s * c.test.fs_hz).round().max(1.0) as u64;
    let (mut ramp, mut force) = (
        Ramp::new(from, hold, ticks),
        Ramp::new(last.f_t, 0.0, ticks),
    );
    // The ramp needs its commands through, not its readings: lost readings are passed over, up to
    // one more in a row than the test tolerates (the one a rig timeout stopped the test on
    // included), so that a dead target ends the ramp after a few timeouts rather than 1024.
    let tolerated = u64::from(c.rig.udp.max_lost_ticks) + 1;
    let (mut n, mut lost_run) = (0, 0);
    let mut failure = None;
    loop {
        if c.realtime.pacing == Pacing::Realtime {
            sleep_until_ns(next_slot + n * period);
        }
        let (x_c, f_t) = (ramp.step().0, force.step().0);
        let tick = k + n;
        match rig.measure(tick) {
            Ok(_) => lost_run = 0,
            Err(RigFault::Timeout { .. }) if lost_run < tolerated => lost_run += 1,
            Err(e) => {
                failure = Some(e.to_string());
                break;
            }
        }
        if let Err(e) = rig.apply(&Command { tick, x_c, f_t }) {
            failure = Some(e.to_string());
            break;
        }
        n += 1;
        if n >= ticks {
            break;
        }
    }
    let complete = n >= ticks;
    if !complete {
        tracing::error!(
            target: LOG,
            applied = n,
            planned = ticks,
            failure = failure.as_deref().unwrap_or("?"),
            "the ramp to the safe hold did not complete: the rig may not be at the hold"
        );
    }
    SafeHold {
        from_tick: k,
        ramp_ticks: n,
        from_mm: from,
        hold_mm: hold,
        seconds: (now_ns() - t_start) as f64 / 1e9,
        planned_ticks: ticks,
        complete,
        failure,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A schedule from t0 = 1000 ns with a 100 ns period.
    fn schedule(realtime: bool) -> Schedule {
        Schedule {
            t0: 1000,
            period: 100,
            slot: 0,
            realtime,
        }
    }

    #[test]
    fn a_wake_up_within_its_slot_stays_in_it_and_skips_nothing() {
        let mut s = schedule(true);
        assert_eq!(s.land(1000), (1000, 0));
        assert_eq!(s.land(1099), (1000, 0));
        assert_eq!(s.slot, 0);
        s.slot += 1;
        assert_eq!(s.next_slot_ns(), 1100);
        assert_eq!(s.land(1150), (1100, 0));
    }

    #[test]
    fn a_wake_up_late_by_whole_periods_skips_them_and_re_anchors() {
        let mut s = schedule(true);
        // Slot 0 starts at 1000; a wake-up at 1350 is in slot 3: slots 0, 1 and 2 are skipped.
        assert_eq!(s.land(1350), (1300, 3));
        assert_eq!(s.slot, 3);
        // Exactly one period late: one slot skipped, on its start.
        let mut s = schedule(true);
        assert_eq!(s.land(1100), (1100, 1));
        s.slot += 1;
        assert_eq!(s.next_slot_ns(), 1200);
    }

    #[test]
    fn under_free_pacing_a_slot_is_its_wake_up_and_none_is_skipped() {
        let mut s = schedule(false);
        assert_eq!(s.land(5000), (5000, 0));
        assert_eq!(s.slot, 0);
        assert!(!s.late(5000, 1_000_000));
    }

    #[test]
    fn a_tick_is_late_only_when_it_closes_after_its_slot_ends() {
        let s = schedule(true);
        assert!(!s.late(1000, 1050));
        assert!(!s.late(1000, 1100), "closing at the slot's end is on time");
        assert!(s.late(1000, 1101));
        assert!(s.late(1300, 1401));
        assert!(!s.late(1300, 1399));
    }
}
