//! The displacement-based RTHS benchmark of Silva, Gomez, Ozdagli, Dyke et al. (MSSP 2020), its facts in
//! `data/rths-benchmark/README.md`. Units kN, mm, s (the benchmark's SI converted on reading).
//!
//! - [`plant`]: the servo-valve, actuator with CSI, force capacity and specimen, stepped once per tick,
//!   and its transfer-function form.
//! - [`cases`]: the four reference structures read from their CSVs (their displacement-based
//!   partition is `substructure::DisplacementSubstructure`'s).
//! - [`criteria`]: J1-J9, accumulated tick by tick in bounded memory.

pub mod cases;
pub mod criteria;
pub mod plant;
mod rig;

pub use cases::BuildingCase;
#[cfg(test)]
pub use cases::Partition;
pub use criteria::{BenchmarkSample, Criteria, CriteriaAccumulator};
pub use plant::{DisplacementPlant, PlantOutput, PlantParameters, Specimen};
pub use rig::{BenchmarkRig, IdealDisplacementRig};
