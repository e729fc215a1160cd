//! The rig a config names: the model's simulated rigs, or the bridge to an outside target.

use crate::udp::UdpRig;
use rths_model::config::{Config, RigKind};
use rths_model::rig::{Rig, RigFault};
use rths_model::tick::{ideal_rig, virtual_rig};

/// The rig a config names, connected and ready to arm.
pub fn build(c: &Config) -> Result<Box<dyn Rig>, RigFault> {
    Ok(match c.rig.kind {
        RigKind::Virtual => virtual_rig(c),
        RigKind::Ideal => ideal_rig(c),
        RigKind::Udp => Box::new(UdpRig::connect(c)?),
    })
}
