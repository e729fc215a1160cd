//! Where a study's runs go: the threads of this machine or, built with the `mpi` feature and
//! started by `mpirun` or `srun`, the ranks of an MPI job. The results are the same either way: run
//! `i` is a function of `i` alone, runs on rank `i mod ranks`, and rank 0 puts the results in index
//! order.
//! - [`Runs`]: a study's runs by index, each with its row of runs.csv; [`Workers::run_all`] runs
//!   them, rank 0 keeping every finished row in runs.csv as it arrives ([`journal`]), so that a
//!   study that stops part-way leaves what it finished and `--resume` completes it.
//! - [`Workers::evaluate`]: a batch of numbers (a generation of the swarm, a map's points), one
//!   exchange a batch, the whole batch on every rank.
//! - `ranks` (feature `mpi`): the messages between the ranks and rank 0's watch over them: a rank
//!   silent for `--rank-timeout`, or one that died, ends the study with a message naming it and
//!   what it was running.

pub mod journal;
#[cfg(feature = "mpi")]
mod ranks;

use crate::StudiesError;
use journal::Journal;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// A study's runs by index: what run `i` is, how it runs, and how its result reads as a row of
/// runs.csv (the file a stopped study is resumed from, so a row must hold the whole result).
pub trait Runs: Sync {
    /// The result of one run.
    type Run: Send;
    /// How many runs the study has.
    fn count(&self) -> usize;
    /// Runs run `i`: the same result on any rank and thread.
    fn run(&self, i: usize) -> Self::Run;
    /// The header line of runs.csv (no newline).
    fn header(&self) -> String;
    /// The columns that start run `i`'s row and name it (`30,12,ambc`).
    fn key(&self, i: usize) -> String;
    /// What run `i` is, for a message (`level 30 %, sample 12, ambc`).
    fn describe(&self, i: usize) -> String;
    /// A result's row of runs.csv (no newline); it starts with its run's [`Runs::key`].
    fn row(&self, run: &Self::Run) -> String;
    /// Run `i`'s row read back, or why it is not one of this study's (another seed, other draws).
    fn parse(&self, i: usize, row: &str) -> Result<Self::Run, NotRow>;
}

/// Why a line of runs.csv is not the row of the run its key names.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct NotRow(pub String);

/// What follows run `key`'s columns in `row`, or why `row` is not that run's.
pub fn after_key<'a>(row: &'a str, key: &str) -> Result<&'a str, NotRow> {
    row.strip_prefix(key)
        .and_then(|r| r.strip_prefix(','))
        .ok_or_else(|| NotRow(format!("it is not the row of {key}")))
}

/// A `true` or `false` column called `what`.
pub fn flag(v: &str, what: &str) -> Result<bool, NotRow> {
    match v {
        "true" => Ok(true),
        "false" => Ok(false),
        v => Err(NotRow(format!("{what} is {v:?}"))),
    }
}

/// Set by SIGINT or SIGTERM during a study's runs (`mpirun` sends SIGTERM to every rank when one
/// of them dies).
static STOP: AtomicBool = AtomicBool::new(false);

/// Set while a study's runs are under way: a signal then ends the study with its runs kept;
/// outside them it ends the process at once, as it would without the handler.
static ACTIVE: AtomicBool = AtomicBool::new(false);

/// Set when a run failed (panicked): the pool takes up no more runs.
static FAILED: AtomicBool = AtomicBool::new(false);

/// Whether a signal asked the study to stop.
fn stopping() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Whether the pool should take up no more runs.
fn halted() -> bool {
    stopping() || FAILED.load(Ordering::Relaxed)
}

/// Marks a study's runs under way until dropped.
struct Active;

impl Active {
    fn start() -> Active {
        ACTIVE.store(true, Ordering::Relaxed);
        Active
    }
}

impl Drop for Active {
    fn drop(&mut self) {
        ACTIVE.store(false, Ordering::Relaxed);
    }
}

/// Runs `f`, a panic caught and given back as its message (a run's failure ends the study with the
/// run named, rather than after every other run of the share).
fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|e| {
        FAILED.store(true, Ordering::Relaxed);
        e.downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| e.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".into())
    })
}

/// The workers of a study: this process's threads and, in an MPI job, the other ranks'.
pub struct Workers {
    pool: rayon::ThreadPool,
    /// How long a rank may send nothing before the study ends naming it.
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    rank_timeout: Duration,
    #[cfg(feature = "mpi")]
    ranks: Option<ranks::Ranks>,
}

impl Workers {
    /// `jobs` threads of this machine, whatever the process is a rank of.
    pub fn threads(jobs: usize) -> Result<Workers, StudiesError> {
        Ok(Workers {
            pool: rayon::ThreadPoolBuilder::new()
                .num_threads(jobs.max(1))
                .build()?,
            rank_timeout: Duration::MAX,
            #[cfg(feature = "mpi")]
            ranks: None,
        })
    }

    /// `jobs` threads on every rank of the MPI job this process is part of (feature `mpi`, MPI
    /// initialised by the caller, more than one rank), or on this machine alone. A rank silent for
    /// `rank_timeout` ends the study; so does a signal, with what was finished kept. Every rank
    /// calls it, in the same order.
    pub fn join(jobs: usize, rank_timeout: Duration) -> Result<Workers, StudiesError> {
        // A tool that set its own handler keeps it; the study then ends as the signal says.
        let _ = ctrlc::set_handler(|| match ACTIVE.load(Ordering::Relaxed) {
            true => STOP.store(true, Ordering::Relaxed),
            false => std::process::exit(rths_model::tick::ending::Exit::Interrupted.code().into()),
        });
        Ok(Workers {
            rank_timeout,
            #[cfg(feature = "mpi")]
            ranks: ranks::Ranks::join()?,
            ..Workers::threads(jobs)?
        })
    }

    /// Rank 0's `text`, on every rank (a resumed swarm's checkpoint, read on rank 0 alone).
    pub fn root_text(&self, text: String) -> String {
        #[cfg(feature = "mpi")]
        if let Some(r) = &self.ranks {
            return r.root_text(text);
        }
        text
    }

    /// This process's rank (0 without MPI).
    pub fn rank(&self) -> usize {
        #[cfg(feature = "mpi")]
        if let Some(r) = &self.ranks {
            return r.rank;
        }
        0
    }

    /// The ranks of the job (1 without MPI).
    pub fn ranks(&self) -> usize {
        #[cfg(feature = "mpi")]
        if let Some(r) = &self.ranks {
            return r.size;
        }
        1
    }

    /// Whether this process writes the study's outputs (rank 0).
    pub fn is_root(&self) -> bool {
        self.rank() == 0
    }

    /// Threads per rank.
    pub fn jobs(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// What the batches' exchanges took on rank 0, for a closing line (empty without MPI).
    pub fn exchange_note(&self) -> String {
        #[cfg(feature = "mpi")]
        if let Some(r) = &self.ranks {
            return r.exchange_note();
        }
        String::new()
    }

    /// Runs every run of `runs` not among `resumed` (rank 0's, read back by [`Journal::open`];
    /// empty for none), this rank's share on its threads. Rank 0 appends each finished row to
    /// `journal`, calls `progress` once a run (any rank's) and gets every result in index order;
    /// the other ranks get `None`.
    pub fn run_all<R: Runs>(
        &self,
        runs: &R,
        resumed: Vec<Option<R::Run>>,
        journal: Option<&mut Journal>,
        progress: &dyn Fn(),
    ) -> Result<Option<Vec<R::Run>>, StudiesError> {
        let n = runs.count();
        let mut results = resumed;
        results.resize_with(n, || None);
        let done: Vec<bool> = results.iter().map(Option::is_some).collect();
        #[cfg(feature = "mpi")]
        let done = match &self.ranks {
            Some(r) => r.share_done(done),
            None => done,
        };
        let (rank, size) = (self.rank(), self.ranks());
        let mine: Vec<usize> = (0..n).filter(|&i| i % size == rank && !done[i]).collect();
        let pool = &self.pool;
        let _active = Active::start();
        let (tx, rx) = mpsc::channel::<Event<R::Run>>();
        let mut out = Collect {
            runs,
            journal,
            progress,
            results,
        };
        std::thread::scope(|s| {
            s.spawn(move || {
                pool.install(|| {
                    mine.par_iter().for_each_with(tx, |tx, &i| {
                        if halted() {
                            return;
                        }
                        let _ = tx.send(Event::Started(i));
                        let _ = tx.send(match guarded(|| runs.run(i)) {
                            Ok(run) => Event::Done(i, runs.row(&run), run),
                            Err(why) => Event::Failed(i, why),
                        });
                    })
                })
            });
            #[cfg(feature = "mpi")]
            if let Some(r) = &self.ranks {
                return r.collect(rx, &mut out, self.rank_timeout);
            }
            local_collect(rx, &mut out)
        })
    }

    /// `f(i)` for every `i < n`, each rank computing its share on its threads; every rank gets the
    /// whole batch, in index order. `progress` (rank 0) is called once per value; `what` names the
    /// batch in a message ("generation 12").
    pub fn evaluate(
        &self,
        n: usize,
        f: &(dyn Fn(usize) -> f64 + Sync),
        progress: &dyn Fn(),
        what: &str,
    ) -> Result<Vec<f64>, StudiesError> {
        let (rank, size) = (self.rank(), self.ranks());
        let mine: Vec<usize> = (rank..n).step_by(size).collect();
        let pool = &self.pool;
        let _active = Active::start();
        let (tx, rx) = mpsc::channel::<(usize, Result<f64, String>)>();
        std::thread::scope(|s| {
            s.spawn(move || {
                pool.install(|| {
                    mine.par_iter().for_each_with(tx, |tx, &i| {
                        if !halted() {
                            let _ = tx.send((i, guarded(|| f(i))));
                        }
                    })
                })
            });
            #[cfg(feature = "mpi")]
            if let Some(r) = &self.ranks {
                return r.evaluate(n, rx, progress, what, self.rank_timeout);
            }
            let mut values = vec![f64::NAN; n];
            for (i, v) in rx_until_stop(&rx) {
                values[i] = v.unwrap_or_else(|why| end_now(&failed_value(i, what, &why, "")));
                progress();
            }
            if stopping() {
                end_now(&StudiesError::Stopped {
                    what: format!("{what} unfinished (its values are not kept)"),
                    ranks: String::new(),
                });
            }
            Ok(values)
        })
    }
}

/// What a thread of the pool tells the rank's main thread.
enum Event<T> {
    /// Run `i` started.
    Started(usize),
    /// Run `i` finished: its row and its result.
    Done(usize, String, T),
    /// Run `i` failed (panicked), and why.
    Failed(usize, String),
}

/// The error of a value of a batch that failed on `rank` ("" for this process).
fn failed_value(i: usize, what: &str, why: &str, rank: &str) -> StudiesError {
    StudiesError::Rank {
        why: format!("value {i} of {what} failed{rank}: {why}"),
    }
}

/// Rank 0's gathering of the results: the journal, the progress, the results by index.
struct Collect<'a, R: Runs> {
    runs: &'a R,
    journal: Option<&'a mut Journal>,
    progress: &'a dyn Fn(),
    results: Vec<Option<R::Run>>,
}

impl<R: Runs> Collect<'_, R> {
    /// One finished run: its row kept, counted. `run` is the result itself when it ran here, or
    /// read back from the row that came from another rank.
    fn finished(&mut self, i: usize, row: String, run: Option<R::Run>) {
        let run = match run {
            Some(r) => r,
            None => self.runs.parse(i, &row).unwrap_or_else(|why| {
                end_now(&StudiesError::Rank {
                    why: format!(
                        "the row of run {i} ({}) did not read back: {why}; {}",
                        self.runs.describe(i),
                        self.state()
                    ),
                })
            }),
        };
        // The runs still under way must not go on while the study cannot keep them.
        if let Some(j) = self.journal.as_deref_mut()
            && let Err(e) = j.append(&row)
        {
            end_now(&e);
        }
        if let Some(slot) = self.results.get_mut(i) {
            *slot = Some(run);
        }
        (self.progress)();
    }

    /// Run `i` failed on `rank` ("" here): the study ends now, naming it.
    fn failed(&self, i: usize, why: &str, rank: &str) -> ! {
        end_now(&StudiesError::Rank {
            why: format!(
                "run {i} ({}) failed{rank}: {why}; the study ends with {}",
                self.runs.describe(i),
                self.state()
            ),
        })
    }

    /// Every result, resumed ones too, in index order; an error names the first run missing.
    fn results(&mut self) -> Result<Option<Vec<R::Run>>, StudiesError> {
        if let Some(i) = self.results.iter().position(Option::is_none) {
            return Err(StudiesError::Rank {
                why: format!("run {i} ({}) never came back", self.runs.describe(i)),
            });
        }
        Ok(Some(self.results.drain(..).flatten().collect()))
    }

    /// The study's state for a message: runs done, and where they are kept.
    fn state(&self) -> String {
        let kept = match &self.journal {
            Some(j) => format!(
                "kept in {}; run again with --resume to finish it",
                j.path().display()
            ),
            None => "not kept".into(),
        };
        let done = self.results.iter().filter(|r| r.is_some()).count();
        format!("{done} of {} runs done ({kept})", self.results.len())
    }
}

/// The events of the local pool until it ends or a signal arrives.
fn rx_until_stop<T>(rx: &mpsc::Receiver<T>) -> impl Iterator<Item = T> + '_ {
    std::iter::from_fn(move || {
        loop {
            if stopping() {
                return None;
            }
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(e) => return Some(e),
                Err(mpsc::RecvTimeoutError::Timeout) => continue,
                Err(mpsc::RecvTimeoutError::Disconnected) => return None,
            }
        }
    })
}

/// Rank 0 alone: every event of the local pool.
fn local_collect<R: Runs>(
    rx: mpsc::Receiver<Event<R::Run>>,
    out: &mut Collect<'_, R>,
) -> Result<Option<Vec<R::Run>>, StudiesError> {
    let mut running = std::collections::BTreeSet::new();
    for e in rx_until_stop(&rx) {
        match e {
            Event::Started(i) => {
                running.insert(i);
            }
            Event::Done(i, row, run) => {
                running.remove(&i);
                out.finished(i, row, Some(run));
            }
            Event::Failed(i, why) => out.failed(i, &why, ""),
        }
    }
    if stopping() {
        let what = running
            .iter()
            .map(|&i| format!("run {i} ({})", out.runs.describe(i)))
            .collect::<Vec<_>>()
            .join(", ");
        end_now(&StudiesError::Stopped {
            what: out.state(),
            ranks: match what.is_empty() {
                true => String::new(),
                false => format!("; running: {what}"),
            },
        });
    }
    out.results()
}

/// Ends the process now, with `e` on stderr: a signal or a lost rank must not wait for the runs
/// still on this rank's threads (`mpirun` kills a job's ranks a second after it tells them to
/// stop). Every finished run is in the journal already; under MPI the other ranks are ended too.
fn end_now(e: &StudiesError) -> ! {
    use rths_model::tick::ending::Exit;
    use std::io::Write as _;
    crate::stdout::flush();
    eprintln!("error: {e}");
    let _ = std::io::stderr().flush();
    let code = match e {
        StudiesError::Stopped { .. } => Exit::Interrupted,
        StudiesError::Rank { .. } => Exit::PeerOrRig,
        _ => Exit::Failure,
    }
    .code();
    end_job(code);
    std::process::exit(code.into())
}

/// Ends every rank of the MPI job this process is a rank of (feature `mpi`) with `code`: one rank's
/// failure must not leave the others waiting for it. Nothing without MPI.
pub fn end_job(code: u8) {
    #[cfg(feature = "mpi")]
    ranks::abort(code.into());
    let _ = code;
}
