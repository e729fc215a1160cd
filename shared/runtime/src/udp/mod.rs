//! A bridge to an external real-time target over UDP, the way labs reach a Speedgoat, a LabVIEW
//! target or a servo-controller process, and [`serve`], the other end for any [`Rig`](rths_model::rig::Rig).
//!
//! The host keeps the clock; the target is stepped by commands (lockstep). Per tick k the host sends
//! `Step(k, x_c, f_t)` in [`Rig::apply`](rths_model::rig::Rig::apply), the target applies it over [k, k+1) and answers with the
//! reading of tick k+1, which [`Rig::measure`](rths_model::rig::Rig::measure)`(k+1)` waits for at the next tick. `Arm` is answered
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

//!
//! - [`wire`]: the datagrams, their tags and the session; the socket settings both ends use.
//! - [`client`]: the host's end, [`UdpRig`].
//! - [`server`]: the target's end, [`serve`].

pub mod client;
pub mod server;
pub mod wire;

pub use client::UdpRig;
pub use server::*;
pub use wire::*;

#[cfg(test)]
mod tests {
    use super::*;

    use rths_model::rig::{Measurement, Reading, Rig};

    use std::net::{SocketAddr, UdpSocket};

    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::Duration;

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
