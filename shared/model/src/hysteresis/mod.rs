//! Hysteretic restoring forces: the Bouc-Wen law (docs/model.md §10), integrated by its owner (the
//! virtual rig's specimen) with its other states, or by [`system`] on the drifts of a second-order
//! system (the reference structure's specimen and stories, the numerical substructure's stories).

pub mod bouc_wen;
pub mod system;

pub use bouc_wen::BoucWen;
pub use system::{Element, End, HystereticSystem};
