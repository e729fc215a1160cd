//! runs.csv while a study runs: every finished run's row appended and flushed as it arrives (in the
//! order the runs finish), so that a study that stops leaves what it finished; `--resume` reads the
//! rows back and runs only the rest. The finished study rewrites the file in index order. Beside it,
//! runs.study names the study's inputs (a digest of its config, record and options): a resume with
//! other inputs is refused.

use super::{NotRow, Runs};
use crate::StudiesError;
use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// A study's runs.csv as it is written.
pub struct Journal {
    path: PathBuf,
    file: File,
}

/// The results read back by [`Journal::open`], by run index (`None`: still to run).
pub type Resumed<T> = Vec<Option<T>>;

impl Journal {
    /// Starts `path` afresh with the header of `runs`, or with `resume` reads the rows it holds
    /// (each must be one of this study's runs, reading back to the same text) and goes on after
    /// them, giving back their results. A last line cut short by a stop is dropped. `inputs` names
    /// what the study ran from; a resume from other inputs is refused.
    pub fn open<R: Runs>(
        runs: &R,
        path: &Path,
        resume: bool,
        inputs: &str,
    ) -> Result<(Journal, Resumed<R::Run>), StudiesError> {
        let header = runs.header();
        let mut results: Resumed<R::Run> = (0..runs.count()).map(|_| None).collect();
        let index: HashMap<String, usize> = (0..runs.count()).map(|i| (runs.key(i), i)).collect();
        if index.len() < runs.count() {
            return Err(StudiesError::TwiceNamed);
        }
        let study = path.with_extension("study");
        let stamp = format!("{:016x} {inputs}\n", digest(inputs.as_bytes()));
        let write = |p: &Path| {
            let p = p.to_path_buf();
            move |source| StudiesError::Write { path: p, source }
        };
        if !resume {
            std::fs::write(&study, &stamp).map_err(write(&study))?;
            let mut file = File::create(path).map_err(write(path))?;
            writeln!(file, "{header}").map_err(write(path))?;
            file.flush().map_err(write(path))?;
            let journal = Journal {
                path: path.to_path_buf(),
                file,
            };
            return Ok((journal, results));
        }
        let read = |p: &Path| {
            let p = p.to_path_buf();
            move |source: std::io::Error| match source.kind() {
                std::io::ErrorKind::NotFound => StudiesError::NothingToResume { path: p.clone() },
                _ => StudiesError::Read { path: p, source },
            }
        };
        let bad = |line: usize, why: String| StudiesError::Resume {
            path: path.to_path_buf(),
            line,
            why,
        };
        let before = std::fs::read_to_string(&study).map_err(read(&study))?;
        if before != stamp {
            return Err(StudiesError::OtherInputs {
                path: study,
                now: inputs.to_string(),
                then: before.trim_end().to_string(),
            });
        }
        let bytes = std::fs::read(path).map_err(read(path))?;
        // Only whole lines count: a stop can cut the last one short, even inside a character.
        let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |e| e + 1);
        let text = std::str::from_utf8(&bytes[..whole]).map_err(|e| {
            bad(
                1 + bytes[..e.valid_up_to()]
                    .iter()
                    .filter(|&&b| b == b'\n')
                    .count(),
                "it is not text (UTF-8)".into(),
            )
        })?;
        let mut lines = text.lines();
        if lines.next() != Some(header.as_str()) {
            return Err(bad(1, "its header is not this study's".into()));
        }
        for (n, line) in lines.enumerate() {
            let at = n + 2;
            let i = key_of(line, &index).ok_or_else(|| {
                bad(
                    at,
                    "it names no run of this study (other levels, cases or --n?)".into(),
                )
            })?;
            let run = runs.parse(i, line).map_err(|NotRow(why)| bad(at, why))?;
            if runs.row(&run) != line {
                return Err(bad(at, "it does not read back to the same row".into()));
            }
            if results[i].is_some() {
                return Err(bad(at, format!("run {i} appears twice")));
            }
            results[i] = Some(run);
        }
        let file = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(write(path))?;
        file.set_len(whole as u64).map_err(write(path))?;
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(write(path))?;
        let journal = Journal {
            path: path.to_path_buf(),
            file,
        };
        Ok((journal, results))
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// A finished run's row, to the file and flushed.
    pub fn append(&mut self, row: &str) -> Result<(), StudiesError> {
        let line = format!("{row}\n");
        self.file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(|source| StudiesError::Write {
                path: self.path.clone(),
                source,
            })
    }

    /// The finished study's runs.csv (`text`, in index order) in place of the journal, by a
    /// rename: a stop while it is written leaves the journal whole.
    pub fn finish(self, text: &str) -> Result<(), StudiesError> {
        let tmp = self.path.with_extension("csv.tmp");
        let fail = |source| StudiesError::Write {
            path: tmp.clone(),
            source,
        };
        std::fs::write(&tmp, text).map_err(fail)?;
        std::fs::rename(&tmp, &self.path).map_err(fail)
    }
}

/// FNV-1a, 64 bits: a digest of a study's inputs, the same on every machine and build.
pub fn digest(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The run a line is the row of: its longest leading run of columns that is a key.
fn key_of(line: &str, index: &HashMap<String, usize>) -> Option<usize> {
    // A key is a prefix ending at a comma (a record's name may hold commas itself).
    line.match_indices(',')
        .map(|(at, _)| &line[..at])
        .filter_map(|k| index.get(k))
        .next_back()
        .copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Squares by index: a study whose rows are `i,i²`.
    struct Squares(usize);

    impl Runs for Squares {
        type Run = u64;
        fn count(&self) -> usize {
            self.0
        }
        fn run(&self, i: usize) -> u64 {
            (i * i) as u64
        }
        fn header(&self) -> String {
            "i,square".into()
        }
        fn key(&self, i: usize) -> String {
            i.to_string()
        }
        fn describe(&self, i: usize) -> String {
            format!("square of {i}")
        }
        fn row(&self, run: &u64) -> String {
            format!("{},{run}", (*run as f64).sqrt() as u64)
        }
        fn parse(&self, i: usize, row: &str) -> Result<u64, NotRow> {
            let v: u64 = row
                .split(',')
                .nth(1)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| NotRow("no square".into()))?;
            match v == self.run(i) {
                true => Ok(v),
                false => Err(NotRow(format!("{v} is not the square of {i}"))),
            }
        }
    }

    #[test]
    fn a_resumed_journal_keeps_the_whole_rows_and_drops_a_cut_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("runs.csv");
        let study = Squares(5);
        let (mut j, none) = Journal::open(&study, &path, false, "squares").unwrap();
        assert!(none.iter().all(Option::is_none));
        for i in [3, 0] {
            j.append(&study.row(&study.run(i))).unwrap();
        }
        drop(j);
        // A stop in the middle of a row.
        std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap()
            .write_all(b"4,1")
            .unwrap();
        let (mut j, resumed) = Journal::open(&study, &path, true, "squares").unwrap();
        assert_eq!(resumed, vec![Some(0), None, None, Some(9), None]);
        for i in [1, 2, 4] {
            j.append(&study.row(&study.run(i))).unwrap();
        }
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "i,square\n3,9\n0,0\n1,1\n2,4\n4,16\n"
        );
    }

    #[test]
    fn a_journal_of_another_study_is_refused_with_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("runs.csv");
        std::fs::write(
            dir.path().join("runs.study"),
            format!("{:016x} s\n", digest(b"s")),
        )
        .unwrap();
        std::fs::write(&path, "i,square\n1,1\n2,5\n").unwrap();
        let e = Journal::open(&Squares(3), &path, true, "s").err().unwrap();
        assert!(
            e.to_string().contains("line 3") && e.to_string().contains("5 is not"),
            "{e}"
        );
        std::fs::write(&path, "i,cube\n").unwrap();
        let e = Journal::open(&Squares(3), &path, true, "s").err().unwrap();
        assert!(e.to_string().contains("header"), "{e}");
        std::fs::write(&path, "i,square\n7,49\n").unwrap();
        let e = Journal::open(&Squares(3), &path, true, "s").err().unwrap();
        assert!(e.to_string().contains("names no run"), "{e}");
        let e = Journal::open(&Squares(3), &path, true, "t").err().unwrap();
        assert!(e.to_string().contains("other inputs"), "{e}");
        std::fs::remove_file(dir.path().join("runs.study")).unwrap();
        let e = Journal::open(&Squares(3), &path, true, "s").err().unwrap();
        assert!(e.to_string().contains("nothing to resume"), "{e}");
    }

    #[test]
    fn a_row_cut_inside_a_character_is_dropped_and_a_study_naming_a_run_twice_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("runs.csv");
        let study = Squares(3);
        drop(Journal::open(&study, &path, false, "squares").unwrap());
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        f.write_all(&"1,1\n2,±".as_bytes()[..7]).unwrap();
        drop(f);
        let (_, resumed) = Journal::open(&study, &path, true, "squares").unwrap();
        assert_eq!(resumed, vec![None, Some(1), None]);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "i,square\n1,1\n");
        /// Every run named 0.
        struct Twice;
        impl Runs for Twice {
            type Run = u64;
            fn count(&self) -> usize {
                2
            }
            fn run(&self, _: usize) -> u64 {
                0
            }
            fn header(&self) -> String {
                "i".into()
            }
            fn key(&self, _: usize) -> String {
                "0".into()
            }
            fn describe(&self, _: usize) -> String {
                "0".into()
            }
            fn row(&self, _: &u64) -> String {
                "0".into()
            }
            fn parse(&self, _: usize, _: &str) -> Result<u64, NotRow> {
                Ok(0)
            }
        }
        let e = Journal::open(&Twice, &path, false, "").err().unwrap();
        assert!(e.to_string().contains("twice"), "{e}");
    }
}
