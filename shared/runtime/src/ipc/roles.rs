//! The daemons' [`Role`]s in ring order, and the services they publish on.

/// Service name of the measurements.
pub const MEASUREMENT: &str = "rths/measurement";
/// Service name of the targets.
pub const TARGET: &str = "rths/target";
/// Service name of the commands.
pub const COMMAND: &str = "rths/command";
/// Service name of the telemetry.
pub const TELEMETRY: &str = "rths/telemetry";

/// The daemon a telemetry message comes from.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Default,
    serde::Serialize,
    serde::Deserialize,
    strum::IntoStaticStr,
    strum::EnumString,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
#[repr(u32)]
pub enum Role {
    /// The rig and the clock.
    #[default]
    PlantSim = 0,
    /// Floors 2-3.
    NumericalSubstructure = 1,
    /// Compensation.
    Controller = 2,
}

impl Role {
    /// All roles in ring order.
    pub const ALL: [Role; 3] = [
        Role::PlantSim,
        Role::NumericalSubstructure,
        Role::Controller,
    ];

    /// The daemon before this one in the ring, whose output is this one's input.
    pub fn upstream(self) -> Role {
        match self {
            Role::PlantSim => Role::Controller,
            Role::NumericalSubstructure => Role::PlantSim,
            Role::Controller => Role::NumericalSubstructure,
        }
    }

    /// The service this daemon publishes its tick's output on.
    pub fn output_service(self) -> &'static str {
        match self {
            Role::PlantSim => MEASUREMENT,
            Role::NumericalSubstructure => TARGET,
            Role::Controller => COMMAND,
        }
    }

    /// The daemon's name, as in its binary `rths-<name>` and its report `<name>.json`.
    pub fn name(self) -> &'static str {
        self.into()
    }
}
