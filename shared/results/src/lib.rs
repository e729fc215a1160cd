//! A run's results on disk, apart from the physics that made them: the samples a test writes tick by
//! tick and the summary it ends with. The model computes; this crate is where its numbers meet files.
//!
//! - [`columns`]: the samples' columns, by name and count.
//! - [`samples`]: `samples.csv` rows, formatted in one place so that the same samples give the same
//!   bytes, the sink that writes them and accumulates the criteria, and the readers.
//! - [`parquet`]: the same samples as Apache Parquet.
//! - [`summary`]: how a run ended, its criteria, realizability and prediction, as `summary.json`.
//! - [`ResultsError`]: why a samples file could not be read back.

pub mod columns;
pub mod error;
pub mod parquet;
pub mod samples;
pub mod summary;

pub use error::ResultsError;
