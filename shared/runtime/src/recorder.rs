//! The samples writer of a real-time loop: a wait-free ring of fixed size to a thread that writes
//! `samples.csv` (or `samples.parquet`) and accumulates the criteria, so that a test of any length
//! takes the same memory.

use rths_model::config::{Config, Pacing};
use rths_model::tick::virtual_test::Sample;
use rths_results::samples::{Assessment, Rows, SampleSink};
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Samples the ring holds: 4 s of a 4096 Hz test, far more than the writer, which drains it every
/// 20 ms, ever lets pile up (about 2 MB).
pub const RING_SAMPLES: usize = 1 << 14;

/// How often the writer drains the ring and flushes the file.
const DRAIN_EVERY: Duration = Duration::from_millis(20);

/// Takes samples from a real-time loop without blocking it and writes them to the samples file on a
/// thread of its own (CSV flushed as it goes, so that a crash loses at most the last moments; Parquet
/// a row group of 16 s at a time), all formatting and I/O off the loop's thread.
pub struct SampleRecorder {
    /// Each sample with its tick.
    producer: rtrb::Producer<(u64, Sample)>,
    done: Arc<AtomicBool>,
    /// Set by the writer when a write failed; the loop polls it every tick to stop the test.
    failed: Arc<AtomicBool>,
    dropped: u64,
    /// Free pacing has no deadline to keep: a full ring waits for the writer instead of losing a
    /// sample, so that a test paced as fast as the machine goes keeps every sample however slow the
    /// disk or however loaded the machine.
    wait_when_full: bool,
    writer: std::thread::JoinHandle<Written>,
}

/// What the writer made of the samples: their criteria, and the write that failed, if one did.
#[derive(Debug)]
pub struct Written {
    /// The criteria of the samples the writer took (up to the failure, if any).
    pub assessment: Assessment,
    /// The OS error of the write that failed; the writer stopped there.
    pub error: Option<io::Error>,
    /// Whole rows the file kept after a failure, when it is a regular file.
    pub rows_kept: Option<u64>,
}

impl SampleRecorder {
    /// Starts the writer of a run of `config` into `path` (or into no file) in the config's
    /// `[output] format`. Call before raising the loop's priority, so that the writer stays an
    /// ordinary thread.
    pub fn start(path: Option<&Path>, config: &Config) -> io::Result<Self> {
        let (producer, mut consumer) = rtrb::RingBuffer::<(u64, Sample)>::new(RING_SAMPLES);
        let done = Arc::new(AtomicBool::new(false));
        let failed = Arc::new(AtomicBool::new(false));
        let file = match path {
            Some(p) => Some(Rows::create(p, config.output.format)?),
            None => None,
        };
        let mut sink = SampleSink::new(config, file);
        sink.write_header()?;
        let (finished, failure) = (done.clone(), failed.clone());
        let path: Option<PathBuf> = path.map(Path::to_path_buf);
        let writer = std::thread::Builder::new()
            .name("samples-writer".into())
            .spawn(move || {
                let drained = (|| loop {
                    // Read the flag before draining, so that nothing pushed before it is left behind.
                    let last = finished.load(Ordering::Acquire);
                    let mut wrote = false;
                    while let Ok((k, s)) = consumer.pop() {
                        sink.push_at(k as usize, &s)?;
                        wrote = true;
                    }
                    if wrote || last {
                        sink.flush()?;
                    }
                    if last {
                        return sink.close();
                    }
                    std::thread::sleep(DRAIN_EVERY);
                })();
                let error = drained.err();
                if error.is_some() {
                    // Published at once: the loop stops the test on it.
                    failure.store(true, Ordering::Release);
                }
                let rows_kept = match (&error, &path) {
                    (Some(_), Some(p)) => sink.keep_whole_rows(p).ok().flatten(),
                    _ => None,
                };
                let assessment = sink.finish_unwritten();
                Written {
                    assessment,
                    error,
                    rows_kept,
                }
            })?;
        Ok(SampleRecorder {
            producer,
            done,
            failed,
            dropped: 0,
            wait_when_full: config.realtime.pacing == Pacing::Free,
            writer,
        })
    }

    /// Hands the sample of tick `k` to the writer; never allocates. Under realtime pacing it never blocks: a
    /// sample that finds the ring full (the writer stalled for seconds) is counted as lost. Under
    /// free pacing it waits for room, unless the writer has failed.
    #[inline]
    pub fn push(&mut self, k: u64, s: Sample) -> bool {
        let mut pushed = self.producer.push((k, s));
        while self.wait_when_full && pushed.is_err() && !self.failed() && !self.writer.is_finished()
        {
            std::thread::yield_now();
            pushed = self.producer.push((k, s));
        }
        let ok = pushed.is_ok();
        self.dropped += u64::from(!ok);
        ok
    }

    /// Whether a write failed (the disk is full, the file cannot grow): the test must stop.
    #[inline]
    pub fn failed(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }

    /// Samples lost so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Waits for the writer to write everything; returns what the samples made and the write that
    /// failed, if one did.
    pub fn finish(self) -> io::Result<Written> {
        self.done.store(true, Ordering::Release);
        self.writer
            .join()
            .map_err(|_| io::Error::other("the samples writer panicked"))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn paper(pacing: Pacing) -> Config {
        let mut c = Config::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/paper.toml"
        )))
        .unwrap();
        c.realtime.pacing = pacing;
        c
    }

    #[test]
    fn a_free_paced_loop_faster_than_the_writer_loses_no_sample() {
        // Pushed in a burst far longer than the ring, while the writer sleeps between drains.
        let n = 6 * RING_SAMPLES;
        let dir = std::env::temp_dir().join(format!("rths-recorder-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("samples.csv");
        let mut r = SampleRecorder::start(Some(&path), &paper(Pacing::Free)).unwrap();
        for k in 0..n {
            let s = Sample {
                ag: k as f64,
                ..Sample::default()
            };
            assert!(r.push(k as u64, s), "sample {k} lost");
        }
        assert_eq!(r.dropped(), 0);
        let written = r.finish().unwrap();
        assert!(written.error.is_none());
        let rows = std::fs::read_to_string(&path).unwrap().lines().count() - 1;
        assert_eq!(rows, n);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn rows_after_lost_samples_keep_their_ticks_time() {
        let dir = std::env::temp_dir().join(format!("rths-recorder-gap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("samples.csv");
        let c = paper(Pacing::Realtime);
        let mut r = SampleRecorder::start(Some(&path), &c).unwrap();
        // Ticks 10-19 never reach the writer, as when its ring was full.
        for k in (0..10).chain(20..30) {
            assert!(r.push(k, Sample::default()));
        }
        r.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let times: Vec<f64> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap().parse().unwrap())
            .collect();
        assert_eq!(times.len(), 20);
        assert_eq!(times[10], 20.0 / c.test.fs_hz);
        assert_eq!(times[19], 29.0 / c.test.fs_hz);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
