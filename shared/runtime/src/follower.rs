//! The pace of a stage without a clock (numerical-substructure, controller): per tick one input from
//! upstream in, one output downstream out.

use crate::daemon::{Daemon, Input};
use crate::ipc::{Header, Kind, RingMessage, StopReason, TelemetryMsg};
use crate::realtime::now_ns;
use crate::tick_loop::{Flow, LoopEnd, Pace, Ring, reason_of};
use rths_model::tick::stages::Stop;
use rths_model::tick::virtual_test::Sample;

/// A stage without a clock, as its daemon supplies it.
pub trait Follower {
    /// What it receives from upstream.
    type In: RingMessage;
    /// What it sends downstream.
    type Out: RingMessage;
    /// Whether it records the test (see [`Pace::RECORDS`]).
    const RECORDS: bool = false;
    /// Tick `k`: the output for the input (its header is set by the loop), or a stop.
    fn tick(&mut self, k: u64, input: &Self::In) -> Result<Self::Out, Stop>;
    /// The sample of the tick just done (a stage that records).
    fn sample(&self) -> Sample {
        Sample::default()
    }
    /// The stage's own fields of a telemetry message.
    fn telemetry(&self, _m: &mut TelemetryMsg) {}
}

/// A [`Follower`] paced by its input: it waits for upstream, answers the start probes as they come
/// and passes a stop on.
pub struct Follow<F> {
    /// The stage.
    pub stage: F,
    /// A stop is on its way round the ring: inputs are drained, not ticked, until it comes back.
    stop_sent: bool,
}

impl<F: Follower> Follow<F> {
    /// Paces `stage` by its input.
    pub fn new(stage: F) -> Self {
        Follow {
            stage,
            stop_sent: false,
        }
    }
}

impl<F: Follower> Pace for Follow<F> {
    type In = F::In;
    type Out = F::Out;
    const RECORDS: bool = F::RECORDS;

    #[inline]
    fn tick(
        &mut self,
        d: &Daemon,
        ring: &mut Ring<F::In, F::Out>,
        k: u64,
        end: &mut LoopEnd,
    ) -> Result<Flow, crate::error::DaemonError> {
        let upstream = d.role.upstream();
        let out = &ring.out;
        let probe = |seq| Ok(out.probe(d, seq)?);
        let input = match d.next_input(&ring.rx, upstream, k, probe) {
            Ok(Input::Data(m)) => m,
            Ok(Input::Stop(reason, culprit)) => {
                (end.reason, end.culprit) = (reason, culprit);
                return Ok(Flow::Stop);
            }
            Err(e) => {
                // Downstream hears of it at once (plant-sim ramps the rig to a safe hold); the
                // report is still written.
                let culprit = e.culprit();
                let _ = out.stop(d, k, StopReason::PeerFailed, culprit);
                (end.reason, end.culprit) = (StopReason::PeerFailed, culprit);
                end.failure = Some(e);
                end.told = true;
                return Ok(Flow::Stop);
            }
        };
        let t_recv = now_ns();
        if self.stop_sent {
            return Ok(Flow::Again);
        }
        if d.interrupted() {
            // This tick's output becomes a stop; it comes back round the ring.
            out.stop(d, k, StopReason::Interrupted, None)?;
            self.stop_sent = true;
            return Ok(Flow::Again);
        }
        if ring.results_failed() {
            out.stop(d, k, StopReason::WriteFailed, None)?;
            tracing::error!(tick = k, "the results cannot be written: stopping the test");
            self.stop_sent = true;
            return Ok(Flow::Again);
        }
        let output = match self.stage.tick(k, &input) {
            Ok(output) => F::Out::with_header(output, Header::new(Kind::Data, k, d.hash)),
            Err(stop) => {
                out.stop(d, k, reason_of(&stop), None)?;
                if let Stop::Tripped(t) = &stop {
                    tracing::error!(%t, "tripped");
                }
                end.own_stop = Some((k, stop));
                self.stop_sent = true;
                return Ok(Flow::Again);
            }
        };
        let t_ready = now_ns();
        d.inject_fault(k);
        ring.out.tx.send(output)?;
        ring.out.tick(k, t_ready - t_recv);
        Ok(Flow::Next)
    }

    #[inline]
    fn sample(&self) -> Sample {
        self.stage.sample()
    }

    fn telemetry(&self, m: &mut TelemetryMsg) {
        self.stage.telemetry(m);
    }
}
