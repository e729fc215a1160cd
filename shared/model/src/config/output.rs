//! `[output]`: how a run writes its samples.

use serde::{Deserialize, Serialize};

/// The samples file's format.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    Default,
    strum::EnumString,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[serde(rename_all = "lowercase")]
#[strum(serialize_all = "lowercase")]
pub enum SampleFormat {
    /// `samples.csv`: text, one row a line (the default).
    #[default]
    Csv,
    /// `samples.parquet`: Apache Parquet, the same columns in binary, compressed (for long tests).
    Parquet,
}

impl SampleFormat {
    /// The name of the samples file of a run directory in this format.
    pub fn file_name(self) -> &'static str {
        match self {
            SampleFormat::Csv => "samples.csv",
            SampleFormat::Parquet => "samples.parquet",
        }
    }
}

/// `[output]`: the samples file's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// `csv` (the default) or `parquet`.
    pub format: SampleFormat,
}

impl OutputSection {
    /// Whether it is the default (left out of a config as run, so earlier configs keep their text).
    pub fn is_default(&self) -> bool {
        *self == OutputSection::default()
    }
}
