//! The samples writer of a real-time loop: a wait-free ring to a thread that writes `samples.csv`.

use rths_model::output::{SAMPLES_HEADER, write_sample_row};
use rths_model::simulation::Sample;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Takes samples from a real-time loop without blocking it and writes them to `samples.csv` on a
/// thread of its own, flushing as it goes, so that a crash loses at most the last moments.
pub struct SampleRecorder {
    producer: rtrb::Producer<Sample>,
    done: std::sync::Arc<std::sync::atomic::AtomicBool>,
    writer: std::thread::JoinHandle<io::Result<Vec<Sample>>>,
}

impl SampleRecorder {
    /// Starts the writer for up to `capacity` samples (all of a test: the loop can never find it full).
    /// Call before raising the loop's priority, so that the writer stays an ordinary thread.
    pub fn start(path: Option<&Path>, capacity: usize, fs_hz: f64) -> io::Result<Self> {
        use std::sync::atomic::Ordering;
        let (producer, mut consumer) = rtrb::RingBuffer::<Sample>::new(capacity.max(1));
        let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut file = match path {
            Some(p) => {
                let mut w = BufWriter::new(File::create(p)?);
                writeln!(w, "{SAMPLES_HEADER}")?;
                Some(w)
            }
            None => None,
        };
        let finished = done.clone();
        let writer = std::thread::Builder::new()
            .name("samples-writer".into())
            .spawn(move || {
                let mut samples = Vec::with_capacity(capacity);
                loop {
                    // Read the flag before draining, so that nothing pushed before it is left behind.
                    let last = finished.load(Ordering::Acquire);
                    let mut wrote = false;
                    while let Ok(s) = consumer.pop() {
                        if let Some(w) = file.as_mut() {
                            write_sample_row(w, samples.len(), fs_hz, &s)?;
                        }
                        samples.push(s);
                        wrote = true;
                    }
                    if let Some(w) = file.as_mut()
                        && wrote
                    {
                        w.flush()?;
                    }
                    if last {
                        return Ok(samples);
                    }
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
            })?;
        Ok(SampleRecorder {
            producer,
            done,
            writer,
        })
    }

    /// Hands one sample to the writer; never blocks or allocates. False if the buffer was full.
    #[inline]
    pub fn push(&mut self, s: Sample) -> bool {
        self.producer.push(s).is_ok()
    }

    /// Waits for the writer to write everything and returns all samples.
    pub fn finish(self) -> io::Result<Vec<Sample>> {
        self.done.store(true, std::sync::atomic::Ordering::Release);
        self.writer
            .join()
            .map_err(|_| io::Error::other("the samples writer panicked"))?
    }
}
