//! Errors a user can cause: bad configuration, bad records, unreadable files.

use std::fmt;
use std::path::PathBuf;

/// An input problem, reported as one line that names the item and the value.
#[derive(Debug, Clone, PartialEq)]
pub enum InputError {
    /// A file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        message: String,
    },
    /// The configuration text is not valid TOML or does not fit the schema.
    Parse {
        /// The config file.
        path: PathBuf,
        /// Its line, when known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A configuration value is out of its range.
    Invalid {
        /// The key, dotted (`structure.mass_kn_s2_per_mm`).
        key: String,
        /// Its value as given.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A structural matrix file is malformed, or the model it gives is not a structure.
    Matrix {
        /// The matrix file.
        path: PathBuf,
        /// Its line, when known.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A ground-motion record is malformed.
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

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InputError::Io { path, message } => {
                write!(f, "cannot read {}: {message}", path.display())
            }
            InputError::Parse {
                path,
                line: Some(l),
                message,
            } => {
                write!(f, "config {} line {l}: {message}", path.display())
            }
            InputError::Parse {
                path,
                line: None,
                message,
            } => write!(f, "config {}: {message}", path.display()),
            InputError::Invalid { key, value, reason } => {
                write!(f, "config key `{key}` = {value}: {reason}")
            }
            InputError::Matrix {
                path,
                line: Some(l),
                message,
            } => write!(f, "matrix file {} line {l}: {message}", path.display()),
            InputError::Matrix {
                path,
                line: None,
                message,
            } => write!(f, "matrix file {}: {message}", path.display()),
            InputError::Record {
                path,
                line: Some(l),
                message,
            } => {
                write!(f, "record {} line {l}: {message}", path.display())
            }
            InputError::Record {
                path,
                line: None,
                message,
            } => write!(f, "record {}: {message}", path.display()),
        }
    }
}

impl std::error::Error for InputError {}
