//! A bridge to an external real-time target over UDP, the way labs reach a Speedgoat, a LabVIEW
//! target or a servo-controller process, and [`serve`], the other end for any [`Rig`].
//!
//! The host keeps the clock; the target is stepped by commands (lockstep). Per tick k the host sends
//! `Step(k, x_c, f_t)` in [`Rig::apply`], the target applies it over [k, k+1) and answers with the
//! reading of tick k+1, which [`Rig::measure`]`(k+1)` waits for at the next tick. `Arm` is answered
//! with the reading of tick 0; `Disarm` is not answered. Datagram layout, version 2, little-endian:
//!
//! ```text
//! command (host -> target), 72 bytes      reading (target -> host), 112 bytes
//!   0  u32  magic "RTHS"                    0  u32  magic "RTHS"
//!   4  u16  version = 2                     4  u16  version = 2
//!   6  u16  kind: 1 arm, 2 step, 3 disarm   6  u16  kind: 16 reading, 17 fault
//!   8  u64  session                         8  u64  session (the command's)
//!  16  u64  sequence number                16  u64  sequence number of the command answered
//!  24  u64  tick k                         24  u64  tick the reading is of
//!  32  f64  x_c, mm                        32  f64  x_p, mm
//!  40  f64  f_t, kN                        40  f64  x_e, mm
//!  48  u64  host clock, ns (echoed)        48  f64  v_e, mm/s
//!  56  [16] tag: HMAC-SHA256 of 0..56      56  f64  f_m, kN
//!                                          64  f64  f_true, kN (NaN if unknown)
//!                                          72  u64  host clock of the command answered, ns
//!                                          80  u32  status: 0 ok, else the target's fault code
//!                                          84  u32  reserved, 0
//!                                          88  u64  target's half of the session (answer to
//!                                               an Arm; 0 in the others)
//!                                          96  [16] tag: HMAC-SHA256 of 0..96
//! ```
//!
//! The tag is HMAC-SHA256 under the link's shared key (the empty key when there is none: then it
//! only checks integrity), truncated to its first 16 bytes. The session is agreed at arming: the
//! host draws a random half H and sends it in its `Arm`s; the target draws its own half T and sends
//! it in the answer; every later datagram of the test carries H ^ T. The host numbers its datagrams
//! 1, 2, 3, ...; the target, once armed, accepts only its peer's address, that session and a
//! sequence number beyond the last it accepted, and refuses an `Arm` of a half it has served
//! before; the host accepts only readings of its session answering a command it sent and not
//! answered yet. Anything else is dropped and counted, never answered, so a
//! forged or replayed datagram neither moves the rig nor stops the test. The target keeps its own
//! envelope besides the host's. The one exception to silence: an arming the target will not take
//! (another key, busy, replayed) is answered with a short [`RefusalDatagram`], so that the host
//! can say why rather than ask whether anything listens. A reading lost on the way is replaced by
//! the last one, up to `max_lost_ticks` in a row; a step lost on the way is held over by the target.

use crate::realtime::{now_ns, wait_readable};
use crate::timing::{Latency, Percentiles};
use hmac::{Hmac, KeyInit, Mac};
use rths_model::config::{Config, EnvelopeSection};
use rths_model::rig::{Command, LostReadings, Measurement, Reading, Rig, RigFault};
use rths_model::safety::{Envelope, Ramp};
use sha2::Sha256;
use std::collections::HashSet;
use std::fmt;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Protocol version carried by every datagram.
pub const VERSION: u16 = 2;
const MAGIC: [u8; 4] = *b"RTHS";
/// Length of the tag that ends every datagram, bytes.
pub const TAG_LEN: usize = 16;
/// Length of a command datagram.
pub const COMMAND_LEN: usize = 72;
/// Length of a reading datagram.
pub const READING_LEN: usize = 112;

/// The MAC of a link: HMAC-SHA256 under its shared key, or under the empty key when it has none.
#[derive(Clone)]
pub struct Authenticator {
    /// The keyed state, set up once; each datagram clones it (a copy on the stack, no allocation).
    mac: Hmac<Sha256>,
    keyed: bool,
}

impl fmt::Debug for Authenticator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Authenticator {{ keyed: {} }}", self.keyed)
    }
}

impl Authenticator {
    /// The MAC under `key`, or under the empty key (an integrity check only) without one.
    pub fn new(key: Option<&[u8]>) -> Self {
        let mac = <Hmac<Sha256> as KeyInit>::new_from_slice(key.unwrap_or(&[]))
            .expect("HMAC takes a key of any length");
        Authenticator {
            mac,
            keyed: key.is_some(),
        }
    }

    /// The MAC of a config's link: its key file's key, if it names one.
    pub fn of(c: &Config) -> Result<Self, RigFault> {
        let key = c
            .rig
            .udp
            .read_key()
            .map_err(|e| RigFault::Io(e.to_string()))?;
        Ok(Authenticator::new(key.as_deref()))
    }

    /// Whether a shared key is in use.
    pub fn keyed(&self) -> bool {
        self.keyed
    }

    /// Writes the tag of `b[..len - TAG_LEN]` into its last `TAG_LEN` bytes.
    fn seal(&self, b: &mut [u8]) {
        let n = b.len() - TAG_LEN;
        let mut m = self.mac.clone();
        m.update(&b[..n]);
        let tag = m.finalize().into_bytes();
        b[n..].copy_from_slice(&tag[..TAG_LEN]);
    }

    /// Whether the last `TAG_LEN` bytes of `b` are the tag of the rest (compared in constant time).
    fn verify(&self, b: &[u8]) -> bool {
        let n = b.len() - TAG_LEN;
        let mut m = self.mac.clone();
        m.update(&b[..n]);
        m.verify_truncated_left(&b[n..]).is_ok()
    }
}

/// Why a datagram was refused (kept without allocating: refusals are counted in the loop).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// Of the wrong length.
    Length(usize),
    /// Without the RTHS magic.
    Magic,
    /// Of another protocol version.
    Version(u16),
    /// Its tag does not match (forged, corrupted, or under another key).
    Tag,
    /// Of an unknown kind.
    Kind(u16),
    /// A reading whose kind and status disagree.
    Status,
    /// Of another session, or an arming of a session already served.
    Session,
    /// Not beyond the last one accepted (a replay), or answering a command never sent.
    Sequence,
    /// From an address other than the armed peer's.
    Peer,
    /// Not an arming, to a target that is not armed.
    NotArmed,
}

impl fmt::Display for Reject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reject::Length(n) => write!(f, "a datagram of {n} bytes"),
            Reject::Magic => write!(f, "a datagram without the RTHS magic"),
            Reject::Version(v) => write!(f, "protocol version {v}, expected {VERSION}"),
            Reject::Tag => write!(
                f,
                "a datagram whose tag does not match (forged, or another key)"
            ),
            Reject::Kind(k) => write!(f, "a datagram of unknown kind {k}"),
            Reject::Status => write!(f, "a reading whose kind and status disagree"),
            Reject::Session => write!(f, "a datagram of another session"),
            Reject::Sequence => write!(f, "a datagram out of sequence (replayed)"),
            Reject::Peer => write!(f, "a datagram from another address than the armed peer"),
            Reject::NotArmed => write!(f, "a command other than an arming to an idle target"),
        }
    }
}

/// What a command asks of the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum CommandKind {
    /// Get ready and answer with the reading of tick 0.
    Arm = 1,
    /// Apply the command over [k, k+1) and answer with the reading of tick k+1.
    Step = 2,
    /// Bring the actuator to a safe hold; no answer.
    Disarm = 3,
}

/// A decoded command datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandDatagram {
    /// What is asked.
    pub kind: CommandKind,
    /// The session the host drew at arming.
    pub session: u64,
    /// The host's datagram number in this session, from 1.
    pub seq: u64,
    /// The tick the command is for.
    pub tick: u64,
    /// Actuator command, mm.
    pub x_c: f64,
    /// Target force, kN.
    pub f_t: f64,
    /// The host's clock when sent, ns.
    pub host_ns: u64,
}

/// A decoded reading datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadingDatagram {
    /// The session of the command answered.
    pub session: u64,
    /// The sequence number of the command answered.
    pub seq: u64,
    /// The tick the reading is of.
    pub tick: u64,
    /// The sensors and the true force.
    pub reading: Reading,
    /// The host clock of the command this answers, ns.
    pub host_ns: u64,
    /// 0, or the target's fault code (the datagram's kind is then "fault").
    pub status: u32,
    /// In the answer to an `Arm`, the target's half of the session; 0 in the others.
    pub target_half: u64,
}

fn put(buf: &mut [u8], at: usize, bytes: &[u8]) {
    buf[at..at + bytes.len()].copy_from_slice(bytes);
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_bits(u64_at(b, at))
}

/// Checks length, magic, version and tag; returns the kind field.
fn check(b: &[u8], len: usize, auth: &Authenticator) -> Result<u16, Reject> {
    if b.len() != len {
        return Err(Reject::Length(b.len()));
    }
    if b[0..4] != MAGIC {
        return Err(Reject::Magic);
    }
    let version = u16_at(b, 4);
    if version != VERSION {
        return Err(Reject::Version(version));
    }
    if !auth.verify(b) {
        return Err(Reject::Tag);
    }
    Ok(u16_at(b, 6))
}

impl CommandDatagram {
    /// The datagram's bytes, tagged under `auth`.
    pub fn encode(&self, auth: &Authenticator) -> [u8; COMMAND_LEN] {
        let mut b = [0u8; COMMAND_LEN];
        put(&mut b, 0, &MAGIC);
        put(&mut b, 4, &VERSION.to_le_bytes());
        put(&mut b, 6, &(self.kind as u16).to_le_bytes());
        put(&mut b, 8, &self.session.to_le_bytes());
        put(&mut b, 16, &self.seq.to_le_bytes());
        put(&mut b, 24, &self.tick.to_le_bytes());
        put(&mut b, 32, &self.x_c.to_le_bytes());
        put(&mut b, 40, &self.f_t.to_le_bytes());
        put(&mut b, 48, &self.host_ns.to_le_bytes());
        auth.seal(&mut b);
        b
    }

    /// Decodes a command datagram and checks its layout and tag under `auth`.
    pub fn decode(b: &[u8], auth: &Authenticator) -> Result<Self, Reject> {
        let kind = match check(b, COMMAND_LEN, auth)? {
            1 => CommandKind::Arm,
            2 => CommandKind::Step,
            3 => CommandKind::Disarm,
            k => return Err(Reject::Kind(k)),
        };
        Ok(CommandDatagram {
            kind,
            session: u64_at(b, 8),
            seq: u64_at(b, 16),
            tick: u64_at(b, 24),
            x_c: f64_at(b, 32),
            f_t: f64_at(b, 40),
            host_ns: u64_at(b, 48),
        })
    }
}

const READING: u16 = 16;
const FAULT: u16 = 17;

impl ReadingDatagram {
    /// The datagram's bytes, tagged under `auth`.
    pub fn encode(&self, auth: &Authenticator) -> [u8; READING_LEN] {
        let mut b = [0u8; READING_LEN];
        let m = &self.reading.measurement;
        let kind = if self.status == 0 { READING } else { FAULT };
        put(&mut b, 0, &MAGIC);
        put(&mut b, 4, &VERSION.to_le_bytes());
        put(&mut b, 6, &kind.to_le_bytes());
        put(&mut b, 8, &self.session.to_le_bytes());
        put(&mut b, 16, &self.seq.to_le_bytes());
        put(&mut b, 24, &self.tick.to_le_bytes());
        for (i, v) in [m.x_p, m.x_e, m.v_e, m.f_m, self.reading.f_true]
            .iter()
            .enumerate()
        {
            put(&mut b, 32 + 8 * i, &v.to_le_bytes());
        }
        put(&mut b, 72, &self.host_ns.to_le_bytes());
        put(&mut b, 80, &self.status.to_le_bytes());
        put(&mut b, 88, &self.target_half.to_le_bytes());
        auth.seal(&mut b);
        b
    }

    /// Decodes a reading datagram and checks its layout and tag under `auth`.
    pub fn decode(b: &[u8], auth: &Authenticator) -> Result<Self, Reject> {
        let kind = check(b, READING_LEN, auth)?;
        if kind != READING && kind != FAULT {
            return Err(Reject::Kind(kind));
        }
        let status = u32_at(b, 80);
        if (kind == FAULT) != (status != 0) {
            return Err(Reject::Status);
        }
        Ok(ReadingDatagram {
            session: u64_at(b, 8),
            seq: u64_at(b, 16),
            tick: u64_at(b, 24),
            reading: Reading {
                measurement: Measurement {
                    x_p: f64_at(b, 32),
                    x_e: f64_at(b, 40),
                    v_e: f64_at(b, 48),
                    f_m: f64_at(b, 56),
                },
                f_true: f64_at(b, 64),
                // The wire carries no specimen states: hardware does not know them.
                f_r: f64::NAN,
                z: f64::NAN,
            },
            host_ns: u64_at(b, 72),
            status,
            target_half: u64_at(b, 88),
        })
    }
}

/// Length of a refusal datagram (target -> host): the answer to an arming the target will not take.
pub const REFUSAL_LEN: usize = 48;
const REFUSED: u16 = 18;

/// Why a target refused an arming, as it tells the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Refusal {
    /// The arming's tag does not match under the target's key: the two ends hold different keys,
    /// or one of them has none.
    Key = 1,
    /// The target is armed by another test.
    Busy = 2,
    /// The target served this arming's host half before (a replayed arming).
    Replayed = 3,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Refusal::Key => {
                "the arming's tag does not match under its key: the two ends hold different keys \
                 or one has none (rig.udp.key_file must name the same key on both)"
            }
            Refusal::Busy => "it is armed by another test (busy): start again when that one ends",
            Refusal::Replayed => "it served an arming of this session before (a replayed arming)",
        })
    }
}

/// A refusal datagram, little-endian:
///
/// ```text
///  0  u32  magic "RTHS"
///  4  u16  version = 2
///  6  u16  kind: 18 refused
///  8  u64  session of the arming refused (the host's half)
/// 16  u64  sequence number of the arming refused
/// 24  u32  why: 1 another key (or none), 2 busy, 3 a replayed arming
/// 28  u32  reserved, 0
/// 32  [16] tag: HMAC-SHA256 of 0..32 under the empty key
/// ```
///
/// Tagged under the empty key whatever the link's key (the two ends may not share one): it carries
/// no authority. The host only words its error with it when the arming gets no valid answer, and
/// keeps arming until then, so a forged refusal can neither stop nor arm anything. Shorter than
/// the arming it answers, so a target cannot be used to amplify traffic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RefusalDatagram {
    /// The session the refused arming carried.
    pub session: u64,
    /// The sequence number of the refused arming.
    pub seq: u64,
    /// Why.
    pub why: Refusal,
}

impl RefusalDatagram {
    /// The datagram's bytes.
    pub fn encode(&self) -> [u8; REFUSAL_LEN] {
        let mut b = [0u8; REFUSAL_LEN];
        put(&mut b, 0, &MAGIC);
        put(&mut b, 4, &VERSION.to_le_bytes());
        put(&mut b, 6, &REFUSED.to_le_bytes());
        put(&mut b, 8, &self.session.to_le_bytes());
        put(&mut b, 16, &self.seq.to_le_bytes());
        put(&mut b, 24, &(self.why as u32).to_le_bytes());
        Authenticator::new(None).seal(&mut b);
        b
    }

    /// Decodes a refusal datagram and checks its layout and (keyless) tag.
    pub fn decode(b: &[u8]) -> Result<Self, Reject> {
        let kind = check(b, REFUSAL_LEN, &Authenticator::new(None))?;
        if kind != REFUSED {
            return Err(Reject::Kind(kind));
        }
        let why = match u32_at(b, 24) {
            1 => Refusal::Key,
            2 => Refusal::Busy,
            3 => Refusal::Replayed,
            _ => return Err(Reject::Status),
        };
        Ok(RefusalDatagram {
            session: u64_at(b, 8),
            seq: u64_at(b, 16),
            why,
        })
    }
}

/// The session and sequence number of a datagram laid out as an arming (length, magic, version
/// and kind), whether or not its tag holds: what a refusal answers.
fn arming_fields(b: &[u8]) -> Option<(u64, u64)> {
    (b.len() == COMMAND_LEN
        && b[0..4] == MAGIC
        && u16_at(b, 4) == VERSION
        && u16_at(b, 6) == CommandKind::Arm as u16)
        .then(|| (u64_at(b, 8), u64_at(b, 16)))
}

/// Receive buffer asked for on both ends, bytes: a burst of datagrams (a forger's spray, a stall of
/// the receiving thread) should not push out the peer's own.
const RECEIVE_BUFFER: libc::c_int = 4 << 20;

/// Asks for a receive buffer of [`RECEIVE_BUFFER`] bytes; best effort, the kernel caps it at
/// `net.core.rmem_max`.
fn enlarge_receive_buffer(socket: &UdpSocket) {
    let v = RECEIVE_BUFFER;
    // SAFETY: a valid socket descriptor, and a pointer to a c_int with its size.
    unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&v as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
}

/// A fresh session id from the operating system's random source (never 0, which no session uses).
pub fn new_session() -> Result<u64, RigFault> {
    loop {
        let id = getrandom::u64().map_err(|e| RigFault::Io(format!("random session id: {e}")))?;
        if id != 0 {
            return Ok(id);
        }
    }
}

/// The host's end: a rig whose sensors and actuator are on the other side of a UDP socket.
#[derive(Debug)]
pub struct UdpRig {
    socket: UdpSocket,
    target: SocketAddr,
    timeout: Duration,
    arm_timeout: Duration,
    auth: Authenticator,
    /// The host's half of this test's session, drawn at arming.
    half: u64,
    /// This test's session: the host's half while arming, then both halves combined.
    session: u64,
    /// The sequence number of the last command sent.
    sent: u64,
    /// The sequence number of the last command whose answer was taken.
    answered: u64,
    /// The reading received for the tick [`Rig::measure`] asks for next.
    pending: Option<ReadingDatagram>,
    round_trip: Latency,
    /// Datagrams dropped as not this session's own (forged, replayed, corrupt).
    refused: u64,
    last_refusal: Option<Reject>,
    /// The target's refusal of this arming, if it sent one: what the error says when the arming
    /// gets no valid answer.
    refused_arming: Option<Refusal>,
    /// Most consecutive readings that may be lost, each replaced by the last one.
    max_lost: u64,
    /// Readings lost so far, and the current run of them.
    lost: LostReadings,
    lost_run: u64,
    /// The last reading taken: what a lost one is replaced by.
    last_reading: Reading,
}

impl UdpRig {
    /// Binds the config's local address, aims at its target and reads the link's key (no traffic
    /// until [`Rig::arm`]).
    pub fn connect(c: &Config) -> Result<Self, RigFault> {
        let u = &c.rig.udp;
        let io = |what: &str, e: std::io::Error| RigFault::Io(format!("{what}: {e}"));
        let target: SocketAddr = u.target.parse().map_err(|e| {
            RigFault::Io(format!(
                "rig.udp.target {:?} is not an address: {e}",
                u.target
            ))
        })?;
        let auth = Authenticator::of(c)?;
        let socket = UdpSocket::bind(&u.bind).map_err(|e| io(&format!("bind {}", u.bind), e))?;
        // Connected: the kernel itself drops datagrams from any other address.
        socket
            .connect(target)
            .map_err(|e| io(&format!("connect {target}"), e))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| io("non-blocking socket", e))?;
        enlarge_receive_buffer(&socket);
        Ok(UdpRig {
            socket,
            target,
            timeout: u.timeout(),
            arm_timeout: u.arm_timeout(),
            auth,
            half: 0,
            session: 0,
            sent: 0,
            answered: 0,
            pending: None,
            round_trip: Latency::new(),
            refused: 0,
            last_refusal: None,
            refused_arming: None,
            max_lost: u64::from(u.max_lost_ticks),
            lost: LostReadings::default(),
            lost_run: 0,
            last_reading: Reading::default(),
        })
    }

    /// Command-to-reading round trips seen so far.
    pub fn round_trip(&self) -> Percentiles {
        self.round_trip.percentiles()
    }

    /// Datagrams dropped so far as not this session's own, and why the last one was.
    pub fn refused(&self) -> (u64, Option<Reject>) {
        (self.refused, self.last_refusal)
    }

    fn send(&mut self, kind: CommandKind, tick: u64, x_c: f64, f_t: f64) -> Result<(), RigFault> {
        self.sent += 1;
        let d = CommandDatagram {
            kind,
            session: self.session,
            seq: self.sent,
            tick,
            x_c,
            f_t,
            host_ns: now_ns(),
        };
        self.socket
            .send(&d.encode(&self.auth))
            .map(|_| ())
            .map_err(|e| RigFault::Io(format!("send to {}: {e}", self.target)))
    }

    fn refuse(&mut self, why: Reject) {
        self.refused += 1;
        self.last_refusal = Some(why);
    }

    /// Waits up to `timeout` for the reading of `tick`, dropping older ones and any that are not
    /// this session's answer to a command sent.
    fn receive(&mut self, tick: u64, timeout: Duration) -> Result<ReadingDatagram, RigFault> {
        let start = Instant::now();
        let mut buf = [0u8; READING_LEN + 1];
        loop {
            match self.socket.recv(&mut buf) {
                Ok(REFUSAL_LEN) => match RefusalDatagram::decode(&buf[..REFUSAL_LEN]) {
                    // The target's refusal of this arming: kept to say why, if no answer comes.
                    Ok(r) if self.session == self.half && r.session == self.half => {
                        self.refused_arming = Some(r.why);
                        self.refuse(Reject::Session);
                    }
                    Ok(_) => self.refuse(Reject::Session),
                    Err(why) => self.refuse(why),
                },
                Ok(n) => match ReadingDatagram::decode(&buf[..n], &self.auth) {
                    Err(why) => self.refuse(why),
                    // The answer to an arming retried after its first answer: already taken.
                    Ok(d) if d.session == self.half && self.session != self.half => {}
                    Ok(d) if d.session != self.session => self.refuse(Reject::Session),
                    Ok(d) if d.seq <= self.answered || d.seq > self.sent => {
                        self.refuse(Reject::Sequence)
                    }
                    Ok(d) => {
                        self.answered = d.seq;
                        if d.status != 0 {
                            return Err(RigFault::Tripped(format!(
                                "the target reports fault code {} at tick {}",
                                d.status, d.tick
                            )));
                        }
                        if d.tick == tick {
                            self.round_trip
                                .record_ns(now_ns().saturating_sub(d.host_ns));
                            return Ok(d);
                        }
                        if d.tick > tick {
                            return Err(RigFault::Protocol(format!(
                                "reading of tick {} while waiting for tick {tick}",
                                d.tick
                            )));
                        }
                        // Older: it answers a command the host already gave up on.
                    }
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                // A refused port (nobody listening yet) reads as ECONNREFUSED on a connected socket.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(RigFault::Io(format!("receive from {}: {e}", self.target))),
            }
            let waited = start.elapsed();
            if waited >= timeout {
                return Err(RigFault::Timeout {
                    tick,
                    waited_ms: waited.as_secs_f64() * 1e3,
                });
            }
            wait_readable(
                self.socket.as_raw_fd(),
                (timeout - waited).min(Duration::from_millis(50)),
            );
        }
    }
}

impl Rig for UdpRig {
    fn name(&self) -> &'static str {
        "udp"
    }

    /// Draws this test's session and sends `Arm` until the reading of tick 0 comes back (the
    /// target may start after the host).
    fn arm(&mut self) -> Result<(), RigFault> {
        self.half = new_session()?;
        self.session = self.half;
        self.refused_arming = None;
        tracing::info!(
            target_addr = %self.target,
            timeout_ms = self.arm_timeout.as_millis() as u64,
            "arming the UDP target"
        );
        let start = Instant::now();
        loop {
            self.send(CommandKind::Arm, 0, 0.0, 0.0)?;
            match self.receive(0, Duration::from_millis(100)) {
                Ok(d) if d.target_half == 0 || d.target_half == self.half => {
                    return Err(RigFault::Protocol(
                        "the target's answer to the arming has no half of the session".into(),
                    ));
                }
                Ok(d) => {
                    // From here on every datagram carries the session both sides agreed.
                    self.session = self.half ^ d.target_half;
                    self.pending = Some(d);
                    return Ok(());
                }
                Err(RigFault::Timeout { .. }) if start.elapsed() < self.arm_timeout => continue,
                Err(RigFault::Timeout { .. }) => {
                    let waited_ms = start.elapsed().as_secs_f64() * 1e3;
                    // The target's own refusal says most; answers that were all refused say more
                    // than silence: another version or key.
                    if let Some(why) = self.refused_arming {
                        return Err(RigFault::Protocol(format!(
                            "the target {} refused the arming: {why} (waited {waited_ms:.0} ms)",
                            self.target
                        )));
                    }
                    return Err(match self.last_refusal {
                        Some(why) => RigFault::Protocol(format!(
                            "no valid answer to the arming within {waited_ms:.0} ms; {} datagrams \
                             refused, the last: {why}",
                            self.refused
                        )),
                        None => RigFault::Unanswered {
                            target: self.target.to_string(),
                            waited_ms,
                        },
                    });
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// The reading of `tick`; one that does not come within the timeout is lost, and up to
    /// `max_lost_ticks` of them in a row are each replaced by the last reading taken (counted).
    #[inline]
    fn measure(&mut self, tick: u64) -> Result<Reading, RigFault> {
        let got = match self.pending.take() {
            Some(d) if d.tick == tick => Ok(d),
            _ => self.receive(tick, self.timeout),
        };
        match got {
            Ok(d) => {
                self.lost_run = 0;
                self.last_reading = d.reading;
                Ok(d.reading)
            }
            Err(RigFault::Timeout { .. }) if self.lost_run < self.max_lost => {
                self.lost_run += 1;
                self.lost.total += 1;
                self.lost.longest_run = self.lost.longest_run.max(self.lost_run);
                Ok(self.last_reading)
            }
            Err(e) => Err(e),
        }
    }

    #[inline]
    fn apply(&mut self, command: &Command) -> Result<(), RigFault> {
        self.send(CommandKind::Step, command.tick, command.x_c, command.f_t)
    }

    fn disarm(&mut self) {
        let _ = self.send(CommandKind::Disarm, 0, 0.0, 0.0);
    }

    fn round_trip_us(&self) -> Option<Percentiles> {
        Some(self.round_trip())
    }

    fn refused_datagrams(&self) -> Option<u64> {
        Some(self.refused)
    }

    fn lost_readings(&self) -> Option<LostReadings> {
        Some(self.lost)
    }
}

/// What [`serve`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServeStats {
    /// Tests armed.
    pub tests: u64,
    /// Steps applied.
    pub steps: u64,
    /// Datagrams refused (bad layout or tag, another peer or session, replayed, out of sequence),
    /// and steps refused after an envelope trip.
    pub refused: u64,
    /// Tests the server's own envelope stopped.
    pub trips: u64,
    /// Tests given up because the armed peer fell silent.
    pub lapsed: u64,
    /// Ticks whose step was lost on the way, over which the rig held the last command.
    pub held: u64,
}

/// Most ticks of lost steps in a row a server holds the last command over; a step further ahead
/// is out of sequence.
pub const MAX_HELD_TICKS: u64 = rths_model::config::MAX_LOST_TICKS as u64;

/// Fault code of a step out of sequence.
pub const FAULT_SEQUENCE: u32 = 1;
/// Fault code of a rig that failed its step.
pub const FAULT_RIG: u32 = 2;
/// Fault code of a target that left (or was commanded out of) its own envelope: it has ramped to
/// a hold and applies no further step of this session.
pub const FAULT_ENVELOPE: u32 = 3;

/// An armed server that hears nothing valid from its peer this long holds and disarms.
pub const PEER_SILENCE: Duration = Duration::from_secs(10);

/// How [`serve`] guards its rig.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// The link's MAC (keyed or not).
    pub auth: Authenticator,
    /// The served rig's own envelope and the tick rate its velocity is taken at; `None`: unchecked.
    pub envelope: Option<(EnvelopeSection, f64)>,
    /// Exit after the first test is disarmed (or lapses).
    pub once: bool,
}

impl ServeOptions {
    /// The options a config gives: its key, its `[rig.envelope]` when enabled.
    pub fn of(c: &Config, once: bool) -> Result<Self, RigFault> {
        Ok(ServeOptions {
            auth: Authenticator::of(c)?,
            envelope: c
                .rig
                .envelope
                .enabled
                .then(|| (c.rig.envelope.clone(), c.test.fs_hz)),
            once,
        })
    }
}

/// One armed test on the server.
struct Session {
    peer: SocketAddr,
    /// The host's half, which its `Arm`s carry, and the target's.
    host_half: u64,
    target_half: u64,
    /// Both halves combined: what every later datagram carries.
    id: u64,
    /// The last sequence number accepted.
    seq: u64,
    /// The tick the next step must be for.
    next: u64,
    rig: Box<dyn Rig>,
    envelope: Option<Envelope>,
    ramp_ticks: u64,
    /// The last command applied and the last reading taken.
    last_x_c: f64,
    last_f_t: f64,
    last: Reading,
    /// The rig's own tick count (it goes on through a ramp-out).
    rig_tick: u64,
    tripped: bool,
    heard: Instant,
}

impl Session {
    /// Ramps the command from the last one to the piston's measured position, and the force to
    /// zero, over the envelope's ramp time (the target's own clock), then holds.
    fn ramp_out(&mut self) {
        let n = self.ramp_ticks;
        let (mut x, mut f) = (
            Ramp::new(self.last_x_c, self.last.measurement.x_p, n),
            Ramp::new(self.last_f_t, 0.0, n),
        );
        for _ in 0..n {
            let command = Command {
                tick: self.rig_tick,
                x_c: x.step().0,
                f_t: f.step().0,
            };
            if self.rig.apply(&command).is_err() {
                break;
            }
            self.rig_tick += 1;
            match self.rig.measure(self.rig_tick) {
                Ok(r) => self.last = r,
                Err(_) => break,
            }
        }
        self.tripped = true;
    }

    /// Applies an authentic step and returns its answer (reading and status).
    fn step(&mut self, c: &CommandDatagram, stats: &mut ServeStats) -> (u64, Reading, u32) {
        if self.tripped {
            stats.refused += 1;
            return (c.tick + 1, self.last, FAULT_ENVELOPE);
        }
        if c.tick > self.next && c.tick - self.next <= MAX_HELD_TICKS {
            // The steps before it were lost on the way: the rig holds the last command over
            // their ticks, as hardware left without a command does, and stays in step with the host.
            while self.next < c.tick {
                let held = Command {
                    tick: self.next,
                    x_c: self.last_x_c,
                    f_t: self.last_f_t,
                };
                if self.rig.apply(&held).is_err() {
                    return (c.tick, Reading::default(), FAULT_RIG);
                }
                self.next += 1;
                self.rig_tick = self.next;
                match self.rig.measure(self.next) {
                    Ok(r) => self.last = r,
                    Err(_) => return (c.tick, Reading::default(), FAULT_RIG),
                }
                stats.held += 1;
                if let Some(e) = &mut self.envelope
                    && e.check_measurement(self.next, &self.last.measurement)
                        .is_err()
                {
                    stats.trips += 1;
                    self.ramp_out();
                    return (c.tick + 1, self.last, FAULT_ENVELOPE);
                }
            }
        }
        if c.tick != self.next {
            stats.refused += 1;
            return (c.tick, Reading::default(), FAULT_SEQUENCE);
        }
        self.next += 1;
        if let Some(e) = &self.envelope
            && e.check_command(c.tick, c.x_c).is_err()
        {
            // Never applied: the target refuses a command beyond its range, whoever sent it.
            stats.trips += 1;
            self.ramp_out();
            return (c.tick + 1, self.last, FAULT_ENVELOPE);
        }
        let command = Command {
            tick: c.tick,
            x_c: c.x_c,
            f_t: c.f_t,
        };
        if self.rig.apply(&command).is_err() {
            return (c.tick + 1, Reading::default(), FAULT_RIG);
        }
        self.rig_tick = c.tick + 1;
        let reading = match self.rig.measure(c.tick + 1) {
            Ok(r) => r,
            Err(_) => return (c.tick + 1, Reading::default(), FAULT_RIG),
        };
        (self.last_x_c, self.last_f_t, self.last) = (c.x_c, c.f_t, reading);
        stats.steps += 1;
        if let Some(e) = &mut self.envelope
            && e.check_measurement(c.tick + 1, &reading.measurement)
                .is_err()
        {
            stats.trips += 1;
            self.ramp_out();
            return (c.tick + 1, reading, FAULT_ENVELOPE);
        }
        (c.tick + 1, reading, 0)
    }
}

/// Serves a rig behind `socket` until `stop` is set, or after the first test when `once`: a fresh
/// rig from `make` for every accepted `Arm`, one reading per `Step`. Once armed it answers its peer
/// only (address, session, a sequence number beyond the last), refuses an `Arm` of any session it
/// served before, and enforces its own envelope whatever the host commands.
pub fn serve(
    socket: &UdpSocket,
    make: &mut dyn FnMut() -> Box<dyn Rig>,
    stop: &AtomicBool,
    options: &ServeOptions,
) -> Result<ServeStats, RigFault> {
    let io = |e: std::io::Error| RigFault::Io(e.to_string());
    socket.set_nonblocking(true).map_err(io)?;
    enlarge_receive_buffer(socket);
    let auth = &options.auth;
    let mut stats = ServeStats::default();
    let mut armed: Option<Session> = None;
    let mut served: HashSet<u64> = HashSet::new();
    let mut buf = [0u8; COMMAND_LEN + 1];
    while !stop.load(Ordering::Relaxed) {
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                if armed
                    .as_ref()
                    .is_some_and(|s| s.heard.elapsed() > PEER_SILENCE)
                {
                    // The host died or was cut off: hold, and be ready for the next test.
                    if let Some(mut s) = armed.take() {
                        s.rig.disarm();
                    }
                    stats.lapsed += 1;
                    if options.once {
                        break;
                    }
                }
                wait_readable(socket.as_raw_fd(), Duration::from_millis(100));
                continue;
            }
            Err(e) => return Err(io(e)),
        };
        // An arming refused is answered with why, unless it is from the armed peer (whose own
        // retries are answered below); nothing else refused is ever answered.
        let refuse_arming = |why: Refusal, armed: &Option<Session>| -> Result<(), RigFault> {
            let Some((session, seq)) = arming_fields(&buf[..n]) else {
                return Ok(());
            };
            if armed.as_ref().is_some_and(|s| s.peer == from) {
                return Ok(());
            }
            let d = RefusalDatagram { session, seq, why };
            match socket.send_to(&d.encode(), from) {
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
                r => r.map(|_| ()).map_err(io),
            }
        };
        let c = match CommandDatagram::decode(&buf[..n], auth) {
            Ok(c) => c,
            Err(why) => {
                stats.refused += 1;
                if why == Reject::Tag {
                    refuse_arming(Refusal::Key, &armed)?;
                }
                continue;
            }
        };
        let reply = |tick: u64, reading: Reading, status: u32, target_half: u64| {
            let d = ReadingDatagram {
                session: c.session,
                seq: c.seq,
                tick,
                reading,
                host_ns: c.host_ns,
                status,
                target_half,
            };
            match socket.send_to(&d.encode(auth), from) {
                // A full send buffer loses this answer as the network would; the host times out.
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
                r => r.map(|_| ()).map_err(io),
            }
        };
        if armed.is_none() && c.kind == CommandKind::Arm && served.contains(&c.session) {
            stats.refused += 1;
            refuse_arming(Refusal::Replayed, &armed)?;
            continue;
        }
        if armed.as_ref().is_some_and(|s| s.peer != from) && c.kind == CommandKind::Arm {
            stats.refused += 1;
            refuse_arming(Refusal::Busy, &armed)?;
            continue;
        }
        let Some(s) = armed.as_mut() else {
            if c.kind != CommandKind::Arm || c.session == 0 || !served.insert(c.session) {
                stats.refused += 1;
                continue;
            }
            let mut rig = make();
            rig.arm()?;
            let reading = rig.measure(0)?;
            let envelope = options
                .envelope
                .as_ref()
                .map(|(e, fs)| Envelope::new(e, *fs));
            let ramp_ticks = options
                .envelope
                .as_ref()
                .map_or(1, |(e, fs)| (e.ramp_s * fs).round().max(1.0) as u64);
            // The target's half: a replayed arming of an earlier test gets a session that none of
            // that test's datagrams carries.
            let target_half = loop {
                let t = new_session()?;
                if t != c.session {
                    break t;
                }
            };
            let mut s = Session {
                peer: from,
                host_half: c.session,
                target_half,
                id: c.session ^ target_half,
                seq: c.seq,
                next: 0,
                rig,
                envelope,
                ramp_ticks,
                last_x_c: 0.0,
                last_f_t: 0.0,
                last: reading,
                rig_tick: 0,
                tripped: false,
                heard: Instant::now(),
            };
            let outside = s
                .envelope
                .as_mut()
                .is_some_and(|e| e.check_measurement(0, &reading.measurement).is_err());
            let status = if outside {
                stats.trips += 1;
                s.tripped = true;
                FAULT_ENVELOPE
            } else {
                0
            };
            stats.tests += 1;
            armed = Some(s);
            reply(0, reading, status, target_half)?;
            continue;
        };
        let retried_arm = c.kind == CommandKind::Arm && c.session == s.host_half;
        if from != s.peer || (c.session != s.id && !retried_arm) || c.seq <= s.seq {
            stats.refused += 1;
            continue;
        }
        s.seq = c.seq;
        s.heard = Instant::now();
        match c.kind {
            // The host repeats its arming until answered: answer again until the first step.
            CommandKind::Arm if retried_arm && s.next == 0 && !s.tripped => {
                reply(0, s.last, 0, s.target_half)?
            }
            CommandKind::Arm => stats.refused += 1,
            CommandKind::Step => {
                let (tick, reading, status) = s.step(&c, &mut stats);
                reply(tick, reading, status, 0)?;
            }
            CommandKind::Disarm => {
                if let Some(mut s) = armed.take() {
                    s.rig.disarm();
                }
                if options.once {
                    break;
                }
            }
        }
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(session: u64, seq: u64, tick: u64, x_c: f64) -> CommandDatagram {
        CommandDatagram {
            kind: CommandKind::Step,
            session,
            seq,
            tick,
            x_c,
            f_t: 0.1 + 0.2,
            host_ns: 42,
        }
    }

    #[test]
    fn datagrams_round_trip_bit_for_bit() {
        let auth = Authenticator::new(Some(b"0123456789abcdef"));
        let c = step(0xdead_beef, 7, 123_456, -1.234_567_890_123);
        assert_eq!(CommandDatagram::decode(&c.encode(&auth), &auth), Ok(c));
        let r = ReadingDatagram {
            session: 0xdead_beef,
            seq: 7,
            tick: 7,
            reading: Reading {
                measurement: Measurement {
                    x_p: 1.0,
                    x_e: -2.5e-9,
                    v_e: 3.0,
                    f_m: 0.3,
                },
                f_true: f64::NAN,
                f_r: f64::NAN,
                z: f64::NAN,
            },
            host_ns: 9,
            status: 0,
            target_half: 3,
        };
        let back = ReadingDatagram::decode(&r.encode(&auth), &auth).unwrap();
        assert_eq!(back.reading.measurement, r.reading.measurement);
        assert!(back.reading.f_true.is_nan() && back.tick == 7 && back.host_ns == 9);
        assert_eq!(
            (back.session, back.seq, back.target_half),
            (0xdead_beef, 7, 3)
        );
    }

    #[test]
    fn corrupt_datagrams_and_datagrams_under_another_key_are_refused() {
        let auth = Authenticator::new(None);
        let c = step(1, 1, 0, 0.0).encode(&auth);
        for (i, why) in [
            (0, Reject::Magic),
            (4, Reject::Version(VERSION ^ 1)),
            (33, Reject::Tag),
            (70, Reject::Tag),
        ] {
            let mut b = c;
            b[i] ^= 1;
            assert_eq!(CommandDatagram::decode(&b, &auth), Err(why), "byte {i}");
        }
        assert_eq!(
            CommandDatagram::decode(&c[..40], &auth),
            Err(Reject::Length(40))
        );
        let keyed = Authenticator::new(Some(b"0123456789abcdef"));
        let other = Authenticator::new(Some(b"0123456789abcdeF"));
        let k = step(1, 1, 0, 0.0).encode(&keyed);
        assert!(CommandDatagram::decode(&k, &keyed).is_ok());
        assert_eq!(CommandDatagram::decode(&k, &other), Err(Reject::Tag));
        assert_eq!(CommandDatagram::decode(&k, &auth), Err(Reject::Tag));
        assert_eq!(CommandDatagram::decode(&c, &keyed), Err(Reject::Tag));
    }

    /// A server on loopback with the paper's virtual rig and its envelope, and a client socket.
    fn server(key: Option<&'static [u8]>) -> (SocketAddr, UdpSocket, Arc<AtomicBool>) {
        let c = rths_model::config::Config::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/paper.toml"
        )))
        .unwrap();
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = socket.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let mut options = ServeOptions::of(&c, false).unwrap();
        options.auth = Authenticator::new(key);
        std::thread::spawn(move || {
            let mut make = || -> Box<dyn Rig> { Box::new(rths_model::rig::VirtualRig::new(&c)) };
            serve(&socket, &mut make, &flag, &options)
        });
        let client = UdpSocket::bind("127.0.0.1:0").unwrap();
        client
            .set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        (addr, client, stop)
    }

    fn answer(client: &UdpSocket, auth: &Authenticator) -> Option<ReadingDatagram> {
        let mut buf = [0u8; READING_LEN];
        let n = client.recv(&mut buf).ok()?;
        Some(ReadingDatagram::decode(&buf[..n], auth).unwrap())
    }

    use std::sync::Arc;

    #[test]
    fn an_armed_server_answers_its_session_only_and_never_a_replay() {
        let auth = Authenticator::new(None);
        let (addr, host, stop) = server(None);
        let send = |s: &UdpSocket, d: CommandDatagram| {
            s.send_to(&d.encode(&auth), addr).unwrap();
        };
        let arm = CommandDatagram {
            kind: CommandKind::Arm,
            ..step(77, 1, 0, 0.0)
        };
        send(&host, arm);
        let armed = answer(&host, &auth).unwrap();
        assert_eq!((armed.tick, armed.session), (0, 77));
        assert!(armed.target_half != 0);
        // The session both halves make; the host's half alone no longer moves the rig.
        let id = 77 ^ armed.target_half;
        send(&host, step(77, 2, 0, 5.0));
        send(&host, step(id, 3, 0, 0.1));
        let first = answer(&host, &auth).unwrap();
        assert_eq!((first.tick, first.seq, first.status), (1, 3, 0));
        // The same step again (a replay), another session, another peer, an arming: no answer.
        send(&host, step(id, 3, 1, 0.1));
        send(&host, step(id ^ 1, 4, 1, 5.0));
        send(
            &host,
            CommandDatagram {
                kind: CommandKind::Arm,
                ..step(79, 1, 0, 0.0)
            },
        );
        let forger = UdpSocket::bind("127.0.0.1:0").unwrap();
        send(&forger, step(id, 9, 1, 5.0));
        send(
            &forger,
            CommandDatagram {
                kind: CommandKind::Disarm,
                ..step(id, 10, 0, 0.0)
            },
        );
        assert!(answer(&host, &auth).is_none());
        send(&host, step(id, 4, 1, 0.1));
        let second = answer(&host, &auth).unwrap();
        assert_eq!((second.tick, second.seq, second.status), (2, 4, 0));
        stop.store(true, Ordering::Relaxed);
    }

    #[test]
    fn a_server_given_a_step_after_lost_ones_holds_over_their_ticks_and_stays_in_step() {
        let auth = Authenticator::new(None);
        let (addr, host, stop) = server(None);
        let send = |d: CommandDatagram| {
            host.send_to(&d.encode(&auth), addr).unwrap();
        };
        send(CommandDatagram {
            kind: CommandKind::Arm,
            ..step(11, 1, 0, 0.0)
        });
        let id = 11 ^ answer(&host, &auth).unwrap().target_half;
        send(step(id, 2, 0, 0.1));
        assert_eq!(answer(&host, &auth).unwrap().tick, 1);
        // The steps of ticks 1 and 2 never arrive; the step of tick 3 is taken after two holds.
        send(step(id, 5, 3, 0.1));
        let a = answer(&host, &auth).unwrap();
        assert_eq!((a.tick, a.status), (4, 0), "{a:?}");
        send(step(id, 6, 4, 0.1));
        assert_eq!(answer(&host, &auth).unwrap().tick, 5);
        // Further ahead than a server holds over: out of sequence.
        send(step(id, 7, 5 + MAX_HELD_TICKS + 1, 0.1));
        assert_eq!(answer(&host, &auth).unwrap().status, FAULT_SEQUENCE);
        stop.store(true, Ordering::Relaxed);
    }

    /// The refusal `socket` gets for `arm`, if any within its timeout.
    fn refusal(socket: &UdpSocket, addr: SocketAddr, arm: &[u8]) -> Option<RefusalDatagram> {
        socket.send_to(arm, addr).unwrap();
        let mut buf = [0u8; READING_LEN];
        let n = socket.recv(&mut buf).ok()?;
        Some(RefusalDatagram::decode(&buf[..n]).unwrap())
    }

    #[test]
    fn an_arming_a_server_will_not_take_is_answered_with_why_and_only_that() {
        let key = b"0123456789abcdef";
        let (link, other) = (
            Authenticator::new(Some(key)),
            Authenticator::new(Some(b"0123456789abcdeF")),
        );
        let (addr, host, stop) = server(Some(key));
        let arm = |half| CommandDatagram {
            kind: CommandKind::Arm,
            ..step(half, 1, 0, 0.0)
        };
        // Under another key (or none): the tag does not hold.
        let r = refusal(&host, addr, &arm(21).encode(&other)).unwrap();
        assert_eq!((r.why, r.session, r.seq), (Refusal::Key, 21, 1));
        let r = refusal(&host, addr, &arm(22).encode(&Authenticator::new(None))).unwrap();
        assert_eq!(r.why, Refusal::Key);
        // A refused step is never answered, whatever its tag.
        host.send_to(&step(23, 2, 0, 1.0).encode(&other), addr)
            .unwrap();
        let mut buf = [0u8; READING_LEN];
        assert!(host.recv(&mut buf).is_err());
        // Armed by one host, busy for another.
        host.send_to(&arm(24).encode(&link), addr).unwrap();
        assert_eq!(answer(&host, &link).unwrap().tick, 0);
        let second = UdpSocket::bind("127.0.0.1:0").unwrap();
        second
            .set_read_timeout(Some(Duration::from_millis(300)))
            .unwrap();
        let r = refusal(&second, addr, &arm(25).encode(&link)).unwrap();
        assert_eq!((r.why, r.session), (Refusal::Busy, 25));
        stop.store(true, Ordering::Relaxed);
        // A refusal is shorter than the arming it answers: no amplification.
        const { assert!(REFUSAL_LEN < COMMAND_LEN) };
    }

    #[test]
    fn a_server_commanded_beyond_its_envelope_ramps_out_and_refuses_further_steps() {
        let auth = Authenticator::new(None);
        let (addr, host, stop) = server(None);
        let send = |d: CommandDatagram| {
            host.send_to(&d.encode(&auth), addr).unwrap();
        };
        send(CommandDatagram {
            kind: CommandKind::Arm,
            ..step(5, 1, 0, 0.0)
        });
        let id = 5 ^ answer(&host, &auth).unwrap().target_half;
        let mut peak = 0.0f64;
        let mut tripped_at = None;
        for k in 0..4096u64 {
            // A ramp of the command to 60 mm over 0.5 s: far past the 10 mm stroke.
            send(step(id, k + 2, k, (k as f64 / 2048.0).min(1.0) * 60.0));
            let a = answer(&host, &auth).unwrap();
            if a.status == 0 {
                assert!(
                    tripped_at.is_none(),
                    "a step applied after the trip at tick {k}"
                );
                peak = peak.max(a.reading.measurement.x_p.abs());
            } else {
                assert_eq!(a.status, FAULT_ENVELOPE);
                tripped_at.get_or_insert(k);
            }
        }
        assert!(tripped_at.is_some(), "never tripped; peak x_p {peak}");
        assert!(
            peak <= 10.0,
            "x_p {peak} mm reported as within the envelope"
        );
        stop.store(true, Ordering::Relaxed);
    }
}
