//! The host's end: [`UdpRig`], a [`Rig`] that steps an external target over the link.

use super::wire::*;
use crate::realtime::{now_ns, wait_readable};
use crate::timing::{Latency, Percentiles};
use rths_model::config::Config;
use rths_model::rig::{Command, LostReadings, Reading, Rig, RigFault};
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};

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
