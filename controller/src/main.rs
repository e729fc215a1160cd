//! `rths-controller`: turns the target force into the target displacement, compensates it (none, IFF,
//! AMBC) and sends the command; it also records the test, since it is the one stage that sees the
//! measurement, the target and the command of every tick.

use clap::Parser;
use rths::daemon::{DaemonArgs, DaemonError, Input, LoopStats, Stage, main_of, write_json};
use rths::ipc::{
    COMMAND, CommandMsg, Header, Kind, MEASUREMENT, MeasurementMsg, Receiver, Role, Sender,
    StopReason, TARGET, TELEMETRY, TargetMsg, TelemetryMsg, node,
};
use rths::output::{SampleRecorder, Summary, realtime_summary};
use rths::realtime::{CountingAllocator, now_ns};
use rths::rig::Measurement;
use rths::safety::TestState;
use rths::simulation::{Command, Controller, Outcome, RunResult, Sample, evaluate, within_bound};
use rths::substructure::Target;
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

/// Running sums of J2 and A2 for telemetry.
#[derive(Default)]
struct Running {
    e_x: f64,
    n_x: f64,
    e_f: f64,
    n_f: f64,
}

impl Running {
    fn add(&mut self, s: &Sample) {
        self.e_x += (s.x_p - s.x_t) * (s.x_p - s.x_t);
        self.n_x += s.x_t * s.x_t;
        self.e_f += (s.f_m - s.f_t) * (s.f_m - s.f_t);
        self.n_f += s.f_t * s.f_t;
    }

    fn pct(&self) -> [f64; 2] {
        [
            100.0 * (self.e_x / self.n_x).sqrt(),
            100.0 * (self.e_f / self.n_f).sqrt(),
        ]
    }
}

/// The measurement of tick `k`, which plant-sim published before the target of that tick existed.
fn measurement_of(
    rx: &Receiver<MeasurementMsg>,
    stage: &Stage,
    k: u64,
) -> Result<MeasurementMsg, DaemonError> {
    loop {
        let Some(m) = rx.recv_timeout(stage.input_timeout())? else {
            return Err(DaemonError::Peer(format!(
                "no measurement of tick {k}: plant-sim is silent"
            )));
        };
        if m.header.is(Kind::Data) && m.header.tick == k {
            return Ok(m);
        }
        if m.header.is(Kind::Data) && m.header.tick > k {
            return Err(DaemonError::Peer(format!(
                "measurement of tick {k} lost (got tick {})",
                m.header.tick
            )));
        }
    }
}

fn kernel() -> String {
    std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map_or_else(|_| "unknown".into(), |s| s.trim().to_string())
}

fn git_commit() -> String {
    std::env::var("RTHS_GIT_COMMIT")
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

fn run(args: Args) -> Result<(), DaemonError> {
    let stage = Stage::load(Role::Controller, &args.daemon)?;
    let c = &stage.config;
    let node = node(Role::Controller.name(), &args.daemon.ipc_prefix)?;
    let target_rx: Receiver<TargetMsg> = Receiver::open(&node, TARGET)?;
    let measurement_rx: Receiver<MeasurementMsg> = Receiver::open(&node, MEASUREMENT)?;
    let command_tx: Sender<CommandMsg> = Sender::open(&node, COMMAND)?;
    let telemetry: Sender<TelemetryMsg> = Sender::open(&node, TELEMETRY)?;
    let mut controller = Controller::new(c, c.compensator.kind);
    let ticks = stage.ticks() as u64;
    let samples_path = stage.out.as_ref().map(|d| d.join("samples.csv"));
    let mut recorder = SampleRecorder::start(samples_path.as_deref(), stage.ticks(), c.test.fs_hz)
        .map_err(|e| DaemonError::Io(format!("cannot start the samples writer: {e}")))?;
    let mut stats = LoopStats::default();
    let mut running = Running::default();
    let rt = stage.realtime_setup();
    let every = stage.telemetry_every();
    let send_telemetry = |state: TestState, k: u64, s: &LoopStats, r: &Running| {
        let _ = telemetry.send(TelemetryMsg {
            role: Role::Controller as u32,
            state: state as u32,
            tick: k,
            ticks_total: ticks,
            fs_hz: c.test.fs_hz,
            compute_us: [s.last_compute_ns as f64 / 1e3, s.compute.max_us()],
            compute_hist: s.compute.buckets(),
            running_pct: r.pct(),
            ..Default::default()
        });
    };
    send_telemetry(TestState::RampIn, 0, &stats, &running);
    tracing::info!(
        ticks,
        compensator = c.compensator.kind.name(),
        "waiting for the ring"
    );

    let start = now_ns();
    let mut k: u64 = 0;
    let mut stop_sent = false;
    let mut outcome = Outcome::Completed;
    let mut failure: Option<DaemonError> = None;
    let (reason, culprit) = loop {
        let probe = |seq| {
            Ok(command_tx.send(CommandMsg {
                header: Header::new(Kind::Probe, seq, stage.hash),
                ..Default::default()
            })?)
        };
        let t = match stage.next_input(&target_rx, Role::NumericalSubstructure, k, probe) {
            Ok(Input::Data(t)) => t,
            Ok(Input::Stop(reason, culprit)) => {
                // A stop that began upstream (a signal to numerical-substructure) goes on to
                // plant-sim, which ramps the rig out; one that began there is simply ignored by it.
                let _ = command_tx.send(CommandMsg {
                    header: Header::stop(k, reason, stage.hash).blaming(culprit),
                    ..Default::default()
                });
                break (reason, culprit);
            }
            Err(e) => {
                // plant-sim hears of it at once and ramps the rig to a safe hold; the samples so far
                // and the summary are still written below.
                let culprit = e.culprit();
                let _ = command_tx.send(CommandMsg {
                    header: Header::stop(k, StopReason::PeerFailed, stage.hash).blaming(culprit),
                    ..Default::default()
                });
                failure = Some(e);
                break (StopReason::PeerFailed, culprit);
            }
        };
        let t_recv = now_ns();
        let m = match measurement_of(&measurement_rx, &stage, k) {
            Ok(m) => m,
            Err(e) => {
                let _ = command_tx.send(CommandMsg {
                    header: Header::stop(k, StopReason::PeerFailed, stage.hash)
                        .blaming(Some(Role::PlantSim)),
                    ..Default::default()
                });
                failure = Some(e);
                break (StopReason::PeerFailed, Some(Role::PlantSim));
            }
        };
        if stop_sent {
            continue; // a stop is on its way round the ring
        }
        if stage.interrupted() {
            command_tx.send(CommandMsg {
                header: Header::stop(k, StopReason::Interrupted, stage.hash),
                ..Default::default()
            })?;
            stop_sent = true;
            continue;
        }
        let target = Target {
            f_t: t.f_t,
            x_n: t.x_n,
            v_n: t.v_n,
        };
        let meas = Measurement {
            x_p: m.x_p,
            x_e: m.x_e,
            v_e: m.v_e,
            f_m: m.f_m,
        };
        let cmd: Command = controller.step(&target, &meas);
        if !within_bound(c.test.divergence_bound_mm, &cmd, &meas) {
            command_tx.send(CommandMsg {
                header: Header::stop(k, StopReason::Diverged, stage.hash),
                ..Default::default()
            })?;
            outcome = Outcome::Diverged { tick: k as usize };
            stop_sent = true;
            continue;
        }
        if let Err(trip) = controller.check(k, &cmd, &meas, target.f_t) {
            command_tx.send(CommandMsg {
                header: Header::stop(k, StopReason::HealthTrip, stage.hash),
                ..Default::default()
            })?;
            tracing::error!(%trip, "health check tripped");
            outcome = Outcome::Tripped(trip);
            stop_sent = true;
            continue;
        }
        let header = Header::new(Kind::Data, k, stage.hash);
        let t_ready = now_ns();
        stage.inject_fault(k);
        command_tx.send(CommandMsg {
            header,
            x_t: cmd.x_t,
            x_c: cmd.x_c,
            f_t: target.f_t,
            a: cmd.a,
        })?;
        let sample = Sample::new(t.ag, &target, &meas, &cmd, t.x1_ref, m.f_true);
        recorder.push(sample);
        running.add(&sample);
        stats.tick(
            k,
            t_ready - t_recv,
            command_tx.allocations() + telemetry.allocations(),
        );
        if k.is_multiple_of(every) {
            send_telemetry(TestState::Running, k, &stats, &running);
        }
        k += 1;
    };
    let wall = (now_ns() - start) as f64 / 1e9;
    let mut report = stats.report(
        Role::Controller,
        k,
        reason,
        &rt,
        command_tx.allocations() + telemetry.allocations(),
    );
    report.error = failure.as_ref().map(|e| e.to_string());
    match outcome {
        Outcome::Diverged { .. } => report.stop_reason = StopReason::Diverged.name(),
        Outcome::Tripped(t) => {
            report.stop_reason = StopReason::HealthTrip.name();
            report.error = Some(t.to_string());
        }
        _ => {}
    }
    stage.write_report(&report)?;
    send_telemetry(TestState::Done, k, &stats, &running);

    let samples = recorder
        .finish()
        .map_err(|e| DaemonError::Io(format!("samples.csv: {e}")))?;
    let result = RunResult {
        metrics: evaluate(&samples, c.test.fs_hz),
        samples,
        outcome,
        fs_hz: c.test.fs_hz,
        fault: None, // a rig fault is plant-sim's to report; it reaches here as a stop reason
    };
    let summary = Summary::new(c, &result, wall);
    println!(
        "{} ({}): {} of {ticks} ticks, J2 {:.3} %, A2 {:.3} %, tau_d {:.3} ms, SNR {:.2} dB, J4 {:.3} %",
        summary.test,
        summary.compensator,
        summary.ticks,
        summary.metrics.j2_pct,
        summary.metrics.a2_pct,
        summary.metrics.tau_d_ms,
        summary.metrics.snr_db,
        summary.metrics.j4_pct,
    );
    if let Some(dir) = &stage.out {
        // On a stop signal every daemon stops on its own, and plant-sim ramps the rig before it writes
        // its report: give the others' reports a moment to land so the summary can merge them.
        let waited = std::time::Instant::now();
        while reason == StopReason::Interrupted
            && Role::ALL
                .iter()
                .any(|r| !dir.join(format!("{}.json", r.name())).exists())
            && waited.elapsed() < std::time::Duration::from_secs(2)
        {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        std::fs::write(dir.join("config.toml"), c.to_toml())
            .map_err(|e| DaemonError::Io(format!("cannot write config.toml: {e}")))?;
        let full = realtime_summary(
            &summary,
            c,
            dir,
            reason,
            stage.ticks(),
            &git_commit(),
            &kernel(),
        );
        write_json(&dir.join("summary.json"), &full)?;
    }
    tracing::info!(ticks = k, reason = reason.name(), "stopped");
    if let Some(e) = failure {
        return Err(e);
    }
    if reason == StopReason::PeerFailed {
        return Err(DaemonError::stopped_by(culprit, Role::Controller));
    }
    match outcome {
        Outcome::Diverged { tick } => Err(DaemonError::Diverged(format!(
            "the test diverged at tick {tick} (t = {:.4} s): a signal left ±{} mm; stopped there",
            tick as f64 / c.test.fs_hz,
            c.test.divergence_bound_mm
        ))),
        Outcome::Tripped(t) => Err(DaemonError::Health(format!(
            "health check tripped: {t}; the test was stopped and the rig ramped to a safe hold"
        ))),
        // A rig fault is found by plant-sim, which reports it; here it is a stop like any other.
        Outcome::Completed | Outcome::RigFault { .. } => Ok(()),
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    main_of(Role::Controller, || run(args))
}
