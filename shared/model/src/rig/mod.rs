//! The rig contract and the rigs that fulfil it.
//!
//! A rig is whatever stands between the controller's command and the sensors: the simulated
//! servo-hydraulic rig, an ideal force source, or a bridge to an external real-time target that drives
//! the real actuator. The host (`rths-plant-sim`, or `rths simulate` offline) owns the clock and calls
//! the rig in this order, once per tick k, never concurrently:
//!
//! 1. [`Rig::arm`] once before tick 0: the rig is ready, at rest, and its sensors read tick 0;
//! 2. [`Rig::measure`]`(k)`: the sensors at tick k (for the measurement message of tick k);
//! 3. [`Rig::apply`]`(command k)`: the command held over [k, k+1) — under `overrun = "hold"` the host
//!    repeats the previous command when the new one is late;
//! 4. [`Rig::disarm`] once at the end, whatever the reason: bring the actuator to a safe hold.
//!
//! Units are mm, mm/s and kN; positive displacement and force point the same way (the spring in
//! tension pulls the specimen towards +x). A rig that cannot do its part of a tick returns a
//! [`RigFault`]; the host then stops the test, names the rig and keeps every sample up to the fault.
//! See docs/hil.md for a driver author's obligations.

pub mod sensors;
pub mod spring;

mod ideal;
mod servo_hydraulic;

pub use ideal::IdealRig;
pub use servo_hydraulic::{
    RIG_STATES, RigModel, VirtualRig, actuator_against_spring, bare_actuator, paper_eq10,
};

use crate::numerics::percentiles::Percentiles;

/// What the rig's sensors read at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Piston displacement, mm.
    pub x_p: f64,
    /// Specimen displacement, mm.
    pub x_e: f64,
    /// Specimen velocity, mm/s.
    pub v_e: f64,
    /// Load-cell force, kN.
    pub f_m: f64,
}

/// A tick's sensor readings and, where the rig knows it, the noise-free spring force.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// The sensors.
    pub measurement: Measurement,
    /// The true spring force, kN; NaN when the rig cannot know it (real hardware).
    pub f_true: f64,
    /// The specimen's true restoring force, kN; NaN when the rig does not model it.
    pub f_r: f64,
    /// The specimen's hysteretic displacement z, mm; NaN for a linear specimen or real hardware.
    pub z: f64,
}

/// What the rig receives for tick k.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// The tick the command is for.
    pub tick: u64,
    /// Actuator command, mm: what a servo-hydraulic rig follows.
    pub x_c: f64,
    /// Target force, kN: what an ideal force source applies; a real rig ignores it.
    pub f_t: f64,
}

/// Why a rig could not do its part of a tick.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigFault {
    /// No reading of `tick` within the rig's timeout.
    #[error("no reading of tick {tick} within {waited_ms:.1} ms")]
    Timeout {
        /// The tick whose reading is missing.
        tick: u64,
        /// How long the rig waited, ms.
        waited_ms: f64,
    },
    /// The other side answered with something that breaks the protocol.
    #[error("protocol error: {0}")]
    Protocol(String),
    /// The rig itself reported a fault (interlock, hydraulics, its own limits).
    #[error("rig tripped: {0}")]
    Tripped(String),
    /// The operating system refused (socket, device).
    #[error("I/O error: {0}")]
    Io(String),
    /// The outside target never answered the arming: nothing listens where the config says.
    #[error(
        "the target {target} did not answer the arming within {waited_ms:.0} ms: is \
         `rths rig-server` (or the lab's real-time target) listening there?"
    )]
    Unanswered {
        /// Where the target was looked for.
        target: String,
        /// How long the rig waited, ms.
        waited_ms: f64,
    },
}

/// The rig contract: one implementation per kind of rig, called by the host once per tick.
pub trait Rig: Send {
    /// The rig's name in logs and summaries (`virtual`, `ideal`, `udp`).
    fn name(&self) -> &'static str;
    /// Gets ready for tick 0; the rig is at rest afterwards.
    fn arm(&mut self) -> Result<(), RigFault>;
    /// The sensors at tick `tick`.
    fn measure(&mut self, tick: u64) -> Result<Reading, RigFault>;
    /// Applies the command over [k, k+1).
    fn apply(&mut self, command: &Command) -> Result<(), RigFault>;
    /// Brings the rig to a safe hold at the end of a test, whatever ended it; never fails.
    fn disarm(&mut self);
    /// Round trips to the rig's own hardware or target, when it has any to measure.
    fn round_trip_us(&self) -> Option<Percentiles> {
        None
    }
    /// Datagrams (or frames) from the rig's link that were refused as not its own: forged,
    /// replayed, of another session; for rigs behind a link.
    fn refused_datagrams(&self) -> Option<u64> {
        None
    }
    /// Readings lost on the rig's link and replaced by the last one held: how many, and the
    /// longest run of them; for rigs behind a link.
    fn lost_readings(&self) -> Option<LostReadings> {
        None
    }
}

/// Readings a rig behind a link did not get in time and replaced by the last one it had.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LostReadings {
    /// Readings lost (and held) over the test.
    pub total: u64,
    /// The longest run of consecutive lost readings.
    pub longest_run: u64,
}
