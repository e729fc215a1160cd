//! The one 4096 Hz loop every daemon runs, from arming to the stop that goes round the ring.
//!
//! A daemon supplies its [`Pace`]: a stage without a clock is paced by its input
//! (`follower::Follow`), plant-sim by the wall clock (`clock::Clock`). The loop owns
//! the rest: the ports, the safety state machine, telemetry, the samples recorder of the stage that
//! records, the report, the stop downstream and the daemon's result.

use crate::daemon::{Daemon, Outputs};
use crate::error::DaemonError;
use crate::ipc::{Receiver, RingMessage, TelemetryMsg};
pub use crate::loop_end::{LoopEnd, reason_of};
use crate::realtime::now_ns;
use crate::recording::{Recording, finish_recording};
use crate::report::StageReport;
use rths_model::safety::{SafetyEvent, StateMachine, TestState};
use rths_model::tick::stages::Stop;
use rths_model::tick::virtual_test::Sample;

/// A daemon's ports: its input from upstream, its outputs downstream, and the recorder of the
/// stage that records the test.
pub struct Ring<In: RingMessage, Out: RingMessage> {
    /// The input from upstream (plant-sim: the commands).
    pub rx: Receiver<In>,
    /// The output downstream, telemetry and the loop's statistics.
    pub out: Outputs<Out>,
    /// The samples writer, for the stage that records ([`Pace::RECORDS`]).
    pub recording: Option<Recording>,
}

impl<In: RingMessage, Out: RingMessage> Ring<In, Out> {
    /// Whether the results can no longer be written (one atomic load).
    #[inline]
    pub fn results_failed(&self) -> bool {
        self.recording.as_ref().is_some_and(|r| r.recorder.failed())
    }
}

/// What a tick of a [`Pace`] came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// The tick was done; on to the next.
    Next,
    /// No tick was done (a stop is on its way round the ring); wait again for the same one.
    Again,
    /// The tick was done and it was the last one.
    Last,
    /// The test ends before this tick.
    Stop,
}

/// How a daemon's ticks are paced and what each of them does; the loop [`run`] does the rest.
pub trait Pace {
    /// What comes from upstream.
    type In: RingMessage;
    /// What goes downstream.
    type Out: RingMessage;
    /// Whether this stage records the test (samples, criteria, the summary): the controller, the one
    /// stage that sees the measurement, the target and the command of every tick.
    const RECORDS: bool = false;
    /// Arms what the stage drives (plant-sim: the rig) before the ring starts.
    fn arm(&mut self, _d: &Daemon) -> Result<(), DaemonError> {
        Ok(())
    }
    /// Disarms it, whatever ended the test.
    fn disarm(&mut self) {}
    /// Closes the ring before tick 0 (the clock's start barrier); a follower answers the probes as
    /// they reach it.
    fn start(
        &mut self,
        _d: &Daemon,
        _ring: &mut Ring<Self::In, Self::Out>,
    ) -> Result<(), DaemonError> {
        Ok(())
    }
    /// Tick `k`: its wait, its step and its output; how the test ends goes into `end`.
    fn tick(
        &mut self,
        d: &Daemon,
        ring: &mut Ring<Self::In, Self::Out>,
        k: u64,
        end: &mut LoopEnd,
    ) -> Result<Flow, DaemonError>;
    /// The sample of the tick just done, for the recorder ([`Pace::RECORDS`]).
    fn sample(&self) -> Sample {
        Sample::default()
    }
    /// The stage's own fields of a telemetry message.
    fn telemetry(&self, _m: &mut TelemetryMsg) {}
    /// After the last tick: settles why the test ended from what the ticks found (before the state
    /// machine takes the stop or the fault).
    fn conclude(&mut self, _d: &Daemon, _end: &mut LoopEnd) {}
    /// Brings what the stage drives to a safe hold (the clock's ramp) and adds it, with the stage's
    /// own view of the run, to its report.
    fn hold(
        &mut self,
        _d: &Daemon,
        _ring: &mut Ring<Self::In, Self::Out>,
        _end: &LoopEnd,
        _report: &mut StageReport,
    ) {
    }
    /// Words to log when the loop stopped, beside the ticks and the reason.
    fn log_stopped(&self, end: &LoopEnd) {
        tracing::info!(ticks = end.ticks, reason = end.reason.name(), "stopped");
    }
}

/// Runs daemon `d` paced by `pace`, from arming to the stop that goes round the ring, then writes
/// its report (and, for the stage that records, the samples and the summary).
pub fn run<P: Pace>(d: &Daemon, pace: &mut P) -> Result<(), DaemonError> {
    let rx = Receiver::open(&d.node, d.role.upstream().output_service())?;
    let out = Outputs::open(d)?;
    // Started before the loop raises its priority, so that the writer stays an ordinary thread.
    let recording = if P::RECORDS {
        Some(Recording::start(d)?)
    } else {
        None
    };
    let mut ring = Ring { rx, out, recording };
    pace.arm(d)?;
    let result = run_armed(d, pace, &mut ring);
    pace.disarm();
    let end = result?;
    match ring.recording.take() {
        Some(recording) => finish_recording(d, recording, end),
        None => end.result(d),
    }
}

/// The loop of an armed stage.
fn run_armed<P: Pace>(
    d: &Daemon,
    pace: &mut P,
    ring: &mut Ring<P::In, P::Out>,
) -> Result<LoopEnd, DaemonError> {
    let mut machine = StateMachine::new();
    let illegal = DaemonError::Safety;
    machine.go(SafetyEvent::Arm).map_err(illegal)?;
    let rt = d.realtime_setup();
    machine.go(SafetyEvent::StartBarrier).map_err(illegal)?;
    send_telemetry(ring, pace, machine.state(), 0);
    tracing::info!(
        ticks = d.ticks(),
        "waiting for {}",
        d.role.upstream().name()
    );
    pace.start(d, ring)?;

    let start = now_ns();
    let mut end = LoopEnd::default();
    let mut k: u64 = 0;
    loop {
        let flow = pace.tick(d, ring, k, &mut end)?;
        match flow {
            Flow::Stop => break,
            Flow::Again => continue,
            Flow::Next | Flow::Last => {}
        }
        if k == 0 {
            machine.go(SafetyEvent::FirstTick).map_err(illegal)?;
        }
        if let Some(r) = &mut ring.recording {
            r.push(k, pace.sample());
        }
        if flow == Flow::Next && ring.out.telemetry.due(k) {
            send_telemetry(ring, pace, machine.state(), k);
        }
        k += 1;
        if flow == Flow::Last {
            break;
        }
    }
    end.ticks = k;
    end.wall_s = (now_ns() - start) as f64 / 1e9;
    pace.conclude(d, &mut end);

    // Whatever ended the test, what the stage drives ramps to a hold: RampOut after a clean end,
    // Abort after a fault; then Done or Latched.
    let event = if end.reason.is_fault() {
        SafetyEvent::Fault
    } else {
        SafetyEvent::Stop
    };
    machine.go(event).map_err(illegal)?;
    send_telemetry(ring, pace, machine.state(), k);
    let mut report = ring.out.report(d, k, end.reason, &rt, end.failure.as_ref());
    if let Some((_, stop)) = &end.own_stop {
        report.stop_reason = reason_of(stop);
        if let Stop::Tripped(t) = stop {
            report.error = Some(t.to_string());
        }
    }
    pace.hold(d, ring, &end, &mut report);
    machine.go(SafetyEvent::Held).map_err(illegal)?;
    report.final_state = machine.state();
    // The report is on disk before the stop goes on, so the controller can merge it; one that
    // cannot be written (a full disk) fails the daemon after the stop went on, not before.
    let report_error = d.write_report(&report).err();
    send_telemetry(ring, pace, machine.state(), k);
    if !end.told {
        let sent = ring.out.stop(d, k, end.reason, end.culprit);
        if let Err(e) = sent
            && end.failure.is_none()
        {
            end.failure = Some(e.into());
        }
    }
    pace.log_stopped(&end);
    end.failure = end.failure.or(report_error);
    Ok(end)
}

/// Sends telemetry of tick `k` in `state`, with the stage's fields and its recording's.
#[inline]
fn send_telemetry<P: Pace>(ring: &Ring<P::In, P::Out>, pace: &P, state: TestState, k: u64) {
    let recording = ring.recording.as_ref();
    ring.out.send_telemetry(state, k, |m| {
        pace.telemetry(m);
        if let Some(r) = recording {
            m.running_pct = r.running.pct();
        }
    });
}
#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::ipc::{
        MeasurementMsg, Role, StopReason, TELEMETRY, TargetMsg, clean_dead_nodes,
        remove_shm_leftovers,
    };
    use crate::report::StageReport;
    use rths_model::config::Config;
    use rths_model::safety::TestState;

    /// A pace that ticks `ticks` times, then ends the test for `reason`.
    struct Counting {
        ticks: u64,
        reason: StopReason,
        ticked: Vec<u64>,
    }

    impl Pace for Counting {
        type In = MeasurementMsg;
        type Out = TargetMsg;

        fn tick(
            &mut self,
            _d: &Daemon,
            _ring: &mut Ring<MeasurementMsg, TargetMsg>,
            k: u64,
            end: &mut LoopEnd,
        ) -> Result<Flow, DaemonError> {
            if k == self.ticks {
                end.reason = self.reason;
                return Ok(Flow::Stop);
            }
            self.ticked.push(k);
            Ok(Flow::Next)
        }
    }

    /// The states the loop sent in telemetry, and the report it wrote, for a test of `ticks` that
    /// ends for `reason`.
    fn run_counting(ticks: u64, reason: StopReason, tag: &str) -> (Vec<TestState>, StageReport) {
        let prefix = format!("rths_unit_loop_{tag}_{}_", std::process::id());
        let dir = std::env::temp_dir().join(&prefix);
        std::fs::create_dir_all(&dir).unwrap();
        let config = Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/paper.toml"
        )))
        .unwrap();
        let role = Role::NumericalSubstructure;
        // A watcher on a node of its own, as `rths monitor` is: what a sender sent is received while
        // the sender lives.
        let (ready, subscribed) = std::sync::mpsc::channel();
        let watched = prefix.clone();
        let watcher = std::thread::spawn(move || {
            let n = crate::ipc::node("watcher", &watched).unwrap();
            let telemetry: Receiver<TelemetryMsg> = Receiver::open(&n, TELEMETRY).unwrap();
            ready.send(()).unwrap();
            let mut states = Vec::new();
            let until = std::time::Instant::now() + std::time::Duration::from_secs(10);
            while std::time::Instant::now() < until {
                if let Some(m) = telemetry
                    .recv_timeout(std::time::Duration::from_millis(10))
                    .unwrap()
                {
                    states.push(TestState::from_code(m.state));
                    if states.last().is_some_and(|s| s.is_final()) {
                        break;
                    }
                }
            }
            states
        });
        subscribed.recv().unwrap();
        let (result, ticked) = {
            let d = Daemon::for_test(role, &prefix, config, 100, Some(dir.clone()));
            let mut pace = Counting {
                ticks,
                reason,
                ticked: Vec::new(),
            };
            (run(&d, &mut pace), pace.ticked)
        };
        let states = watcher.join().unwrap();
        clean_dead_nodes(&prefix).unwrap();
        remove_shm_leftovers(&prefix);
        let text = std::fs::read_to_string(dir.join(format!("{}.json", role.name()))).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(ticked, (0..ticks).collect::<Vec<_>>());
        // A fault that came round the ring is a peer's failure for this daemon; a clean end is not.
        assert_eq!(
            result.is_err(),
            reason == StopReason::PeerFailed,
            "{result:?}"
        );
        (states, serde_json::from_str(&text).unwrap())
    }

    #[test]
    fn a_clean_test_goes_through_every_state_of_the_diagram_in_order() {
        let (states, report) = run_counting(3, StopReason::Completed, "clean");
        use TestState as S;
        // Telemetry is due at tick 0 (then every ~400 ticks): the barrier, the run, the ramp, the end.
        assert_eq!(states, [S::RampIn, S::Running, S::RampOut, S::Done]);
        assert_eq!((report.ticks, report.final_state), (3, S::Done));
        assert_eq!(report.stop_reason, StopReason::Completed);
    }

    #[test]
    fn a_fault_aborts_and_latches_and_a_stop_before_tick_0_never_runs() {
        use TestState as S;
        let (states, report) = run_counting(2, StopReason::PeerFailed, "fault");
        assert_eq!(states, [S::RampIn, S::Running, S::Abort, S::Latched]);
        assert_eq!(report.final_state, S::Latched);
        let (states, report) = run_counting(0, StopReason::Interrupted, "early");
        assert_eq!(states, [S::RampIn, S::RampOut, S::Done]);
        assert_eq!((report.ticks, report.final_state), (0, S::Done));
    }
}
