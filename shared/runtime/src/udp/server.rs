//! The target's end: [`serve`] steps any [`Rig`] for a host over the link.

use super::wire::*;
use crate::realtime::wait_readable;
use rths_model::config::{Config, EnvelopeSection};
use rths_model::rig::{Command, Reading, Rig, RigFault};
use rths_model::safety::{Envelope, Ramp};
use std::collections::HashSet;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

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
