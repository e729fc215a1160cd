//! Ground-motion records: two-column CSV and PEER NGA `.AT2`, scaled and put onto the tick grid.

pub mod columns;
pub mod reading;

use crate::config::{AccelUnit, G_MM_S2, MAX_RECORD_S, input_file};
use crate::error::InputError;
use crate::ground_motion::columns::Column;
use std::path::{Path, PathBuf};

/// The range of peak ground accelerations, g, of the strong motions tests are run with; a peak
/// outside it is warned about, not refused: a record in g read as m/s² peaks 9.8 times too low
/// (El Centro's 0.348 g becomes 0.035 g), one in m/s² read as g 9.8 times too high (3.4 g).
pub const PLAUSIBLE_PGA_G: (f64, f64) = (0.05, 3.0);

/// The largest record file read: ground-motion records are kilobytes to a few MB.
const MAX_RECORD_BYTES: u64 = 256 << 20;

/// A ground-acceleration record in mm/s² at its own (strictly increasing) times in s, its samples
/// held compactly (evenly spaced decimal times in no memory, decimal accelerations in 4 bytes each)
/// and read back exactly as parsed.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Where it was read from.
    pub source: PathBuf,
    /// Sample times.
    pub time_s: Column,
    /// Ground acceleration.
    pub accel_mm_s2: Column,
}

impl Record {
    /// Reads a record; `.AT2` (any case) is read as PEER NGA, anything else as two-column CSV.
    pub fn load(path: &Path, csv_units: AccelUnit) -> Result<Record, InputError> {
        let is_at2 = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("at2"));
        if is_at2 {
            Record::parse_at2(path, &read_bounded(path)?)
        } else {
            Record::read_csv(path, csv_units)
        }
    }

    /// Reads a two-column CSV line by line: a long record's text (some 25 bytes a sample) is never
    /// in memory whole beside its samples.
    fn read_csv(path: &Path, units: AccelUnit) -> Result<Record, InputError> {
        use std::io::{BufRead, Read};
        let file = open_bounded(path)?;
        // The file may grow between the check and the read: read at most one byte past the bound.
        let mut reader = std::io::BufReader::new(file.take(MAX_RECORD_BYTES + 1));
        let mut csv = CsvLines::new(path, units);
        let (mut line, mut bytes) = (String::new(), 0u64);
        loop {
            line.clear();
            let n = reader.read_line(&mut line).map_err(|e| InputError::Io {
                path: path.to_path_buf(),
                message: if e.kind() == std::io::ErrorKind::InvalidData {
                    format!("is not text: {e}")
                } else {
                    e.to_string()
                },
            })?;
            if n == 0 {
                break;
            }
            bytes += n as u64;
            if bytes > MAX_RECORD_BYTES {
                return Err(too_large(path, bytes));
            }
            csv.line(&line)?;
        }
        csv.finish()
    }

    /// Parses a two-column CSV (time, acceleration) with an optional header line.
    pub fn parse_csv(path: &Path, text: &str, units: AccelUnit) -> Result<Record, InputError> {
        let mut csv = CsvLines::new(path, units);
        for raw in text.lines() {
            csv.line(raw)?;
        }
        csv.finish()
    }

    /// Parses a PEER NGA `.AT2`: four header lines, the fourth giving NPTS and DT, then values in g.
    pub fn parse_at2(path: &Path, text: &str) -> Result<Record, InputError> {
        let err = |line: Option<usize>, message: String| InputError::Record {
            path: path.to_path_buf(),
            line,
            message,
        };
        let lines: Vec<&str> = text.lines().collect();
        if lines.len() < 4 {
            return Err(err(None, "an .AT2 file needs 4 header lines".into()));
        }
        let (npts, dt) = parse_at2_header(lines[3]).ok_or_else(|| {
            err(
                Some(4),
                format!("cannot find NPTS and DT in `{}`", quoted(lines[3].trim())),
            )
        })?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(err(Some(4), format!("DT = {dt} must be positive")));
        }
        let mut accel = Column::new(G_MM_S2);
        for (i, line) in lines.iter().enumerate().skip(4) {
            for tok in line.split_whitespace() {
                let a: f64 = tok
                    .parse()
                    .map_err(|_| err(Some(i + 1), format!("not a number: `{}`", quoted(tok))))?;
                if !a.is_finite() {
                    return Err(err(Some(i + 1), format!("acceleration is {a}")));
                }
                accel.push(a);
            }
        }
        if accel.len() != npts {
            return Err(err(
                None,
                format!(
                    "header says NPTS = {npts} but the file holds {} values",
                    accel.len()
                ),
            ));
        }
        let time_s = Column::multiples(dt, npts);
        Record::finish(path, time_s, accel)
    }

    /// A record of the samples given (times in s, accelerations in mm/s²), unchecked: for tests.
    pub fn of_samples(source: &Path, time_s: &[f64], accel_mm_s2: &[f64]) -> Record {
        Record {
            source: source.to_path_buf(),
            time_s: Column::of(time_s),
            accel_mm_s2: Column::of(accel_mm_s2),
        }
    }

    fn finish(path: &Path, time_s: Column, accel_mm_s2: Column) -> Result<Record, InputError> {
        let err = |message: String| InputError::Record {
            path: path.to_path_buf(),
            line: None,
            message,
        };
        if time_s.len() < 2 {
            return Err(err(format!(
                "needs at least 2 samples, found {}",
                time_s.len()
            )));
        }
        let r = Record {
            source: path.to_path_buf(),
            time_s,
            accel_mm_s2,
        };
        if r.duration_s() > MAX_RECORD_S {
            return Err(err(format!(
                "spans {} s, longer than a test may last ({MAX_RECORD_S} s)",
                r.duration_s()
            )));
        }
        if r.pga_mm_s2() == 0.0 {
            return Err(err(
                "every acceleration is zero: there is no motion to test with".into(),
            ));
        }
        Ok(r)
    }

    /// Peak ground acceleration, mm/s².
    pub fn pga_mm_s2(&self) -> f64 {
        self.accel_mm_s2.iter().fold(0.0, |m, a| m.max(a.abs()))
    }

    /// A warning when the record's peak is outside [`PLAUSIBLE_PGA_G`], the sign of a record read in
    /// the wrong units; `units` is how a CSV was read.
    pub fn implausible_pga(&self, units: AccelUnit) -> Option<String> {
        let g = self.pga_mm_s2() / G_MM_S2;
        if (PLAUSIBLE_PGA_G.0..=PLAUSIBLE_PGA_G.1).contains(&g) {
            return None;
        }
        let is_at2 = self
            .source
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("at2"));
        let read_as = if is_at2 {
            "g, as .AT2 files are".to_string()
        } else {
            format!(
                "{} (ground_motion.csv_units); check that this is the file's unit",
                units.name()
            )
        };
        Some(format!(
            "record {} peaks at {g:.4} g ({:.1} mm/s²), outside the {}-{} g of strong motions: \
             its values were read in {read_as}",
            self.source.display(),
            self.pga_mm_s2(),
            PLAUSIBLE_PGA_G.0,
            PLAUSIBLE_PGA_G.1,
        ))
    }

    /// Length of the record in s, from its first to its last sample.
    pub fn duration_s(&self) -> f64 {
        self.time_s.get(self.time_s.len() - 1) - self.time_s.get(0)
    }

    /// The record scaled by `scale`, linearly interpolated at t_k = k/fs for every tick within it
    /// (or within `duration_s` when given), starting at the record's first sample.
    pub fn on_tick_grid(&self, fs_hz: f64, scale: f64, duration_s: Option<f64>) -> Vec<f64> {
        let span = duration_s.map_or(self.duration_s(), |d| d.min(self.duration_s()));
        // A tiny tolerance keeps the last sample when span·fs is an integer up to rounding.
        let ticks = (span * fs_hz * (1.0 + 1e-12)).floor() as usize + 1;
        let (time, accel) = (&self.time_s, &self.accel_mm_s2);
        let t0 = time.get(0);
        let mut j = 0;
        (0..ticks)
            .map(|k| {
                let t = t0 + k as f64 / fs_hz;
                while j + 2 < time.len() && time.get(j + 1) <= t {
                    j += 1;
                }
                let (ta, tb) = (time.get(j), time.get(j + 1));
                let w = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
                scale * (accel.get(j) + w * (accel.get(j + 1) - accel.get(j)))
            })
            .collect()
    }
}

/// Finds NPTS and DT in an AT2 fourth line, in either of the forms PEER has used
/// (`NPTS=  2000, DT= .0100 SEC` or `2000    0.0100    NPTS, DT`).
fn parse_at2_header(line: &str) -> Option<(usize, f64)> {
    let upper = line.to_ascii_uppercase();
    let numbers: Vec<&str> = upper
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == '+' || c == 'E'))
        .filter(|t| t.chars().any(|c| c.is_ascii_digit()))
        .collect();
    if upper.contains("NPTS=") || upper.contains("NPTS =") {
        let after = |key: &str| -> Option<&str> {
            let pos = upper.find(key)? + key.len();
            let rest = upper[pos..].trim_start_matches([' ', '=']);
            let end = rest.find(|c: char| {
                !(c.is_ascii_digit() || c == '.' || c == '-' || c == '+' || c == 'E')
            });
            Some(&rest[..end.unwrap_or(rest.len())])
        };
        let npts = after("NPTS")?.parse().ok()?;
        let dt = after("DT")?.parse().ok()?;
        return Some((npts, dt));
    }
    if numbers.len() >= 2 {
        return Some((numbers[0].parse().ok()?, numbers[1].parse().ok()?));
    }
    None
}

/// A two-column CSV read one line at a time: the samples so far and where the reading is.
struct CsvLines<'a> {
    path: &'a Path,
    /// Lines read so far (the 1-based number of the last one).
    line_no: usize,
    time_s: Column,
    accel: Column,
}

impl<'a> CsvLines<'a> {
    fn new(path: &'a Path, units: AccelUnit) -> Self {
        CsvLines {
            path,
            line_no: 0,
            time_s: Column::new(1.0),
            accel: Column::new(units.to_mm_s2()),
        }
    }

    /// Reads the next line (its line ending, if any, included or not).
    fn line(&mut self, raw: &str) -> Result<(), InputError> {
        let i = self.line_no;
        self.line_no += 1;
        let err = |line: usize, message: String| InputError::Record {
            path: self.path.to_path_buf(),
            line: Some(line),
            message,
        };
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            return Ok(());
        }
        let cols: Vec<&str> = line
            .split([',', ';', '\t', ' '])
            .filter(|c| !c.is_empty())
            .collect();
        let parsed: Option<Vec<f64>> = cols.iter().map(|c| c.parse::<f64>().ok()).collect();
        let Some(values) = parsed else {
            if self.time_s.is_empty() && i == 0 {
                return Ok(()); // a header line
            }
            return Err(err(i + 1, format!("not a number in `{}`", quoted(line))));
        };
        if values.len() != 2 {
            return Err(err(
                i + 1,
                format!(
                    "expected 2 columns (time, acceleration), found {}",
                    values.len()
                ),
            ));
        }
        let (t, a) = (values[0], values[1]);
        if !t.is_finite() {
            return Err(err(i + 1, format!("time is {t}")));
        }
        if !a.is_finite() {
            return Err(err(i + 1, format!("acceleration is {a}")));
        }
        if let Some(last) = self.time_s.last()
            && t <= last
        {
            return Err(err(
                i + 1,
                format!("time {t} does not increase (previous {last})"),
            ));
        }
        self.time_s.push(t);
        // Held raw, read back as a · units, as it was computed before.
        self.accel.push(a);
        Ok(())
    }

    /// The record of the lines read.
    fn finish(mut self) -> Result<Record, InputError> {
        // Grown by doubling while read: the spare capacity goes back.
        self.time_s.shrink_to_fit();
        self.accel.shrink_to_fit();
        Record::finish(self.path, self.time_s, self.accel)
    }
}

/// The error of a record file past [`MAX_RECORD_BYTES`].
fn too_large(path: &Path, bytes: u64) -> InputError {
    InputError::Record {
        path: path.to_path_buf(),
        line: None,
        message: format!(
            "{} MiB is too large for a ground-motion record (at most {} MiB)",
            bytes >> 20,
            MAX_RECORD_BYTES >> 20
        ),
    }
}

/// Where a record path comes from, for the error of one that cannot be opened: the path in the error
/// is already absolute, resolved against the config file's directory.
const RECORD_KEY: &str = "the record is the config's `ground_motion.record`, a path relative to the \
config file's directory (not to the working directory; `--record` takes one relative to the working \
directory)";

/// The refusal of a record file as an input error naming it.
fn refused(path: &Path, r: input_file::Refused) -> InputError {
    match r {
        input_file::Refused::Io(message) => InputError::Io {
            path: path.to_path_buf(),
            message: format!("{message}; {RECORD_KEY}"),
        },
        input_file::Refused::NotRegular => InputError::Io {
            path: path.to_path_buf(),
            message: format!("is not a regular file; {RECORD_KEY}"),
        },
        input_file::Refused::TooLarge(bytes) => too_large(path, bytes),
    }
}

/// Opens a record file after checking that it is a regular file within [`MAX_RECORD_BYTES`].
fn open_bounded(path: &Path) -> Result<std::fs::File, InputError> {
    input_file::open(path, MAX_RECORD_BYTES).map_err(|r| refused(path, r))
}

/// Reads a record file: a regular file (not a device or a FIFO, which could block or never end) of at
/// most [`MAX_RECORD_BYTES`].
fn read_bounded(path: &Path) -> Result<String, InputError> {
    input_file::read_text(path, MAX_RECORD_BYTES).map_err(|r| refused(path, r))
}

/// A piece of a record quoted in an error: its first 40 characters, so that a bad line of a
/// megabyte does not become a megabyte of message.
fn quoted(s: &str) -> String {
    const KEEP: usize = 40;
    match s.char_indices().nth(KEEP) {
        Some((end, _)) => format!("{}…", &s[..end]),
        None => s.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn csv(text: &str) -> Result<Record, InputError> {
        Record::parse_csv(Path::new("r.csv"), text, AccelUnit::MPerS2)
    }

    #[test]
    fn csv_with_header_is_read_in_mm_s2() {
        let r = csv("time_s,accel_m_s2\n0,0\n0.02,1.5\n0.04,-2\n").unwrap();
        assert_eq!(r.accel_mm_s2.to_vec(), vec![0.0, 1500.0, -2000.0]);
        assert_eq!(r.pga_mm_s2(), 2000.0);
    }

    #[test]
    fn csv_errors_name_the_line() {
        let e = csv("t,a\n0,0\n0.02,NaN\n").unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("NaN"), "{e}");
        let e = csv("0,0\n0.02,1\n0.01,1\n").unwrap_err().to_string();
        assert!(
            e.contains("line 3") && e.contains("does not increase"),
            "{e}"
        );
        let e = csv("0,0,1\n").unwrap_err().to_string();
        assert!(e.contains("2 columns"), "{e}");
        let e = csv("t,a\n").unwrap_err().to_string();
        assert!(e.contains("at least 2 samples"), "{e}");
    }

    #[test]
    fn at2_both_header_forms() {
        let body = "0.1 0.2 -0.3\n0.4\n";
        let a = format!(
            "PEER\nquake\nACCELERATION TIME SERIES IN UNITS OF G\nNPTS=    4, DT=   .0100 SEC\n{body}"
        );
        let r = Record::parse_at2(Path::new("a.AT2"), &a).unwrap();
        assert_eq!(r.time_s.to_vec(), vec![0.0, 0.01, 0.02, 0.03]);
        assert!((r.accel_mm_s2.get(2) + 0.3 * G_MM_S2).abs() < 1e-9);
        let b = format!("PEER\nquake\nunits of g\n    4    0.0100    NPTS, DT\n{body}");
        assert_eq!(
            Record::parse_at2(Path::new("b.at2"), &b).unwrap(),
            Record {
                source: "b.at2".into(),
                ..r
            }
        );
    }

    #[test]
    fn the_el_centro_csv_is_held_with_no_memory_for_its_times_and_reads_back_as_parsed() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/elcentro_1940_ns.csv");
        let r = Record::load(&path, AccelUnit::MPerS2).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let rows: Vec<(f64, f64)> = text
            .lines()
            .skip(1)
            .map(|l| {
                let (t, a) = l.split_once(',').unwrap();
                (t.parse().unwrap(), a.parse::<f64>().unwrap() * 1000.0)
            })
            .collect();
        assert_eq!(r.time_s.len(), rows.len());
        for (i, (t, a)) in rows.iter().enumerate() {
            assert_eq!(r.time_s.get(i).to_bits(), t.to_bits(), "time {i}");
            assert_eq!(r.accel_mm_s2.get(i).to_bits(), a.to_bits(), "accel {i}");
        }
        assert_eq!(r.time_s.heap_bytes(), 0);
        // Its accelerations have 17 significant digits: no short decimals, 8 bytes each.
        assert!(r.accel_mm_s2.heap_bytes() <= 8 * rows.len());
    }

    #[test]
    fn at2_header_that_lies_about_npts_is_rejected() {
        let a = "PEER\nquake\ng\nNPTS=    5, DT=   .0100 SEC\n0.1 0.2 0.3 0.4\n";
        let e = Record::parse_at2(Path::new("a.AT2"), a)
            .unwrap_err()
            .to_string();
        assert!(e.contains("NPTS = 5") && e.contains("4 values"), "{e}");
    }

    proptest::proptest! {
        /// Any text is either a valid record (finite, increasing time) or one error naming a line.
        #[test]
        fn csv_parser_never_panics_and_accepts_only_valid_records(text in "[0-9eE.,;+\\- \n#a-zN]{0,200}") {
            match csv(&text) {
                Ok(r) => {
                    proptest::prop_assert!(r.time_s.len() >= 2);
                    proptest::prop_assert!(r.time_s.to_vec().windows(2).all(|w| w[1] > w[0]));
                    proptest::prop_assert!(r.accel_mm_s2.iter().all(|a| a.is_finite()));
                }
                Err(e) => {
                    let m = e.to_string();
                    proptest::prop_assert!(m.contains("r.csv") && !m.contains('\n'), "{}", m);
                }
            }
        }

        /// Well-formed records with a random time step and values parse back to what was written.
        #[test]
        fn csv_round_trips_generated_records(dt in 1e-4f64..0.1, values in proptest::collection::vec(-20.0f64..20.0, 2..50)) {
            let text: String = values.iter().enumerate().map(|(i, a)| format!("{},{a}\n", i as f64 * dt)).collect();
            let r = csv(&text).unwrap();
            proptest::prop_assert_eq!(r.time_s.len(), values.len());
            for (got, a) in r.accel_mm_s2.iter().zip(&values) {
                proptest::prop_assert!((got - a * 1000.0).abs() <= 1e-9 * a.abs().max(1.0) * 1000.0);
            }
        }

        /// Any AT2 text is parsed or rejected, never a panic.
        #[test]
        fn at2_parser_never_panics(header in "[A-Za-z0-9=., ]{0,40}", body in "[0-9eE.+\\- \n]{0,120}") {
            let text = format!("PEER\nx\ng\n{header}\n{body}");
            let _ = Record::parse_at2(Path::new("x.AT2"), &text);
        }
    }

    #[test]
    fn tick_grid_interpolates_linearly_and_scales() {
        let r = csv("0,0\n0.02,1\n0.04,-1\n").unwrap();
        let g = r.on_tick_grid(100.0, 0.5, None);
        assert_eq!(g.len(), 5);
        let expect = [0.0, 250.0, 500.0, 0.0, -500.0];
        for (a, b) in g.iter().zip(expect) {
            assert!((a - b).abs() < 1e-9, "{g:?}");
        }
        assert_eq!(r.on_tick_grid(100.0, 1.0, Some(0.011)).len(), 2);
    }
}
