//! The messages of the tick ring and the construction of every iceoryx2 service, once for all daemons.
//!
//! Per tick k: plant-sim publishes the measurement y_k → numerical-substructure publishes the target
//! f_t,k → controller publishes the command x_c,k → plant-sim applies it over [k, k+1). Each pub-sub
//! service is paired with an event service of the same name, so a consumer can block until a sample
//! arrives instead of polling.

use crate::realtime::thread_allocations;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use rths_model::control::Control;
use rths_model::rig::{Command, Measurement, Reading};
use rths_model::substructure::Target;
use rths_model::tick::ending::Ending;
use rths_model::tick::stages::TargetTick;
use std::cell::Cell;
use std::fmt::Debug;
use std::os::unix::fs::DirBuilderExt;
use std::time::{Duration, Instant};

/// The kind of a ring message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Kind {
    /// The data of tick `tick`.
    Data = 0,
    /// A start-barrier probe, forwarded round the ring before tick 0.
    Probe = 1,
    /// The test stops; `reason` says why.
    Stop = 2,
}

/// Why a test stopped, carried by stop messages and reported in summaries.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    strum::IntoStaticStr,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
#[repr(u32)]
pub enum StopReason {
    /// Every tick of the record ran.
    #[default]
    Completed = 0,
    /// A signal left the divergence bound (found by the controller).
    Diverged = 1,
    /// SIGINT or SIGTERM.
    Interrupted = 2,
    /// Too many consecutive late commands under `overrun = "abort"`.
    Overrun = 3,
    /// A daemon stopped because a peer failed.
    PeerFailed = 4,
    /// The rig left its envelope (found by plant-sim).
    EnvelopeTrip = 5,
    /// An online health check tripped (found by the controller).
    HealthTrip = 6,
    /// The results could not be written (found by the controller's samples writer).
    WriteFailed = 7,
}

impl StopReason {
    /// Decodes a reason code; unknown codes read as a failed peer.
    pub fn from_code(c: u32) -> Self {
        match c {
            0 => StopReason::Completed,
            1 => StopReason::Diverged,
            2 => StopReason::Interrupted,
            3 => StopReason::Overrun,
            5 => StopReason::EnvelopeTrip,
            6 => StopReason::HealthTrip,
            7 => StopReason::WriteFailed,
            _ => StopReason::PeerFailed,
        }
    }

    /// The name used in summaries.
    pub fn name(self) -> &'static str {
        self.into()
    }

    /// Whether the stop is a latched fault (the test ends in Abort → Latched, not RampOut → Done).
    pub fn is_fault(self) -> bool {
        self.ending(0, 0).is_fault()
    }

    /// The code an ending travels round the ring with (the ring has no code for a rig's fault:
    /// the other daemons hear of it as a failed peer).
    pub fn of(ending: &Ending) -> Self {
        match ending {
            Ending::Completed | Ending::Incomplete => StopReason::Completed,
            Ending::Diverged { .. } => StopReason::Diverged,
            Ending::EnvelopeTrip(_) => StopReason::EnvelopeTrip,
            Ending::HealthTrip(_) => StopReason::HealthTrip,
            Ending::Interrupted => StopReason::Interrupted,
            Ending::Overrun => StopReason::Overrun,
            Ending::WriteFailed => StopReason::WriteFailed,
            Ending::RigFault { .. } | Ending::PeerFailed | Ending::Recovered => {
                StopReason::PeerFailed
            }
        }
    }

    /// The ending of a test that stopped for this reason after `ticks` of `total` ticks (a record
    /// that ended short lost ticks on the way).
    pub fn ending(self, ticks: u64, total: u64) -> Ending {
        match self {
            StopReason::Completed if ticks == total => Ending::Completed,
            StopReason::Completed => Ending::Incomplete,
            StopReason::Diverged => Ending::Diverged { tick: ticks },
            StopReason::Interrupted => Ending::Interrupted,
            StopReason::Overrun => Ending::Overrun,
            StopReason::PeerFailed => Ending::PeerFailed,
            StopReason::EnvelopeTrip => Ending::EnvelopeTrip(None),
            StopReason::HealthTrip => Ending::HealthTrip(None),
            StopReason::WriteFailed => Ending::WriteFailed,
        }
    }
}

/// What every ring message starts with.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Header {
    /// Tick index k (or probe sequence number).
    pub tick: u64,
    /// A [`Kind`] code.
    pub kind: u32,
    /// A [`StopReason`] code for stop messages.
    pub reason: u32,
    /// [`rths_model::config::Config::hash`] of the sender's config.
    pub config_hash: u64,
    /// CLOCK_MONOTONIC time of sending, ns.
    pub sent_ns: u64,
    /// For a stop after a failure: 1 + the [`Role`] code of the daemon that failed, else 0.
    pub culprit: u32,
}

impl Header {
    /// A header of `kind` for tick `tick`.
    pub fn new(kind: Kind, tick: u64, config_hash: u64) -> Self {
        Header {
            tick,
            kind: kind as u32,
            reason: 0,
            config_hash,
            sent_ns: crate::realtime::now_ns(),
            culprit: 0,
        }
    }

    /// The same header naming the daemon that failed.
    pub fn blaming(mut self, culprit: Option<Role>) -> Self {
        self.culprit = culprit.map_or(0, |r| r as u32 + 1);
        self
    }

    /// The daemon a stop blames, if any.
    pub fn culprit(&self) -> Option<Role> {
        Role::ALL
            .into_iter()
            .find(|r| *r as u32 + 1 == self.culprit)
    }

    /// A stop header with its reason.
    pub fn stop(tick: u64, reason: StopReason, config_hash: u64) -> Self {
        Header {
            reason: reason as u32,
            ..Header::new(Kind::Stop, tick, config_hash)
        }
    }

    /// Whether this is a message of `kind`.
    pub fn is(&self, kind: Kind) -> bool {
        self.kind == kind as u32
    }
}

/// plant-sim → ring: the rig's sensors at tick k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct MeasurementMsg {
    /// Tick, kind, config hash, timestamp.
    pub header: Header,
    /// Piston displacement, mm.
    pub x_p: f64,
    /// Specimen displacement, mm.
    pub x_e: f64,
    /// Specimen velocity, mm/s.
    pub v_e: f64,
    /// Load-cell force, kN.
    pub f_m: f64,
    /// Noise-free spring force, kN, for the SNR of a virtual rig (NaN from hardware).
    pub f_true: f64,
    /// The specimen's restoring force, kN (NaN where the rig does not model it).
    pub f_r: f64,
    /// The specimen's hysteretic displacement, mm (NaN for a linear specimen).
    pub z: f64,
    /// How the command of tick k-1 was applied ([`rths_model::tick::stages::late`]: 0 on time, 1 late,
    /// 2 held): known only once tick k-1 closed, so it rides on the next measurement.
    pub late: u32,
}

/// numerical-substructure → controller: the target force and the substructure's boundary kinematics,
/// with the measurement they were computed from (so the controller has one input).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct TargetMsg {
    /// Tick, kind, config hash, timestamp.
    pub header: Header,
    /// Ground acceleration of the tick, mm/s².
    pub ag: f64,
    /// Target force, kN.
    pub f_t: f64,
    /// The measured piston displacement, mm.
    pub x_p: f64,
    /// The specimen displacement the substructure used, mm.
    pub x_e: f64,
    /// The specimen velocity the substructure used, mm/s.
    pub v_e: f64,
    /// The load-cell force, kN.
    pub f_m: f64,
    /// The noise-free spring force, kN (NaN from hardware).
    pub f_true: f64,
    /// The specimen's restoring force, kN (NaN where the rig does not model it).
    pub f_r: f64,
    /// The specimen's hysteretic displacement, mm (NaN for a linear specimen).
    pub z: f64,
    /// The reference structure's specimen restoring force, kN.
    pub f_r_ref: f64,
    /// Floors 2-3 displacements, mm.
    pub x_n: [f64; 2],
    /// Floors 2-3 velocities, mm/s.
    pub v_n: [f64; 2],
    /// The target displacement of a displacement-based test, mm (0 in a force-based one).
    pub x_t: f64,
    /// Its velocity, mm/s: for controllers that need it (sliding-mode and the like).
    pub v_t: f64,
    /// Its acceleration relative to the ground, mm/s².
    pub a_t: f64,
    /// The reference structure's floor-1 displacement, mm.
    pub x1_ref: f64,
    /// The numerical substructure's displacements of the structure's DOFs 2 and 3, mm.
    pub floors: [f64; 2],
    /// The reference structure's displacements of the same DOFs, mm.
    pub floors_ref: [f64; 2],
    /// The measurement's late code, passed on (see [`MeasurementMsg::late`]).
    pub late: u32,
}

/// controller → plant-sim: the command of tick k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CommandMsg {
    /// Tick, kind, config hash, timestamp.
    pub header: Header,
    /// Target displacement, mm.
    pub x_t: f64,
    /// Compensated command, mm.
    pub x_c: f64,
    /// Target force, kN (for rigs that apply the force directly).
    pub f_t: f64,
    /// Compensator coefficients A.
    pub a: [f64; 4],
}

/// A payload that starts with a [`Header`].
pub trait RingMessage: Copy + Debug + Default + ZeroCopySend + 'static {
    /// The message's header.
    fn header(&self) -> &Header;
    /// A message with only a header: a probe or a stop.
    fn only(header: Header) -> Self;
    /// The same message under another header.
    fn with_header(self, header: Header) -> Self;
}

macro_rules! ring_message {
    ($($t:ty),*) => {$(
        impl RingMessage for $t {
            fn header(&self) -> &Header {
                &self.header
            }
            fn only(header: Header) -> Self {
                Self { header, ..Default::default() }
            }
            fn with_header(self, header: Header) -> Self {
                Self { header, ..self }
            }
        }
    )*};
}
ring_message!(MeasurementMsg, TargetMsg, CommandMsg);

impl MeasurementMsg {
    /// The message of a reading, with the late code of the tick before it.
    pub fn of(header: Header, r: &Reading, late: u8) -> Self {
        let m = &r.measurement;
        MeasurementMsg {
            header,
            x_p: m.x_p,
            x_e: m.x_e,
            v_e: m.v_e,
            f_m: m.f_m,
            f_true: r.f_true,
            f_r: r.f_r,
            z: r.z,
            late: u32::from(late),
        }
    }

    /// The late code it carries (an unknown code reads as held).
    pub fn late(&self) -> u8 {
        u8::try_from(self.late.min(2)).unwrap_or(2)
    }

    /// The reading it carries.
    pub fn reading(&self) -> Reading {
        reading(
            [self.x_p, self.x_e, self.v_e, self.f_m],
            [self.f_true, self.f_r, self.z],
        )
    }
}

/// The reading a message's fields carry.
#[inline]
fn reading([x_p, x_e, v_e, f_m]: [f64; 4], [f_true, f_r, z]: [f64; 3]) -> Reading {
    Reading {
        measurement: Measurement { x_p, x_e, v_e, f_m },
        f_true,
        f_r,
        z,
    }
}

impl TargetMsg {
    /// The message of a substructure tick.
    pub fn of(header: Header, t: &TargetTick) -> Self {
        let m = &t.reading.measurement;
        TargetMsg {
            header,
            ag: t.ag,
            f_t: t.target.f_t,
            x_p: m.x_p,
            x_e: m.x_e,
            v_e: m.v_e,
            f_m: m.f_m,
            f_true: t.reading.f_true,
            f_r: t.reading.f_r,
            z: t.reading.z,
            f_r_ref: t.f_r_ref,
            x_n: t.target.x_n,
            v_n: t.target.v_n,
            x_t: t.target.x_t,
            v_t: t.target.v_t,
            a_t: t.target.a_t,
            x1_ref: t.x1_ref,
            floors: t.floors,
            floors_ref: t.floors_ref,
            late: u32::from(t.late),
        }
    }

    /// The substructure tick it carries.
    pub fn tick(&self) -> TargetTick {
        TargetTick {
            ag: self.ag,
            target: Target {
                f_t: self.f_t,
                x_n: self.x_n,
                v_n: self.v_n,
                x_t: self.x_t,
                v_t: self.v_t,
                a_t: self.a_t,
            },
            x1_ref: self.x1_ref,
            f_r_ref: self.f_r_ref,
            floors: self.floors,
            floors_ref: self.floors_ref,
            late: u8::try_from(self.late.min(2)).unwrap_or(2),
            reading: reading(
                [self.x_p, self.x_e, self.v_e, self.f_m],
                [self.f_true, self.f_r, self.z],
            ),
        }
    }
}

impl CommandMsg {
    /// The message of a controller tick.
    pub fn of(header: Header, t: &TargetTick, c: &Control) -> Self {
        CommandMsg {
            header,
            x_t: c.x_t,
            x_c: c.x_c,
            f_t: t.target.f_t,
            a: c.a,
        }
    }

    /// The rig's command it carries.
    pub fn command(&self) -> Command {
        Command {
            tick: self.header.tick,
            x_c: self.x_c,
            f_t: self.f_t,
        }
    }
}

/// Service name of the measurements.
pub const MEASUREMENT: &str = "rths/measurement";
/// Service name of the targets.
pub const TARGET: &str = "rths/target";
/// Service name of the commands.
pub const COMMAND: &str = "rths/command";
/// Service name of the telemetry.
pub const TELEMETRY: &str = "rths/telemetry";

/// Samples a subscriber can hold before the oldest is overwritten.
const BUFFER: usize = 16;
const MAX_PORTS: usize = 4;

/// An iceoryx2 failure: what was being done, and iceoryx2's own error as the source.
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2: {what}: {source:?}")]
pub struct IpcError {
    /// What was being done, in words.
    pub what: String,
    /// iceoryx2's error.
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

impl IpcError {
    /// The failure of `what` with iceoryx2's error `source`.
    pub fn new(
        what: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        IpcError {
            what: what.into(),
            source: Box::new(source),
        }
    }
}

fn ipc_err<E: std::error::Error + Send + Sync + 'static>(
    what: &str,
) -> impl FnOnce(E) -> IpcError + '_ {
    move |e| IpcError::new(what, e)
}

/// The iceoryx2 configuration of a test bench: `prefix` keeps two benches on one host apart, and
/// the root path (iceoryx2's nodes, services and sockets) is this user's own directory
/// ([`root_dir`]), so that another user can neither block nor read it.
pub fn ipc_config(prefix: &str) -> Result<Config, IpcError> {
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(ipc_err("invalid ipc prefix"))?;
    let root = root_dir();
    // Made 0700 if missing; one that is not this user's alone is refused by `check_shm_files`.
    for dir in [crate::bench_lock::lock_dir(), root.clone()] {
        if !dir.exists() {
            let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
        }
    }
    let bytes = format!("{}/", root.display());
    let path = Path::new(bytes.as_bytes()).map_err(ipc_err("invalid iceoryx2 root path"))?;
    config.global.set_root_path(&path);
    Ok(config)
}

/// iceoryx2's root path for this user's benches: `iceoryx2/` in the lock directory
/// (`$XDG_RUNTIME_DIR/rths/`, else `/tmp/rths-<uid>/`).
pub fn root_dir() -> std::path::PathBuf {
    crate::bench_lock::lock_dir().join("iceoryx2")
}

/// Where iceoryx2 keeps the shared memory of every bench (its node counter `…global_mgmt`, the
/// services' segments), world-writable and shared by all users.
pub const SHM_DIR: &str = "/dev/shm";

/// The files of the bench `prefix` in [`SHM_DIR`]: iceoryx2 names them `<prefix><hash>_…`.
fn shm_files(prefix: &str) -> Vec<std::path::PathBuf> {
    let Ok(dir) = std::fs::read_dir(SHM_DIR) else {
        return Vec::new();
    };
    dir.filter_map(Result::ok)
        .filter(|e| {
            let name = e.file_name();
            let rest = name.to_str().and_then(|n| n.strip_prefix(prefix));
            rest.is_some_and(|r| r.len() > 21 && r.bytes().take(20).all(|b| b.is_ascii_hexdigit()))
        })
        .map(|e| e.path())
        .collect()
}

/// A user's name from /etc/passwd, else its uid.
fn user_name(uid: u32) -> String {
    let passwd = std::fs::read_to_string("/etc/passwd").unwrap_or_default();
    passwd
        .lines()
        .map(|l| l.split(':').collect::<Vec<_>>())
        .find(|f| f.len() > 2 && f[2] == uid.to_string())
        .map_or_else(|| format!("uid {uid}"), |f| format!("{} (uid {uid})", f[0]))
}

/// Checks that every shared-memory file of the bench `prefix` is this user's and usable: another
/// user's file (or one this user cannot open) makes every node creation on the prefix fail
/// ("UnableToGenerateUniqueNodeId"). The error names the file, its owner and the fix.
pub fn check_shm_files(prefix: &str) -> Result<(), String> {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    for dir in [crate::bench_lock::lock_dir(), root_dir()] {
        let Ok(meta) = std::fs::symlink_metadata(&dir) else {
            continue; // iceoryx2 makes it
        };
        if meta.uid() != me || meta.mode() & 0o022 != 0 || !meta.is_dir() {
            return Err(format!(
                "{} (this user's iceoryx2 directory) belongs to {} with mode {:03o}: it must be this user's alone; remove it, or set XDG_RUNTIME_DIR to a directory of this user's",
                dir.display(),
                user_name(meta.uid()),
                meta.mode() & 0o777
            ));
        }
    }
    for path in shm_files(prefix) {
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue; // gone meanwhile
        };
        let shown = path.display();
        if meta.uid() != me {
            return Err(format!(
                "{shown} (iceoryx2 shared memory of the prefix {prefix}) belongs to {}, not to this user {}: no test can start on this prefix; remove it as root or as its owner (rm {shown}), or choose another --ipc-prefix",
                user_name(meta.uid()),
                user_name(me)
            ));
        }
        let c_path =
            std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap_or_default();
        // SAFETY: a NUL-terminated path that lives across the call.
        if unsafe { libc::access(c_path.as_ptr(), libc::R_OK | libc::W_OK) } != 0 {
            return Err(format!(
                "{shown} (iceoryx2 shared memory of the prefix {prefix}) cannot be opened for reading and writing (mode {:03o}): no test can start on this prefix; `rths clean --ipc-prefix {prefix}` removes it",
                meta.mode() & 0o777
            ));
        }
    }
    Ok(())
}

/// Removes this user's leftovers of the bench `prefix` in [`SHM_DIR`] that no dead-node clean-up
/// removes: the node counter (`…global_mgmt`, which iceoryx2 leaves behind after every run, clean
/// or not) and files this user cannot open. Only for a prefix no daemon runs on.
pub fn remove_shm_leftovers(prefix: &str) -> Leftovers {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    let mut removed = Leftovers::default();
    for path in shm_files(prefix) {
        let mine = std::fs::symlink_metadata(&path).is_ok_and(|m| m.uid() == me);
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        let unusable = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .is_err();
        let counter = name.ends_with(".global_mgmt");
        if mine && (counter || unusable) && std::fs::remove_file(&path).is_ok() {
            if counter && !unusable {
                removed.node_counters += 1;
            } else {
                removed.unusable += 1;
            }
        }
    }
    removed
}

/// What [`remove_shm_leftovers`] removed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Leftovers {
    /// Node counters (`…global_mgmt`): every run leaves one, so removing it is routine.
    pub node_counters: usize,
    /// Files this user could not open: what a run that died, or a foreign process, left.
    pub unusable: usize,
}

/// One daemon's iceoryx2 node (signals are the daemon's own business).
pub fn node(name: &str, prefix: &str) -> Result<Node<ipc::Service>, IpcError> {
    set_log_level(LogLevel::Error);
    let config = ipc_config(prefix)?;
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(ipc_err("invalid node name"))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ipc_err("cannot create the node"))
}

/// Calls `f` with every node of the bench `prefix` that iceoryx2 sees dead (its process is gone).
fn for_each_dead_node(
    prefix: &str,
    mut f: impl FnMut(&iceoryx2::node::DeadNodeView<ipc::Service>),
) -> Result<(), IpcError> {
    let config = ipc_config(prefix)?;
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            f(&view);
        }
        CallbackProgression::Continue
    })
    .map_err(ipc_err("cannot list nodes"))
}

/// Removes what dead nodes of an earlier crashed run left behind; returns how many were cleaned.
pub fn clean_dead_nodes(prefix: &str) -> Result<usize, IpcError> {
    let mut cleaned = 0;
    for_each_dead_node(prefix, |view| {
        if view.clone().try_remove_stale_resources().is_ok() {
            cleaned += 1;
        }
    })?;
    Ok(cleaned)
}

/// The daemons of the bench `prefix` whose processes iceoryx2 sees alive.
pub fn alive_daemons(prefix: &str) -> Result<Vec<Role>, IpcError> {
    let config = ipc_config(prefix)?;
    let mut alive = Vec::new();
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(view) = state
            && let Some(details) = view.details()
            && let Ok(role) = details.name().as_str().parse::<Role>()
        {
            alive.push(role);
        }
        CallbackProgression::Continue
    })
    .map_err(ipc_err("cannot list nodes"))?;
    Ok(alive)
}

/// The daemons of the bench `prefix` that iceoryx2 sees dead. A directory scan: for when a peer is
/// already late, not for every tick.
pub fn dead_daemons(prefix: &str) -> Result<Vec<Role>, IpcError> {
    let mut dead = Vec::new();
    for_each_dead_node(prefix, |view| {
        if let Some(details) = view.details()
            && let Ok(role) = details.name().as_str().parse::<Role>()
        {
            dead.push(role);
        }
    })?;
    Ok(dead)
}

type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

fn services<T: Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<(PubSub<T>, Event), IpcError> {
    let service_name: ServiceName = name.try_into().map_err(ipc_err("invalid service name"))?;
    let pubsub = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .max_publishers(MAX_PORTS)
        .max_subscribers(MAX_PORTS)
        .subscriber_max_buffer_size(BUFFER)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| IpcError::new(format!("cannot open or create service {name}"), e))?;
    let event = node
        .service_builder(&service_name)
        .event()
        .max_notifiers(MAX_PORTS)
        .max_listeners(MAX_PORTS)
        .open_or_create()
        .map_err(|e| IpcError::new(format!("cannot open or create event {name}"), e))?;
    Ok((pubsub, event))
}

/// The sending end of a channel: publisher plus notifier.
pub struct Sender<T: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    subscribers: PubSub<T>,
    /// Heap allocations made inside iceoryx2's send path (0.10's loan allocates a small block).
    allocations: Cell<u64>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Sender<T> {
    /// Opens (or creates) channel `name` for sending.
    pub fn open(node: &Node<ipc::Service>, name: &str) -> Result<Self, IpcError> {
        let (pubsub, event) = services::<T>(node, name)?;
        let publisher = pubsub
            .publisher_builder()
            .create()
            .map_err(ipc_err("cannot create a publisher"))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(ipc_err("cannot create a notifier"))?;
        Ok(Sender {
            publisher,
            notifier,
            subscribers: pubsub,
            allocations: Cell::new(0),
        })
    }

    /// Publishes a copy of `value` and wakes the listeners; never blocks.
    #[inline]
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        let before = thread_allocations();
        self.publisher
            .send_copy(value)
            .map_err(ipc_err("send failed"))?;
        self.notifier.notify().map_err(ipc_err("notify failed"))?;
        self.allocations
            .set(self.allocations.get() + thread_allocations() - before);
        Ok(())
    }

    /// Heap allocations the calling thread made inside iceoryx2's send path so far.
    pub fn allocations(&self) -> u64 {
        self.allocations.get()
    }

    /// How many subscribers the channel has now.
    pub fn subscribers(&self) -> usize {
        self.subscribers.dynamic_config().number_of_subscribers()
    }

    /// Connects to subscribers that appeared since the last send.
    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.publisher
            .update_connections()
            .map_err(ipc_err("update_connections failed"))
    }
}

/// The receiving end of a channel: subscriber plus listener, for blocking receives.
pub struct Receiver<T: Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    /// The listener's socket, for ppoll.
    fd: i32,
    publishers: PubSub<T>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Receiver<T> {
    /// Opens (or creates) channel `name` for receiving.
    pub fn open(node: &Node<ipc::Service>, name: &str) -> Result<Self, IpcError> {
        let (pubsub, event) = services::<T>(node, name)?;
        let subscriber = pubsub
            .subscriber_builder()
            .create()
            .map_err(ipc_err("cannot create a subscriber"))?;
        let listener = event
            .listener_builder()
            .create()
            .map_err(ipc_err("cannot create a listener"))?;
        // SAFETY: the descriptor is only used for ppoll, while the listener that owns it lives.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        Ok(Receiver {
            subscriber,
            listener,
            fd,
            publishers: pubsub,
        })
    }

    /// The next sample, if one is there.
    #[inline]
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(ipc_err("receive failed"))?
            .map(|s| *s.payload()))
    }

    /// The next sample, waiting at most `timeout` for it.
    ///
    /// The wait is a `ppoll` on the listener's socket, which keeps microsecond deadlines:
    /// iceoryx2's own `timed_wait` sets a socket receive timeout, which the kernel rounds to its
    /// timer tick (milliseconds), too coarse for a 244 µs period.
    #[inline]
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, IpcError> {
        let start = Instant::now();
        loop {
            if let Some(v) = self.try_recv()? {
                return Ok(Some(v));
            }
            let waited = start.elapsed();
            if waited >= timeout {
                return Ok(None);
            }
            // A notify that lands between receive() and the poll leaves the socket readable: not lost.
            // The fd lives as long as the listener.
            if crate::realtime::wait_readable(self.fd, timeout - waited) {
                // Consume the notifications, so the next ppoll blocks again.
                match self.listener.try_wait(|_| {}) {
                    Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                    Err(e) => return Err(IpcError::new("wait failed", e)),
                }
            }
        }
    }

    /// How many publishers the channel has now.
    pub fn publishers(&self) -> usize {
        self.publishers.dynamic_config().number_of_publishers()
    }
}

/// The daemon a telemetry message comes from.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Default,
    serde::Serialize,
    serde::Deserialize,
    strum::IntoStaticStr,
    strum::EnumString,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
#[repr(u32)]
pub enum Role {
    /// The rig and the clock.
    #[default]
    PlantSim = 0,
    /// Floors 2-3.
    NumericalSubstructure = 1,
    /// Compensation.
    Controller = 2,
}

impl Role {
    /// All roles in ring order.
    pub const ALL: [Role; 3] = [
        Role::PlantSim,
        Role::NumericalSubstructure,
        Role::Controller,
    ];

    /// The daemon before this one in the ring, whose output is this one's input.
    pub fn upstream(self) -> Role {
        match self {
            Role::PlantSim => Role::Controller,
            Role::NumericalSubstructure => Role::PlantSim,
            Role::Controller => Role::NumericalSubstructure,
        }
    }

    /// The service this daemon publishes its tick's output on.
    pub fn output_service(self) -> &'static str {
        match self {
            Role::PlantSim => MEASUREMENT,
            Role::NumericalSubstructure => TARGET,
            Role::Controller => COMMAND,
        }
    }

    /// The daemon's name, as in its binary `rths-<name>` and its report `<name>.json`.
    pub fn name(self) -> &'static str {
        self.into()
    }
}

/// Telemetry of one daemon, published about ten times a second outside the ring's messages.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct TelemetryMsg {
    /// A [`Role`] code.
    pub role: u32,
    /// A [`rths_model::safety::TestState`] code.
    pub state: u32,
    /// Ticks done.
    pub tick: u64,
    /// Ticks of the whole test.
    pub ticks_total: u64,
    /// Tick rate, Hz.
    pub fs_hz: f64,
    /// Late ticks so far (plant-sim).
    pub late_ticks: u64,
    /// Skipped tick slots so far (plant-sim).
    pub skipped_ticks: u64,
    /// Longest run of consecutive misses (plant-sim).
    pub max_consecutive_misses: u64,
    /// Wake-up lateness p50, p99, p99.9, max, µs (plant-sim).
    pub wake_us: [f64; 4],
    /// Ring closure after the tick p50, p99, p99.9, max, µs (plant-sim).
    pub ring_us: [f64; 4],
    /// This stage's compute time: last and max, µs.
    pub compute_us: [f64; 2],
    /// Running J2 and A2, % (controller).
    pub running_pct: [f64; 2],
    /// This stage's compute times so far, in coarse buckets.
    pub compute_hist: crate::buckets::Buckets,
    /// Wake-up lateness so far, in coarse buckets (plant-sim).
    pub wake_hist: crate::buckets::Buckets,
    /// Ring closure so far, in coarse buckets (plant-sim).
    pub ring_hist: crate::buckets::Buckets,
}
