//! The studies of the offline `rths` tool, each over the models of `rths-model`:
//! - [`identify`]: chirp identification of the rig (Eq 11).
//! - [`montecarlo`]: the robustness study of Table 4; [`tuning`]: open-loop R2 and the particle swarm.
//! - [`plots`]: every figure, PNG and SVG; [`monitor`]: the terminal view of a running test.

pub mod identify;
pub mod monitor;
pub mod montecarlo;
pub mod plots;
pub mod tuning;
