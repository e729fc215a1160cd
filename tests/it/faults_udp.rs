//! Forged and replayed datagrams on the UDP rig's link: a forging process on loopback sends Arm,
//! Disarm and Step datagrams to the rig-server and readings to the host during a test, blind
//! (without the session) and replayed from an earlier test, and the test's samples stay those of an
//! undisturbed run; an idle server moves for no forger with a key, and never past its own envelope
//! without one. No traffic leaves the machine.

use crate::common;
use crate::common::{bench, config, json, logs, rows, run_sh, send_signal, stderr};
use rths_model::config::{Config, RigKind};
use rths_model::rig::{Measurement, Reading};
use rths_runtime::udp::{
    Authenticator, CommandDatagram, CommandKind, FAULT_ENVELOPE, READING_LEN, ReadingDatagram,
    Refusal, RefusalDatagram,
};
use std::io::{BufRead, BufReader, Read};
use std::net::{SocketAddr, UdpSocket};
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Child, ChildStderr, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// A random u64 from the test's own source (what a blind forger guesses).
fn guess() -> u64 {
    let mut b = [0u8; 8];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut b))
        .unwrap();
    u64::from_le_bytes(b)
}

/// Writes a 32-byte key readable by its owner only and returns its path.
fn key_file(dir: &Path) -> String {
    let path = dir.join("rig.key");
    std::fs::write(&path, guess().to_le_bytes().repeat(4)).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    path.to_str().unwrap().to_string()
}

/// `rths rig-server` serving the virtual rig of `cfg` on `port`, until interrupted.
struct Server {
    child: Child,
    err: BufReader<ChildStderr>,
}

impl Drop for Server {
    /// A test that failed half-way leaves no server behind.
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts the server and waits for its first line, which it prints once it listens.
fn rig_server(cfg: &str, port: u16) -> Server {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rths"))
        .args(["rig-server", "--config", cfg])
        .args(["--listen", &format!("127.0.0.1:{port}")])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    err.read_line(&mut line).unwrap();
    assert!(line.starts_with("serving"), "{line}");
    Server { child, err }
}

/// Interrupts the server and returns what it said after its first line.
fn stop_server(mut server: Server) -> String {
    send_signal(server.child.id(), 2);
    let mut text = String::new();
    server.err.read_to_string(&mut text).unwrap();
    assert!(server.child.wait().unwrap().success(), "{text}");
    text
}

/// The numbers of the server's last line, "served T test(s), S steps, R datagrams refused, ...".
fn served(text: &str) -> [u64; 5] {
    let line = text
        .lines()
        .find(|l| l.starts_with("served "))
        .unwrap_or_else(|| panic!("no summary line: {text}"));
    let n: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap())
        .collect();
    n.try_into()
        .unwrap_or_else(|_| panic!("not five numbers: {line}"))
}

/// The datagrams of one test seen by the relay: commands (host to server) and readings.
#[derive(Default, Clone)]
struct Capture {
    commands: Vec<Vec<u8>>,
    readings: Vec<Vec<u8>>,
}

/// What the relay injects, as the forger between host and server (on the path, so its datagrams come
/// from the addresses each side expects): blind forgeries and replays of an earlier test.
struct Injection {
    /// What the forger tags with: the link's own MAC without a key, a guessed key with one.
    forged: Authenticator,
    earlier: Capture,
}

/// Counts of what was forged.
#[derive(Default)]
struct Forged {
    to_host: AtomicU64,
    to_server: AtomicU64,
    direct: AtomicU64,
}

/// A relay on loopback between the host (bound at `host`) and the server: forwards every datagram,
/// records them, and with an `Injection` slips forgeries in ahead of real ones.
struct Relay {
    port: u16,
    stop: Arc<AtomicBool>,
    armed: Arc<AtomicBool>,
    forged: Arc<Forged>,
    thread: JoinHandle<Capture>,
}

/// Every this many real datagrams the relay forges one round.
const EVERY: u64 = 64;
/// Readings of ticks below this are all taken by the host in a 4 s test: forgeries ahead of them
/// are all read (and must all be refused).
const INJECT_BELOW_TICK: u64 = 12_000;

impl Relay {
    fn start(
        host: SocketAddr,
        server: SocketAddr,
        link: Authenticator,
        inject: Option<Injection>,
    ) -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(20)))
            .unwrap();
        let port = socket.local_addr().unwrap().port();
        let stop = Arc::new(AtomicBool::new(false));
        let armed = Arc::new(AtomicBool::new(false));
        let forged = Arc::new(Forged::default());
        let (s, a, f) = (stop.clone(), armed.clone(), forged.clone());
        let thread = std::thread::spawn(move || {
            let mut capture = Capture::default();
            let mut buf = [0u8; 256];
            let (mut readings, mut commands) = (0u64, 0u64);
            while !s.load(Ordering::Relaxed) {
                let Ok((n, from)) = socket.recv_from(&mut buf) else {
                    continue;
                };
                let d = &buf[..n];
                if from == server {
                    capture.readings.push(d.to_vec());
                    readings += 1;
                    let real = ReadingDatagram::decode(d, &link).unwrap();
                    if let Some(i) = &inject
                        && readings % EVERY == 0
                        && real.tick < INJECT_BELOW_TICK
                    {
                        // Blind: the right tick and a likely sequence number, wild values, a guess
                        // of the session. Replayed: the earlier test's reading of a later tick.
                        let blind = ReadingDatagram {
                            session: guess(),
                            reading: Reading {
                                measurement: Measurement {
                                    x_p: 49.6,
                                    x_e: 0.9,
                                    v_e: 0.0,
                                    f_m: 25.5,
                                },
                                f_true: 25.5,
                                f_r: f64::NAN,
                                z: f64::NAN,
                            },
                            ..real
                        };
                        socket.send_to(&blind.encode(&i.forged), host).unwrap();
                        let later = i.earlier.readings.iter().find(|b| {
                            ReadingDatagram::decode(b, &link).unwrap().tick == real.tick + 7
                        });
                        if let Some(old) = later {
                            socket.send_to(old, host).unwrap();
                            f.to_host.fetch_add(1, Ordering::Relaxed);
                        }
                        f.to_host.fetch_add(1, Ordering::Relaxed);
                    }
                    a.store(true, Ordering::Relaxed);
                    socket.send_to(d, host).unwrap();
                } else if from == host {
                    capture.commands.push(d.to_vec());
                    commands += 1;
                    let real = CommandDatagram::decode(d, &link).unwrap();
                    if let Some(i) = &inject
                        && commands % EVERY == 0
                        && real.kind == CommandKind::Step
                    {
                        // From the host's own address: blind Arm, Step and Disarm of a guessed
                        // session, then the earlier test's Arm, a Step of a later tick and Disarm.
                        for kind in [CommandKind::Arm, CommandKind::Step, CommandKind::Disarm] {
                            let blind = CommandDatagram {
                                kind,
                                session: guess(),
                                seq: real.seq + 1,
                                x_c: 49.6,
                                ..real
                            };
                            socket.send_to(&blind.encode(&i.forged), server).unwrap();
                        }
                        let old = &i.earlier.commands;
                        let later = old.iter().find(|b| {
                            let c = CommandDatagram::decode(b, &link).unwrap();
                            c.kind == CommandKind::Step && c.tick == real.tick + 3
                        });
                        for b in [old.first(), later, old.last()].into_iter().flatten() {
                            socket.send_to(b, server).unwrap();
                            f.to_server.fetch_add(1, Ordering::Relaxed);
                        }
                        f.to_server.fetch_add(3, Ordering::Relaxed);
                    }
                    socket.send_to(d, server).unwrap();
                }
            }
            capture
        });
        Relay {
            port,
            stop,
            armed,
            forged,
            thread,
        }
    }

    fn finish(self) -> (Capture, Arc<Forged>) {
        self.stop.store(true, Ordering::Relaxed);
        (self.thread.join().unwrap(), self.forged)
    }
}

/// A forging process's socket of its own (another port than either side's): once the test is armed
/// it sprays the server with blind Steps and Disarms and the earlier test's datagrams, and the host
/// with blind and replayed readings, until `stop`.
fn spray(
    host: SocketAddr,
    server: SocketAddr,
    forged: Authenticator,
    earlier: Capture,
    armed: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    count: Arc<Forged>,
) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        while !armed.load(Ordering::Relaxed) && !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(1));
        }
        let mut k = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let kind = if k % 16 == 15 {
                CommandKind::Disarm
            } else {
                CommandKind::Step
            };
            let blind = CommandDatagram {
                kind,
                session: guess(),
                seq: k + 2,
                tick: k,
                x_c: 49.6,
                f_t: 25.5,
                host_ns: 0,
            };
            let old = |v: &Vec<Vec<u8>>| v[(k as usize * 97) % v.len()].clone();
            for (to, b) in [
                (server, blind.encode(&forged).to_vec()),
                (server, old(&earlier.commands)),
                (host, old(&earlier.readings)),
            ] {
                let _ = socket.send_to(&b, to);
                count.direct.fetch_add(1, Ordering::Relaxed);
            }
            k += 1;
            // About 3,000 datagrams a second: the forger applied 5,392 Steps in one test.
            std::thread::sleep(Duration::from_millis(1));
        }
    })
}

/// The host's config: the UDP rig aimed at `target`, bound at `bind`, with the key if given.
fn udp_config(dir: &Path, cfg: &str, target: u16, bind: u16) -> String {
    let mut c = Config::load(Path::new(cfg)).unwrap();
    c.rig.kind = RigKind::Udp;
    c.rig.udp.target = format!("127.0.0.1:{target}");
    c.rig.udp.bind = format!("127.0.0.1:{bind}");
    // A loaded machine may stall a process for more than the default 100 ms; the samples do not
    // depend on it.
    c.rig.udp.timeout_ms = 5000.0;
    c.realtime.input_timeout_s = 10.0;
    let path = dir.join("udp.toml");
    std::fs::write(&path, c.to_toml()).unwrap();
    path.to_str().unwrap().to_string()
}

/// Runs one test through the relay; returns its samples, the host's refused count and the capture.
#[allow(clippy::too_many_arguments)]
fn one_test(
    dir: &Path,
    cfg: &str,
    server: SocketAddr,
    link: &Authenticator,
    inject: Option<Injection>,
    name: &str,
) -> (Vec<u8>, u64, Capture, Arc<Forged>) {
    let bind = common::free_udp_port();
    let host: SocketAddr = format!("127.0.0.1:{bind}").parse().unwrap();
    let spraying = inject
        .as_ref()
        .map(|i| (i.forged.clone(), i.earlier.clone()));
    let relay = Relay::start(host, server, link.clone(), inject);
    let udp_cfg = udp_config(dir, cfg, relay.port, bind);
    let stop = Arc::new(AtomicBool::new(false));
    let sprayer = spraying.map(|(forged, earlier)| {
        spray(
            host,
            server,
            forged,
            earlier,
            relay.armed.clone(),
            stop.clone(),
            relay.forged.clone(),
        )
    });
    let out = dir.join(name);
    let o = run_sh(
        &[
            &udp_cfg,
            "--pacing",
            "free",
            "--duration",
            "4",
            "--out",
            out.to_str().unwrap(),
        ],
        &format!("h3_{name}_"),
    );
    stop.store(true, Ordering::Relaxed);
    if let Some(t) = sprayer {
        t.join().unwrap();
    }
    let (capture, forged) = relay.finish();
    assert!(
        o.status.success(),
        "{name}: run.sh failed: {}\n{}",
        stderr(&o),
        logs(&out)
    );
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["stop_reason"], "completed", "{name}: {summary}");
    let report = json(&out.join("plant-sim.json"));
    let refused = report["clock"]["rig_refused_datagrams"]
        .as_u64()
        .unwrap_or_else(|| panic!("{name}: no refused count in {report}"));
    assert_eq!(rows(&out), 16_385, "{name}: 4 s at 4096 Hz");
    (
        std::fs::read(out.join("samples.csv")).unwrap(),
        refused,
        capture,
        forged,
    )
}

/// An undisturbed test, then the same test under forgery on the same server; the samples must agree.
fn forgery_leaves_the_test_as_it_was(keyed: bool, name: &str) {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let key = keyed.then(|| key_file(dir.path()));
    let cfg = config(dir.path(), true, |c| {
        c.rig.udp.key_file = key.as_ref().map(Into::into);
    });
    let link = Authenticator::of(&Config::load(Path::new(&cfg)).unwrap()).unwrap();
    assert_eq!(link.keyed(), keyed);
    let port = common::free_udp_port();
    let server_addr: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let server = rig_server(&cfg, port);

    let (undisturbed, refused_before, earlier, _) = one_test(
        dir.path(),
        &cfg,
        server_addr,
        &link,
        None,
        &format!("{name}1"),
    );
    assert_eq!(refused_before, 0, "an undisturbed test refuses nothing");
    // Without the key the forger tags correctly (the MAC is public) and only the session stops it;
    // with it, the forger's guessed key fails the tag first.
    let forged = if keyed {
        Authenticator::new(Some(&guess().to_le_bytes().repeat(4)))
    } else {
        link.clone()
    };
    let injection = Injection {
        forged,
        earlier: earlier.clone(),
    };
    let (disturbed, refused, _, count) = one_test(
        dir.path(),
        &cfg,
        server_addr,
        &link,
        Some(injection),
        &format!("{name}2"),
    );
    let text = stop_server(server);
    let [tests, steps, server_refused, trips, lapsed] = served(&text);
    let (to_host, to_server, direct) = (
        count.to_host.load(Ordering::Relaxed),
        count.to_server.load(Ordering::Relaxed),
        count.direct.load(Ordering::Relaxed),
    );
    eprintln!(
        "{name}: forged {to_host} readings to the host through the path, {to_server} commands to \
         the server through the path, {direct} from a socket of its own; host refused {refused}; \
         {text}"
    );
    assert!(
        to_host > 100 && to_server > 100 && direct > 300,
        "too little forged"
    );
    assert!(
        undisturbed == disturbed,
        "the samples under forgery differ from the undisturbed test's"
    );
    // Every forged reading ahead of a real one was read by the host and refused; the forger's own
    // socket is not the target's address, and the connected socket never delivers it.
    assert_eq!(refused, to_host, "the host refused exactly what was forged");
    // Two tests, each its 16,385 ticks and the 1024-tick ramp to the hold; nothing forged applied.
    assert_eq!(
        (tests, steps, trips, lapsed),
        (2, 2 * (16_385 + 1024), 0, 0),
        "{text}"
    );
    assert!(
        server_refused >= to_server && server_refused <= to_server + direct,
        "{text}"
    );
    replay_to_a_fresh_server(&cfg, &link, &earlier);
}

/// The whole earlier test replayed, in order, to a freshly started (idle) server that has no memory
/// of it: the replayed `Arm` arms it, but under a session of the server's drawing, which none of
/// the replayed steps carries; the rig is still at tick 0 afterwards.
fn replay_to_a_fresh_server(cfg: &str, link: &Authenticator, earlier: &Capture) {
    let port = common::free_udp_port();
    let server = rig_server(cfg, port);
    let forger = UdpSocket::bind("127.0.0.1:0").unwrap();
    forger.connect(("127.0.0.1", port)).unwrap();
    forger
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let mut buf = [0u8; READING_LEN];
    forger.send(&earlier.commands[0]).unwrap();
    let n = forger.recv(&mut buf).unwrap();
    let armed = ReadingDatagram::decode(&buf[..n], link).unwrap();
    for b in &earlier.commands[1..] {
        forger.send(b).unwrap();
    }
    // Checked with the key and the server's half (which the verifier, not a forger, has): the next
    // step the server takes is still the one for tick 0, so none of the replayed steps was taken.
    let arm = CommandDatagram::decode(&earlier.commands[0], link).unwrap();
    let check = CommandDatagram {
        kind: CommandKind::Step,
        session: arm.session ^ armed.target_half,
        seq: u64::MAX,
        tick: 0,
        x_c: 0.0,
        f_t: 0.0,
        host_ns: 0,
    };
    forger.send(&check.encode(link)).unwrap();
    let n = forger.recv(&mut buf).unwrap();
    let answer = ReadingDatagram::decode(&buf[..n], link).unwrap();
    let text = stop_server(server);
    let [tests, steps, refused, _, _] = served(&text);
    eprintln!(
        "replayed {} datagrams of the earlier test to a fresh server: {text}",
        earlier.commands.len()
    );
    assert_eq!((answer.tick, answer.status), (1, 0), "{answer:?}");
    assert_eq!((tests, steps), (1, 1), "{text}");
    assert!(
        refused > 0 && refused < earlier.commands.len() as u64,
        "{text}"
    );
}

#[test]
fn forged_and_replayed_datagrams_leave_a_keyed_test_byte_identical() {
    forgery_leaves_the_test_as_it_was(true, "key");
}

#[test]
fn without_a_key_the_session_alone_turns_away_blind_and_replayed_datagrams() {
    forgery_leaves_the_test_as_it_was(false, "nokey");
}

/// Sends `d` under `auth` and returns the answer, if one comes within 200 ms.
fn ask(socket: &UdpSocket, d: CommandDatagram, auth: &Authenticator) -> Option<ReadingDatagram> {
    socket.send(&d.encode(auth)).unwrap();
    let mut buf = [0u8; READING_LEN];
    let n = socket.recv(&mut buf).ok()?;
    Some(ReadingDatagram::decode(&buf[..n], auth).unwrap())
}

#[test]
fn an_idle_server_moves_for_no_forger_with_a_key_and_never_past_its_envelope_without() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    for keyed in [true, false] {
        let key = keyed.then(|| key_file(dir.path()));
        let cfg = config(dir.path(), true, |c| {
            c.rig.udp.key_file = key.as_ref().map(Into::into);
        });
        let port = common::free_udp_port();
        let server = rig_server(&cfg, port);
        let forger = UdpSocket::bind("127.0.0.1:0").unwrap();
        forger.connect(("127.0.0.1", port)).unwrap();
        forger
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        // The forger does not have the key: it tags with the empty one (the keyless MAC).
        let auth = Authenticator::new(None);
        let half = guess() | 1;
        let session = std::cell::Cell::new(half);
        let command = |kind, seq: u64, tick, x_c| CommandDatagram {
            kind,
            session: session.get(),
            seq,
            tick,
            x_c,
            f_t: 25.5,
            host_ns: 0,
        };
        let (mut peak_x_p, mut peak_f_m, mut applied, mut refused_steps) = (0.0f64, 0.0f64, 0, 0);
        let mut tripped = false;
        let armed = if keyed {
            // Told why, and nothing more: the arming's tag does not hold under the server's key.
            forger
                .send(&command(CommandKind::Arm, 1, 0, 0.0).encode(&auth))
                .unwrap();
            let mut buf = [0u8; READING_LEN];
            let n = forger
                .recv(&mut buf)
                .expect("an arming refused is answered");
            let r = RefusalDatagram::decode(&buf[..n]).unwrap();
            assert_eq!((r.why, r.session, r.seq), (Refusal::Key, half, 1));
            None
        } else {
            ask(&forger, command(CommandKind::Arm, 1, 0, 0.0), &auth)
        };
        if let Some(a) = &armed {
            // The session the forger agreed with an idle keyless target.
            session.set(half ^ a.target_half);
        }
        // The command of the forger: to 49.6 mm over 0.25 s, then held.
        let x_c = |k: u64| (k as f64 / 1024.0).min(1.0) * 49.6;
        if keyed {
            for k in 0..4096u64 {
                forger
                    .send(&command(CommandKind::Step, k + 2, k, x_c(k)).encode(&auth))
                    .unwrap();
            }
            // The genuine host's arming, after all of it: answered, so the server was listening.
            let link = Authenticator::of(&Config::load(Path::new(&cfg)).unwrap()).unwrap();
            let host = UdpSocket::bind("127.0.0.1:0").unwrap();
            host.connect(("127.0.0.1", port)).unwrap();
            host.set_read_timeout(Some(Duration::from_millis(100)))
                .unwrap();
            let genuine = CommandDatagram {
                session: guess() | 1,
                ..command(CommandKind::Arm, 1, 0, 0.0)
            };
            // Repeated as a host does: the spray may have filled the server's socket buffer.
            let a = (1..=50)
                .find_map(|seq| ask(&host, CommandDatagram { seq, ..genuine }, &link))
                .expect("the genuine arming is answered");
            // At rest (the sensor noise aside): nothing forged moved it.
            assert_eq!((a.tick, a.status), (0, 0));
            assert!(a.reading.measurement.x_p.abs() < 0.01, "{:?}", a.reading);
            let mut buf = [0u8; READING_LEN];
            assert!(forger.recv(&mut buf).is_err(), "the forger was answered");
        } else {
            for k in 0..4096u64 {
                let Some(a) = ask(&forger, command(CommandKind::Step, k + 2, k, x_c(k)), &auth)
                else {
                    panic!("no answer to the armed peer's step {k}");
                };
                if a.status == 0 {
                    assert!(
                        !tripped,
                        "a step applied after the envelope trip, at tick {k}"
                    );
                    applied += 1;
                    peak_x_p = peak_x_p.max(a.reading.measurement.x_p.abs());
                    peak_f_m = peak_f_m.max(a.reading.measurement.f_m.abs());
                } else {
                    assert_eq!(a.status, FAULT_ENVELOPE, "tick {k}");
                    tripped = true;
                    refused_steps += 1;
                    // What the rig holds after its ramp-out, reported with every refusal.
                    assert!(a.reading.measurement.x_p.abs() <= 10.5, "{:?}", a.reading);
                }
            }
        }
        let text = stop_server(server);
        let [tests, steps, refused, trips, _] = served(&text);
        eprintln!(
            "keyed {keyed}: armed {}, {applied} steps answered, {refused_steps} refused after a \
             trip, peak |x_p| {peak_x_p:.3} mm, |f_m| {peak_f_m:.3} kN; {text}",
            armed.is_some()
        );
        if keyed {
            assert!(armed.is_none(), "a keyed server armed for a forged arming");
            // One test: the genuine arming; the forged datagrams (the arming, 4096 steps) refused,
            // those the kernel kept (a full socket buffer drops the rest).
            assert_eq!((tests, steps, trips), (1, 0, 0), "{text}");
            assert!(refused > 100 && refused <= 4097, "{text}");
        } else {
            // Without a key anyone may arm an idle target; its own envelope still holds.
            assert!(armed.is_some(), "{text}");
            assert!(
                tripped && trips == 1 && tests == 1 && applied > 100,
                "{text}"
            );
            assert!(
                peak_x_p <= 10.0 && peak_f_m <= 8.9,
                "{peak_x_p} mm, {peak_f_m} kN answered as within the envelope"
            );
            // The step that tripped was applied (its reading is what tripped); none after it.
            assert_eq!(steps, applied + 1, "{text}");
            assert_eq!(refused_steps, 4096 - applied, "{text}");
            assert_eq!(refused, refused_steps - 1, "{text}");
        }
    }
}

#[test]
fn a_key_file_others_can_read_is_refused_naming_the_file_and_its_mode() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let key = key_file(dir.path());
    let cfg = config(dir.path(), true, |c| {
        c.rig.udp.key_file = Some(key.clone().into())
    });
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rths"))
        .args(["rig-server", "--config", &cfg, "--once"])
        .args([
            "--listen",
            &format!("127.0.0.1:{}", common::free_udp_port()),
        ])
        .output()
        .unwrap();
    let text = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{text}");
    assert!(
        text.contains(&key) && text.contains("mode 644") && text.contains("rig.udp.key_file"),
        "{text}"
    );
    assert_eq!(text.trim().lines().count(), 1, "one line: {text}");
}

#[test]
fn a_udp_rig_with_no_target_says_what_it_waits_for_and_who_did_not_answer() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    // A port nobody listens on.
    let port = common::free_udp_port();
    let mut c = common::paper();
    c.rig.kind = rths_model::config::RigKind::Udp;
    c.rig.udp.target = format!("127.0.0.1:{port}");
    c.rig.udp.arm_timeout_ms = 300.0;
    let cfg = common::write_config(dir.path(), "nobody.toml", &c);
    let o = common::rths(&["simulate", "--config", &cfg, "--duration", "1"]);
    let (err, printed) = (common::stderr(&o), String::from_utf8(o.stdout).unwrap());
    assert_eq!(o.status.code(), Some(4), "{err}");
    let target = format!("127.0.0.1:{port}");
    assert!(
        err.contains("arming the UDP target") && err.contains(&target),
        "{err}"
    );
    assert!(err.contains("did not answer the arming"), "{err}");
    for word in ["NaN", "inf"] {
        assert!(!printed.contains(word), "{word} printed: {printed}");
    }
}

/// What a [`Dropper`] loses on the way, by the tick of the datagram.
#[derive(Clone, Default)]
struct Losses {
    /// Readings (server to host) of these ticks.
    readings: Vec<u64>,
    /// Steps (host to server) of these ticks.
    steps: Vec<u64>,
    /// From the reading of this tick on, nothing more reaches the host (the target fell silent).
    silent_from: Option<u64>,
}

/// A relay on loopback between the host (bound at `host`) and the server that forwards every
/// datagram but those `losses` names, as a lossy link would.
struct Dropper {
    port: u16,
    stop: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

impl Dropper {
    fn start(host: SocketAddr, server: SocketAddr, link: Authenticator, losses: Losses) -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(20)))
            .unwrap();
        let port = socket.local_addr().unwrap().port();
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut buf = [0u8; 256];
            let (mut readings, mut steps) = (losses.readings.clone(), losses.steps.clone());
            while !s.load(Ordering::Relaxed) {
                let Ok((n, from)) = socket.recv_from(&mut buf) else {
                    continue;
                };
                let d = &buf[..n];
                if from == server {
                    let tick = ReadingDatagram::decode(d, &link).unwrap().tick;
                    // Each named reading is lost once: a retried one (the ramp's) gets through.
                    if let Some(i) = readings.iter().position(|&t| t == tick) {
                        readings.swap_remove(i);
                        continue;
                    }
                    if losses.silent_from.is_some_and(|t| tick >= t) {
                        continue;
                    }
                    socket.send_to(d, host).unwrap();
                } else if from == host {
                    let c = CommandDatagram::decode(d, &link).unwrap();
                    if c.kind == CommandKind::Step
                        && let Some(i) = steps.iter().position(|&t| t == c.tick)
                    {
                        steps.swap_remove(i);
                        continue;
                    }
                    socket.send_to(d, server).unwrap();
                }
            }
        });
        Dropper { port, stop, thread }
    }

    fn finish(self) {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap();
    }
}

/// A 4 s test through a [`Dropper`] with `losses`, a reading timeout of `timeout_ms`; returns
/// run.sh's output and the run directory.
fn lossy_test(
    dir: &Path,
    cfg: &str,
    port: u16,
    losses: Losses,
    timeout_ms: f64,
    name: &str,
) -> (std::process::Output, std::path::PathBuf) {
    let link = Authenticator::of(&Config::load(Path::new(cfg)).unwrap()).unwrap();
    let bind = common::free_udp_port();
    let host: SocketAddr = format!("127.0.0.1:{bind}").parse().unwrap();
    let server: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let dropper = Dropper::start(host, server, link, losses);
    let mut c = Config::load(Path::new(&udp_config(dir, cfg, dropper.port, bind))).unwrap();
    c.rig.udp.timeout_ms = timeout_ms;
    // Longer than every wait for a lost reading, the ramp's included: the peers wait for plant-sim.
    c.realtime.input_timeout_s = 60.0;
    let udp_cfg = common::write_config(dir, &format!("{name}.toml"), &c);
    let out = dir.join(name);
    let o = run_sh(
        &[
            &udp_cfg,
            "--pacing",
            "free",
            "--duration",
            "4",
            "--out",
            out.to_str().unwrap(),
        ],
        &format!("h15_{name}_"),
    );
    dropper.finish();
    (o, out)
}

/// The `x_p_mm` column of a run's samples.
fn x_p(out: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    let mut lines = text.lines();
    let at = lines
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "x_p_mm")
        .unwrap();
    lines
        .map(|l| l.split(',').nth(at).unwrap().to_string())
        .collect()
}

#[test]
fn lost_readings_up_to_the_limit_are_held_and_counted_and_one_more_stops_the_test_after_a_full_ramp()
 {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |c| c.rig.udp.max_lost_ticks = 3);
    let port = common::free_udp_port();
    let server = rig_server(&cfg, port);
    // A long timeout: a loaded machine's stall is not taken for a loss, so the counts are exact.
    let timeout_ms = 2000.0;

    // One reading lost (the defect report's tick 2426), three in a row, and one step: the step's
    // tick is held by the server, and the host misses the reading that step would have brought.
    let losses = Losses {
        readings: vec![2426, 5000, 5001, 5002],
        steps: vec![8000],
        silent_from: None,
    };
    let (o, out) = lossy_test(dir.path(), &cfg, port, losses, timeout_ms, "held");
    assert!(o.status.success(), "{}\n{}", stderr(&o), logs(&out));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["complete"], true, "{s}");
    assert_eq!(s["rig_lost_readings"], 5, "{s}");
    assert_eq!(s["rig_longest_lost_run"], 3, "{s}");
    assert_eq!(rows(&out), 16_385);
    // A lost reading is the one before it, held.
    let x = x_p(&out);
    assert_eq!(x[2426], x[2425]);
    assert_eq!(
        (&x[5000], &x[5001], &x[5002]),
        (&x[4999], &x[4999], &x[4999])
    );
    assert_ne!(x[2427], x[2426], "the next reading is the rig's own again");
    assert!(
        String::from_utf8_lossy(&o.stdout)
            .contains("rig readings lost and held: 5 (longest run 3)"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );

    // Four in a row: the test stops on the fourth (exit 4), and the ramp to the hold runs whole.
    let losses = Losses {
        readings: vec![3000, 3001, 3002, 3003],
        ..Losses::default()
    };
    let (o, out) = lossy_test(dir.path(), &cfg, port, losses, timeout_ms, "four");
    assert_eq!(o.status.code(), Some(4), "{}\n{}", stderr(&o), logs(&out));
    let s = json(&out.join("summary.json"));
    assert_eq!(s["rig_lost_readings"], 3, "{s}");
    assert!(
        s["errors"]["plant-sim"]
            .as_str()
            .unwrap()
            .contains("no reading of tick 3003"),
        "{s}"
    );
    let hold = &s["safe_hold"];
    assert_eq!(
        (hold["ramp_ticks"].as_u64(), hold["complete"].as_bool()),
        (Some(1024), Some(true)),
        "{s}"
    );
    let text = stop_server(server);
    assert!(
        text.contains("held the last command over 1 ticks"),
        "{text}"
    );
}

#[test]
fn a_target_that_falls_silent_stops_the_test_and_the_incomplete_ramp_is_flagged() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), true, |c| c.rig.udp.max_lost_ticks = 3);
    let port = common::free_udp_port();
    let server = rig_server(&cfg, port);
    let losses = Losses {
        silent_from: Some(3000),
        ..Losses::default()
    };
    let (o, out) = lossy_test(dir.path(), &cfg, port, losses, 300.0, "silent");
    assert_eq!(o.status.code(), Some(4), "{}\n{}", stderr(&o), logs(&out));
    let s = json(&out.join("summary.json"));
    let hold = &s["safe_hold"];
    // The ramp passes over as many lost readings as the test did, and one more, then gives up.
    assert_eq!(hold["complete"], false, "{s}");
    assert_eq!(
        (hold["ramp_ticks"].as_u64(), hold["planned_ticks"].as_u64()),
        (Some(4), Some(1024)),
        "{s}"
    );
    assert!(
        s["errors"]["plant-sim"]
            .as_str()
            .unwrap()
            .contains("the ramp to the safe hold did not complete: 4 of 1024 ticks"),
        "{s}"
    );
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("SAFE HOLD INCOMPLETE"), "{said}");
    let log = std::fs::read_to_string(out.join("plant-sim.log")).unwrap();
    assert!(log.contains("did not complete"), "{log}");
    drop(stop_server(server));
}

#[test]
fn an_arming_under_another_key_or_to_a_busy_target_says_what_the_target_answered() {
    let _bench = bench();
    let dir = tempfile::tempdir().unwrap();
    let server_dir = dir.path().join("server");
    std::fs::create_dir_all(&server_dir).unwrap();
    let server_key = key_file(&server_dir);
    let server_cfg = config(&server_dir, true, |c| {
        c.rig.udp.key_file = Some(server_key.clone().into())
    });
    let port = common::free_udp_port();
    let server = rig_server(&server_cfg, port);
    let host = |dir: &Path, key: Option<String>| {
        let mut c = common::paper();
        c.rig.kind = RigKind::Udp;
        c.rig.udp.target = format!("127.0.0.1:{port}");
        c.rig.udp.arm_timeout_ms = 500.0;
        c.rig.udp.key_file = key.map(Into::into);
        common::write_config(dir, "host.toml", &c)
    };
    let simulate = |cfg: &str| common::rths(&["simulate", "--config", cfg, "--duration", "1"]);
    // Another key, and none: refused for the key, not "is anyone listening".
    let other_dir = dir.path().join("other");
    std::fs::create_dir_all(&other_dir).unwrap();
    let other = key_file(&other_dir);
    for (what, cfg) in [
        ("another key", host(&other_dir, Some(other))),
        ("no key", host(dir.path(), None)),
    ] {
        let o = simulate(&cfg);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(4), "{what}: {err}");
        assert!(
            err.contains("refused the arming") && err.contains("different keys"),
            "{what}: {err}"
        );
        assert!(!err.contains("listening there"), "{what}: {err}");
    }
    // Armed by another host (which holds it for its 10 s of silence), busy for this one.
    let link = Authenticator::of(&Config::load(Path::new(&server_cfg)).unwrap()).unwrap();
    let first = UdpSocket::bind("127.0.0.1:0").unwrap();
    first.connect(("127.0.0.1", port)).unwrap();
    first
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let arm = CommandDatagram {
        kind: CommandKind::Arm,
        session: guess() | 1,
        seq: 1,
        tick: 0,
        x_c: 0.0,
        f_t: 0.0,
        host_ns: 0,
    };
    let answer = ask(&first, arm, &link).expect("the first host is armed");
    assert_eq!(answer.tick, 0);
    let same_key = dir.path().join("same");
    std::fs::create_dir_all(&same_key).unwrap();
    let copy = same_key.join("rig.key");
    std::fs::copy(&server_key, &copy).unwrap();
    let o = simulate(&host(&same_key, Some(copy.to_str().unwrap().into())));
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("refused the arming") && err.contains("busy"),
        "{err}"
    );
    drop(stop_server(server));
}

/// `rths rig-server --once` and `rths simulate --rig udp` on a config naming `key`: both refuse
/// it before anything moves (exit 2, one line naming the file); returns the server's line.
fn key_refused(dir: &Path, key: &Path) -> String {
    // Written unchecked: loading it is what is refused.
    let mut c = common::paper();
    c.rig.udp.key_file = Some(key.to_path_buf());
    let cfg = common::write_config(dir, "bad-key.toml", &c);
    let mut texts = Vec::new();
    for args in [
        vec![
            "rig-server".to_string(),
            "--once".into(),
            "--listen".into(),
            format!("127.0.0.1:{}", common::free_udp_port()),
        ],
        vec![
            "simulate".into(),
            "--rig".into(),
            "udp".into(),
            "--duration".into(),
            "1".into(),
        ],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_rths"))
            .args(&args)
            .args(["--config", &cfg])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // A FIFO opened for reading would block for ever: a hang fails here, not the suite.
        let (code, _) = common::wait_within(&mut child, Duration::from_secs(30), "rths");
        let mut text = String::new();
        child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut text)
            .unwrap();
        assert_eq!(code, Some(2), "{args:?}: {text}");
        assert!(
            text.contains(key.to_str().unwrap()) && text.contains("rig.udp.key_file"),
            "{text}"
        );
        assert_eq!(text.trim().lines().count(), 1, "one line: {text}");
        texts.push(text);
    }
    texts.swap_remove(0)
}

#[test]
fn a_key_file_that_is_a_fifo_huge_or_another_users_is_refused_by_host_and_server() {
    let _bench = bench();
    use std::os::unix::fs::MetadataExt;
    let dir = tempfile::tempdir().unwrap();
    // A FIFO: refused at once, never opened for a blocking read.
    let fifo = dir.path().join("fifo.key");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    std::fs::set_permissions(&fifo, std::fs::Permissions::from_mode(0o600)).unwrap();
    let text = key_refused(dir.path(), &fifo);
    assert!(text.contains("not a regular file"), "{text}");
    // 1 GiB (sparse): refused by its size, not read.
    let huge = dir.path().join("huge.key");
    std::fs::File::create(&huge)
        .unwrap()
        .set_len(1 << 30)
        .unwrap();
    std::fs::set_permissions(&huge, std::fs::Permissions::from_mode(0o600)).unwrap();
    let text = key_refused(dir.path(), &huge);
    assert!(
        text.contains("1073741824 bytes") && text.contains("at most 4096"),
        "{text}"
    );
    // Another user's key, through a symlink: that user could arm and drive the rig.
    let euid = std::fs::metadata("/proc/self").unwrap().uid();
    let theirs = if euid == 0 {
        // Root can make a file of another user's: nobody's, 0600.
        let p = dir.path().join("theirs.key");
        std::fs::write(&p, [7u8; 32]).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        std::os::unix::fs::chown(&p, Some(65_534), Some(65_534)).unwrap();
        p
    } else {
        // Anyone else can read a file of root's.
        Path::new("/etc/passwd").to_path_buf()
    };
    let owner = std::fs::metadata(&theirs).unwrap().uid();
    assert_ne!(owner, euid);
    let link = dir.path().join("link.key");
    std::os::unix::fs::symlink(&theirs, &link).unwrap();
    let text = key_refused(dir.path(), &link);
    assert!(text.contains(&format!("owned by uid {owner}")), "{text}");
}
