//! The recording of a test by the stage that sees all its signals (the controller): the samples
//! writer started before the loop, the running criteria for telemetry, and after the loop the
//! samples' criteria merged with every daemon's report into the run's summary.

use crate::daemon::Daemon;
use crate::error::DaemonError;
use crate::ipc::{Role, StopReason};
use crate::loop_end::LoopEnd;
use crate::recorder::SampleRecorder;
use crate::report::write_json;
use crate::run_dir::realtime_summary;
use rths_model::config::CompensatorKind;
use rths_model::tick::ending::Ending;
use rths_model::tick::virtual_test::Sample;
use rths_results::summary::Summary;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Running sums of J2 and A2 for telemetry.
pub struct Running {
    e_x: f64,
    n_x: f64,
    e_f: f64,
    n_f: f64,
    ticks: u64,
    /// The rms of x_t below which the running criteria mean nothing (a record's quiet start).
    min_rms_mm: f64,
}

impl Running {
    /// No samples yet; criteria shown once the rms of x_t reaches `min_rms_mm`.
    pub fn new(min_rms_mm: f64) -> Self {
        Running {
            e_x: 0.0,
            n_x: 0.0,
            e_f: 0.0,
            n_f: 0.0,
            ticks: 0,
            min_rms_mm,
        }
    }

    /// Adds one tick's sample.
    #[inline]
    pub fn add(&mut self, s: &Sample) {
        self.e_x += (s.x_p - s.x_t) * (s.x_p - s.x_t);
        self.n_x += s.x_t * s.x_t;
        self.e_f += (s.f_m - s.f_t) * (s.f_m - s.f_t);
        self.n_f += s.f_t * s.f_t;
        self.ticks += 1;
    }

    /// Running J2 and A2, %; NaN (shown as none) while the target has not moved: during a record's
    /// quiet start they would divide noise by nothing and read thousands of percent.
    pub fn pct(&self) -> [f64; 2] {
        let rms_x_t = (self.n_x / self.ticks.max(1) as f64).sqrt();
        if self.ticks == 0 || rms_x_t < self.min_rms_mm {
            return [f64::NAN; 2];
        }
        [
            100.0 * (self.e_x / self.n_x).sqrt(),
            100.0 * (self.e_f / self.n_f).sqrt(),
        ]
    }
}

/// A test being recorded: the samples writer and the running criteria.
pub struct Recording {
    /// The samples writer, off the loop's thread.
    pub recorder: SampleRecorder,
    /// The running J2 and A2 of telemetry.
    pub running: Running,
    /// The samples file, if the run has a directory.
    path: Option<PathBuf>,
}

impl Recording {
    /// Writes the config as run into the run directory (first, so that a run whose recorder dies is
    /// recovered with it) and starts the samples writer.
    pub fn start(d: &Daemon) -> Result<Recording, DaemonError> {
        let c = &d.config;
        let path = d
            .out
            .as_ref()
            .map(|dir| dir.join(c.output.format.file_name()));
        if let Some(dir) = &d.out {
            std::fs::write(dir.join("config.toml"), c.to_toml())
                .map_err(DaemonError::io("write config.toml"))?;
        }
        let recorder = SampleRecorder::start(path.as_deref(), c)
            .map_err(DaemonError::io("start the samples writer"))?;
        tracing::info!(compensator = c.compensator.kind.name(), "recording");
        Ok(Recording {
            recorder,
            running: Running::new(c.health.min_rms_mm),
            path,
        })
    }

    /// Records tick `k`'s sample.
    #[inline]
    pub fn push(&mut self, k: u64, sample: Sample) {
        self.recorder.push(k, sample);
        self.running.add(&sample);
    }
}

/// The kernel this test ran on.
fn kernel() -> String {
    std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map_or_else(|_| "unknown".into(), |s| s.trim().to_string())
}

/// The commit the launcher says this build is of.
fn git_commit() -> String {
    std::env::var("RTHS_GIT_COMMIT")
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// After the loop of the recording daemon ended as `end`: the samples written out, the summary
/// (criteria, every daemon's report, how the test ended) written and printed, and the daemon's
/// result, a failed write first.
pub fn finish_recording(d: &Daemon, recording: Recording, end: LoopEnd) -> Result<(), DaemonError> {
    let c = &d.config;
    let samples_name = c.output.format.file_name();
    let Recording { recorder, path, .. } = recording;
    let dropped = recorder.dropped();
    let written = recorder
        .finish()
        .map_err(DaemonError::io(format!("write {samples_name}")))?;
    let assessment = written.assessment;
    // A write that failed stopped the test: the samples kept end on a whole row, the summary says
    // why, and the daemon fails with the OS's words for it.
    let write_error = written.error.map(|source| DaemonError::Io {
        what: format!(
            "write {} (results could not be written; the test was stopped and the rig ramped to a safe hold{})",
            path.as_deref().unwrap_or(Path::new(samples_name)).display(),
            written.rows_kept.map_or(String::new(), |n| format!("; {n} whole rows kept"))
        ),
        source,
    });
    // Samples that found the ring full after the writer stopped are not lost by a slow writer.
    let dropped = if write_error.is_some() { 0 } else { dropped };
    if dropped > 0 {
        tracing::error!(dropped, "the samples writer fell behind: samples lost");
    }
    // This stage's own stop, with its tick and trip; any other ending reaches the summary as the
    // reason that came round the ring (a rig fault is plant-sim's to report).
    let outcome = end.own_ending().unwrap_or(Ending::Completed);
    let mut summary = Summary::of(c, &assessment, outcome, None, end.wall_s);
    // What loading warned of; realtime_summary adds the results' own once the prediction is in.
    summary.warnings = d.warnings.clone();
    if c.compensator.kind == CompensatorKind::Ambc {
        // After the loop: the AMBC's verdict frozen where its adaptation took it.
        summary.prediction_at_end = Some(rths_model::preflight::stability::verdict_at(
            c,
            assessment.last_parameters,
        ));
    }
    println!("{}", summary.one_line(d.ticks()));
    if let Some(dir) = &d.out {
        // On a stop signal every daemon stops on its own, and plant-sim ramps the rig before it writes
        // its report: give the others' reports a moment to land so the summary can merge them.
        let waited = Instant::now();
        while end.reason == StopReason::Interrupted
            && Role::ALL
                .iter()
                .any(|r| !dir.join(format!("{}.json", r.name())).exists())
            && waited.elapsed() < Duration::from_secs(2)
        {
            std::thread::sleep(Duration::from_millis(5));
        }
        let full = realtime_summary(
            &summary,
            c,
            dir,
            (end.reason, end.culprit),
            d.ticks(),
            &git_commit(),
            &kernel(),
        )
        .with_lost_samples(dropped)
        .with_write_error(write_error.as_ref().map(ToString::to_string));
        // After a failed write the samples' error is the one to name; the summary's is logged.
        match (write_json(&dir.join("summary.json"), &full), &write_error) {
            (Err(e), None) => return Err(e),
            (Err(e), Some(_)) => tracing::error!(%e, "summary not written"),
            (Ok(()), _) => {}
        }
    }
    if let Some(e) = write_error {
        return Err(e);
    }
    end.result(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(x_t: f64, x_p: f64) -> Sample {
        Sample {
            x_t,
            x_p,
            f_t: x_t,
            f_m: x_p,
            ..Sample::default()
        }
    }

    #[test]
    fn running_criteria_wait_for_the_target_to_move() {
        let mut r = Running::new(0.05);
        // A record's quiet start: noise on a target at rest.
        for k in 0..4096 {
            r.add(&sample(1e-4 * (k as f64).sin(), 2e-4));
        }
        assert!(r.pct().iter().all(|p| p.is_nan()), "{:?}", r.pct());
        // Then the motion: x_p 10 % off a target of 1 mm amplitude.
        for k in 0..40_960 {
            let x = (k as f64 / 100.0).sin();
            r.add(&sample(x, 1.1 * x));
        }
        let [j2, a2] = r.pct();
        assert!(
            (9.0..10.5).contains(&j2) && (9.0..10.5).contains(&a2),
            "{j2} {a2}"
        );
    }
}
