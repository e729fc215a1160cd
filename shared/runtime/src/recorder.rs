//! The samples writer of a real-time loop: a wait-free ring of fixed size to a thread that writes
//! `samples.csv` and accumulates the criteria, so that a test of any length takes the same memory.

use rths_model::config::Config;
use rths_model::output::{Recorded, SampleSink};
use rths_model::simulation::Sample;
use std::fs::File;
use std::io::{self, BufWriter};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Samples the ring holds: 4 s of a 4096 Hz test, far more than the writer, which drains it every
/// 20 ms, ever lets pile up (about 2 MB).
pub const RING_SAMPLES: usize = 1 << 14;

/// How often the writer drains the ring and flushes the file.
const DRAIN_EVERY: Duration = Duration::from_millis(20);

/// Takes samples from a real-time loop without blocking it and writes them to `samples.csv` on a
/// thread of its own, flushing as it goes, so that a crash loses at most the last moments.
pub struct SampleRecorder {
    producer: rtrb::Producer<Sample>,
    done: Arc<AtomicBool>,
    dropped: u64,
    writer: std::thread::JoinHandle<io::Result<Recorded>>,
}

impl SampleRecorder {
    /// Starts the writer of a run of `config` into `path` (or into no file). Call before raising the
    /// loop's priority, so that the writer stays an ordinary thread.
    pub fn start(path: Option<&Path>, config: &Config) -> io::Result<Self> {
        let (producer, mut consumer) = rtrb::RingBuffer::<Sample>::new(RING_SAMPLES);
        let done = Arc::new(AtomicBool::new(false));
        let file = match path {
            Some(p) => Some(BufWriter::new(File::create(p)?)),
            None => None,
        };
        let mut sink = SampleSink::new(config, file);
        sink.write_header()?;
        let finished = done.clone();
        let writer = std::thread::Builder::new()
            .name("samples-writer".into())
            .spawn(move || {
                loop {
                    // Read the flag before draining, so that nothing pushed before it is left behind.
                    let last = finished.load(Ordering::Acquire);
                    let mut wrote = false;
                    while let Ok(s) = consumer.pop() {
                        sink.push(&s)?;
                        wrote = true;
                    }
                    if wrote {
                        sink.flush()?;
                    }
                    if last {
                        return sink.finish();
                    }
                    std::thread::sleep(DRAIN_EVERY);
                }
            })?;
        Ok(SampleRecorder {
            producer,
            done,
            dropped: 0,
            writer,
        })
    }

    /// Hands one sample to the writer; never blocks or allocates. A sample that finds the ring full
    /// (the writer stalled for seconds) is counted as lost.
    #[inline]
    pub fn push(&mut self, s: Sample) -> bool {
        let ok = self.producer.push(s).is_ok();
        self.dropped += u64::from(!ok);
        ok
    }

    /// Samples lost so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Waits for the writer to write everything; returns what the samples made.
    pub fn finish(self) -> io::Result<Recorded> {
        self.done.store(true, Ordering::Release);
        self.writer
            .join()
            .map_err(|_| io::Error::other("the samples writer panicked"))?
    }
}
