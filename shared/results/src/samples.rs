//! A run's samples on disk: `samples.csv` (one row per tick) or `samples.parquet`, written and read.
//!
//! Every writer of samples (the offline tool, the daemons) formats rows here, so that the same
//! samples give the same bytes.

use crate::ResultsError;
use crate::columns::{SAMPLES_COLUMNS, SAMPLES_HEADER, row_values, sample_of_row, samples_columns};
use rths_model::config::Config;
use rths_model::evaluation::metrics::{Accumulator, Evaluation};
use rths_model::evaluation::realizability::{Realizability, RealizabilityReport};
use rths_model::silva2020::{Criteria, CriteriaAccumulator};
use rths_model::tick::virtual_test::Sample;
use std::fs::File;
use std::io::{self, Write};
use std::path::Path;

/// Writes one row of `samples.csv` for tick `k` (shortest round-trip decimal form of each value).
pub fn write_sample_row(w: &mut impl Write, k: usize, fs_hz: f64, s: &Sample) -> io::Result<()> {
    let [first, rest @ ..] = row_values(k, fs_hz, s);
    write!(w, "{first}")?;
    for v in rest {
        write!(w, ",{v}")?;
    }
    writeln!(w)
}

/// Where a run's rows go: `samples.csv` through a writer, or `samples.parquet`.
pub enum Rows {
    /// Text rows, each formatted whole before it is written.
    Csv(Box<dyn Write + Send>),
    /// Parquet row groups.
    Parquet(Box<crate::parquet::ParquetRows>),
}

impl Rows {
    /// Creates the samples file `path` in `format`.
    pub fn create(path: &Path, format: rths_model::config::SampleFormat) -> io::Result<Rows> {
        Ok(match format {
            rths_model::config::SampleFormat::Csv => {
                Rows::Csv(Box::new(io::BufWriter::new(File::create(path)?)))
            }
            rths_model::config::SampleFormat::Parquet => {
                Rows::Parquet(Box::new(crate::parquet::ParquetRows::create(path)?))
            }
        })
    }
}

/// Cuts the CSV rows file at `path` back to its last whole row (just after its last newline), so
/// that a write that failed part-way leaves no torn row; returns the rows it keeps after the header,
/// or none for what is not a regular file (a device is left as it is).
pub fn truncate_csv_to_whole_rows(path: &Path) -> io::Result<Option<u64>> {
    use std::io::Read;
    use std::os::unix::fs::FileExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)?;
    let len = file.metadata()?.len();
    if !file.metadata()?.is_file() {
        return Ok(None);
    }
    let mut end = len;
    let mut buf = [0u8; 4096];
    let keep = loop {
        if end == 0 {
            break 0;
        }
        let start = end.saturating_sub(buf.len() as u64);
        let chunk = &mut buf[..(end - start) as usize];
        file.read_exact_at(chunk, start)?;
        if let Some(i) = chunk.iter().rposition(|&b| b == b'\n') {
            break start + i as u64 + 1;
        }
        end = start;
    };
    if keep < len {
        file.set_len(keep)?;
    }
    let mut lines = 0u64;
    let mut reader = io::BufReader::new(file);
    let mut block = [0u8; 1 << 16];
    loop {
        let n = reader.read(&mut block)?;
        if n == 0 {
            break;
        }
        lines += block[..n].iter().filter(|&&b| b == b'\n').count() as u64;
    }
    Ok(Some(lines.saturating_sub(1)))
}

/// What a run's samples make as they come, in memory that does not grow with the test: their rows
/// (when written, CSV or Parquet), the criteria and the realizability verdict.
pub struct SampleSink {
    rows: Option<Rows>,
    /// One row, formatted whole before it is written, so that the file always ends on a whole row
    /// whenever its buffer is flushed (or the process is killed).
    line: Vec<u8>,
    fs_hz: f64,
    criteria: Accumulator,
    check: Realizability,
    peak_ag_mm_s2: f64,
    last_parameters: [f64; 4],
    benchmark: Option<CriteriaAccumulator>,
    dissipation: Dissipation,
}

/// The energy the specimen dissipates, ∮ f_r dx_e by the trapezoid rule (kN·mm), in the hybrid test
/// (the measured x_e) and in the reference structure, and the peak |x_e|.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Dissipation {
    last: Option<(f64, f64, f64, f64)>,
    /// ∮ f_r dx_e of the hybrid test, kN·mm.
    pub energy_kn_mm: f64,
    /// ∮ f_r dx_1 of the reference structure, kN·mm.
    pub energy_ref_kn_mm: f64,
    /// The peak |x_e| of the hybrid test, mm.
    pub peak_x_e_mm: f64,
    /// The peak |x_1| of the reference structure, mm.
    pub peak_x1_ref_mm: f64,
}

impl Dissipation {
    /// Adds a tick's sample.
    #[inline]
    pub fn push(&mut self, s: &Sample) {
        if let Some((x, f, x_ref, f_ref)) = self.last {
            self.energy_kn_mm += 0.5 * (f + s.f_r) * (s.x_e - x);
            self.energy_ref_kn_mm += 0.5 * (f_ref + s.f_r_ref) * (s.x1_ref - x_ref);
        }
        self.last = Some((s.x_e, s.f_r, s.x1_ref, s.f_r_ref));
        self.peak_x_e_mm = self.peak_x_e_mm.max(s.x_e.abs());
        self.peak_x1_ref_mm = self.peak_x1_ref_mm.max(s.x1_ref.abs());
    }
}

/// The assessment of a run from its samples: the criteria and the realizability verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct Assessment {
    /// The criteria, the ticks and the peaks.
    pub evaluation: Evaluation,
    /// Whether the commands could drive a real rig.
    pub realizability: RealizabilityReport,
    /// The peak ground acceleration the test applied, mm/s².
    pub peak_ag_mm_s2: f64,
    /// The benchmark's J1-J9, for a displacement-based test.
    pub benchmark: Option<Criteria>,
    /// The compensator's parameters A at the last tick recorded.
    pub last_parameters: [f64; 4],
    /// The energy the specimen dissipated and its peak displacement.
    pub dissipation: Dissipation,
}

impl SampleSink {
    /// A sink for the samples of a run of `config`, writing rows to `rows` if given (its header first,
    /// when the rows are written).
    pub fn new(config: &Config, rows: Option<Rows>) -> Self {
        SampleSink {
            rows,
            line: Vec::with_capacity(1024),
            fs_hz: config.test.fs_hz,
            // A test of any length in the memory of a long one, held from the start.
            criteria: Accumulator::preallocated(config.test.fs_hz),
            check: Realizability::of(config),
            peak_ag_mm_s2: 0.0,
            last_parameters: rths_model::control::compensator::a_ini_of(config),
            benchmark: config
                .partition
                .is_displacement()
                .then(|| CriteriaAccumulator::new(config.test.fs_hz)),
            dissipation: Dissipation::default(),
        }
    }

    /// Writes the header of `samples.csv` (a Parquet file's schema is written when it is created).
    pub fn write_header(&mut self) -> io::Result<()> {
        match self.rows.as_mut() {
            Some(Rows::Csv(w)) => writeln!(w, "{SAMPLES_HEADER}"),
            _ => Ok(()),
        }
    }

    /// The next tick's sample.
    pub fn push(&mut self, s: &Sample) -> io::Result<()> {
        self.push_at(self.criteria.ticks(), s)
    }

    /// The sample of tick `k`: its row carries the tick's time even when samples before it were
    /// lost (a writer that fell behind a real-time loop).
    pub fn push_at(&mut self, k: usize, s: &Sample) -> io::Result<()> {
        self.criteria.add(&s.signals());
        self.check.push(k as u64, s.x_c, s.x_t, s.f_m);
        self.peak_ag_mm_s2 = self.peak_ag_mm_s2.max(s.ag.abs());
        self.last_parameters = s.a;
        self.dissipation.push(s);
        if let Some(b) = &mut self.benchmark {
            b.push(&s.benchmark());
        }
        match self.rows.as_mut() {
            Some(Rows::Csv(w)) => {
                self.line.clear();
                write_sample_row(&mut self.line, k, self.fs_hz, s)?;
                w.write_all(&self.line)
            }
            Some(Rows::Parquet(p)) => p.push(k, self.fs_hz, s),
            None => Ok(()),
        }
    }

    /// Ticks pushed so far.
    pub fn ticks(&self) -> usize {
        self.criteria.ticks()
    }

    /// Flushes the rows written so far (a Parquet file's rows go a whole row group at a time).
    pub fn flush(&mut self) -> io::Result<()> {
        match self.rows.as_mut() {
            Some(Rows::Csv(w)) => w.flush(),
            Some(Rows::Parquet(p)) => p.flush(),
            None => Ok(()),
        }
    }

    /// Writes the last rows and closes the file (a Parquet file's last row group and footer).
    pub fn close(&mut self) -> io::Result<()> {
        match self.rows.as_mut() {
            Some(Rows::Csv(w)) => w.flush(),
            Some(Rows::Parquet(p)) => p.finish(),
            None => Ok(()),
        }
    }

    /// After a failed write: closes the file `path` and cuts it back to what reads whole (whole rows
    /// of a CSV, whole row groups of a Parquet file, closed with their footer); returns the rows
    /// kept, or none for what is not a regular file. No more rows are written.
    pub fn keep_whole_rows(&mut self, path: &Path) -> io::Result<Option<u64>> {
        match self.rows.take() {
            Some(Rows::Csv(w)) => {
                // Closed first (a last flush may be tried and fail), then cut back.
                drop(w);
                truncate_csv_to_whole_rows(path)
            }
            Some(Rows::Parquet(mut p)) => p.keep_whole_row_groups(),
            None => Ok(None),
        }
    }

    /// Closes the rows and returns what the samples made.
    pub fn finish(mut self) -> io::Result<Assessment> {
        self.close()?;
        Ok(self.finish_unwritten())
    }

    /// What the samples made, without flushing (for a sink that wrote no rows).
    pub fn finish_unwritten(self) -> Assessment {
        Assessment {
            realizability: self.check.report(),
            evaluation: self.criteria.finish(),
            peak_ag_mm_s2: self.peak_ag_mm_s2,
            benchmark: self.benchmark.as_ref().map(CriteriaAccumulator::criteria),
            last_parameters: self.last_parameters,
            dissipation: self.dissipation,
        }
    }
}

/// Reads a samples file back (`samples.csv`, or `samples.parquet` by its extension): the time of each
/// row and its sample (the noise-free force, not written, reads as NaN).
pub fn read_samples(path: &Path) -> Result<(Vec<f64>, Vec<Sample>), ResultsError> {
    let (mut t, mut s) = (Vec::new(), Vec::new());
    for_each_row(path, |time, sample| {
        t.push(time);
        s.push(*sample);
    })?;
    Ok((t, s))
}

/// Reads a samples file row by row (CSV in the memory of one row, Parquet of one row group), handing
/// each sample to `f`.
pub fn for_each_sample(path: &Path, mut f: impl FnMut(&Sample)) -> Result<(), ResultsError> {
    for_each_row(path, |_, s| f(s))
}

/// The samples file of a run directory: `samples.csv`, else `samples.parquet` (the one there).
pub fn samples_file(dir: &Path) -> std::path::PathBuf {
    let csv = dir.join("samples.csv");
    let parquet = dir.join("samples.parquet");
    if !csv.exists() && parquet.exists() {
        parquet
    } else {
        csv
    }
}

/// Whether `path` names a Parquet samples file (by its extension).
pub fn is_parquet(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "parquet")
}

/// Reads a samples file row by row (`samples.csv`, or `samples.parquet` by its extension): the time
/// of each row and its sample.
fn for_each_row(path: &Path, f: impl FnMut(f64, &Sample)) -> Result<(), ResultsError> {
    if is_parquet(path) {
        crate::parquet::for_each_row(path, f)
    } else {
        for_each_csv_row(path, f)
    }
}

/// Reads a `samples.csv` row by row: the time of each row and its sample.
fn for_each_csv_row(path: &Path, mut f: impl FnMut(f64, &Sample)) -> Result<(), ResultsError> {
    use std::io::BufRead;
    let read = |source| ResultsError::Read {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(read)?;
    let mut lines = io::BufReader::new(file).lines();
    let header = lines.next().transpose().map_err(read)?;
    let Some(columns) = header.as_deref().and_then(samples_columns) else {
        return Err(ResultsError::NotSamplesCsv {
            path: path.to_path_buf(),
        });
    };
    let mut v = Vec::with_capacity(SAMPLES_COLUMNS);
    for (i, line) in lines.enumerate() {
        let line = line.map_err(read)?;
        v.clear();
        for x in line.split(',') {
            v.push(x.parse::<f64>().map_err(|source| ResultsError::Value {
                path: path.to_path_buf(),
                line: i + 2,
                source,
            })?);
        }
        if v.len() != columns {
            return Err(ResultsError::Columns {
                path: path.to_path_buf(),
                line: i + 2,
                found: v.len(),
                expected: columns,
            });
        }
        // An earlier file has no floors 2-3, no late code and no specimen columns.
        let (t, sample) = sample_of_row(&v);
        f(t, &sample);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn sample() -> Sample {
        Sample {
            ag: 1.5,
            f_t: -0.25,
            x_p: 3.0,
            a: [1.0, 0.5, 0.25, 0.125],
            kc: 0.5397,
            floors: [0.75, f64::NAN],
            floors_ref: [0.875, f64::NAN],
            late: 2,
            f_r: 0.625,
            z: -0.03125,
            ..Sample::default()
        }
    }

    #[test]
    fn a_row_reads_back_as_written_with_its_floors_and_late_code() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("samples.csv");
        let mut text = format!("{SAMPLES_HEADER}\n");
        let mut row = Vec::new();
        write_sample_row(&mut row, 3, 4096.0, &sample()).unwrap();
        text += std::str::from_utf8(&row).unwrap();
        assert!(
            text.ends_with(",0.75,NaN,0.875,NaN,2,0.625,-0.03125\n"),
            "{text}"
        );
        std::fs::write(&path, &text).unwrap();
        let (t, s) = read_samples(&path).unwrap();
        assert_eq!(t, [3.0 / 4096.0]);
        let (got, want) = (s[0], sample());
        assert_eq!((got.x_p, got.a, got.kc), (want.x_p, want.a, want.kc));
        assert_eq!(
            (got.floors[0], got.floors_ref[0], got.late),
            (0.75, 0.875, 2)
        );
        assert!(got.floors[1].is_nan() && got.floors_ref[1].is_nan());
        assert_eq!((got.f_r, got.z), (0.625, -0.03125));
    }

    #[test]
    fn an_earlier_20_column_file_reads_with_no_specimen_columns() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("samples.csv");
        let mut row = Vec::new();
        write_sample_row(&mut row, 0, 4096.0, &sample()).unwrap();
        let row = std::str::from_utf8(&row).unwrap();
        let old: Vec<&str> = row.trim_end().split(',').take(20).collect();
        std::fs::write(
            &path,
            format!("{}\n{}\n", crate::columns::SAMPLES_HEADER_20, old.join(",")),
        )
        .unwrap();
        let (_, s) = read_samples(&path).unwrap();
        assert_eq!((s[0].x_p, s[0].late, s[0].floors[0]), (3.0, 2, 0.75));
        assert!(s[0].f_r.is_nan() && s[0].z.is_nan());
    }

    #[test]
    fn an_earlier_15_column_file_reads_with_no_floors_and_never_late() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("samples.csv");
        let mut row = Vec::new();
        write_sample_row(&mut row, 0, 4096.0, &sample()).unwrap();
        let row = std::str::from_utf8(&row).unwrap();
        // The same row as an earlier version wrote it: the first 15 columns.
        let old: Vec<&str> = row.trim_end().split(',').take(15).collect();
        std::fs::write(
            &path,
            format!("{}\n{}\n", crate::columns::SAMPLES_HEADER_15, old.join(",")),
        )
        .unwrap();
        let (_, s) = read_samples(&path).unwrap();
        assert_eq!((s[0].x_p, s[0].kc, s[0].late), (3.0, 0.5397, 0));
        assert!(
            s[0].floors
                .iter()
                .chain(&s[0].floors_ref)
                .all(|v| v.is_nan())
        );
        // A new header over old rows is refused, naming the line.
        std::fs::write(&path, format!("{SAMPLES_HEADER}\n{}\n", old.join(","))).unwrap();
        let e = read_samples(&path).unwrap_err().to_string();
        assert!(e.contains("line 2: 15 columns, expected 22"), "{e}");
    }
}
