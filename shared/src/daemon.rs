//! What the three daemons share around their loops: the command line, start-up, stop signals,
//! errors with their exit codes, and the report each writes when it stops.

use crate::cli::{ConfigArgs, RealtimeArgs};
use crate::config::{Config, FaultStage};
use crate::error::InputError;
use crate::ipc::{IpcError, Kind, Receiver, RingMessage, Role, StopReason};
use crate::realtime::RealtimeSetup;
use crate::simulation::ground_motion;
use crate::timing::{Latency, Percentiles};
use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;
use std::fmt::Debug;
use std::path::{Path, PathBuf};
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
    /// Prefix of every iceoryx2 resource, so that two benches on one host stay apart.
    #[arg(long, default_value = "rths_")]
    pub ipc_prefix: String,
}

/// Why a daemon stopped with an error; each has its exit code.
#[derive(Debug)]
pub enum DaemonError {
    /// Bad config, record or arguments.
    Input(InputError),
    /// The three daemons were given different configs.
    ConfigMismatch(String),
    /// iceoryx2 failed.
    Ipc(IpcError),
    /// A peer went silent or never came.
    Peer(String),
    /// The test diverged and was stopped.
    Diverged(String),
    /// Too many consecutive late commands under `overrun = "abort"`.
    Overrun(String),
    /// Results could not be written.
    Io(String),
    /// SIGINT or SIGTERM before the test started.
    Interrupted,
    /// The rig left its envelope: latched, ramped to a safe hold.
    Envelope(String),
    /// An online health check tripped: latched, ramped to a safe hold.
    Health(String),
}

impl DaemonError {
    /// The process exit code: 2 bad input, 3 diverged, 4 peer or rig failure, 5 overrun, 6 envelope
    /// trip, 7 health trip, 130 interrupted before the start, 1 otherwise.
    pub fn exit_code(&self) -> ExitCode {
        ExitCode::from(match self {
            DaemonError::Input(_) | DaemonError::ConfigMismatch(_) => 2,
            DaemonError::Diverged(_) => 3,
            DaemonError::Peer(_) => 4,
            DaemonError::Overrun(_) => 5,
            DaemonError::Envelope(_) => 6,
            DaemonError::Health(_) => 7,
            DaemonError::Ipc(_) | DaemonError::Io(_) => 1,
            DaemonError::Interrupted => 130,
        })
    }
}

impl std::fmt::Display for DaemonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DaemonError::Input(e) => write!(f, "{e}"),
            DaemonError::ConfigMismatch(m)
            | DaemonError::Peer(m)
            | DaemonError::Diverged(m)
            | DaemonError::Overrun(m)
            | DaemonError::Envelope(m)
            | DaemonError::Health(m)
            | DaemonError::Io(m) => write!(f, "{m}"),
            DaemonError::Ipc(e) => write!(f, "{e}"),
            DaemonError::Interrupted => write!(f, "interrupted before the test started"),
        }
    }
}

impl DaemonError {
    /// The peer this error blames, when it is a peer's failure.
    pub fn culprit(&self) -> Option<Role> {
        match self {
            DaemonError::Peer(m) => Role::named_in(m),
            _ => None,
        }
    }

    /// The error of a daemon stopped by the ring because `culprit` failed.
    pub fn stopped_by(culprit: Option<Role>, reporter: Role) -> Self {
        DaemonError::Peer(match culprit {
            Some(c) => format!(
                "{} failed; the test was stopped ({} stops too)",
                c.name(),
                reporter.name()
            ),
            None => format!(
                "a peer failed; the test was stopped ({} stops too)",
                reporter.name()
            ),
        })
    }
}

impl From<InputError> for DaemonError {
    fn from(e: InputError) -> Self {
        DaemonError::Input(e)
    }
}

impl From<IpcError> for DaemonError {
    fn from(e: IpcError) -> Self {
        DaemonError::Ipc(e)
    }
}

/// A daemon's loaded test: the config as run, its ground motion, and its stop flag.
pub struct Stage {
    /// Which daemon this is.
    pub role: Role,
    /// The config with every override applied.
    pub config: Config,
    /// Ground acceleration per tick, mm/s².
    pub ground: Vec<f64>,
    /// [`Config::hash`] of `config`.
    pub hash: u64,
    /// The run directory, if any.
    pub out: Option<PathBuf>,
    /// Set by SIGINT or SIGTERM.
    pub interrupted: Arc<AtomicBool>,
    /// The bench's iceoryx2 prefix, to ask which peers died.
    pub ipc_prefix: String,
}

impl Stage {
    /// Loads the config and record and installs the stop-signal handler.
    pub fn load(role: Role, args: &DaemonArgs) -> Result<Stage, DaemonError> {
        let mut config = args.config.load()?;
        args.realtime.apply(&mut config);
        config.validate()?;
        let ground = ground_motion(&config)?;
        let interrupted = Arc::new(AtomicBool::new(false));
        let flag = interrupted.clone();
        // The handler only sets a flag; the loop turns it into a stop that travels round the ring.
        ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
            .map_err(|e| DaemonError::Io(format!("cannot install the signal handler: {e}")))?;
        if let Some(dir) = &args.out {
            std::fs::create_dir_all(dir).map_err(|e| {
                DaemonError::Io(format!(
                    "cannot create run directory {}: {e}",
                    dir.display()
                ))
            })?;
        }
        Ok(Stage {
            role,
            hash: config.hash(),
            config,
            ground,
            out: args.out.clone(),
            interrupted,
            ipc_prefix: args.ipc_prefix.clone(),
        })
    }

    /// Ticks of the whole test.
    pub fn ticks(&self) -> usize {
        self.ground.len()
    }

    /// Whether SIGINT or SIGTERM arrived.
    #[inline]
    pub fn interrupted(&self) -> bool {
        self.interrupted.load(Ordering::Relaxed)
    }

    /// The input timeout of the config.
    pub fn input_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.config.realtime.input_timeout_s)
    }

    /// The start timeout of the config.
    pub fn start_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.config.realtime.start_timeout_s)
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

    /// Ticks between two telemetry messages.
    pub fn telemetry_every(&self) -> u64 {
        ((self.config.test.fs_hz / self.config.realtime.telemetry_hz).round() as u64).max(1)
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
        const SLICE: Duration = Duration::from_millis(50);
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

    /// A peer of this bench that iceoryx2 sees dead, if any.
    pub fn dead_peer(&self) -> Option<String> {
        crate::ipc::dead_daemons(&self.ipc_prefix)
            .ok()?
            .into_iter()
            .find(|d| d != self.role.name())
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
            std::thread::sleep(Duration::from_micros(f.sleep_us));
        }
        if mine && f.stall_at_tick == Some(k) {
            std::thread::sleep(Duration::from_secs_f64(f.stall_s));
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
        loop {
            let m = match self.receive(rx, timeout, k == 0)? {
                Received::Message(m) => m,
                Received::Interrupted => return Err(DaemonError::Interrupted),
                Received::Dead(name) => {
                    return Err(DaemonError::Peer(format!(
                        "{name} died (its process is gone, seen by iceoryx2) while {} waited for tick {k}",
                        self.role.name()
                    )));
                }
                Received::Silent => {
                    return Err(DaemonError::Peer(format!(
                        "nothing from {} for {:.1} s at tick {k}: {} is silent",
                        peer.name(),
                        timeout.as_secs_f64(),
                        peer.name()
                    )));
                }
            };
            let h = *m.header();
            if h.is(Kind::Probe) {
                self.check_hash(peer, h.config_hash)?;
                answer_probe(h.tick)?;
            } else if h.is(Kind::Stop) {
                return Ok(Input::Stop(StopReason::from_code(h.reason), h.culprit()));
            } else if h.tick != k || k >= self.ticks() as u64 {
                return Err(DaemonError::Peer(format!(
                    "{} sent tick {} where tick {k} was due: the ring lost a sample",
                    peer.name(),
                    h.tick
                )));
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
            Err(DaemonError::ConfigMismatch(format!(
                "{} runs a different config (hash {hash:016x}) from {} ({:016x}): start all three with the same config and options",
                peer.name(),
                self.role.name(),
                self.hash
            )))
        }
    }

    /// Writes this daemon's report into the run directory (if any).
    pub fn write_report(&self, report: &StageReport) -> Result<(), DaemonError> {
        let Some(dir) = &self.out else { return Ok(()) };
        write_json(&dir.join(format!("{}.json", self.role.name())), report)
    }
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
    Dead(String),
}

/// Writes pretty JSON to a file.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), DaemonError> {
    let text = serde_json::to_string_pretty(value).expect("reports always serialise") + "\n";
    std::fs::write(path, text)
        .map_err(|e| DaemonError::Io(format!("cannot write {}: {e}", path.display())))
}

/// What one daemon reports when it stops.
#[derive(Debug, Clone, Serialize, Default)]
pub struct StageReport {
    /// The daemon.
    pub role: &'static str,
    /// Ticks it executed.
    pub ticks: u64,
    /// Why the test stopped, as this daemon saw it.
    pub stop_reason: &'static str,
    /// The error that stopped it, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Its compute time per tick, µs.
    pub compute_us: Percentiles,
    /// Heap allocations of the loop thread in steady state (from tick 1024 on), all of them.
    pub loop_allocations: u64,
    /// Of those, the ones made inside iceoryx2's send path.
    pub loop_allocations_iceoryx2: u64,
    /// Real-time facilities obtained.
    pub realtime_obtained: Vec<String>,
    /// Real-time facilities the OS refused.
    pub realtime_refused: Vec<String>,
    /// The clock's timing (plant-sim only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock: Option<ClockReport>,
    /// The state the test ended in, as this daemon saw it: done or latched.
    pub final_state: &'static str,
    /// The ramp to a safe hold (plant-sim only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safe_hold: Option<SafeHold>,
}

/// How the rig was brought to a safe hold at the end of a test.
#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct SafeHold {
    /// The tick of the fault or stop the ramp started from.
    pub from_tick: u64,
    /// Ticks of the ramp until the hold was reached.
    pub ramp_ticks: u64,
    /// The command the ramp started from, mm.
    pub from_mm: f64,
    /// The hold: the piston's measured position when the ramp started, mm.
    pub hold_mm: f64,
    /// Seconds from the fault or stop to the hold (wall clock).
    pub seconds: f64,
}

/// The clock's view of the ring (plant-sim).
#[derive(Debug, Clone, Serialize, Default)]
pub struct ClockReport {
    /// Tick slots of the wall clock from the first tick to the last (executed + skipped).
    pub expected_ticks: u64,
    /// Ticks whose command came after the next slot started, or never (hold).
    pub late_ticks: u64,
    /// Tick slots that passed without a tick.
    pub skipped_ticks: u64,
    /// Longest run of consecutive late ticks.
    pub max_consecutive_misses: u64,
    /// Wake-up lateness t_wake - t_slot, µs.
    pub wake_us: Percentiles,
    /// Ring closure t_command - t_slot, µs.
    pub ring_us: Percentiles,
    /// Round trip t_command - t_measurement_sent, µs.
    pub round_trip_us: Percentiles,
    /// The rig driven (virtual, ideal, udp).
    pub rig: &'static str,
    /// UDP rig: command sent → its reading taken, µs. Under realtime pacing the reading is taken at
    /// the next tick slot, so this sits near one period unless the target is late.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rig_round_trip_us: Option<Percentiles>,
    /// Wall time from the first tick to the last, s.
    pub wall_time_s: f64,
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
            role: role.name(),
            ticks,
            stop_reason: reason.name(),
            error: None,
            compute_us: self.compute.percentiles(),
            loop_allocations: total,
            loop_allocations_iceoryx2: ipc,
            realtime_obtained: rt.obtained.clone(),
            realtime_refused: rt.refused.clone(),
            clock: None,
            final_state: if reason.is_fault() {
                crate::safety::TestState::Latched.name()
            } else {
                crate::safety::TestState::Done.name()
            },
            safe_hold: None,
        }
    }
}

/// Runs a daemon body: logs to stderr, maps its error to a message and exit code.
pub fn main_of(role: Role, body: impl FnOnce() -> Result<(), DaemonError>) -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    match body() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}: error: {e}", role.name());
            e.exit_code()
        }
    }
}
