//! What every daemon has around its stage of the model: the command line, start-up, the wait for
//! input (probes, stops, dead and silent peers, signals), telemetry, loop statistics, the stop that
//! goes round the ring and the report each daemon writes when it stops. The loop that uses them is
//! `tick_loop::run`.

use crate::cli::{ConfigArgs, RealtimeArgs};
use crate::error::{DaemonError, PeerCause};
use crate::ipc::{
    Header, IpcError, Kind, Receiver, RingMessage, Role, Sender, StopReason, TELEMETRY,
    TelemetryMsg, node,
};
use crate::peer_watch::PeerWatch;
use crate::realtime::RealtimeSetup;
use crate::report::{StageReport, peak_rss_mib, write_json};
use crate::timing::Latency;
use iceoryx2::prelude::{Node, ZeroCopySend, ipc};
use rths_model::config::{Config, FaultStage};
use rths_model::ground_motion::reading::GroundMotion;
use rths_model::safety::TestState;
use rths_model::tick::virtual_test::ground_reader_checked;
use std::fmt::Debug;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The command line of every daemon.
#[derive(Debug, Clone, clap::Args)]
pub struct DaemonArgs {
    /// The test config and its overrides (the three daemons must be given the same).
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Pacing and overrun overrides.
    #[command(flatten)]
    pub realtime: RealtimeArgs,
    /// Run directory for samples, reports and the summary.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Prefix of every iceoryx2 resource, so that two tests on one host stay apart.
    #[arg(long, default_value = "rths_")]
    pub ipc_prefix: String,
    /// Overwrite an earlier run in `--out` (the controller refuses one otherwise).
    #[arg(long)]
    pub replace: bool,
}

/// A daemon's loaded test: the config as run, its ground motion, its iceoryx2 node and stop flag.
pub struct Daemon {
    /// Which daemon this is.
    pub role: Role,
    /// The config with every override applied.
    pub config: Config,
    /// The ground motion, read tick by tick (the memory of the record, not of the test): kept by
    /// the numerical substructure alone, which takes it; the others need only [`Daemon::ticks`].
    pub ground: Option<GroundMotion>,
    /// Ticks of the whole test.
    ticks: usize,
    /// [`Config::hash`] of `config`.
    pub hash: u64,
    /// The run directory, if any.
    pub out: Option<PathBuf>,
    /// Set by SIGINT or SIGTERM.
    pub interrupted: Arc<AtomicBool>,
    /// The test's iceoryx2 prefix, to ask which peers died.
    pub ipc_prefix: String,
    /// The daemon's iceoryx2 node.
    pub node: Node<ipc::Service>,
    /// Which peers iceoryx2 sees dead, scanned off the loop's thread.
    pub peers: PeerWatch,
    /// The launcher that supervises this daemon (`RTHS_SUPERVISOR_PID`, set by run.sh), if any.
    pub supervisor: Option<u32>,
    /// What loading the test warned about (the config's and the record's), for the summary.
    pub warnings: Vec<String>,
}

/// The environment variable a launcher sets to its pid, so that its daemons stop when it dies.
pub const SUPERVISOR_ENV: &str = "RTHS_SUPERVISOR_PID";

impl Daemon {
    /// Loads the config and record, installs the stop-signal handler and creates the node.
    pub fn load(role: Role, args: &DaemonArgs) -> Result<Daemon, DaemonError> {
        let mut config = args.config.load()?;
        args.realtime.apply(&mut config);
        config.validate()?;
        let (ground, warning) = ground_reader_checked(&config)?;
        let warnings: Vec<String> = config.warnings().into_iter().chain(warning).collect();
        for w in &warnings {
            tracing::warn!("{w}");
        }
        let ticks = ground.ticks();
        // Only the numerical substructure reads the ground motion: the record is dropped here by
        // the others, so a long record costs them nothing past loading.
        let ground = (role == Role::NumericalSubstructure).then_some(ground);
        let interrupted = Arc::new(AtomicBool::new(false));
        let flag = interrupted.clone();
        // The handler only sets a flag; the loop turns it into a stop that travels round the ring.
        ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
            .map_err(|e| DaemonError::io("install the signal handler")(std::io::Error::other(e)))?;
        // Under a launcher, its death is a stop signal (SIGTERM from the kernel): a daemon never
        // runs the rig unsupervised. Started by hand (no launcher pid), a daemon keeps running.
        let supervisor = std::env::var(SUPERVISOR_ENV)
            .ok()
            .and_then(|p| p.parse::<u32>().ok());
        if let Some(pid) = supervisor
            && !crate::realtime::stop_with_parent(pid)
        {
            interrupted.store(true, Ordering::Relaxed);
        }
        if let Some(dir) = &args.out {
            std::fs::create_dir_all(dir).map_err(DaemonError::io(format!(
                "create run directory {}",
                dir.display()
            )))?;
            // The controller writes the results: it refuses an earlier run's, or with --replace
            // removes its summary and reports (the logs are open already, run.sh checked them).
            if role == Role::Controller {
                use crate::run_dir::{claim_run_dir, is_samples_file};
                if args.replace {
                    // Both samples files go: the writer creates the one of this run's format.
                    claim_run_dir(dir, true, |n| n.ends_with(".json") || is_samples_file(n))?;
                } else {
                    claim_run_dir(dir, false, |n| is_samples_file(n) || n == "summary.json")?;
                }
            }
        }
        crate::ipc::check_shm_files(&args.ipc_prefix)?;
        refuse_a_second_bench(role, &args.ipc_prefix, supervisor)?;
        Ok(Daemon {
            role,
            hash: config.hash(),
            config,
            ground,
            ticks,
            out: args.out.clone(),
            interrupted,
            ipc_prefix: args.ipc_prefix.clone(),
            node: node(role.name(), &args.ipc_prefix)?,
            peers: PeerWatch::start(&args.ipc_prefix, role)
                .map_err(DaemonError::io("start the peer watch"))?,
            supervisor,
            warnings,
        })
    }

    /// A daemon of `role` on its own iceoryx2 `prefix` for a unit test: `ticks` ticks of `config`,
    /// no record, no signal handler ([`Daemon::load`] installs one per process), no OS real-time
    /// facility asked for.
    #[cfg(test)]
    pub(crate) fn for_test(
        role: Role,
        prefix: &str,
        mut config: Config,
        ticks: usize,
        out: Option<PathBuf>,
    ) -> Daemon {
        config.realtime.cpu = None;
        config.realtime.priorities = [0; 3];
        config.realtime.lock_memory = false;
        config.realtime.hold_dma_latency = false;
        #[allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
        Daemon {
            role,
            hash: config.hash(),
            config,
            ground: None,
            ticks,
            out,
            interrupted: Arc::new(AtomicBool::new(false)),
            ipc_prefix: prefix.to_string(),
            node: node(role.name(), prefix).unwrap(),
            peers: PeerWatch::start(prefix, role).unwrap(),
            supervisor: None,
            warnings: Vec::new(),
        }
    }

    /// Ticks of the whole test.
    pub fn ticks(&self) -> usize {
        self.ticks
    }

    /// Whether SIGINT or SIGTERM arrived.
    #[inline]
    pub fn interrupted(&self) -> bool {
        self.interrupted.load(Ordering::Relaxed)
    }

    /// The input timeout of the config.
    pub fn input_timeout(&self) -> Duration {
        self.config.realtime.input_timeout()
    }

    /// The start timeout of the config.
    pub fn start_timeout(&self) -> Duration {
        self.config.realtime.start_timeout()
    }

    /// Applies this daemon's real-time settings to the calling thread.
    pub fn realtime_setup(&self) -> RealtimeSetup {
        let r = &self.config.realtime;
        let is_clock = self.role == Role::PlantSim;
        RealtimeSetup::apply(
            r.cpu,
            r.priorities[self.role as usize],
            r.lock_memory,
            is_clock && r.hold_dma_latency,
        )
    }

    /// Waits up to `timeout` for the next message, in short slices so that a stop signal is seen
    /// while waiting if `interruptible` (before the test starts; once it runs, plant-sim turns a
    /// signal into a stop that comes round the ring, and a dead plant-sim is a timeout).
    /// In steady state the first slice returns at once.
    pub fn receive<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        rx: &Receiver<T>,
        timeout: Duration,
        interruptible: bool,
    ) -> Result<Received<T>, DaemonError> {
        // Short slices: a dead peer is named within a slice and a scan (`peer_watch::SCAN_EVERY`).
        const SLICE: Duration = Duration::from_millis(10);
        let start = std::time::Instant::now();
        loop {
            let waited = start.elapsed();
            if waited >= timeout {
                return Ok(Received::Silent);
            }
            if let Some(m) = rx.recv_timeout((timeout - waited).min(SLICE))? {
                return Ok(Received::Message(m));
            }
            if interruptible && self.interrupted() {
                return Ok(Received::Interrupted);
            }
            // Late by a whole slice: a peer that died is named now, not at the timeout.
            if let Some(dead) = self.dead_peer() {
                return Ok(Received::Dead(dead));
            }
        }
    }

    /// After this daemon's input went silent: waits a little longer for the stop that names the
    /// stage that holds the tick. A stalled stage silences every input round the ring, so an
    /// upstream that is silent may itself be waiting; the clock (plant-sim) sees both the targets
    /// and the commands and names the right one, and each follower waits for the verdict of the
    /// daemons before it (the clock ramps the rig out before its stop goes round).
    fn wait_for_verdict<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        rx: &Receiver<T>,
    ) -> Result<Received<T>, DaemonError> {
        let hops = match self.role {
            Role::PlantSim => return Ok(Received::Silent),
            Role::NumericalSubstructure => 1.0,
            Role::Controller => 2.0,
        };
        let grace = self.config.rig.envelope.ramp_s + 0.25 * hops;
        self.receive(rx, Duration::from_secs_f64(grace), false)
    }

    /// A peer of this prefix that iceoryx2 sees dead, if any; never allocates.
    #[inline]
    pub fn dead_peer(&self) -> Option<Role> {
        self.peers.dead_peer()
    }

    /// Sleeps if the config injects a fault into this daemon at tick `k` (a test facility).
    #[inline]
    pub fn inject_fault(&self, k: u64) {
        let f = &self.config.faults;
        let mine = matches!(
            (f.stage, self.role),
            (FaultStage::PlantSim, Role::PlantSim)
                | (
                    FaultStage::NumericalSubstructure,
                    Role::NumericalSubstructure
                )
                | (FaultStage::Controller, Role::Controller)
        );
        if mine && f.every_ticks > 0 && k % f.every_ticks == f.every_ticks - 1 {
            std::thread::sleep(f.sleep());
        }
        if mine && f.stall_at_tick == Some(k) {
            std::thread::sleep(f.stall());
        }
    }

    /// The next message of tick `k` from `peer` on `rx`: probes of the start barrier are checked
    /// (config hash) and answered with `answer_probe(seq)`; a stop ends the input; a silent peer, a
    /// lost tick or a signal before the start is an error.
    pub fn next_input<T: RingMessage>(
        &self,
        rx: &Receiver<T>,
        peer: Role,
        k: u64,
        mut answer_probe: impl FnMut(u64) -> Result<(), DaemonError>,
    ) -> Result<Input<T>, DaemonError> {
        let timeout = if k == 0 {
            self.start_timeout()
        } else {
            self.input_timeout()
        };
        let failed = |culprit, cause| DaemonError::Peer {
            reporter: self.role,
            culprit: Some(culprit),
            cause,
        };
        loop {
            let m = match self.receive(rx, timeout, k == 0)? {
                Received::Message(m) => m,
                Received::Interrupted => return Err(DaemonError::Interrupted),
                Received::Dead(dead) => return Err(failed(dead, PeerCause::Died { tick: k })),
                Received::Silent => match self.wait_for_verdict(rx)? {
                    Received::Message(m) => m,
                    Received::Dead(dead) => return Err(failed(dead, PeerCause::Died { tick: k })),
                    _ => {
                        let seconds = timeout.as_secs_f64();
                        return Err(failed(peer, PeerCause::Silent { seconds, tick: k }));
                    }
                },
            };
            let h = *m.header();
            if h.is(Kind::Probe) {
                self.check_hash(peer, h.config_hash)?;
                answer_probe(h.tick)?;
            } else if h.is(Kind::Stop) {
                return Ok(Input::Stop(StopReason::from_code(h.reason), h.culprit()));
            } else if h.tick != k || k >= self.ticks() as u64 {
                let cause = PeerCause::LostTick {
                    sent: h.tick,
                    due: k,
                };
                return Err(failed(peer, cause));
            } else {
                return Ok(Input::Data(m));
            }
        }
    }

    /// Checks a peer's config hash against ours.
    pub fn check_hash(&self, peer: Role, hash: u64) -> Result<(), DaemonError> {
        if hash == self.hash {
            Ok(())
        } else {
            Err(DaemonError::ConfigMismatch {
                me: self.role,
                peer,
                theirs: hash,
                ours: self.hash,
            })
        }
    }

    /// Whether this daemon's launcher has died (its parent is no longer the launcher).
    pub fn orphaned(&self) -> bool {
        self.supervisor
            .is_some_and(|pid| crate::realtime::parent_pid() != pid)
    }

    /// Writes this daemon's report into the run directory (if any); a stop because the launcher
    /// died says so in the report's error, so that the summary does too.
    pub fn write_report(&self, report: &StageReport) -> Result<(), DaemonError> {
        let Some(dir) = &self.out else { return Ok(()) };
        let mut report = report.clone();
        if report.error.is_none() && self.orphaned() {
            let pid = self.supervisor.unwrap_or_default();
            let e = format!("the launcher (pid {pid}) died: stopped and ramped out unsupervised");
            tracing::error!("{e}");
            report.error = Some(e);
        }
        write_json(&dir.join(format!("{}.json", self.role.name())), &report)
    }
}

/// Refuses to join the iceoryx2 prefix `prefix` when another test holds it: a daemon of the same
/// role runs on it, or a launcher other than this daemon's own holds its lock. A second test on a
/// prefix would mix its messages into the first one's ring.
fn refuse_a_second_bench(
    role: Role,
    prefix: &str,
    supervisor: Option<u32>,
) -> Result<(), DaemonError> {
    let holder = crate::prefix_lock::holder(prefix);
    let foreign = holder
        .as_ref()
        .filter(|h| h.pid.is_none() || h.pid != supervisor);
    let twin = crate::ipc::alive_daemons(prefix)?.contains(&role);
    if foreign.is_some() || twin {
        let holder = holder.map_or_else(
            || format!("a running {} (started without run.sh)", role.name()),
            |h| h.describe(),
        );
        return Err(DaemonError::PrefixInUse {
            role,
            prefix: prefix.to_string(),
            holder,
        });
    }
    Ok(())
}

/// The next input of a stage that has no clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input<T> {
    /// The data of the tick that was due.
    Data(T),
    /// The test stops, for this reason, blaming this daemon if one failed.
    Stop(StopReason, Option<Role>),
}

/// What a wait for input ended with.
#[derive(Debug, Clone, PartialEq)]
pub enum Received<T> {
    /// A message.
    Message(T),
    /// Nothing for the whole timeout.
    Silent,
    /// Nothing, and a stop signal arrived.
    Interrupted,
    /// Nothing, and iceoryx2 sees this daemon dead.
    Dead(Role),
}

/// The telemetry port of a daemon, with the fields every daemon fills the same way.
pub struct Telemetry {
    tx: Sender<TelemetryMsg>,
    role: Role,
    ticks_total: u64,
    fs_hz: f64,
    every: u64,
}

impl Telemetry {
    /// Opens the telemetry service for daemon `d`.
    pub fn open(d: &Daemon) -> Result<Self, DaemonError> {
        let c = &d.config;
        Ok(Telemetry {
            tx: Sender::open(&d.node, TELEMETRY)?,
            role: d.role,
            ticks_total: d.ticks() as u64,
            fs_hz: c.test.fs_hz,
            every: ((c.test.fs_hz / c.realtime.telemetry_hz).round() as u64).max(1),
        })
    }

    /// Whether tick `k` sends telemetry (about ten times a second).
    #[inline]
    pub fn due(&self, k: u64) -> bool {
        k.is_multiple_of(self.every)
    }

    /// Sends the state at tick `k` with the loop's compute times; `fill` adds the daemon's own
    /// fields. A lost telemetry message is no fault of the test's.
    #[inline]
    pub fn send(
        &self,
        state: TestState,
        k: u64,
        stats: &LoopStats,
        fill: impl FnOnce(&mut TelemetryMsg),
    ) {
        let mut m = TelemetryMsg {
            role: self.role as u32,
            state: state as u32,
            tick: k,
            ticks_total: self.ticks_total,
            fs_hz: self.fs_hz,
            compute_us: [stats.last_compute_ns as f64 / 1e3, stats.compute.max_us()],
            compute_hist: stats.compute.buckets(),
            running_pct: [f64::NAN; 2],
            ..Default::default()
        };
        fill(&mut m);
        let _ = self.tx.send(m);
    }

    /// Heap allocations the telemetry sender made inside iceoryx2 so far.
    pub fn allocations(&self) -> u64 {
        self.tx.allocations()
    }
}

/// A loop's output side, the same in every daemon: its port downstream, its telemetry and its loop
/// statistics, and the probes, stops and report it sends and writes.
pub struct Outputs<T: RingMessage> {
    /// The port downstream.
    pub tx: Sender<T>,
    /// The telemetry port.
    pub telemetry: Telemetry,
    /// The loop's compute times and allocations.
    pub stats: LoopStats,
}

impl<T: RingMessage> Outputs<T> {
    /// Opens daemon `d`'s port downstream, then its telemetry.
    pub fn open(d: &Daemon) -> Result<Self, DaemonError> {
        let tx = Sender::open(&d.node, d.role.output_service())?;
        Ok(Outputs::of(tx, Telemetry::open(d)?))
    }

    /// The outputs around ports opened already.
    pub fn of(tx: Sender<T>, telemetry: Telemetry) -> Self {
        Outputs {
            tx,
            telemetry,
            stats: LoopStats::default(),
        }
    }

    /// What the senders allocated inside iceoryx2 so far.
    #[inline]
    pub fn ipc_allocations(&self) -> u64 {
        self.tx.allocations() + self.telemetry.allocations()
    }

    /// Records tick `k`'s compute time (see [`LoopStats::tick`]).
    #[inline]
    pub fn tick(&mut self, k: u64, compute_ns: u64) {
        let ipc = self.ipc_allocations();
        self.stats.tick(k, compute_ns, ipc);
    }

    /// Sends telemetry of tick `k` in `state`; `fill` adds the daemon's own fields.
    #[inline]
    pub fn send_telemetry(&self, state: TestState, k: u64, fill: impl FnOnce(&mut TelemetryMsg)) {
        self.telemetry.send(state, k, &self.stats, fill);
    }

    /// Sends start probe `seq` of daemon `d` downstream.
    #[inline]
    pub fn probe(&self, d: &Daemon, seq: u64) -> Result<(), IpcError> {
        self.tx.send(T::only(Header::new(Kind::Probe, seq, d.hash)))
    }

    /// Sends the stop at tick `k` downstream, for `reason`, blaming `culprit` if a daemon failed.
    #[inline]
    pub fn stop(
        &self,
        d: &Daemon,
        k: u64,
        reason: StopReason,
        culprit: Option<Role>,
    ) -> Result<(), IpcError> {
        self.tx
            .send(T::only(Header::stop(k, reason, d.hash).blaming(culprit)))
    }

    /// The report of daemon `d` after `ticks` ticks, stopped for `reason` with `failure` if any;
    /// call it on the loop's thread (see [`LoopStats::report`]).
    pub fn report(
        &self,
        d: &Daemon,
        ticks: u64,
        reason: StopReason,
        rt: &RealtimeSetup,
        failure: Option<&DaemonError>,
    ) -> StageReport {
        let ipc = self.ipc_allocations();
        let mut report = self.stats.report(d.role, ticks, reason, rt, ipc);
        report.error = failure.map(|e| e.to_string());
        report
    }
}

/// The state a test ends in for `reason`: latched after a fault, else done.
pub fn final_state(reason: StopReason) -> TestState {
    reason.ending(0, 0).test_state()
}

/// The loop state every daemon keeps: its compute-time histogram and allocation baseline.
#[derive(Default)]
pub struct LoopStats {
    /// Compute time per tick.
    pub compute: Latency,
    /// Last compute time, ns.
    pub last_compute_ns: u64,
    /// Allocation count of the loop thread when steady state began.
    pub alloc_baseline: Option<u64>,
    /// Allocations inside iceoryx2 when steady state began.
    pub ipc_baseline: u64,
}

/// The tick from which the loop counts allocations.
pub const STEADY_STATE_TICK: u64 = 1024;

impl LoopStats {
    /// Records one tick's compute time and, at steady state, starts counting allocations;
    /// `ipc_allocations` is what the loop's senders have allocated inside iceoryx2 so far.
    #[inline]
    pub fn tick(&mut self, tick: u64, compute_ns: u64, ipc_allocations: u64) {
        self.compute.record_ns(compute_ns);
        self.last_compute_ns = compute_ns;
        if tick == STEADY_STATE_TICK {
            self.alloc_baseline = Some(crate::realtime::thread_allocations());
            self.ipc_baseline = ipc_allocations;
        }
    }

    /// The report of a daemon that executed `ticks` and stopped for `reason`; call it on the loop's
    /// thread, with the senders' iceoryx2 allocations, before anything else allocates there.
    pub fn report(
        &self,
        role: Role,
        ticks: u64,
        reason: StopReason,
        rt: &RealtimeSetup,
        ipc_allocations: u64,
    ) -> StageReport {
        let total = self
            .alloc_baseline
            .map_or(0, |b| crate::realtime::thread_allocations() - b);
        let ipc = self
            .alloc_baseline
            .map_or(0, |_| ipc_allocations - self.ipc_baseline);
        StageReport {
            role,
            ticks,
            stop_reason: reason,
            error: None,
            compute_us: self.compute.percentiles(),
            loop_allocations: total,
            loop_allocations_iceoryx2: ipc,
            realtime_obtained: rt.obtained.clone(),
            realtime_refused: rt.refused.clone(),
            clock: None,
            final_state: final_state(reason),
            safe_hold: None,
            peak_rss_mib: peak_rss_mib(),
        }
    }
}

/// Runs a daemon body: logs to stderr, maps its error to a message and exit code.
pub fn main_of(role: Role, body: impl FnOnce() -> Result<(), DaemonError>) -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        // Colour for a terminal only: a log file gets plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    match body() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}: error: {e}", role.name());
            if let DaemonError::Peer { culprit, .. } = &e {
                // For the launcher: this daemon stopped for a peer's failure, not its own.
                let who = culprit.map_or("unknown", Role::name);
                eprintln!("{}: culprit: {who}", role.name());
            }
            e.exit_code()
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::ipc::{MEASUREMENT, MeasurementMsg, clean_dead_nodes, remove_shm_leftovers};
    use crate::loop_end::reason_of;
    use rths_model::rig::RigFault;
    use rths_model::safety::{Limit, Trip};
    use rths_model::tick::ending::Ending;
    use rths_model::tick::stages::Stop;
    use strum::IntoEnumIterator;

    #[test]
    fn a_test_ends_latched_exactly_when_its_ending_is_a_fault() {
        for r in StopReason::iter() {
            let ending = r.ending(0, 0);
            assert_eq!(final_state(r), ending.test_state(), "{}", r.name());
            let latched = final_state(r) == TestState::Latched;
            assert_eq!(latched, ending.is_fault(), "{}", r.name());
            assert_eq!(latched, r.is_fault(), "{}", r.name());
        }
        assert_eq!(final_state(StopReason::Completed), TestState::Done);
        assert_eq!(final_state(StopReason::Interrupted), TestState::Done);
        assert_eq!(final_state(StopReason::Diverged), TestState::Latched);
        assert_eq!(final_state(StopReason::PeerFailed), TestState::Latched);
    }

    #[test]
    fn a_stages_own_stop_travels_as_the_reason_of_its_ending_and_latches() {
        let trip = |limit| Trip {
            limit,
            tick: 3,
            value: 2.0,
            bound: 1.0,
        };
        let rig = RigFault::Protocol("garbled".into());
        for (stop, reason) in [
            (Stop::Diverged, StopReason::Diverged),
            (Stop::Tripped(trip(Limit::Stroke)), StopReason::EnvelopeTrip),
            (
                Stop::Tripped(trip(Limit::RunningJ2)),
                StopReason::HealthTrip,
            ),
            (Stop::Rig(rig), StopReason::PeerFailed),
        ] {
            assert_eq!(reason_of(&stop), reason, "{stop:?}");
            assert_eq!(reason_of(&stop), StopReason::of(&Ending::of_stop(9, &stop)));
            assert_eq!(
                final_state(reason_of(&stop)),
                TestState::Latched,
                "{stop:?}"
            );
        }
    }

    /// The input wait itself is tested on a hand-built [`Daemon`] (no record, no signal handler:
    /// [`Daemon::load`] installs one per process) whose node is on a prefix of this test's own.
    #[test]
    fn an_input_that_never_comes_is_a_silent_upstream_after_the_input_timeout() {
        let prefix = format!("rths_unit_daemon_{}_", std::process::id());
        let role = Role::NumericalSubstructure;
        let mut config = Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/paper.toml"
        )))
        .unwrap();
        config.realtime.input_timeout_s = 0.02;
        // The grace for the stop of the daemons before this one: the ramp plus a quarter second.
        config.rig.envelope.ramp_s = 0.0;
        let error = {
            let d = Daemon::for_test(role, &prefix, config, 10, None);
            let rx: Receiver<MeasurementMsg> = Receiver::open(&d.node, MEASUREMENT).unwrap();
            let mut probes = 0;
            let got = d.next_input(&rx, role.upstream(), 1, |_| {
                probes += 1;
                Ok(())
            });
            assert_eq!(probes, 0);
            got.unwrap_err()
        };
        clean_dead_nodes(&prefix).unwrap();
        remove_shm_leftovers(&prefix);
        let left: Vec<_> = std::fs::read_dir(crate::ipc::SHM_DIR)
            .unwrap()
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .collect();
        assert!(left.is_empty(), "left behind: {left:?}");
        match &error {
            DaemonError::Peer {
                reporter,
                culprit,
                cause: PeerCause::Silent { tick, seconds },
            } => {
                assert_eq!(
                    (*reporter, *culprit, *tick),
                    (role, Some(Role::PlantSim), 1)
                );
                assert!((seconds - 0.02).abs() < 1e-9, "{seconds} s");
            }
            other => panic!("not a silent upstream: {other:?}"),
        }
        assert!(error.to_string().contains("plant-sim"), "{error}");
    }
}
