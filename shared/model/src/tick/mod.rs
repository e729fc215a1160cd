//! One tick of the hybrid test and the whole virtual test built from it.
//!
//! - [`stages`]: the three stages of a tick (plant, numerical substructure, controller), each a
//!   struct with a `tick`, stepped alike by the daemons and offline.
//! - [`virtual_test`]: the whole virtual test in one process, and the sample a tick leaves.

pub mod stages;
pub mod virtual_test;
