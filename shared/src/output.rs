//! A run's results on disk: `samples.csv` (one row per tick), `summary.json` and the config used.
//!
//! Every writer of samples (the offline tool, the daemons) formats rows here, so that the same
//! samples give the same bytes.

use crate::config::Config;
use crate::metrics::Metrics;
use crate::simulation::{Outcome, RunResult, Sample};
use serde::Serialize;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Header of `samples.csv`; units in the names.
pub const SAMPLES_HEADER: &str = "time_s,ag_mm_s2,f_t_kn,f_m_kn,x_t_mm,x_c_mm,x_p_mm,x_e_mm,a0,a1,a2,a3,x1_ref_mm,kc_kn_per_mm,force_correction_mm";

/// Writes one row of `samples.csv` for tick `k` (shortest round-trip decimal form of each value).
pub fn write_sample_row(w: &mut impl Write, k: usize, fs_hz: f64, s: &Sample) -> io::Result<()> {
    let t = k as f64 / fs_hz;
    writeln!(
        w,
        "{t},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        s.ag,
        s.f_t,
        s.f_m,
        s.x_t,
        s.x_c,
        s.x_p,
        s.x_e,
        s.a[0],
        s.a[1],
        s.a[2],
        s.a[3],
        s.x1_ref,
        s.kc,
        s.force_correction
    )
}

/// Writes a whole `samples.csv`.
pub fn write_samples(path: &Path, samples: &[Sample], fs_hz: f64) -> io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    writeln!(w, "{SAMPLES_HEADER}")?;
    for (k, s) in samples.iter().enumerate() {
        write_sample_row(&mut w, k, fs_hz, s)?;
    }
    w.flush()
}

/// The summary of one run, as `rths simulate --json` prints it and `summary.json` holds it.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The config's test name.
    pub test: String,
    /// none, iff or ambc.
    pub compensator: &'static str,
    /// The rig driven: virtual, ideal or udp.
    pub rig: &'static str,
    /// "completed", "diverged" or "rig-fault".
    pub status: &'static str,
    /// The tick at which a diverged run stopped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diverged_at_tick: Option<usize>,
    /// The rig's fault that stopped the run, and its tick.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rig_fault: Option<String>,
    /// The envelope limit or health check that stopped the run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trip: Option<String>,
    /// Ticks that ran.
    pub ticks: usize,
    /// Tick rate, Hz.
    pub fs_hz: f64,
    /// Noise seed.
    pub seed: u64,
    /// Whether sensor noise was on.
    pub noise: bool,
    /// rk4 or zoh.
    pub integrator: crate::config::Integrator,
    /// The ground-motion record.
    pub record: String,
    /// Fraction of the record's PGA applied.
    pub pga_fraction: f64,
    /// The criteria: J2, A2, τ_d, |FEI|, SNR, J4.
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Peak target force, kN.
    pub peak_f_t_kn: f64,
    /// Peak piston displacement, mm.
    pub peak_x_p_mm: f64,
    /// How the record was put onto the tick grid (interpolation, taper at the start).
    pub record_reading: crate::record_reading::RecordReadingSection,
    /// Whether the commands could drive a real rig: D/A range, activity, force capacity.
    pub realizability: crate::realizability::RealizabilityReport,
    /// Wall time of the simulation, s.
    pub wall_time_s: f64,
}

impl Summary {
    /// The summary of a run of `config`.
    pub fn new(config: &Config, result: &RunResult, wall_time_s: f64) -> Self {
        let peak =
            |f: fn(&Sample) -> f64| result.samples.iter().fold(0.0f64, |m, s| m.max(f(s).abs()));
        let (status, diverged_at_tick) = match result.outcome {
            Outcome::Completed => ("completed", None),
            Outcome::Diverged { tick } => ("diverged", Some(tick)),
            Outcome::RigFault { .. } => ("rig-fault", None),
            Outcome::Tripped(t) if t.limit.is_envelope() => ("envelope-trip", None),
            Outcome::Tripped(_) => ("health-trip", None),
        };
        let rig_fault = match (result.outcome, &result.fault) {
            (Outcome::RigFault { tick }, Some(f)) => Some(format!("tick {tick}: {f}")),
            _ => None,
        };
        let trip = match result.outcome {
            Outcome::Tripped(t) => Some(t.to_string()),
            _ => None,
        };
        let mut check = crate::realizability::Realizability::of(config);
        for (k, s) in result.samples.iter().enumerate() {
            check.push(k as u64, s.x_c, s.x_t, s.f_m);
        }
        Summary {
            test: config.test.name.clone(),
            compensator: config.compensator.kind.name(),
            rig: config.rig.kind.name(),
            status,
            diverged_at_tick,
            rig_fault,
            trip,
            ticks: result.samples.len(),
            fs_hz: config.test.fs_hz,
            seed: config.test.seed,
            noise: config.sensors.noisy(),
            integrator: config.test.integrator,
            record: config.ground_motion.record.display().to_string(),
            pga_fraction: config.ground_motion.pga_fraction,
            metrics: result.metrics,
            peak_f_t_kn: peak(|s| s.f_t),
            peak_x_p_mm: peak(|s| s.x_p),
            record_reading: config.ground_motion.reading.clone(),
            realizability: match result.outcome {
                Outcome::Completed => check.report(),
                _ => check.report().stopped(status),
            },
            wall_time_s,
        }
    }

    /// The summary as one line of JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a summary always serialises")
    }
}

/// Writes a run directory: `config.toml` (the config as run), `samples.csv`, then `summary.json`.
pub fn write_run_dir(
    dir: &Path,
    config: &Config,
    result: &RunResult,
    summary: &Summary,
) -> io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("config.toml"), config.to_toml())?;
    write_samples(&dir.join("samples.csv"), &result.samples, result.fs_hz)?;
    let json = serde_json::to_string_pretty(summary).expect("a summary always serialises");
    std::fs::write(dir.join("summary.json"), json + "\n")
}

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

/// The summary of a run through the three daemons: the offline summary's keys, plus the clock's
/// timing, each stage's compute time and allocations, the settings, the git commit and the kernel.
/// Reports missing from `dir` (a daemon that died) are named in `missing_reports`.
pub fn realtime_summary(
    base: &Summary,
    config: &Config,
    dir: &Path,
    reason: crate::ipc::StopReason,
    total_ticks: usize,
    git_commit: &str,
    kernel: &str,
) -> serde_json::Value {
    use crate::ipc::Role;
    use serde_json::{Map, Value, json};
    let mut out = serde_json::to_value(base).expect("a summary always serialises");
    let o = out.as_object_mut().expect("a summary is an object");
    let (mut compute, mut allocations, mut refused, mut missing) =
        (Map::new(), Map::new(), Map::new(), Vec::new());
    let (mut errors, mut test_state) = (Map::new(), Value::Null);
    for role in Role::ALL {
        let path = dir.join(format!("{}.json", role.name()));
        let Some(report) = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        else {
            missing.push(role.name());
            continue;
        };
        compute.insert(role.name().into(), report["compute_us"].clone());
        allocations.insert(role.name().into(), report["loop_allocations"].clone());
        refused.insert(role.name().into(), report["realtime_refused"].clone());
        if let Some(e) = report["error"].as_str() {
            errors.insert(role.name().into(), json!(e));
        }
        if role == Role::PlantSim {
            test_state = report["final_state"].clone();
            o.insert("safe_hold".into(), report["safe_hold"].clone());
        }
        if role == Role::PlantSim
            && let Some(clock) = report["clock"].as_object()
        {
            for key in [
                "expected_ticks",
                "late_ticks",
                "skipped_ticks",
                "max_consecutive_misses",
                "wake_us",
                "ring_us",
                "round_trip_us",
                "rig",
                "rig_round_trip_us",
            ] {
                o.insert(key.into(), clock.get(key).cloned().unwrap_or(Value::Null));
            }
        }
    }
    o.insert("stop_reason".into(), json!(reason.name()));
    o.insert("test_state".into(), test_state);
    let total = total_ticks;
    let complete = reason == crate::ipc::StopReason::Completed && base.ticks == total;
    o.insert("complete".into(), json!(complete));
    if !complete {
        o.insert(
            "incomplete_reason".into(),
            json!(format!(
                "{}: {} of {total} ticks recorded",
                reason.name(),
                base.ticks
            )),
        );
    }
    if !errors.is_empty() {
        o.insert("errors".into(), Value::Object(errors));
    }
    o.insert("compute_us".into(), Value::Object(compute));
    o.insert("loop_allocations".into(), Value::Object(allocations));
    o.insert("realtime_refused".into(), Value::Object(refused));
    o.insert(
        "realtime".into(),
        serde_json::to_value(&config.realtime).expect("settings serialise"),
    );
    o.insert("git_commit".into(), json!(git_commit));
    o.insert("kernel".into(), json!(kernel));
    if !missing.is_empty() {
        o.insert("missing_reports".into(), json!(missing));
    }
    out
}

/// Reads a `samples.csv` back: the time of each row and its sample (the noise-free force, not
/// written, reads as NaN).
pub fn read_samples(path: &Path) -> Result<(Vec<f64>, Vec<Sample>), String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut lines = text.lines();
    if lines.next() != Some(SAMPLES_HEADER) {
        return Err(format!(
            "{}: not a samples.csv (its header differs)",
            path.display()
        ));
    }
    let (mut t, mut s) = (Vec::new(), Vec::new());
    for (i, line) in lines.enumerate() {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{} line {}: {e}", path.display(), i + 2))?;
        if v.len() != 15 {
            return Err(format!(
                "{} line {}: {} columns, expected 15",
                path.display(),
                i + 2,
                v.len()
            ));
        }
        t.push(v[0]);
        s.push(Sample {
            ag: v[1],
            f_t: v[2],
            f_m: v[3],
            x_t: v[4],
            x_c: v[5],
            x_p: v[6],
            x_e: v[7],
            a: [v[8], v[9], v[10], v[11]],
            x1_ref: v[12],
            kc: v[13],
            force_correction: v[14],
            f_true: f64::NAN,
        });
    }
    Ok((t, s))
}

/// Rebuilds `summary.json` for a run whose controller died before writing it: the criteria over the
/// samples that reached `samples.csv`, the reports that exist, marked incomplete with `reason`.
pub fn recover_summary(dir: &Path, config: &Config, reason: &str) -> Result<usize, String> {
    let (_, samples) = read_samples(&dir.join("samples.csv"))?;
    let result = RunResult {
        metrics: crate::simulation::evaluate(&samples, config.test.fs_hz),
        samples,
        outcome: Outcome::Completed,
        fs_hz: config.test.fs_hz,
        fault: None,
    };
    let total = crate::simulation::ground_motion(config)
        .map_err(|e| e.to_string())?
        .len();
    let base = Summary::new(config, &result, f64::NAN);
    let mut v = realtime_summary(
        &base,
        config,
        dir,
        crate::ipc::StopReason::PeerFailed,
        total,
        &std::env::var("RTHS_GIT_COMMIT").unwrap_or_else(|_| "unknown".into()),
        "unknown",
    );
    let o = v.as_object_mut().expect("a summary is an object");
    o.insert("status".into(), serde_json::json!("incomplete"));
    o.insert("complete".into(), serde_json::json!(false));
    o.insert(
        "incomplete_reason".into(),
        serde_json::json!(format!(
            "{reason}; {} of {total} ticks recorded",
            result.samples.len()
        )),
    );
    o.insert("recovered".into(), serde_json::json!(true));
    if !dir.join("config.toml").exists() {
        std::fs::write(dir.join("config.toml"), config.to_toml())
            .map_err(|e| format!("cannot write config.toml: {e}"))?;
    }
    let text = serde_json::to_string_pretty(&v).expect("serialises") + "\n";
    std::fs::write(dir.join("summary.json"), text)
        .map_err(|e| format!("cannot write summary.json: {e}"))?;
    Ok(result.samples.len())
}
