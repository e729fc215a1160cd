//! `[partition]`: how the structure is split between the rig and the computer. `force` (the paper's
//! test: the actuator imposes the target force through the compliance spring) or `displacement` (the
//! RTHS benchmark's: the actuator drives the specimen to the target displacement, the measured force
//! goes back into the numerical substructure). Absent means `force`, so every earlier config runs as
//! before and writes the same config text.

use serde::{Deserialize, Serialize};

/// The kinds of partition.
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
pub enum PartitionKind {
    /// Force-based: compliance spring, target force, x_t = f_t/kc + x_e (docs/model.md §2-3).
    #[default]
    Force,
    /// Displacement-based: no spring, the target is the interface DOF's displacement
    /// (docs/model.md §8, the RTHS benchmark).
    Displacement,
}

impl PartitionKind {
    /// The name used in configs and summaries.
    pub fn name(self) -> &'static str {
        self.into()
    }
}

/// The test's partition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PartitionSection {
    /// Force- or displacement-based.
    pub kind: PartitionKind,
}

impl PartitionSection {
    /// Whether this is the force-based default (then the section is not written out).
    pub fn is_force(&self) -> bool {
        self.kind == PartitionKind::Force
    }

    /// Whether the test is displacement-based.
    pub fn is_displacement(&self) -> bool {
        self.kind == PartitionKind::Displacement
    }
}

impl super::Config {
    /// Checks what a displacement-based test cannot have: the force path's extensions (spring
    /// estimate, force loop, coupling lead of f_t), and a specimen as heavy as its floor.
    pub(super) fn validate_partition(&self) -> Result<(), crate::error::InputError> {
        use crate::error::InputError;
        if !self.partition.is_displacement() {
            return Ok(());
        }
        let c = &self.compensator;
        for (key, on) in [
            (
                "compensator.spring_estimate.enabled",
                c.spring_estimate.enabled,
            ),
            ("compensator.force_loop.enabled", c.force_loop.enabled),
            (
                "substructure.coupling.enabled",
                self.substructure.coupling.enabled,
            ),
        ] {
            if on {
                return Err(InputError::invalid(
                    key,
                    true,
                    "a force-based extension: a displacement-based test ([partition] kind = \
                     \"displacement\") has no spring and no target force to act on",
                ));
            }
        }
        let i = self.structure.interface();
        let me = self.specimen.mass_kn_s2_per_mm;
        if me >= self.structure.mass_at(i) {
            return Err(InputError::invalid(
                "specimen.mass_kn_s2_per_mm",
                me,
                format!(
                    "a displacement-based specimen must be lighter than its floor's mass {:e}",
                    self.structure.mass_at(i)
                ),
            ));
        }
        Ok(())
    }
}
