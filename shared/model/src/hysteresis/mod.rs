//! Hysteretic restoring forces: the Bouc-Wen law (docs/model.md §10), integrated by its owner (the
//! virtual rig's specimen, the reference structure's story) with its other states.

pub mod bouc_wen;

pub use bouc_wen::BoucWen;
