//! The studies of the offline `rths` tool, each over the models of `rths-model`:
//! - [`identify`]: chirp identification of the rig (Eq 11).
//! - [`benchmark`]: the RTHS benchmark study: cases × records × perturbed plants, J1-J9.
//! - [`montecarlo`]: the robustness study of Table 4; [`tuning`]: open-loop R2 and the particle swarm.
//! - [`cluster`]: where a study's runs go (threads, or the ranks of an MPI job), runs.csv kept as
//!   they finish, `--resume`.
//! - [`neighbourhood`]: the R2 maps of Fig 9 around a point of the gains.
//! - [`stability_study`]: the stability prediction against the simulation, over variants.
//! - [`bode`]: the responses of Fig 6; [`reproduce`]: the report against the paper's Table 4.
//! - [`plots`]: every figure, PNG and SVG (one file per family); [`monitor`]: the terminal view of a
//!   running test; [`scope`]: the live scope in the browser; [`stdout`]: the tool's output, quiet on
//!   a closed pipe.
//! - [`StudiesError`]: why a study could not run or a run directory could not be read; the
//!   figures' own is [`plots::PlotError`].

pub mod benchmark;
pub mod bode;
pub mod cluster;
pub mod error;
pub mod identify;
pub mod monitor;
pub mod montecarlo;
pub mod neighbourhood;
pub mod plots;
pub mod reproduce;
pub mod scope;
pub mod stability_study;
pub mod stdout;
pub mod tuning;

pub use error::StudiesError;
