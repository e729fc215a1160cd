//! Why a samples file could not be read back.

use std::path::PathBuf;

/// A samples file that could not be read, reported as one line that names the file and what failed.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// The file could not be opened or read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The Parquet file could not be decoded.
    #[error("cannot read {}: {source}", path.display())]
    Parquet {
        /// The file.
        path: PathBuf,
        /// What the Parquet reader said.
        #[source]
        source: ::parquet::errors::ParquetError,
    },
    /// A CSV whose header is not that of a samples file.
    #[error("{}: not a samples.csv (its header differs)", path.display())]
    NotSamplesCsv {
        /// The file.
        path: PathBuf,
    },
    /// A Parquet file whose columns are not those of a samples file.
    #[error("{}: not a samples.parquet (its columns differ)", path.display())]
    NotSamplesParquet {
        /// The file.
        path: PathBuf,
    },
    /// A row group of a Parquet file holding fewer values than its rows.
    #[error("{}: row group {group} holds fewer values than its {rows} rows", path.display())]
    ShortRowGroup {
        /// The file.
        path: PathBuf,
        /// The row group, from 0.
        group: usize,
        /// Its rows.
        rows: usize,
    },
    /// A CSV value that is not a number.
    #[error("{} line {line}: {source}", path.display())]
    Value {
        /// The file.
        path: PathBuf,
        /// The line, from 1 (the header's).
        line: usize,
        /// Why the value is not a number.
        #[source]
        source: std::num::ParseFloatError,
    },
    /// A CSV row with another number of columns than its header.
    #[error("{} line {line}: {found} columns, expected {expected}", path.display())]
    Columns {
        /// The file.
        path: PathBuf,
        /// The line, from 1 (the header's).
        line: usize,
        /// The row's columns.
        found: usize,
        /// The header's.
        expected: usize,
    },
}

// io and Parquet errors have no equality of their own: two errors are equal when they say the
// same, which is what a test comparing a reader's result means.
impl PartialEq for ResultsError {
    fn eq(&self, other: &Self) -> bool {
        self.to_string() == other.to_string()
    }
}
