//! The ranks of an MPI study: every rank runs its share on its threads while its main thread talks
//! to rank 0 (MPI from one thread only: `MPI_THREAD_FUNNELED`). Rank 0 gathers the results, counts
//! the progress, and watches the others: a rank silent for the timeout (hung, stopped, or dead
//! where the launcher lets the job go on) ends the study naming it and what it was running; so does
//! the SIGTERM that `mpirun` sends every rank when one dies, rank 0 then naming the rank on its
//! node that has gone.

use super::{Collect, Event, Runs, end_now, failed_value, stopping};
use crate::StudiesError;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::cell::Cell;
use std::collections::BTreeSet;
use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::time::{Duration, Instant};

/// A worker's process id and node, sent once when the study starts.
const HELLO: i32 = 1;
/// A worker started a run: its index.
const STARTED: i32 = 2;
/// A worker finished a run: its index, then its row of runs.csv.
const DONE: i32 = 3;
/// A worker is alive (sent when it has had nothing else to say for [`BEAT_EVERY`]).
const BEAT: i32 = 4;
/// A worker's share of the runs is done.
const FINISHED: i32 = 5;
/// A worker's share of a batch: (index, value) pairs.
const VALUES: i32 = 6;
/// A worker's run or value failed: its index, then why.
const FAILED: i32 = 7;

/// How often a worker with nothing to report says it is alive.
const BEAT_EVERY: Duration = Duration::from_secs(1);

/// How long a worker told to stop stays, so that rank 0 can tell it from a rank that died.
const LINGER: Duration = Duration::from_secs(3);

/// A rank's process, as rank 0 knows it.
struct Peer {
    pid: u32,
    node: String,
}

/// This process in an MPI job of more than one rank.
pub(super) struct Ranks {
    /// This rank.
    pub rank: usize,
    /// Ranks in the job.
    pub size: usize,
    world: SimpleCommunicator,
    /// Every rank's process (rank 0 only).
    peers: Vec<Peer>,
    /// The batches' exchanges so far.
    exchanges: Cell<Exchanges>,
}

/// Rank 0's time in the batches' exchanges.
#[derive(Debug, Clone, Copy, Default)]
struct Exchanges {
    /// Batches exchanged.
    batches: u32,
    /// From its own share done to every rank's values in, s.
    gather_s: f64,
    /// The broadcast of the whole batch, s.
    broadcast_s: f64,
}

/// Ends the whole job (every rank) with `code`, when there is one of more than one rank.
pub(super) fn abort(code: i32) {
    if mpi::environment::is_initialized() && !mpi::environment::is_finalized() {
        let world = SimpleCommunicator::world();
        if world.size() > 1 {
            world.abort(code);
        }
    }
}

impl Ranks {
    /// The job this process is a rank of, when MPI is initialised with more than one rank; rank 0
    /// learns every rank's process.
    pub fn join() -> Result<Option<Ranks>, StudiesError> {
        if !mpi::environment::is_initialized() {
            return Ok(None);
        }
        let world = SimpleCommunicator::world();
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        if size < 2 {
            return Ok(None);
        }
        let node = mpi::environment::processor_name().unwrap_or_default();
        let me = format!("{} {node}", std::process::id());
        let mut peers = Vec::new();
        if rank == 0 {
            peers.push(Peer {
                pid: std::process::id(),
                node,
            });
            for r in 1..size {
                let (bytes, _) = world
                    .process_at_rank(r as i32)
                    .receive_vec_with_tag::<u8>(HELLO);
                let text = String::from_utf8_lossy(&bytes);
                let (pid, node) = text.split_once(' ').unwrap_or(("0", ""));
                peers.push(Peer {
                    pid: pid.parse().unwrap_or(0),
                    node: node.to_string(),
                });
            }
        } else {
            world.process_at_rank(0).send_with_tag(me.as_bytes(), HELLO);
        }
        Ok(Some(Ranks {
            rank,
            size,
            world,
            peers,
            exchanges: Cell::new(Exchanges::default()),
        }))
    }

    /// Rank 0's list of the runs already done (resumed), given to every rank.
    pub fn share_done(&self, done: Vec<bool>) -> Vec<bool> {
        let mut bytes: Vec<u8> = done.iter().map(|&d| d as u8).collect();
        self.world.process_at_rank(0).broadcast_into(&mut bytes[..]);
        bytes.into_iter().map(|b| b != 0).collect()
    }

    /// Rank 0 gathers every rank's results into `out`; a worker sends its own and gets `None`.
    pub fn collect<R: Runs>(
        &self,
        rx: Receiver<Event<R::Run>>,
        out: &mut Collect<'_, R>,
        timeout: Duration,
    ) -> Result<Option<Vec<R::Run>>, StudiesError> {
        if self.rank != 0 {
            self.forward(rx);
            return Ok(None);
        }
        let mut running = vec![BTreeSet::new(); self.size];
        let mut watch = Watch::new(self.size, timeout);
        let mut local = true;
        loop {
            let mut idle = true;
            while local {
                match rx.try_recv() {
                    Ok(Event::Started(i)) => {
                        running[0].insert(i);
                    }
                    Ok(Event::Done(i, row, run)) => {
                        running[0].remove(&i);
                        out.finished(i, row, Some(run));
                    }
                    Ok(Event::Failed(i, why)) => out.failed(i, &why, ""),
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => local = false,
                }
                idle = false;
            }
            while let Some((r, tag, bytes)) = self.next_message(&mut watch) {
                idle = false;
                match tag {
                    STARTED => {
                        running[r].insert(index(&bytes));
                    }
                    DONE => {
                        let i = index(&bytes);
                        running[r].remove(&i);
                        let row = String::from_utf8_lossy(tail(&bytes)).into_owned();
                        out.finished(i, row, None);
                    }
                    FINISHED => watch.finished[r] = true,
                    BEAT => {}
                    FAILED => out.failed(
                        index(&bytes),
                        &String::from_utf8_lossy(tail(&bytes)),
                        &format!(" on {}", self.name(r)),
                    ),
                    tag => self.stray(tag, r),
                }
            }
            // What a rank is on: the runs it said it took up or, frozen between two, its next.
            let who = |i: &usize| format!("run {i} ({})", out.runs.describe(*i));
            let doing = |r: usize| match running[r].is_empty() {
                false => running[r].iter().map(who).collect::<Vec<_>>().join(", "),
                true => (r..out.results.len())
                    .step_by(self.size)
                    .find(|&i| out.results[i].is_none() && !running.iter().any(|s| s.contains(&i)))
                    .map_or(String::new(), |i| format!("{} (its next)", who(&i))),
            };
            if stopping() {
                let all: Vec<String> = (0..self.size).map(doing).collect();
                end_now(&StudiesError::Stopped {
                    what: out.state(),
                    ranks: self.roll_call(&all),
                });
            }
            if let Some(r) = watch.silent() {
                let doing = match doing(r).as_str() {
                    "" => "nothing".to_string(),
                    d => d.to_string(),
                };
                end_now(&StudiesError::Rank {
                    why: format!(
                        "{} sent nothing for {:.0} s while running {doing}: the study ends with {}",
                        self.name(r),
                        timeout.as_secs_f64(),
                        out.state()
                    ),
                });
            }
            if !local && watch.all_in() {
                let results = out.results();
                self.fence();
                return results;
            }
            pause(idle);
        }
    }

    /// The end of a batch on every rank: a worker goes on only when rank 0 has everything, so a
    /// message of the next batch never meets rank 0 still gathering this one.
    fn fence(&self) {
        let mut done = [1u8];
        self.world.process_at_rank(0).broadcast_into(&mut done[..]);
    }

    /// A message rank 0 did not expect: a defect of the protocol, which must not pass unseen.
    fn stray(&self, tag: i32, r: usize) -> ! {
        end_now(&StudiesError::Rank {
            why: format!(
                "{} sent a message rank 0 did not expect (tag {tag})",
                self.name(r)
            ),
        })
    }

    /// Rank 0's `text` on every rank.
    pub fn root_text(&self, text: String) -> String {
        let zero = self.world.process_at_rank(0);
        let mut len = [text.len() as u64];
        zero.broadcast_into(&mut len[..]);
        let mut bytes = text.into_bytes();
        bytes.resize(len[0] as usize, 0);
        zero.broadcast_into(&mut bytes[..]);
        String::from_utf8_lossy(&bytes).into_owned()
    }

    /// A worker: every start and result of its pool to rank 0, a beat when there is nothing else.
    fn forward<T>(&self, rx: Receiver<Event<T>>) {
        let zero = self.world.process_at_rank(0);
        loop {
            match rx.recv_timeout(BEAT_EVERY) {
                Ok(Event::Started(i)) => zero.send_with_tag(&(i as u64).to_le_bytes()[..], STARTED),
                Ok(Event::Done(i, row, _)) => zero.send_with_tag(&message(i, &row)[..], DONE),
                Ok(Event::Failed(i, why)) => zero.send_with_tag(&message(i, &why)[..], FAILED),
                Err(RecvTimeoutError::Timeout) => zero.send_with_tag(&[0u8][..], BEAT),
                Err(RecvTimeoutError::Disconnected) => break,
            }
            linger_if_stopping();
        }
        zero.send_with_tag(&[0u8][..], FINISHED);
        self.fence();
    }

    /// Every rank's share of a batch of `n` values, gathered on rank 0 and given to every rank.
    pub fn evaluate(
        &self,
        n: usize,
        rx: Receiver<(usize, Result<f64, String>)>,
        progress: &dyn Fn(),
        what: &str,
        timeout: Duration,
    ) -> Result<Vec<f64>, StudiesError> {
        let mut values = vec![f64::NAN; n];
        let zero = self.world.process_at_rank(0);
        if self.rank != 0 {
            let mut mine = Vec::new();
            loop {
                match rx.recv_timeout(BEAT_EVERY) {
                    Ok((i, Ok(v))) => {
                        mine.extend_from_slice(&(i as u64).to_le_bytes());
                        mine.extend_from_slice(&v.to_bits().to_le_bytes());
                    }
                    Ok((i, Err(why))) => zero.send_with_tag(&message(i, &why)[..], FAILED),
                    Err(RecvTimeoutError::Timeout) => zero.send_with_tag(&[0u8][..], BEAT),
                    Err(RecvTimeoutError::Disconnected) => break,
                }
                linger_if_stopping();
            }
            zero.send_with_tag(&mine[..], VALUES);
        } else {
            let mut watch = Watch::new(self.size, timeout);
            let mut local = true;
            let mut own_done = None;
            let mut filled = vec![false; n];
            loop {
                let mut idle = true;
                while local {
                    match rx.try_recv() {
                        Ok((i, v)) => {
                            values[i] = v.unwrap_or_else(|why| {
                                end_now(&failed_value(i, what, &why, " on rank 0"))
                            });
                            filled[i] = true;
                            progress();
                        }
                        Err(TryRecvError::Empty) => break,
                        Err(TryRecvError::Disconnected) => {
                            local = false;
                            own_done = Some(Instant::now());
                        }
                    }
                    idle = false;
                }
                while let Some((r, tag, bytes)) = self.next_message(&mut watch) {
                    idle = false;
                    match tag {
                        VALUES => {
                            for pair in bytes.chunks_exact(16) {
                                let i = index(pair);
                                let bits = index(&pair[8..]) as u64;
                                if let Some(slot) = values.get_mut(i) {
                                    *slot = f64::from_bits(bits);
                                    filled[i] = true;
                                    progress();
                                }
                            }
                            watch.finished[r] = true;
                        }
                        BEAT => {}
                        FAILED => end_now(&failed_value(
                            index(&bytes),
                            what,
                            &String::from_utf8_lossy(tail(&bytes)),
                            &format!(" on {}", self.name(r)),
                        )),
                        tag => self.stray(tag, r),
                    }
                }
                if stopping() {
                    let busy: Vec<String> = (0..self.size)
                        .map(|r| match watch.finished[r] || (r == 0 && !local) {
                            true => String::new(),
                            false => format!("its share of {what}"),
                        })
                        .collect();
                    end_now(&StudiesError::Stopped {
                        what: format!("{what} unfinished (its values are not kept)"),
                        ranks: self.roll_call(&busy),
                    });
                }
                if let Some(r) = watch.silent() {
                    end_now(&StudiesError::Rank {
                        why: format!(
                            "{} sent nothing for {:.0} s while computing its share of {what}",
                            self.name(r),
                            timeout.as_secs_f64(),
                        ),
                    });
                }
                if !local && watch.all_in() {
                    break;
                }
                pause(idle);
            }
            if let Some(i) = filled.iter().position(|f| !f) {
                end_now(&StudiesError::Rank {
                    why: format!(
                        "{} sent its share of {what} without value {i}",
                        self.name(i % self.size)
                    ),
                });
            }
            let mut e = self.exchanges.get();
            e.batches += 1;
            e.gather_s += own_done.map_or(0.0, |t| t.elapsed().as_secs_f64());
            self.exchanges.set(e);
        }
        let t = Instant::now();
        zero.broadcast_into(&mut values[..]);
        let mut e = self.exchanges.get();
        e.broadcast_s += t.elapsed().as_secs_f64();
        self.exchanges.set(e);
        Ok(values)
    }

    /// Rank 0's mean exchange a batch, for a closing line.
    pub fn exchange_note(&self) -> String {
        let e = self.exchanges.get();
        if e.batches == 0 {
            return String::new();
        }
        let n = f64::from(e.batches);
        format!(
            "; exchange a batch on rank 0: {:.2} ms from its own share done to all {} ranks' values in, {:.3} ms to broadcast them",
            e.gather_s * 1e3 / n,
            self.size,
            e.broadcast_s * 1e3 / n
        )
    }

    /// The next message from any rank, if one is waiting: its sender (now heard from), tag and bytes.
    fn next_message(&self, watch: &mut Watch) -> Option<(usize, i32, Vec<u8>)> {
        let m = self.world.any_process().immediate_matched_probe()?;
        let (bytes, status) = m.matched_receive_vec::<u8>();
        let r = status.source_rank() as usize;
        watch.heard[r] = Instant::now();
        Some((r, status.tag(), bytes))
    }

    /// "rank 2 (pid 4711 on node7)".
    fn name(&self, r: usize) -> String {
        match self.peers.get(r) {
            Some(p) => format!("rank {r} (pid {} on {})", p.pid, p.node),
            None => format!("rank {r}"),
        }
    }

    /// What every rank was running when the study stopped (`doing`, by rank: "" for nothing), a
    /// rank of rank 0's node whose process has gone named first: that is the one whose death made
    /// the launcher stop the job.
    fn roll_call(&self, doing: &[String]) -> String {
        let here = self.peers.first().map(|p| p.node.as_str());
        let mut gone = Vec::new();
        let mut busy = Vec::new();
        for (r, d) in doing.iter().enumerate() {
            let Some(p) = self.peers.get(r) else {
                continue;
            };
            let ended = r != 0 && Some(p.node.as_str()) == here && !alive(p.pid);
            let d = if d.is_empty() { "nothing" } else { d };
            match ended {
                true => gone.push(format!("{} had ended, while running {d}", self.name(r))),
                false if d != "nothing" => busy.push(format!("{} was running {d}", self.name(r))),
                false => {}
            }
        }
        gone.into_iter()
            .chain(busy)
            .map(|s| format!("; {s}"))
            .collect()
    }
}

/// Rank 0's watch over the others during a batch: when each was last heard from, and whether its
/// share is in.
struct Watch {
    heard: Vec<Instant>,
    finished: Vec<bool>,
    timeout: Duration,
}

impl Watch {
    /// `size` ranks, none heard from yet (all as of now), none finished.
    fn new(size: usize, timeout: Duration) -> Watch {
        Watch {
            heard: vec![Instant::now(); size],
            finished: vec![false; size],
            timeout,
        }
    }

    /// A rank still owing its share that has been silent past the timeout.
    fn silent(&self) -> Option<usize> {
        (1..self.heard.len()).find(|&r| !self.finished[r] && self.heard[r].elapsed() > self.timeout)
    }

    /// Whether every other rank's share is in.
    fn all_in(&self) -> bool {
        self.finished[1..].iter().all(|&f| f)
    }
}

/// Rank 0's wait between two looks at its messages, when the last look found nothing.
fn pause(idle: bool) {
    if idle {
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A message of a run: its index, then `text`.
fn message(i: usize, text: &str) -> Vec<u8> {
    let mut bytes = (i as u64).to_le_bytes().to_vec();
    bytes.extend_from_slice(text.as_bytes());
    bytes
}

/// What follows the run index of a message.
fn tail(bytes: &[u8]) -> &[u8] {
    bytes.get(8..).unwrap_or_default()
}

/// The run index at the head of a message (a number of 8 bytes, little-endian).
fn index(bytes: &[u8]) -> usize {
    let mut head = [0u8; 8];
    for (h, b) in head.iter_mut().zip(bytes) {
        *h = *b;
    }
    u64::from_le_bytes(head) as usize
}

/// Whether process `pid` of this node still runs (not gone, not a zombie).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the command's closing parenthesis.
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X'])),
        Err(_) => false,
    }
}

/// A worker told to stop (SIGTERM from the launcher) stays a moment, then goes: rank 0 tells the
/// rank that died from the ones still there by their processes.
fn linger_if_stopping() {
    if stopping() {
        std::thread::sleep(LINGER);
        std::process::exit(130);
    }
}
