//! What the scope shows, gathered outside the ring: the daemons' telemetry (iceoryx2, about ten
//! messages a second each) and the `samples.csv` the controller's writer already writes, read from
//! where the last read stopped. Nothing here talks to the daemons: a slow or absent scope costs
//! them nothing.

use crate::StudiesError;
use rths_results::columns::{SAMPLES_COLUMNS, SAMPLES_HEADER_15, samples_columns};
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

/// Rows per block of the last-10-s charts (each block gives its min and max: 512 points per
/// second).
pub const FINE_BLOCK: usize = 16;
/// Rows per block of the whole-test charts (32 points per second).
pub const COARSE_BLOCK: usize = 256;
/// Rows between two points of the synchronisation subspace plots (and of the specimen's loop).
pub const SYNC_EVERY: usize = 32;
/// The columns of the sync points, in the order they are sent: the subspace plots' and the
/// specimen's loop (x_e against f_r).
pub const SYNC_COLUMNS: [&str; 6] = ["x_t", "x_p", "f_t", "f_m", "x_e", "f_r"];

/// Points of the whole-test charts held at most: past this its blocks double, so that memory and a
/// page's first event stay bounded whatever the test's length.
pub const COARSE_MAX: usize = 8192;
/// Points of the subspace plots held at most: past this every other one is dropped.
pub const SYNC_MAX: usize = 16384;
/// Points of the last-seconds charts held before the oldest, older than [`FINE_KEEP_S`], go.
const FINE_MAX: usize = 16384;
/// Seconds of fine points kept when they are trimmed (the page shows 10).
pub const FINE_KEEP_S: f64 = 12.0;
/// Bytes of samples.csv read at a time, into one buffer reused.
const CHUNK: usize = 1 << 20;
/// A line longer than this is not a row of rths.
const MAX_LINE: usize = 64 * 1024;
/// More unread than this (a long run opened late, or a scope that fell behind): the stretch is
/// skimmed, a stride of rows read by seeking, and only the last [`TAIL`] bytes are read whole, so
/// that memory and time do not grow with the file.
pub const SKIM_ABOVE: u64 = 32 << 20;
/// Bytes at the end of a skimmed file read whole: the last-seconds charts (about 50 s at 4096 Hz).
const TAIL: u64 = 16 << 20;
/// Rows read by seeking over a skimmed stretch.
const SKIM_ROWS: u64 = 2048;
/// Bytes read at each seek of a skim: a row of rths is some 300.
const SKIM_READ: usize = 4096;

/// Decimated points: times and one column per channel.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Time of each point, s.
    pub t: Vec<f64>,
    /// One column per channel of [`CHANNELS`] (or per sync pair).
    pub cols: Vec<Vec<f64>>,
    /// Points dropped from the front: the index of `t[0]` in the stream a page follows.
    pub base: usize,
}

impl Series {
    fn new(n: usize) -> Self {
        Series {
            t: Vec::new(),
            cols: vec![Vec::new(); n],
            base: 0,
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

    /// The index after the last point in the stream (points held and dropped).
    pub fn end(&self) -> usize {
        self.base + self.t.len()
    }

    fn drop_front(&mut self, k: usize) {
        self.t.drain(..k);
        for c in &mut self.cols {
            c.drain(..k);
        }
        self.base += k;
    }

    /// Keeps points 0, 2, 4, …: the subspace plots at half the rate.
    fn keep_every_other(&mut self) {
        let keep = |v: &mut Vec<f64>| {
            let mut i = 0;
            v.retain(|_| {
                i += 1;
                i % 2 == 1
            });
        };
        keep(&mut self.t);
        self.cols.iter_mut().for_each(keep);
    }

    /// Merges each two blocks of min/max pairs into one (the blocks doubled), keeping each pair's
    /// extremes in the order they came.
    fn merge_pairs(&mut self) {
        let n = self.t.len() / 4 * 4;
        let mut t = Vec::with_capacity(self.t.len() / 2 + 2);
        for g in (0..n).step_by(4) {
            t.push(self.t[g]);
            t.push(self.t[g + 2]);
        }
        t.extend_from_slice(&self.t[n..]);
        self.t = t;
        for col in &mut self.cols {
            let mut c = Vec::with_capacity(col.len() / 2 + 2);
            for g in (0..n).step_by(4) {
                let v = &col[g..g + 4];
                let (mut lo, mut hi) = (0, 0);
                for (i, &x) in v.iter().enumerate() {
                    if x < v[lo] || x.is_nan() {
                        lo = i;
                    }
                    if x > v[hi] || x.is_nan() {
                        hi = i;
                    }
                }
                let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
                c.push(v[a]);
                c.push(v[b]);
            }
            c.extend_from_slice(&col[n..]);
            *col = c;
        }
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

/// What a run's rows say of its specimen's loop, in the order a row showing more wins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum Specimen {
    /// No row read yet.
    #[default]
    Unknown,
    /// f_r is NaN in every row: the rig does not model the specimen's force (or an earlier
    /// version's samples.csv, without the column).
    NotModelled,
    /// f_r is finite but z is NaN: a linear specimen, f_r = k x_e, a line and no loop.
    Linear,
    /// f_r and z finite: a hysteretic specimen, whose f_r against x_e is a loop.
    Hysteretic,
}

impl Specimen {
    /// The name the snapshot gives it.
    pub fn name(self) -> Option<&'static str> {
        match self {
            Specimen::Unknown => None,
            Specimen::NotModelled => Some("not modelled"),
            Specimen::Linear => Some("linear"),
            Specimen::Hysteretic => Some("hysteretic"),
        }
    }

    /// Takes one row's f_r and z: a row showing more wins (a row of a hysteretic specimen makes the
    /// run's so).
    fn see(&mut self, f_r: f64, z: f64) {
        let this = match (f_r.is_finite(), z.is_finite()) {
            (true, true) => Specimen::Hysteretic,
            (true, false) => Specimen::Linear,
            _ => Specimen::NotModelled,
        };
        *self = (*self).max(this);
    }
}

/// One row's time, its channels, its sync values (as [`SYNC_COLUMNS`]) and its z, the parameters
/// still raw.
fn parse_row(line: &str) -> ([f64; CHANNELS.len()], f64, [f64; SYNC_COLUMNS.len()], f64) {
    let mut v = [f64::NAN; SAMPLES_COLUMNS];
    for (slot, field) in v.iter_mut().zip(line.split(',')) {
        *slot = field.parse().unwrap_or(f64::NAN);
    }
    let [t, _ag, f_t, f_m, x_t, x_c, x_p, x_e, a0, a1, a2, a3, ..] = v;
    let (f_r, z) = (v[20], v[21]);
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
    (ch, t, [x_t, x_p, f_t, f_m, x_e, f_r], z)
}

/// Index of the first parameter channel (a0) in [`CHANNELS`].
const A0: usize = 7;

/// A run directory followed as it grows: its samples, decimated three ways, and its summary. What
/// it holds is bounded whatever the file's length.
#[derive(Debug)]
pub struct Run {
    /// The directory.
    pub dir: PathBuf,
    offset: u64,
    partial: Vec<u8>,
    buf: Vec<u8>,
    header_seen: bool,
    /// After a skim: the bytes up to the next newline end a row already skipped.
    resync: bool,
    /// Rows read; once a stretch was skimmed, the last row's tick + 1 (its time over the period).
    pub rows: u64,
    /// Time of the last row, s.
    pub last_t: f64,
    first_t: Option<f64>,
    dt: Option<f64>,
    /// The parameters a0…a3 of the first row: the charts show each as its change from this, in %
    /// (they differ by decades), as `rths plot` does; a parameter that starts at 0 is shown raw.
    pub a_start: Option<[f64; 4]>,
    /// Whether a stretch of the file was skimmed (a stride of rows read) rather than read whole.
    pub skimmed: bool,
    /// The last-seconds charts' points (the last [`FINE_KEEP_S`] s or more; the page keeps 10 s).
    pub fine: Series,
    /// The whole-test charts' points.
    pub coarse: Series,
    /// The synchronisation subspace points and the specimen's loop: [`SYNC_COLUMNS`].
    pub sync: Series,
    /// What the rows read so far say of the specimen (whether it has a loop to show).
    pub specimen: Specimen,
    sync_every: usize,
    fine_mm: MinMax,
    coarse_mm: MinMax,
    /// The coarse or sync points were thinned: pages must start afresh.
    reshaped: bool,
    /// summary.json, once the test has written it.
    pub summary: Option<serde_json::Value>,
}

/// Whether `dir` is a run directory: a directory with a `samples.csv` that starts with our header
/// (the scope follows CSV only; a Parquet run is refused, saying so). The error names the directory
/// and what is wrong.
pub fn check_run_dir(dir: &Path) -> Result<(), StudiesError> {
    if !dir.is_dir() {
        return Err(StudiesError::NotDirectory {
            dir: dir.to_path_buf(),
        });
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
        return Err(StudiesError::NotSamples { path: samples });
    }
    if dir.join("samples.parquet").exists() {
        // Parquet goes to disk a row group of 16 s at a time: nothing to follow live.
        return Err(StudiesError::ParquetRun {
            dir: dir.to_path_buf(),
        });
    }
    Err(StudiesError::NotRunDirectory {
        dir: dir.to_path_buf(),
    })
}

impl Run {
    /// Follows `dir` (already checked by [`check_run_dir`] or found by [`newest_run`]).
    pub fn new(dir: PathBuf) -> Self {
        Run {
            dir,
            offset: 0,
            partial: Vec::new(),
            buf: Vec::new(),
            header_seen: false,
            resync: false,
            rows: 0,
            last_t: 0.0,
            first_t: None,
            dt: None,
            a_start: None,
            skimmed: false,
            fine: Series::new(CHANNELS.len()),
            coarse: Series::new(CHANNELS.len()),
            sync: Series::new(SYNC_COLUMNS.len()),
            specimen: Specimen::Unknown,
            sync_every: SYNC_EVERY,
            fine_mm: MinMax::new(FINE_BLOCK),
            coarse_mm: MinMax::new(COARSE_BLOCK),
            reshaped: false,
            summary: None,
        }
    }

    /// Whether the coarse or sync points were thinned since the last call (pages start afresh).
    pub fn take_reshaped(&mut self) -> bool {
        std::mem::take(&mut self.reshaped)
    }

    /// Reads what was appended to samples.csv since the last call, a chunk at a time (a long
    /// stretch skimmed), and summary.json once it is there. Returns whether anything changed.
    pub fn poll(&mut self) -> Result<bool, StudiesError> {
        let path = self.dir.join("samples.csv");
        let err = |source| StudiesError::Follow {
            path: path.clone(),
            source,
        };
        let mut changed = false;
        if let Ok(mut f) = std::fs::File::open(&path) {
            let len = f.metadata().map(|m| m.len()).unwrap_or(0);
            if len < self.offset {
                return Err(StudiesError::Truncated { path: path.clone() });
            }
            let mut buf = std::mem::take(&mut self.buf);
            while self.offset < len {
                // The first rows are read whole first: they give the period and a0…a3's start.
                if self.dt.is_some() && len - self.offset > SKIM_ABOVE {
                    self.skim(&mut f, len - TAIL).map_err(err)?;
                    changed = true;
                }
                let n = (len - self.offset).min(CHUNK as u64) as usize;
                buf.resize(n, 0);
                f.seek(SeekFrom::Start(self.offset)).map_err(err)?;
                f.read_exact(&mut buf).map_err(err)?;
                self.offset += n as u64;
                let mut bytes = &buf[..];
                if self.resync {
                    let Some(i) = bytes.iter().position(|&b| b == b'\n') else {
                        continue;
                    };
                    bytes = &bytes[i + 1..];
                    self.resync = false;
                }
                self.partial.extend_from_slice(bytes);
                // Only whole lines: the writer may be in the middle of one.
                if let Some(end) = self.partial.iter().rposition(|&b| b == b'\n') {
                    let text = String::from_utf8_lossy(&self.partial[..end]).into_owned();
                    self.partial.drain(..=end);
                    for line in text.lines() {
                        self.line(line)?;
                    }
                    changed = true;
                }
                if self.partial.len() > MAX_LINE {
                    return Err(StudiesError::LongLine {
                        path: path.clone(),
                        max: MAX_LINE,
                    });
                }
                self.trim_fine();
            }
            // One chunk's buffer is kept for the next poll, not a larger one.
            buf.truncate(CHUNK);
            self.buf = buf;
        }
        if self.summary.is_none()
            && let Ok(text) = std::fs::read_to_string(self.dir.join("summary.json"))
            && let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
        {
            // The summary is written after the last sample: flush the blocks the run ended inside.
            if self.partial.is_empty() {
                self.fine_mm.flush(&mut self.fine);
                self.coarse_mm.flush(&mut self.coarse);
                self.bound();
            }
            self.summary = Some(v);
            changed = true;
        }
        Ok(changed)
    }

    /// Reads [`SKIM_ROWS`] rows evenly spaced over [offset, until), one seek and one short read
    /// each, into the whole-test charts and the subspace plots, and goes on from `until`.
    fn skim(&mut self, f: &mut std::fs::File, until: u64) -> std::io::Result<()> {
        self.fine_mm.flush(&mut self.fine);
        self.coarse_mm.flush(&mut self.coarse);
        // The last-seconds charts restart from the tail.
        self.fine.drop_front(self.fine.len());
        self.partial.clear();
        let span = until.saturating_sub(self.offset);
        let mut buf = [0u8; SKIM_READ];
        for i in 0..SKIM_ROWS {
            f.seek(SeekFrom::Start(self.offset + span * i / SKIM_ROWS))?;
            let mut n = 0;
            while n < buf.len() {
                match f.read(&mut buf[n..])? {
                    0 => break,
                    k => n += k,
                }
            }
            // The row after the first newline: the one the seek landed in may be cut.
            let b = &buf[..n];
            let Some(s) = b.iter().position(|&c| c == b'\n') else {
                continue;
            };
            let Some(e) = b[s + 1..].iter().position(|&c| c == b'\n') else {
                continue;
            };
            let line = String::from_utf8_lossy(&b[s + 1..s + 1 + e]).into_owned();
            let (ch, t, sy, z) = parse_row(&line);
            self.specimen.see(sy[5], z);
            let ch = self.relative(ch);
            // One row stands for its stretch: both points of its pair.
            for _ in 0..2 {
                self.coarse.t.push(t);
                for (c, &x) in ch.iter().enumerate() {
                    self.coarse.cols[c].push(short(x));
                }
            }
            self.sync.t.push(t);
            for (c, x) in sy.into_iter().enumerate() {
                self.sync.cols[c].push(short(x));
            }
            self.set_rows_from(t);
            self.bound();
        }
        self.offset = until;
        self.resync = true;
        self.skimmed = true;
        Ok(())
    }

    /// After a skim the rows are counted from the time: tick = (t - t0) / period.
    fn set_rows_from(&mut self, t: f64) {
        if let (Some(t0), Some(dt)) = (self.first_t, self.dt) {
            self.rows = ((t - t0) / dt).round().max(0.0) as u64 + 1;
        }
        self.last_t = t;
    }

    /// The parameters as their change from the first row's, in % (raw where that was 0).
    fn relative(&self, mut ch: [f64; CHANNELS.len()]) -> [f64; CHANNELS.len()] {
        if let Some(a) = self.a_start {
            for (x, &a0) in ch[A0..].iter_mut().zip(&a) {
                if a0 != 0.0 {
                    *x = 100.0 * (*x / a0 - 1.0);
                }
            }
        }
        ch
    }

    /// Keeps the coarse and sync points within their bounds.
    fn bound(&mut self) {
        if self.coarse.len() >= COARSE_MAX {
            self.coarse.merge_pairs();
            self.coarse_mm.block *= 2;
            self.reshaped = true;
        }
        if self.sync.len() >= SYNC_MAX {
            self.sync.keep_every_other();
            self.sync_every *= 2;
            self.reshaped = true;
        }
    }

    /// Drops fine points older than [`FINE_KEEP_S`] once there are many (pairs stay whole).
    fn trim_fine(&mut self) {
        if self.fine.len() > FINE_MAX {
            let cut = self.last_t - FINE_KEEP_S;
            let k = self.fine.t.partition_point(|&t| t < cut) & !1;
            self.fine.drop_front(k);
        }
    }

    fn line(&mut self, line: &str) -> Result<(), StudiesError> {
        if !self.header_seen {
            if samples_columns(line).is_none() {
                return Err(StudiesError::NotSamples {
                    path: self.dir.join("samples.csv"),
                });
            }
            self.header_seen = true;
            return Ok(());
        }
        let (ch, t, sy, z) = parse_row(line);
        self.specimen.see(sy[5], z);
        match self.first_t {
            None => {
                self.first_t = Some(t);
                self.a_start = Some([ch[A0], ch[A0 + 1], ch[A0 + 2], ch[A0 + 3]]);
            }
            Some(t0) if self.dt.is_none() && t > t0 => self.dt = Some(t - t0),
            _ => {}
        }
        let ch = self.relative(ch);
        self.fine_mm.push(t, &ch, &mut self.fine);
        self.coarse_mm.push(t, &ch, &mut self.coarse);
        if (self.rows as usize).is_multiple_of(self.sync_every) {
            self.sync.t.push(t);
            for (c, x) in sy.into_iter().enumerate() {
                self.sync.cols[c].push(short(x));
            }
        }
        if self.skimmed {
            self.set_rows_from(t);
        } else {
            self.rows += 1;
            self.last_t = t;
        }
        self.bound();
        Ok(())
    }
}

/// The run directory the iceoryx2 prefix `prefix`'s lock file names (run.sh writes it there,
/// wherever `--out` put it), if its samples.csv changed after `since`. The file is read, not
/// locked: a lock taken here could make a run.sh starting at that instant refuse the prefix.
pub fn locked_run(prefix: &str, since: SystemTime) -> Option<PathBuf> {
    let dir = rths_runtime::prefix_lock::last_run(prefix)?;
    let m = std::fs::metadata(dir.join("samples.csv"))
        .and_then(|m| m.modified())
        .ok()?;
    (m >= since).then_some(dir)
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

/// Places where misses were counted, held at most (past this, neighbours merge).
pub const MISSES_MAX: usize = 2048;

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
                // A new test on the prefix: its misses start afresh.
                self.misses.clear();
            }
            let (dl, ds) = (
                m.late_ticks.saturating_sub(late),
                m.skipped_ticks.saturating_sub(skipped),
            );
            if dl + ds > 0 {
                self.misses.push((m.tick as f64 / m.fs_hz, dl, ds));
                if self.misses.len() > MISSES_MAX {
                    // Every event carries them all: neighbours merge, the counts kept.
                    self.misses = self
                        .misses
                        .chunks(2)
                        .map(|p| {
                            (
                                p[0].0,
                                p.iter().map(|m| m.1).sum(),
                                p.iter().map(|m| m.2).sum(),
                            )
                        })
                        .collect();
                }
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
    fn the_specimen_loop_travels_with_the_sync_points() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("samples.csv");
        let row = |k: usize, z: &str| {
            let x_e = (k as f64 / 10.0).sin();
            format!(
                "{},0,1,2,3,4,5,{x_e},7,8,9,10,11,12,13,0,0,0,0,0,{},{z}\n",
                k as f64 / 4096.0,
                0.5 * x_e
            )
        };
        // A linear specimen: f_r finite, z NaN.
        let mut text = format!("{SAMPLES_HEADER}\n");
        for k in 0..64 {
            text += &row(k, "NaN");
        }
        std::fs::write(&path, &text).unwrap();
        let mut run = Run::new(dir.path().to_path_buf());
        assert_eq!(run.specimen, Specimen::Unknown);
        run.poll().unwrap();
        assert_eq!(run.specimen, Specimen::Linear);
        assert_eq!(run.sync.cols.len(), SYNC_COLUMNS.len());
        assert_eq!(run.sync.cols[4][1], short((32.0f64 / 10.0).sin()), "x_e");
        assert_eq!(
            run.sync.cols[5][1],
            short(0.5 * (32.0f64 / 10.0).sin()),
            "f_r"
        );
        // Then rows with z: hysteretic, and it stays so.
        for k in 64..128 {
            text += &row(k, if k == 64 { "0.1" } else { "NaN" });
        }
        std::fs::write(&path, &text).unwrap();
        run.poll().unwrap();
        assert_eq!(run.specimen, Specimen::Hysteretic);
        // Rows of the 20-column layout: no f_r at all.
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("samples.csv"),
            format!("{SAMPLES_HEADER}\n0,0,1,2,3,4,5,6,7,8,9,10,11,12,13,0,0,0,0,0\n"),
        )
        .unwrap();
        let mut run = Run::new(dir.path().to_path_buf());
        run.poll().unwrap();
        assert_eq!(run.specimen, Specimen::NotModelled);
        assert!(run.sync.cols[5][0].is_nan());
        assert_eq!(run.sync.cols[4][0], 6.0, "x_e");
    }

    #[test]
    fn what_is_not_a_run_directory_is_named() {
        let dir = tempfile::tempdir().unwrap();
        assert!(
            check_run_dir(dir.path())
                .unwrap_err()
                .to_string()
                .contains("no samples.csv")
        );
        std::fs::write(dir.path().join("samples.csv"), "a,b\n1,2\n").unwrap();
        assert!(
            check_run_dir(dir.path())
                .unwrap_err()
                .to_string()
                .contains("header differs")
        );
        assert!(
            check_run_dir(&dir.path().join("nope"))
                .unwrap_err()
                .to_string()
                .contains("not a directory")
        );
    }

    #[test]
    fn the_parameters_are_changes_from_their_start_in_percent() {
        let dir = tempfile::tempdir().unwrap();
        let mut text = format!("{SAMPLES_HEADER}\n");
        for k in 0..64 {
            // a0 starts at 0 (shown raw), a1 goes from 2 to 2.2 (10 %).
            let a1 = 2.0 + 0.2 * k as f64 / 63.0;
            text += &format!(
                "{},0,1,2,3,4,5,6,{k},{a1},1e-7,1e-9,0,0,0\n",
                k as f64 / 4096.0
            );
        }
        std::fs::write(dir.path().join("samples.csv"), text).unwrap();
        let mut run = Run::new(dir.path().to_path_buf());
        run.poll().unwrap();
        assert_eq!(run.a_start, Some([0.0, 2.0, 1e-7, 1e-9]));
        let a1 = &run.fine.cols[A0 + 1];
        assert_eq!(a1[0], 0.0);
        assert!((a1.last().unwrap() - 10.0).abs() < 1e-3, "{a1:?}");
        assert_eq!(run.fine.cols[A0].last(), Some(&63.0), "raw");
        assert_eq!(run.fine.cols[A0 + 2].last(), Some(&0.0), "constant: 0 %");
    }

    #[test]
    fn a_long_file_is_skimmed_in_bounded_memory() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("samples.csv");
        let mut w = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        use std::io::Write;
        writeln!(w, "{SAMPLES_HEADER}").unwrap();
        let n = 220_000u64;
        let pad = "1.2345678901234567";
        for k in 0..n {
            let t = k as f64 / 4096.0;
            writeln!(w, "{t},{pad},{pad},{pad},{t},{pad},{pad},{pad},1,2,3,4,{pad},{pad},{pad},{pad},{pad},{pad},{pad},0").unwrap();
        }
        drop(w);
        assert!(std::fs::metadata(&path).unwrap().len() > SKIM_ABOVE + TAIL);
        let mut run = Run::new(dir.path().to_path_buf());
        run.poll().unwrap();
        assert!(run.skimmed);
        assert_eq!(run.rows, n, "counted from the last row's time");
        assert_eq!(run.last_t, (n - 1) as f64 / 4096.0);
        assert!(run.buf.capacity() <= CHUNK && run.partial.len() < MAX_LINE);
        assert!(run.fine.len() <= FINE_MAX && run.coarse.len() < COARSE_MAX);
        // The last-seconds points come from the tail alone (16 MiB: some 14 s of these rows).
        assert!(run.fine.base > 0 && run.fine.t[0] > run.last_t - 20.0);
        assert!(run.fine.t[0] < run.last_t - 10.0, "the last 10 s are there");
        // The skim's stride spans the skipped stretch in order; x_t is t here.
        assert!(run.coarse.t.windows(2).all(|w| w[0] <= w[1]));
        assert!(run.coarse.len() > SKIM_ROWS as usize);
    }

    #[test]
    fn thinned_points_keep_their_extremes_and_order() {
        let mut s = Series::new(1);
        s.t = vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        s.cols[0] = vec![1.0, 5.0, -3.0, 2.0, 7.0, 8.0];
        s.merge_pairs();
        assert_eq!(s.t, [0.0, 2.0, 4.0, 5.0]);
        assert_eq!(
            s.cols[0],
            [5.0, -3.0, 7.0, 8.0],
            "max then min, as they came"
        );
        s.keep_every_other();
        assert_eq!(s.t, [0.0, 4.0]);
    }

    #[test]
    fn misses_stay_bounded_and_keep_their_counts() {
        let mut d = Daemons::default();
        let now = Instant::now();
        for k in 1..=10_000u64 {
            d.update(
                TelemetryMsg {
                    role: Role::PlantSim as u32,
                    tick: k * 400,
                    late_ticks: k,
                    fs_hz: 4096.0,
                    ..TelemetryMsg::default()
                },
                now,
            );
        }
        assert!(d.misses.len() <= MISSES_MAX);
        assert_eq!(d.misses.iter().map(|m| m.1).sum::<u64>(), 10_000);
    }
}
