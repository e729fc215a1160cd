//! Hysteretic restoring forces: the Bouc-Wen law (docs/model.md §10), integrated by its owner (the
//! virtual rig's specimen) with its other states, or by [`system`] on the drifts of a second-order
//! system (the reference structure's specimen and stories, the numerical substructure's stories),
//! or by [`specimen`] inside a small linear block (the benchmark plant's specimen).

pub mod bouc_wen;
pub mod specimen;
pub mod system;

pub use bouc_wen::BoucWen;
pub use specimen::BlockSpecimen;
pub use system::{Element, End, HystereticSystem};
