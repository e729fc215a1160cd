//! A bridge to an external real-time target over UDP, the way labs reach a Speedgoat, a LabVIEW
//! target or a servo-controller process, and [`serve`], the other end for any [`Rig`].
//!
//! The host keeps the clock; the target is stepped by commands (lockstep). Per tick k the host sends
//! `Step(k, x_c, f_t)` in [`Rig::apply`], the target applies it over [k, k+1) and answers with the
//! reading of tick k+1, which [`Rig::measure`]`(k+1)` waits for at the next tick. `Arm` is answered
//! with the reading of tick 0; `Disarm` is not answered. Datagram layout, version 1, little-endian:
//!
//! ```text
//! command (host -> target), 48 bytes      reading (target -> host), 72 bytes
//!   0  u32  magic "RTHS"                    0  u32  magic "RTHS"
//!   4  u16  version = 1                     4  u16  version = 1
//!   6  u16  kind: 1 arm, 2 step, 3 disarm   6  u16  kind: 16 reading, 17 fault
//!   8  u64  tick k                          8  u64  tick the reading is of
//!  16  f64  x_c, mm                        16  f64  x_p, mm
//!  24  f64  f_t, kN                        24  f64  x_e, mm
//!  32  u64  host clock, ns (echoed)        32  f64  v_e, mm/s
//!  40  u32  reserved, 0                    40  f64  f_m, kN
//!  44  u32  CRC-32 of bytes 0..44          48  f64  f_true, kN (NaN if unknown)
//!                                          56  u64  host clock of the command answered, ns
//!                                          64  u32  status: 0 ok, else the target's fault code
//!                                          68  u32  CRC-32 of bytes 0..68
//! ```
//!
//! A datagram with a wrong magic, version, length or checksum is a protocol fault; a reading older
//! than the one awaited is dropped (it answers a command the host already gave up on); no reading
//! within `timeout_ms` is a timeout fault. Either stops the test.

use crate::realtime::{now_ns, wait_readable};
use crate::timing::{Latency, Percentiles};
use rths_model::config::Config;
use rths_model::rig::{Command, Measurement, Reading, Rig, RigFault};
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Protocol version carried by every datagram.
pub const VERSION: u16 = 1;
const MAGIC: [u8; 4] = *b"RTHS";
/// Length of a command datagram.
pub const COMMAND_LEN: usize = 48;
/// Length of a reading datagram.
pub const READING_LEN: usize = 72;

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
    /// The tick the reading is of.
    pub tick: u64,
    /// The sensors and the true force.
    pub reading: Reading,
    /// The host clock of the command this answers, ns.
    pub host_ns: u64,
    /// 0, or the target's fault code (the datagram's kind is then "fault").
    pub status: u32,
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

/// Checks length, magic, version and checksum; returns the kind field.
fn check(b: &[u8], len: usize, what: &str) -> Result<u16, RigFault> {
    if b.len() != len {
        return Err(RigFault::Protocol(format!(
            "{what} of {} bytes, expected {len}",
            b.len()
        )));
    }
    if b[0..4] != MAGIC {
        return Err(RigFault::Protocol(format!("{what} without the RTHS magic")));
    }
    let version = u16_at(b, 4);
    if version != VERSION {
        return Err(RigFault::Protocol(format!(
            "{what} of protocol version {version}, expected {VERSION}"
        )));
    }
    let crc = crc32fast::hash(&b[..len - 4]);
    if crc != u32_at(b, len - 4) {
        return Err(RigFault::Protocol(format!("{what} with a bad checksum")));
    }
    Ok(u16_at(b, 6))
}

impl CommandDatagram {
    /// The datagram's bytes.
    pub fn encode(&self) -> [u8; COMMAND_LEN] {
        let mut b = [0u8; COMMAND_LEN];
        put(&mut b, 0, &MAGIC);
        put(&mut b, 4, &VERSION.to_le_bytes());
        put(&mut b, 6, &(self.kind as u16).to_le_bytes());
        put(&mut b, 8, &self.tick.to_le_bytes());
        put(&mut b, 16, &self.x_c.to_le_bytes());
        put(&mut b, 24, &self.f_t.to_le_bytes());
        put(&mut b, 32, &self.host_ns.to_le_bytes());
        let crc = crc32fast::hash(&b[..COMMAND_LEN - 4]);
        put(&mut b, COMMAND_LEN - 4, &crc.to_le_bytes());
        b
    }

    /// Decodes and checks a command datagram.
    pub fn decode(b: &[u8]) -> Result<Self, RigFault> {
        let kind = match check(b, COMMAND_LEN, "command")? {
            1 => CommandKind::Arm,
            2 => CommandKind::Step,
            3 => CommandKind::Disarm,
            k => return Err(RigFault::Protocol(format!("command of unknown kind {k}"))),
        };
        Ok(CommandDatagram {
            kind,
            tick: u64_at(b, 8),
            x_c: f64_at(b, 16),
            f_t: f64_at(b, 24),
            host_ns: u64_at(b, 32),
        })
    }
}

const READING: u16 = 16;
const FAULT: u16 = 17;

impl ReadingDatagram {
    /// The datagram's bytes.
    pub fn encode(&self) -> [u8; READING_LEN] {
        let mut b = [0u8; READING_LEN];
        let m = &self.reading.measurement;
        let kind = if self.status == 0 { READING } else { FAULT };
        put(&mut b, 0, &MAGIC);
        put(&mut b, 4, &VERSION.to_le_bytes());
        put(&mut b, 6, &kind.to_le_bytes());
        put(&mut b, 8, &self.tick.to_le_bytes());
        for (i, v) in [m.x_p, m.x_e, m.v_e, m.f_m, self.reading.f_true]
            .iter()
            .enumerate()
        {
            put(&mut b, 16 + 8 * i, &v.to_le_bytes());
        }
        put(&mut b, 56, &self.host_ns.to_le_bytes());
        put(&mut b, 64, &self.status.to_le_bytes());
        let crc = crc32fast::hash(&b[..READING_LEN - 4]);
        put(&mut b, READING_LEN - 4, &crc.to_le_bytes());
        b
    }

    /// Decodes and checks a reading datagram.
    pub fn decode(b: &[u8]) -> Result<Self, RigFault> {
        let kind = check(b, READING_LEN, "reading")?;
        if kind != READING && kind != FAULT {
            return Err(RigFault::Protocol(format!(
                "reading of unknown kind {kind}"
            )));
        }
        let status = u32_at(b, 64);
        if (kind == FAULT) != (status != 0) {
            return Err(RigFault::Protocol(format!(
                "reading of kind {kind} with status {status}"
            )));
        }
        Ok(ReadingDatagram {
            tick: u64_at(b, 8),
            reading: Reading {
                measurement: Measurement {
                    x_p: f64_at(b, 16),
                    x_e: f64_at(b, 24),
                    v_e: f64_at(b, 32),
                    f_m: f64_at(b, 40),
                },
                f_true: f64_at(b, 48),
            },
            host_ns: u64_at(b, 56),
            status,
        })
    }
}

/// The host's end: a rig whose sensors and actuator are on the other side of a UDP socket.
#[derive(Debug)]
pub struct UdpRig {
    socket: UdpSocket,
    target: SocketAddr,
    timeout: Duration,
    arm_timeout: Duration,
    /// The reading received for the tick [`Rig::measure`] asks for next.
    pending: Option<ReadingDatagram>,
    round_trip: Latency,
}

impl UdpRig {
    /// Binds the config's local address and aims at its target (no traffic until [`Rig::arm`]).
    pub fn connect(c: &Config) -> Result<Self, RigFault> {
        let u = &c.rig.udp;
        let io = |what: &str, e: std::io::Error| RigFault::Io(format!("{what}: {e}"));
        let target: SocketAddr = u.target.parse().map_err(|e| {
            RigFault::Io(format!(
                "rig.udp.target {:?} is not an address: {e}",
                u.target
            ))
        })?;
        let socket = UdpSocket::bind(&u.bind).map_err(|e| io(&format!("bind {}", u.bind), e))?;
        socket
            .connect(target)
            .map_err(|e| io(&format!("connect {target}"), e))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| io("non-blocking socket", e))?;
        Ok(UdpRig {
            socket,
            target,
            timeout: u.timeout(),
            arm_timeout: u.arm_timeout(),
            pending: None,
            round_trip: Latency::new(),
        })
    }

    /// Command-to-reading round trips seen so far.
    pub fn round_trip(&self) -> Percentiles {
        self.round_trip.percentiles()
    }

    fn send(&self, kind: CommandKind, tick: u64, x_c: f64, f_t: f64) -> Result<(), RigFault> {
        let d = CommandDatagram {
            kind,
            tick,
            x_c,
            f_t,
            host_ns: now_ns(),
        };
        self.socket
            .send(&d.encode())
            .map(|_| ())
            .map_err(|e| RigFault::Io(format!("send to {}: {e}", self.target)))
    }

    /// Waits up to `timeout` for the reading of `tick`, dropping older ones.
    fn receive(&mut self, tick: u64, timeout: Duration) -> Result<ReadingDatagram, RigFault> {
        let start = Instant::now();
        let mut buf = [0u8; READING_LEN + 1];
        loop {
            match self.socket.recv(&mut buf) {
                Ok(n) => {
                    let d = ReadingDatagram::decode(&buf[..n])?;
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
                }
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

    /// Sends `Arm` until the reading of tick 0 comes back (the target may start after the host).
    fn arm(&mut self) -> Result<(), RigFault> {
        let start = Instant::now();
        loop {
            self.send(CommandKind::Arm, 0, 0.0, 0.0)?;
            match self.receive(0, Duration::from_millis(100)) {
                Ok(d) => {
                    self.pending = Some(d);
                    return Ok(());
                }
                Err(RigFault::Timeout { .. }) if start.elapsed() < self.arm_timeout => continue,
                Err(RigFault::Timeout { .. }) => {
                    return Err(RigFault::Timeout {
                        tick: 0,
                        waited_ms: start.elapsed().as_secs_f64() * 1e3,
                    });
                }
                Err(e) => return Err(e),
            }
        }
    }

    #[inline]
    fn measure(&mut self, tick: u64) -> Result<Reading, RigFault> {
        let d = match self.pending.take() {
            Some(d) if d.tick == tick => d,
            _ => self.receive(tick, self.timeout)?,
        };
        Ok(d.reading)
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
}

/// What [`serve`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServeStats {
    /// Tests armed.
    pub tests: u64,
    /// Steps applied.
    pub steps: u64,
    /// Datagrams refused (bad layout or out of sequence).
    pub refused: u64,
}

/// Fault code of a step out of sequence.
pub const FAULT_SEQUENCE: u32 = 1;
/// Fault code of a rig that failed its step.
pub const FAULT_RIG: u32 = 2;

/// Serves a rig behind `socket` until `stop` is set, or after the first test when `once`: a fresh
/// rig from `make` for every `Arm`, one reading per `Step`.
pub fn serve(
    socket: &UdpSocket,
    make: &mut dyn FnMut() -> Box<dyn Rig>,
    stop: &AtomicBool,
    once: bool,
) -> Result<ServeStats, RigFault> {
    let io = |e: std::io::Error| RigFault::Io(e.to_string());
    socket.set_nonblocking(true).map_err(io)?;
    let mut stats = ServeStats::default();
    let mut rig: Option<Box<dyn Rig>> = None;
    let mut next = 0u64;
    let mut buf = [0u8; COMMAND_LEN + 1];
    while !stop.load(Ordering::Relaxed) {
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                wait_readable(socket.as_raw_fd(), Duration::from_millis(100));
                continue;
            }
            Err(e) => return Err(io(e)),
        };
        let Ok(c) = CommandDatagram::decode(&buf[..n]) else {
            stats.refused += 1;
            continue;
        };
        let reply = |tick: u64, reading: Reading, status: u32| {
            let d = ReadingDatagram {
                tick,
                reading,
                host_ns: c.host_ns,
                status,
            };
            socket.send_to(&d.encode(), from).map(|_| ()).map_err(io)
        };
        match c.kind {
            CommandKind::Arm => {
                let mut r = make();
                r.arm()?;
                let reading = r.measure(0)?;
                rig = Some(r);
                next = 0;
                stats.tests += 1;
                reply(0, reading, 0)?;
            }
            CommandKind::Step => {
                let Some(r) = rig.as_mut().filter(|_| c.tick == next) else {
                    stats.refused += 1;
                    reply(c.tick, Reading::default(), FAULT_SEQUENCE)?;
                    continue;
                };
                let command = Command {
                    tick: c.tick,
                    x_c: c.x_c,
                    f_t: c.f_t,
                };
                match r.apply(&command).and_then(|_| r.measure(c.tick + 1)) {
                    Ok(reading) => reply(c.tick + 1, reading, 0)?,
                    Err(_) => reply(c.tick + 1, Reading::default(), FAULT_RIG)?,
                }
                next += 1;
                stats.steps += 1;
            }
            CommandKind::Disarm => {
                if let Some(mut r) = rig.take() {
                    r.disarm();
                    if once {
                        break;
                    }
                }
            }
        }
    }
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datagrams_round_trip_bit_for_bit() {
        let c = CommandDatagram {
            kind: CommandKind::Step,
            tick: 123_456,
            x_c: -1.234_567_890_123,
            f_t: 0.1 + 0.2,
            host_ns: 42,
        };
        assert_eq!(CommandDatagram::decode(&c.encode()), Ok(c));
        let r = ReadingDatagram {
            tick: 7,
            reading: Reading {
                measurement: Measurement {
                    x_p: 1.0,
                    x_e: -2.5e-9,
                    v_e: 3.0,
                    f_m: 0.3,
                },
                f_true: f64::NAN,
            },
            host_ns: 9,
            status: 0,
        };
        let back = ReadingDatagram::decode(&r.encode()).unwrap();
        assert_eq!(back.reading.measurement, r.reading.measurement);
        assert!(back.reading.f_true.is_nan() && back.tick == 7 && back.host_ns == 9);
    }

    #[test]
    fn corrupt_datagrams_are_protocol_faults() {
        let c = CommandDatagram {
            kind: CommandKind::Arm,
            tick: 0,
            x_c: 0.0,
            f_t: 0.0,
            host_ns: 0,
        }
        .encode();
        for (i, why) in [(0, "magic"), (4, "version"), (20, "checksum")] {
            let mut b = c;
            b[i] ^= 1;
            let e = CommandDatagram::decode(&b).unwrap_err().to_string();
            assert!(e.contains(why), "{why}: {e}");
        }
        let e = CommandDatagram::decode(&c[..40]).unwrap_err().to_string();
        assert!(e.contains("40 bytes"), "{e}");
    }
}
