//! The link's datagrams (layout in the module above), their tags, and the socket both ends use.

use hmac::{Hmac, KeyInit, Mac};
use rths_model::config::Config;
use rths_model::rig::{Measurement, Reading, RigFault};
use sha2::Sha256;
use std::fmt;
use std::net::UdpSocket;
use std::os::fd::AsRawFd;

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
pub(super) fn arming_fields(b: &[u8]) -> Option<(u64, u64)> {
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
pub(super) fn enlarge_receive_buffer(socket: &UdpSocket) {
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
