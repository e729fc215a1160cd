//! What the scope shows, gathered outside the ring: the daemons' telemetry (iceoryx2, about ten
//! messages a second each) and the `samples.csv` the controller's writer already writes, read from
//! where the last read stopped. Nothing here talks to the daemons: a slow or absent scope costs them
//! nothing.

use rths_results::columns::{SAMPLES_HEADER_15, samples_columns};
use rths_runtime::ipc::{Role, TelemetryMsg};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// The channels of the strip charts, in the order they are sent.
pub const CHANNELS: [&str; 11] = [
    "x_t", "x_p", "f_t", "f_m", "x_c", "e_x", "e_f", "a0", "a1", "a2", "a3",
];

/// Telemetry older than this means the daemon is gone.
pub const STALE: Duration = Duration::from_secs(2);

/// Rows per block of the last-10-s charts (each block gives its min and max: 512 points per second).
pub const FINE_BLOCK: usize = 16;
/// Rows per block of the whole-test charts (32 points per second).
pub const COARSE_BLOCK: usize = 256;
/// Rows between two points of the synchronisation subspace plots.
pub const SYNC_EVERY: usize = 32;

/// Decimated points: times and one column per channel.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Time of each point, s.
    pub t: Vec<f64>,
    /// One column per channel of [`CHANNELS`] (or per sync pair).
    pub cols: Vec<Vec<f64>>,
}

impl Series {
    fn new(n: usize) -> Self {
        Series {
            t: Vec::new(),
            cols: vec![Vec::new(); n],
        }
    }

    /// Points held.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// `x` to 5 significant digits, far finer than a chart's pixel and a third of the JSON.
fn short(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    format!("{x:.4e}").parse().unwrap_or(x)
}

/// Turns blocks of rows into two points each, the block's extremes in the order they came, so that
/// a single-tick spike (a command spike, a miss) survives decimation.
#[derive(Debug, Clone)]
struct MinMax {
    block: usize,
    n: usize,
    t0: f64,
    t_mid: f64,
    min: [(f64, usize); CHANNELS.len()],
    max: [(f64, usize); CHANNELS.len()],
}

impl MinMax {
    fn new(block: usize) -> Self {
        MinMax {
            block,
            n: 0,
            t0: 0.0,
            t_mid: 0.0,
            min: [(f64::INFINITY, 0); CHANNELS.len()],
            max: [(f64::NEG_INFINITY, 0); CHANNELS.len()],
        }
    }

    fn push(&mut self, t: f64, v: &[f64; CHANNELS.len()], out: &mut Series) {
        if self.n == 0 {
            self.t0 = t;
        }
        if self.n == self.block / 2 {
            self.t_mid = t;
        }
        for (c, &x) in v.iter().enumerate() {
            // NaN (a diverged tick) is kept: it shows as a gap.
            if x < self.min[c].0 || x.is_nan() {
                self.min[c] = (x, self.n);
            }
            if x > self.max[c].0 || x.is_nan() {
                self.max[c] = (x, self.n);
            }
        }
        self.n += 1;
        if self.n == self.block {
            self.flush(out);
        }
    }

    fn flush(&mut self, out: &mut Series) {
        if self.n == 0 {
            return;
        }
        let t_mid = if self.n > self.block / 2 {
            self.t_mid
        } else {
            self.t0
        };
        out.t.push(self.t0);
        out.t.push(t_mid);
        for c in 0..CHANNELS.len() {
            let (first, second) = if self.min[c].1 <= self.max[c].1 {
                (self.min[c].0, self.max[c].0)
            } else {
                (self.max[c].0, self.min[c].0)
            };
            out.cols[c].push(short(first));
            out.cols[c].push(short(second));
        }
        *self = MinMax::new(self.block);
    }
}

/// A run directory followed as it grows: its samples, decimated three ways, and its summary.
#[derive(Debug)]
pub struct Run {
    /// The directory.
    pub dir: PathBuf,
    offset: u64,
    partial: Vec<u8>,
    header_seen: bool,
    /// Rows read.
    pub rows: u64,
    /// Time of the last row, s.
    pub last_t: f64,
    /// The last-10-s charts' points (for the whole run; the page keeps 10 s).
    pub fine: Series,
    /// The whole-test charts' points.
    pub coarse: Series,
    /// The synchronisation subspace points: x_t, x_p, f_t, f_m.
    pub sync: Series,
    fine_mm: MinMax,
    coarse_mm: MinMax,
    /// summary.json, once the test has written it.
    pub summary: Option<serde_json::Value>,
}

/// Whether `dir` is a run directory: a directory with a `samples.csv` that starts with our header
/// (the scope follows CSV only; a Parquet run is refused, saying so). The error names the directory
/// and what is wrong.
pub fn check_run_dir(dir: &Path) -> Result<(), String> {
    if !dir.is_dir() {
        return Err(format!("{}: not a directory", dir.display()));
    }
    let samples = dir.join("samples.csv");
    // The earlier 15-column header is a prefix of this version's: either starts so.
    let mut head = vec![0u8; SAMPLES_HEADER_15.len()];
    let ok = std::fs::File::open(&samples)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && head == SAMPLES_HEADER_15.as_bytes();
    if ok {
        return Ok(());
    }
    if samples.exists() {
        return Err(format!(
            "{}: not a samples.csv of rths (its header differs)",
            samples.display()
        ));
    }
    if dir.join("samples.parquet").exists() {
        // Parquet goes to disk a row group of 16 s at a time: nothing to follow live.
        return Err(format!(
            "{}: the scope reads samples.csv only, and this run wrote samples.parquet (run with \
             --format csv to watch it; rths plot, summary and recover read either)",
            dir.display()
        ));
    }
    Err(format!(
        "{}: not a run directory (no samples.csv)",
        dir.display()
    ))
}

impl Run {
    /// Follows `dir` (already checked by [`check_run_dir`] or found by [`newest_run`]).
    pub fn new(dir: PathBuf) -> Self {
        Run {
            dir,
            offset: 0,
            partial: Vec::new(),
            header_seen: false,
            rows: 0,
            last_t: 0.0,
            fine: Series::new(CHANNELS.len()),
            coarse: Series::new(CHANNELS.len()),
            sync: Series::new(4),
            fine_mm: MinMax::new(FINE_BLOCK),
            coarse_mm: MinMax::new(COARSE_BLOCK),
            summary: None,
        }
    }

    /// Reads what was appended to samples.csv since the last call, and summary.json once it is there.
    /// Returns whether anything changed.
    pub fn poll(&mut self) -> Result<bool, String> {
        let path = self.dir.join("samples.csv");
        let mut changed = false;
        if let Ok(mut f) = std::fs::File::open(&path) {
            let len = f.metadata().map(|m| m.len()).unwrap_or(0);
            if len < self.offset {
                return Err(format!("{} was truncated", path.display()));
            }
            if len > self.offset {
                f.seek(SeekFrom::Start(self.offset))
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                let mut buf = Vec::with_capacity((len - self.offset) as usize);
                f.take(len - self.offset)
                    .read_to_end(&mut buf)
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                self.offset += buf.len() as u64;
                self.partial.extend_from_slice(&buf);
                // Only whole lines: the writer may be in the middle of one.
                if let Some(end) = self.partial.iter().rposition(|&b| b == b'\n') {
                    let text = String::from_utf8_lossy(&self.partial[..end]).into_owned();
                    self.partial.drain(..=end);
                    for line in text.lines() {
                        self.line(line)?;
                    }
                    changed = true;
                }
            }
        }
        if self.summary.is_none()
            && let Ok(text) = std::fs::read_to_string(self.dir.join("summary.json"))
            && let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
        {
            // The summary is written after the last sample: flush the blocks the run ended inside.
            if self.partial.is_empty() {
                self.fine_mm.flush(&mut self.fine);
                self.coarse_mm.flush(&mut self.coarse);
            }
            self.summary = Some(v);
            changed = true;
        }
        Ok(changed)
    }

    fn line(&mut self, line: &str) -> Result<(), String> {
        if !self.header_seen {
            if samples_columns(line).is_none() {
                return Err(format!(
                    "{}: not a samples.csv of rths (its header differs)",
                    self.dir.join("samples.csv").display()
                ));
            }
            self.header_seen = true;
            return Ok(());
        }
        let mut v = [f64::NAN; 15];
        for (slot, field) in v.iter_mut().zip(line.split(',')) {
            *slot = field.parse().unwrap_or(f64::NAN);
        }
        let [t, _ag, f_t, f_m, x_t, x_c, x_p, _x_e, a0, a1, a2, a3, ..] = v;
        let ch = [
            x_t,
            x_p,
            f_t,
            f_m,
            x_c,
            x_t - x_p,
            f_t - f_m,
            a0,
            a1,
            a2,
            a3,
        ];
        self.fine_mm.push(t, &ch, &mut self.fine);
        self.coarse_mm.push(t, &ch, &mut self.coarse);
        if (self.rows as usize).is_multiple_of(SYNC_EVERY) {
            self.sync.t.push(t);
            for (c, x) in [x_t, x_p, f_t, f_m].into_iter().enumerate() {
                self.sync.cols[c].push(short(x));
            }
        }
        self.rows += 1;
        self.last_t = t;
        Ok(())
    }
}

/// The run directory under `runs` whose samples.csv changed last, if it changed after `since`.
pub fn newest_run(runs: &Path, since: SystemTime) -> Option<PathBuf> {
    std::fs::read_dir(runs)
        .ok()?
        .flatten()
        .filter_map(|e| {
            let p = e.path();
            let m = std::fs::metadata(p.join("samples.csv"))
                .and_then(|m| m.modified())
                .ok()?;
            (m >= since).then_some((m, p))
        })
        .max()
        .map(|(_, p)| p)
}

/// The latest telemetry of each daemon, and the misses as they were counted.
#[derive(Debug, Default)]
pub struct Daemons {
    /// Each daemon's last message and when it came.
    pub latest: [Option<(TelemetryMsg, Instant)>; 3],
    /// Where misses were counted: test time (s), late ticks and skipped slots added since the last
    /// message of plant-sim.
    pub misses: Vec<(f64, u64, u64)>,
}

impl Daemons {
    /// Takes one message.
    pub fn update(&mut self, m: TelemetryMsg, at: Instant) {
        let Some(slot) = self.latest.get_mut(m.role as usize) else {
            return;
        };
        if m.role == Role::PlantSim as u32 {
            let (late, skipped) = slot
                .filter(|(p, _)| p.tick <= m.tick)
                .map_or((0, 0), |(p, _)| (p.late_ticks, p.skipped_ticks));
            if m.tick == 0 && m.late_ticks == 0 {
                // A new test on the bench: its misses start afresh.
                self.misses.clear();
            }
            let (dl, ds) = (
                m.late_ticks.saturating_sub(late),
                m.skipped_ticks.saturating_sub(skipped),
            );
            if dl + ds > 0 {
                self.misses.push((m.tick as f64 / m.fs_hz, dl, ds));
            }
        }
        *slot = Some((m, at));
    }

    /// Whether any daemon spoke recently.
    pub fn live(&self, now: Instant) -> bool {
        self.latest
            .iter()
            .flatten()
            .any(|(_, t)| now.duration_since(*t) < STALE)
    }

    /// plant-sim's last message, if it spoke.
    pub fn plant(&self) -> Option<&TelemetryMsg> {
        self.latest[Role::PlantSim as usize]
            .as_ref()
            .map(|(m, _)| m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rths_results::columns::SAMPLES_HEADER;

    #[test]
    fn a_single_tick_spike_survives_decimation() {
        let mut mm = MinMax::new(16);
        let mut out = Series::new(CHANNELS.len());
        for k in 0..64 {
            let mut v = [0.0; CHANNELS.len()];
            v[4] = if k == 37 { 90.0 } else { (k as f64).sin() };
            mm.push(k as f64 / 4096.0, &v, &mut out);
        }
        assert_eq!(out.len(), 8, "two points per block of 16");
        assert!(out.cols[4].contains(&90.0));
        assert!(out.t.windows(2).all(|w| w[0] <= w[1]), "times ascend");
    }

    #[test]
    fn a_run_is_read_as_it_grows_even_mid_line() {
        a_run_is_read_as_it_grows(SAMPLES_HEADER, ",NaN,NaN,0.5,0.25,2");
    }

    #[test]
    fn a_run_of_the_earlier_15_column_layout_is_read_too() {
        a_run_is_read_as_it_grows(SAMPLES_HEADER_15, "");
    }

    fn a_run_is_read_as_it_grows(header: &str, tail: &str) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("samples.csv");
        let row = |k: usize| {
            format!(
                "{},0,1,2,3,4,5,6,7,8,9,10,11,12,13{tail}\n",
                k as f64 / 4096.0
            )
        };
        let mut text = format!("{header}\n");
        for k in 0..100 {
            text += &row(k);
        }
        let cut = text.len() - 7;
        std::fs::write(&path, &text[..cut]).unwrap();
        check_run_dir(dir.path()).unwrap();
        let mut run = Run::new(dir.path().to_path_buf());
        assert!(run.poll().unwrap());
        assert_eq!(run.rows, 99, "the half-written row waits");
        std::fs::write(&path, &text).unwrap();
        run.poll().unwrap();
        assert_eq!(run.rows, 100);
        assert_eq!(run.sync.len(), 4, "rows 0, 32, 64, 96");
        assert_eq!(run.sync.cols[1][0], 5.0, "x_p");
        assert_eq!(run.fine.cols[5][0], -2.0, "e_x = x_t - x_p");
    }

    #[test]
    fn what_is_not_a_run_directory_is_named() {
        let dir = tempfile::tempdir().unwrap();
        assert!(
            check_run_dir(dir.path())
                .unwrap_err()
                .contains("no samples.csv")
        );
        std::fs::write(dir.path().join("samples.csv"), "a,b\n1,2\n").unwrap();
        assert!(
            check_run_dir(dir.path())
                .unwrap_err()
                .contains("header differs")
        );
        assert!(
            check_run_dir(&dir.path().join("nope"))
                .unwrap_err()
                .contains("not a directory")
        );
    }
}
