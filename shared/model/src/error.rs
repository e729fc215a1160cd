//! Errors a user can cause: bad configuration, bad records, unreadable files.

use std::fmt;
use std::path::PathBuf;

/// An input problem, reported as one line that names the item and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    /// A file could not be read.
    #[error("cannot read {}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        message: String,
    },
    /// The configuration text is not valid TOML or does not fit the schema.
    #[error("config {}{}: {message}", path.display(), at_line(line))]
    Parse {
        /// The config file.
        path: PathBuf,
        /// Its line, when known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A configuration value is out of its range.
    #[error("config key `{key}` = {value}: {reason}")]
    Invalid {
        /// The key, dotted (`structure.mass_kn_s2_per_mm`).
        key: String,
        /// Its value as given.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A structural matrix file is malformed, or the model it gives is not a structure.
    #[error("matrix file {}{}: {message}", path.display(), at_line(line))]
    Matrix {
        /// The matrix file.
        path: PathBuf,
        /// Its line, when known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A ground-motion record is malformed.
    #[error("record {}{}: {message}", path.display(), at_line(line))]
    Record {
        /// The record file.
        path: PathBuf,
        /// Its line, when known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
}

impl InputError {
    /// A configuration value out of range.
    pub fn invalid(
        key: impl Into<String>,
        value: impl fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        InputError::Invalid {
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// " line N" when the line is known, else nothing: the place in an input error's message.
fn at_line(line: &Option<usize>) -> String {
    line.map_or(String::new(), |l| format!(" line {l}"))
}
