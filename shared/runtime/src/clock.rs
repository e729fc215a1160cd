//! The pace of the test's only clock (plant-sim): the [`crate::tick_loop`] on the wall clock.
//!
//! Per tick k it wakes at its slot (or at once under free pacing), has the [`PlantStage`] read the
//! rig and publishes the measurement y_k, waits for the command x_c,k and hands it to the rig over
//! [k, k+1). It owns the schedule, counts late and skipped ticks, and measures the ring. The rig is
//! armed before the ring starts and disarmed whatever ends the test; whatever ends it, the command
//! first ramps to a safe hold, and the stop goes round the ring after the report is on disk.

use crate::daemon::Daemon;
use crate::error::{DaemonError, PeerCause};
use crate::ipc::{
    CommandMsg, Header, Kind, MeasurementMsg, Receiver, Role, StopReason, TARGET, TargetMsg,
    TelemetryMsg,
};
use crate::realtime::{now_ns, sleep_until_ns};
use crate::report::{ClockReport, ClockTiming, SafeHold, StageReport};
use crate::tick_loop::{Flow, LoopEnd, Pace, Ring};
use crate::timing::{Latency, Misses};
use rths_model::config::{Overrun, Pacing};
use rths_model::rig::{Command, Rig, RigFault};
use rths_model::safety::{Ramp, Trip};
use rths_model::tick::stages::{PlantStage, Stop, late};
use std::time::Duration;

/// The target of the clock's log lines: plant-sim's own, as when this loop was in its binary, so
/// that log filters (`RUST_LOG=rths_plant_sim=...`) and readers of its log see the same lines.
const LOG: &str = "rths_plant_sim";

/// Longest single wait for a command, so that a stop signal is seen while a peer is slow.
const SLICE_NS: u64 = 10_000_000;

/// The clock's view of the ring so far: wake-ups, ring closures and round trips, misses.
#[derive(Default)]
struct RingTiming {
    wake: Latency,
    ring: Latency,
    round_trip: Latency,
    misses: Misses,
}

impl RingTiming {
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
    fn wake(&mut self, timing: &mut RingTiming) -> (u64, u64) {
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

/// The ring as the clock sees it: the commands in, the measurements out.
type ClockRing = Ring<CommandMsg, MeasurementMsg>;

/// The pace of the test's only clock: the [`PlantStage`] ticked on the wall clock's slots.
pub struct Clock {
    plant: PlantStage,
    /// Only read when a command is missing, to tell which peer is silent.
    target: Receiver<TargetMsg>,
    timing: RingTiming,
    schedule: Schedule,
    limits: Limits,
    watch: Watch,
    /// The command the rig holds.
    last_command: Command,
    /// The piston's last measured position: where the safe hold holds.
    last_x_p: f64,
    /// How the last tick's command was applied, told with the next measurement.
    late_code: u8,
    /// Ticks up to the last one the controller commanded (holds after it do not count).
    commanded: u64,
    /// The envelope trip that ended the test, if one did.
    trip: Option<Trip>,
}

impl Clock {
    /// The clock of daemon `d` around `plant`.
    pub fn new(d: &Daemon, plant: PlantStage) -> Result<Clock, DaemonError> {
        let r = &d.config.realtime;
        let period = (1e9 / d.config.test.fs_hz).round() as u64;
        Ok(Clock {
            plant,
            target: Receiver::open(&d.node, TARGET)?,
            timing: RingTiming::default(),
            schedule: Schedule {
                t0: 0,
                period,
                slot: 0,
                realtime: r.pacing == Pacing::Realtime,
            },
            limits: Limits {
                input_timeout: d.input_timeout().as_nanos() as u64,
                input_timeout_s: r.input_timeout_s,
                bounded_wait: r.pacing == Pacing::Realtime && r.overrun != Overrun::Wait,
            },
            watch: Watch {
                last_command_ns: 0,
                next_dead_check: 0,
            },
            last_command: Command::default(),
            last_x_p: 0.0,
            late_code: late::ON_TIME,
            commanded: 0,
            trip: None,
        })
    }

    /// The rig's failure at tick `tick`.
    fn rig_failed(&self, tick: u64, fault: RigFault) -> DaemonError {
        DaemonError::Rig {
            rig: self.plant.rig().name(),
            tick: Some(tick),
            fault,
        }
    }
}

impl Pace for Clock {
    type In = CommandMsg;
    type Out = MeasurementMsg;

    fn arm(&mut self, _d: &Daemon) -> Result<(), DaemonError> {
        let rig = self.plant.rig().name();
        self.plant
            .rig_mut()
            .arm()
            .map_err(|fault| DaemonError::Rig {
                rig,
                tick: None,
                fault,
            })
    }

    fn disarm(&mut self) {
        self.plant.rig_mut().disarm();
    }

    fn start(&mut self, d: &Daemon, ring: &mut ClockRing) -> Result<(), DaemonError> {
        let r = &d.config.realtime;
        tracing::info!(
            target: LOG,
            ticks = d.ticks(),
            pacing = ?r.pacing,
            overrun = ?r.overrun,
            "waiting for the ring"
        );
        start_barrier(d, ring)?;
        tracing::info!(target: LOG, "ring closed, ticking");
        let t0 = now_ns();
        self.schedule.t0 = t0;
        self.watch.last_command_ns = t0;
        Ok(())
    }

    #[inline]
    fn tick(
        &mut self,
        d: &Daemon,
        ring: &mut ClockRing,
        k: u64,
        end: &mut LoopEnd,
    ) -> Result<Flow, DaemonError> {
        if k >= d.ticks() as u64 {
            return Ok(Flow::Stop);
        }
        let (t_slot, t_wake) = self.schedule.wake(&mut self.timing);
        if d.interrupted() {
            end.reason = StopReason::Interrupted;
            return Ok(Flow::Stop);
        }
        let reading = match self.plant.measure(k) {
            Ok(r) => r,
            Err(Stop::Tripped(t)) => {
                self.trip = Some(t);
                return Ok(Flow::Stop);
            }
            Err(Stop::Rig(e)) => {
                end.failure = Some(self.rig_failed(k, e));
                return Ok(Flow::Stop);
            }
            Err(Stop::Diverged) => unreachable!("the plant stage never diverges"),
        };
        self.last_x_p = reading.measurement.x_p;
        let header = Header::new(Kind::Data, k, d.hash);
        let compute_measure = now_ns() - t_wake;
        ring.out
            .tx
            .send(MeasurementMsg::of(header, &reading, self.late_code))?;

        let deadline = t_slot + self.schedule.period;
        let command = wait_command(
            d,
            ring,
            &self.target,
            k,
            deadline,
            &self.limits,
            &mut self.watch,
            end,
        )?;
        let t_closed = now_ns();
        let late = self.schedule.late(t_slot, t_closed);
        let applied = match command {
            Some(c) => {
                self.watch.last_command_ns = t_closed;
                let t0_apply = now_ns();
                self.last_command = c.command();
                let applied = self.plant.apply(&self.last_command);
                if let Err(Stop::Tripped(t)) = applied {
                    self.trip = Some(t);
                    return Ok(Flow::Stop);
                }
                self.commanded = k + 1;
                ring.out.tick(k, compute_measure + (now_ns() - t0_apply));
                let timing = &mut self.timing;
                timing.ring.record_ns(t_closed - t_slot);
                timing.round_trip.record_ns(t_closed - header.sent_ns);
                timing.misses.tick(late);
                self.late_code = if late { late::LATE } else { late::ON_TIME };
                applied
            }
            None if end.failure.is_none()
                && end.reason == StopReason::Completed
                && self.limits.bounded_wait =>
            {
                // Hold: the command missed its slot; the rig keeps the last one.
                self.timing.misses.tick(true);
                self.late_code = late::HELD;
                self.last_command.tick = k;
                self.plant.hold(&self.last_command)
            }
            None => return Ok(Flow::Stop),
        };
        if let Err(Stop::Rig(e)) = applied {
            end.failure = Some(self.rig_failed(k, e));
            return Ok(Flow::Last);
        }
        let r = &d.config.realtime;
        if r.overrun == Overrun::Abort
            && self.timing.misses.consecutive >= u64::from(r.abort_after_misses)
        {
            end.reason = StopReason::Overrun;
            return Ok(Flow::Last);
        }
        d.inject_fault(k);
        self.schedule.slot += 1;
        Ok(Flow::Next)
    }

    #[inline]
    fn telemetry(&self, m: &mut TelemetryMsg) {
        self.timing.fill(m);
    }

    fn conclude(&mut self, _d: &Daemon, end: &mut LoopEnd) {
        if end.reason == StopReason::PeerFailed && end.failure.is_none() {
            end.failure = Some(DaemonError::stopped_by(end.culprit, Role::PlantSim));
        }
        if let Some(f) = &end.failure {
            end.reason = StopReason::PeerFailed;
            // A failure of plant-sim's own (its rig) blames plant-sim, so the others name it too.
            let own = (!matches!(f, DaemonError::Peer { .. })).then_some(Role::PlantSim);
            end.culprit = end.culprit.or(f.culprit()).or(own);
        }
        if let Some(t) = self.trip {
            end.reason = StopReason::EnvelopeTrip;
            tracing::error!(target: LOG, %t, "envelope left: latched");
            end.failure = Some(DaemonError::Envelope(t));
        }
        if end.reason == StopReason::Overrun && end.failure.is_none() {
            end.overrun_misses = Some(self.timing.misses.consecutive);
        }
    }

    fn hold(&mut self, d: &Daemon, _ring: &mut ClockRing, end: &LoopEnd, report: &mut StageReport) {
        let k = end.ticks;
        report.safe_hold = Some(safe_hold(
            d,
            self.plant.rig_mut(),
            k,
            &self.last_command,
            self.last_x_p,
            self.schedule.next_slot_ns(),
            self.schedule.period,
        ));
        let (timing, misses, rig) = (&self.timing, &self.timing.misses, self.plant.rig());
        report.clock = Some(ClockReport {
            timing: ClockTiming {
                expected_ticks: if self.schedule.realtime {
                    self.schedule.slot.min(k + misses.skipped_ticks)
                } else {
                    k
                },
                late_ticks: misses.late_ticks,
                skipped_ticks: misses.skipped_ticks,
                max_consecutive_misses: misses.max_consecutive_misses,
                wake_us: timing.wake.percentiles(),
                ring_us: timing.ring.percentiles(),
                round_trip_us: timing.round_trip.percentiles(),
                rig_round_trip_us: rig.round_trip_us(),
                rig_refused_datagrams: rig.refused_datagrams(),
                rig_lost_readings: rig.lost_readings().map(|l| l.total),
                rig_longest_lost_run: rig.lost_readings().map(|l| l.longest_run),
            },
            rig: rig.name().into(),
            wall_time_s: end.wall_s,
            commanded_ticks: Some(self.commanded),
        });
    }

    fn log_stopped(&self, end: &LoopEnd) {
        if let Some(n) = self.plant.rig().refused_datagrams() {
            tracing::info!(target: LOG, refused = n, "rig datagrams refused as not this test's own");
        }
        let misses = &self.timing.misses;
        tracing::info!(
            target: LOG,
            ticks = end.ticks,
            reason = end.reason.name(),
            late = misses.late_ticks,
            skipped = misses.skipped_ticks,
            "stopped"
        );
    }
}

/// Sends probes round the ring until `rounds` came back, or names the peer that is missing.
fn start_barrier(d: &Daemon, ring: &ClockRing) -> Result<(), DaemonError> {
    let deadline = now_ns() + d.start_timeout().as_nanos() as u64;
    let rounds = u64::from(d.config.realtime.warmup_rounds.max(1));
    let mut seq = 0;
    while seq < rounds {
        ring.out.tx.update_connections()?;
        ring.out.probe(d, seq)?;
        while let Some(c) =
            ring.rx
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
            let missing = if ring.out.tx.subscribers() == 0 {
                "numerical-substructure is not running (nobody subscribes to the measurements)"
            } else if ring.rx.publishers() == 0 {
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
fn silent_peer(target: &Receiver<TargetMsg>, k: u64) -> Role {
    let mut target_seen = false;
    while let Ok(Some(t)) = target.try_recv() {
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
#[allow(clippy::too_many_arguments)] // the wait's inputs, each read on the hot path
fn wait_command(
    d: &Daemon,
    ring: &ClockRing,
    target: &Receiver<TargetMsg>,
    k: u64,
    deadline: u64,
    limits: &Limits,
    watch: &mut Watch,
    end: &mut LoopEnd,
) -> Result<Option<CommandMsg>, DaemonError> {
    // The timeout is judged after a look at the input: a clock that was itself stopped a while
    // finds the command waiting rather than blaming a peer.
    let mut looked = false;
    loop {
        let now = now_ns();
        if looked && now - watch.last_command_ns > limits.input_timeout {
            let culprit = silent_peer(target, k);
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
        match ring.rx.recv_timeout(Duration::from_nanos(slice))? {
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
