//! One tick of the hybrid test and the whole virtual test built from it.
//!
//! - [`stages`]: the three stages of a tick (plant, numerical substructure, controller), each a
//!   struct with a `tick`, stepped alike by the daemons and offline.
//! - [`ending`]: how a run ends, the one value its status, final state and exit code derive from.
//! - [`virtual_test`]: the whole virtual test in one process, and the sample a tick leaves.
//! - [`virtual_rig`], [`ideal_rig`]: the simulated rigs of a config's partition.

pub mod ending;
pub mod stages;
pub mod virtual_test;

use crate::rig::{IdealRig, Rig, VirtualRig};
use crate::silva2020::{BenchmarkRig, IdealDisplacementRig};

/// The simulated rig of a config's partition: the virtual servo-hydraulic rig with its spring
/// (force-based) or the benchmark's plant (displacement-based).
pub fn virtual_rig(c: &crate::config::Config) -> Box<dyn Rig> {
    if c.partition.is_displacement() {
        Box::new(BenchmarkRig::new(c))
    } else {
        Box::new(VirtualRig::new(c))
    }
}

/// The perfect rig of a config's partition: the target force applied exactly (force-based) or the
/// specimen at the command exactly (displacement-based).
pub fn ideal_rig(c: &crate::config::Config) -> Box<dyn Rig> {
    if c.partition.is_displacement() {
        Box::new(IdealDisplacementRig::new(c))
    } else {
        Box::new(IdealRig::new(c))
    }
}
