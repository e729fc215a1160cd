//! The ring's messages and their wire codes ([`Kind`], [`StopReason`], [`Header`]).

use super::roles::Role;
use iceoryx2::prelude::ZeroCopySend;
use rths_model::control::Control;
use rths_model::rig::{Command, Measurement, Reading};
use rths_model::substructure::Target;
use rths_model::tick::ending::Ending;
use rths_model::tick::stages::TargetTick;
use std::fmt::Debug;

/// The kind of a ring message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Kind {
    /// The data of tick `tick`.
    Data = 0,
    /// A start-barrier probe, forwarded round the ring before tick 0.
    Probe = 1,
    /// The test stops; `reason` says why.
    Stop = 2,
}

/// Why a test stopped, carried by stop messages and reported in summaries.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    strum::IntoStaticStr,
    strum::EnumIter,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
#[repr(u32)]
pub enum StopReason {
    /// Every tick of the record ran.
    #[default]
    Completed = 0,
    /// A signal left the divergence bound (found by the controller).
    Diverged = 1,
    /// SIGINT or SIGTERM.
    Interrupted = 2,
    /// Too many consecutive late commands under `overrun = "abort"`.
    Overrun = 3,
    /// A daemon stopped because a peer failed.
    PeerFailed = 4,
    /// The rig left its envelope (found by plant-sim).
    EnvelopeTrip = 5,
    /// An online health check tripped (found by the controller).
    HealthTrip = 6,
    /// The results could not be written (found by the controller's samples writer).
    WriteFailed = 7,
}

impl StopReason {
    /// Decodes a reason code; unknown codes read as a failed peer.
    pub fn from_code(c: u32) -> Self {
        match c {
            0 => StopReason::Completed,
            1 => StopReason::Diverged,
            2 => StopReason::Interrupted,
            3 => StopReason::Overrun,
            5 => StopReason::EnvelopeTrip,
            6 => StopReason::HealthTrip,
            7 => StopReason::WriteFailed,
            _ => StopReason::PeerFailed,
        }
    }

    /// The name used in summaries.
    pub fn name(self) -> &'static str {
        self.into()
    }

    /// Whether the stop is a latched fault (the test ends in Abort → Latched, not RampOut → Done).
    pub fn is_fault(self) -> bool {
        self.ending(0, 0).is_fault()
    }

    /// The code an ending travels round the ring with (the ring has no code for a rig's fault:
    /// the other daemons hear of it as a failed peer).
    pub fn of(ending: &Ending) -> Self {
        match ending {
            Ending::Completed | Ending::Incomplete => StopReason::Completed,
            Ending::Diverged { .. } => StopReason::Diverged,
            Ending::EnvelopeTrip(_) => StopReason::EnvelopeTrip,
            Ending::HealthTrip(_) => StopReason::HealthTrip,
            Ending::Interrupted => StopReason::Interrupted,
            Ending::Overrun => StopReason::Overrun,
            Ending::WriteFailed => StopReason::WriteFailed,
            Ending::RigFault { .. } | Ending::PeerFailed | Ending::Recovered => {
                StopReason::PeerFailed
            }
        }
    }

    /// The ending of a test that stopped for this reason after `ticks` of `total` ticks (a record
    /// that ended short lost ticks on the way).
    pub fn ending(self, ticks: u64, total: u64) -> Ending {
        match self {
            StopReason::Completed if ticks == total => Ending::Completed,
            StopReason::Completed => Ending::Incomplete,
            StopReason::Diverged => Ending::Diverged { tick: ticks },
            StopReason::Interrupted => Ending::Interrupted,
            StopReason::Overrun => Ending::Overrun,
            StopReason::PeerFailed => Ending::PeerFailed,
            StopReason::EnvelopeTrip => Ending::EnvelopeTrip(None),
            StopReason::HealthTrip => Ending::HealthTrip(None),
            StopReason::WriteFailed => Ending::WriteFailed,
        }
    }
}

/// What every ring message starts with.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct Header {
    /// Tick index k (or probe sequence number).
    pub tick: u64,
    /// A [`Kind`] code.
    pub kind: u32,
    /// A [`StopReason`] code for stop messages.
    pub reason: u32,
    /// [`rths_model::config::Config::hash`] of the sender's config.
    pub config_hash: u64,
    /// CLOCK_MONOTONIC time of sending, ns.
    pub sent_ns: u64,
    /// For a stop after a failure: 1 + the [`Role`] code of the daemon that failed, else 0.
    pub culprit: u32,
}

impl Header {
    /// A header of `kind` for tick `tick`.
    pub fn new(kind: Kind, tick: u64, config_hash: u64) -> Self {
        Header {
            tick,
            kind: kind as u32,
            reason: 0,
            config_hash,
            sent_ns: crate::realtime::now_ns(),
            culprit: 0,
        }
    }

    /// The same header naming the daemon that failed.
    pub fn blaming(mut self, culprit: Option<Role>) -> Self {
        self.culprit = culprit.map_or(0, |r| r as u32 + 1);
        self
    }

    /// The daemon a stop blames, if any.
    pub fn culprit(&self) -> Option<Role> {
        Role::ALL
            .into_iter()
            .find(|r| *r as u32 + 1 == self.culprit)
    }

    /// A stop header with its reason.
    pub fn stop(tick: u64, reason: StopReason, config_hash: u64) -> Self {
        Header {
            reason: reason as u32,
            ..Header::new(Kind::Stop, tick, config_hash)
        }
    }

    /// Whether this is a message of `kind`.
    pub fn is(&self, kind: Kind) -> bool {
        self.kind == kind as u32
    }
}

/// plant-sim → ring: the rig's sensors at tick k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct MeasurementMsg {
    /// Tick, kind, config hash, timestamp.
    pub header: Header,
    /// Piston displacement, mm.
    pub x_p: f64,
    /// Specimen displacement, mm.
    pub x_e: f64,
    /// Specimen velocity, mm/s.
    pub v_e: f64,
    /// Load-cell force, kN.
    pub f_m: f64,
    /// Noise-free spring force, kN, for the SNR of a virtual rig (NaN from hardware).
    pub f_true: f64,
    /// The specimen's restoring force, kN (NaN where the rig does not model it).
    pub f_r: f64,
    /// The specimen's hysteretic displacement, mm (NaN for a linear specimen).
    pub z: f64,
    /// How the command of tick k-1 was applied ([`rths_model::tick::stages::late`]: 0 on time, 1 late,
    /// 2 held): known only once tick k-1 closed, so it rides on the next measurement.
    pub late: u32,
}

/// numerical-substructure → controller: the target force and the substructure's boundary kinematics,
/// with the measurement they were computed from (so the controller has one input).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct TargetMsg {
    /// Tick, kind, config hash, timestamp.
    pub header: Header,
    /// Ground acceleration of the tick, mm/s².
    pub ag: f64,
    /// Target force, kN.
    pub f_t: f64,
    /// The measured piston displacement, mm.
    pub x_p: f64,
    /// The specimen displacement the substructure used, mm.
    pub x_e: f64,
    /// The specimen velocity the substructure used, mm/s.
    pub v_e: f64,
    /// The load-cell force, kN.
    pub f_m: f64,
    /// The noise-free spring force, kN (NaN from hardware).
    pub f_true: f64,
    /// The specimen's restoring force, kN (NaN where the rig does not model it).
    pub f_r: f64,
    /// The specimen's hysteretic displacement, mm (NaN for a linear specimen).
    pub z: f64,
    /// The reference structure's specimen restoring force, kN.
    pub f_r_ref: f64,
    /// Floors 2-3 displacements, mm.
    pub x_n: [f64; 2],
    /// Floors 2-3 velocities, mm/s.
    pub v_n: [f64; 2],
    /// The target displacement of a displacement-based test, mm (0 in a force-based one).
    pub x_t: f64,
    /// Its velocity, mm/s: for controllers that need it (sliding-mode and the like).
    pub v_t: f64,
    /// Its acceleration relative to the ground, mm/s².
    pub a_t: f64,
    /// The reference structure's floor-1 displacement, mm.
    pub x1_ref: f64,
    /// The numerical substructure's displacements of the structure's DOFs 2 and 3, mm.
    pub floors: [f64; 2],
    /// The reference structure's displacements of the same DOFs, mm.
    pub floors_ref: [f64; 2],
    /// The measurement's late code, passed on (see [`MeasurementMsg::late`]).
    pub late: u32,
}

/// controller → plant-sim: the command of tick k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct CommandMsg {
    /// Tick, kind, config hash, timestamp.
    pub header: Header,
    /// Target displacement, mm.
    pub x_t: f64,
    /// Compensated command, mm.
    pub x_c: f64,
    /// Target force, kN (for rigs that apply the force directly).
    pub f_t: f64,
    /// Compensator coefficients A.
    pub a: [f64; 4],
}

/// A payload that starts with a [`Header`].
pub trait RingMessage: Copy + Debug + Default + ZeroCopySend + 'static {
    /// The message's header.
    fn header(&self) -> &Header;
    /// A message with only a header: a probe or a stop.
    fn only(header: Header) -> Self;
    /// The same message under another header.
    fn with_header(self, header: Header) -> Self;
}

macro_rules! ring_message {
    ($($t:ty),*) => {$(
        impl RingMessage for $t {
            fn header(&self) -> &Header {
                &self.header
            }
            fn only(header: Header) -> Self {
                Self { header, ..Default::default() }
            }
            fn with_header(self, header: Header) -> Self {
                Self { header, ..self }
            }
        }
    )*};
}
ring_message!(MeasurementMsg, TargetMsg, CommandMsg);

impl MeasurementMsg {
    /// The message of a reading, with the late code of the tick before it.
    pub fn of(header: Header, r: &Reading, late: u8) -> Self {
        let m = &r.measurement;
        MeasurementMsg {
            header,
            x_p: m.x_p,
            x_e: m.x_e,
            v_e: m.v_e,
            f_m: m.f_m,
            f_true: r.f_true,
            f_r: r.f_r,
            z: r.z,
            late: u32::from(late),
        }
    }

    /// The late code it carries (an unknown code reads as held).
    pub fn late(&self) -> u8 {
        u8::try_from(self.late.min(2)).unwrap_or(2)
    }

    /// The reading it carries.
    pub fn reading(&self) -> Reading {
        reading(
            [self.x_p, self.x_e, self.v_e, self.f_m],
            [self.f_true, self.f_r, self.z],
        )
    }
}

/// The reading a message's fields carry.
#[inline]
fn reading([x_p, x_e, v_e, f_m]: [f64; 4], [f_true, f_r, z]: [f64; 3]) -> Reading {
    Reading {
        measurement: Measurement { x_p, x_e, v_e, f_m },
        f_true,
        f_r,
        z,
    }
}

impl TargetMsg {
    /// The message of a substructure tick.
    pub fn of(header: Header, t: &TargetTick) -> Self {
        let m = &t.reading.measurement;
        TargetMsg {
            header,
            ag: t.ag,
            f_t: t.target.f_t,
            x_p: m.x_p,
            x_e: m.x_e,
            v_e: m.v_e,
            f_m: m.f_m,
            f_true: t.reading.f_true,
            f_r: t.reading.f_r,
            z: t.reading.z,
            f_r_ref: t.f_r_ref,
            x_n: t.target.x_n,
            v_n: t.target.v_n,
            x_t: t.target.x_t,
            v_t: t.target.v_t,
            a_t: t.target.a_t,
            x1_ref: t.x1_ref,
            floors: t.floors,
            floors_ref: t.floors_ref,
            late: u32::from(t.late),
        }
    }

    /// The substructure tick it carries.
    pub fn tick(&self) -> TargetTick {
        TargetTick {
            ag: self.ag,
            target: Target {
                f_t: self.f_t,
                x_n: self.x_n,
                v_n: self.v_n,
                x_t: self.x_t,
                v_t: self.v_t,
                a_t: self.a_t,
            },
            x1_ref: self.x1_ref,
            f_r_ref: self.f_r_ref,
            floors: self.floors,
            floors_ref: self.floors_ref,
            late: u8::try_from(self.late.min(2)).unwrap_or(2),
            reading: reading(
                [self.x_p, self.x_e, self.v_e, self.f_m],
                [self.f_true, self.f_r, self.z],
            ),
        }
    }
}

impl CommandMsg {
    /// The message of a controller tick.
    pub fn of(header: Header, t: &TargetTick, c: &Control) -> Self {
        CommandMsg {
            header,
            x_t: c.x_t,
            x_c: c.x_c,
            f_t: t.target.f_t,
            a: c.a,
        }
    }

    /// The rig's command it carries.
    pub fn command(&self) -> Command {
        Command {
            tick: self.header.tick,
            x_c: self.x_c,
            f_t: self.f_t,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::ipc::roles::{COMMAND, MEASUREMENT, TARGET};
    use strum::IntoEnumIterator;

    const KINDS: [Kind; 3] = [Kind::Data, Kind::Probe, Kind::Stop];

    #[test]
    fn every_stop_reason_round_trips_through_its_code_and_unknown_codes_read_as_a_failed_peer() {
        for r in StopReason::iter() {
            assert_eq!(StopReason::from_code(r as u32), r, "{}", r.name());
        }
        for c in [8, 9, 100, u32::MAX] {
            assert_eq!(StopReason::from_code(c), StopReason::PeerFailed, "code {c}");
        }
    }

    #[test]
    fn every_kind_travels_in_a_header_as_its_own_code_and_no_other() {
        for k in KINDS {
            let h = Header::new(k, 0, 0);
            assert_eq!(h.kind, k as u32);
            for other in KINDS {
                assert_eq!(h.is(other), k == other, "{k:?} read as {other:?}");
            }
        }
        // A code no kind has is none of them.
        let unknown = Header {
            kind: 3,
            ..Header::default()
        };
        assert!(KINDS.iter().all(|k| !unknown.is(*k)));
    }

    #[test]
    fn a_new_header_carries_its_kind_tick_and_hash_and_a_stop_its_reason() {
        let h = Header::new(Kind::Data, 12_345, 0xfeed_beef);
        assert_eq!(
            (h.kind, h.tick, h.config_hash),
            (Kind::Data as u32, 12_345, 0xfeed_beef)
        );
        assert_eq!((h.reason, h.culprit), (0, 0));
        assert_eq!(h.culprit(), None);
        for r in StopReason::iter() {
            let s = Header::stop(7, r, 3);
            assert!(s.is(Kind::Stop));
            assert_eq!((s.tick, s.config_hash), (7, 3));
            assert_eq!(StopReason::from_code(s.reason), r);
        }
    }

    #[test]
    fn a_header_blames_each_role_and_none() {
        let h = Header::new(Kind::Stop, 1, 2);
        for r in Role::ALL {
            assert_eq!(h.blaming(Some(r)).culprit(), Some(r));
        }
        assert_eq!(
            h.blaming(Some(Role::Controller)).blaming(None).culprit(),
            None
        );
        // A culprit code no role has blames nobody.
        assert_eq!(Header { culprit: 4, ..h }.culprit(), None);
    }

    /// `T::only` and `with_header` set the header, and `with_header` keeps the payload `marked` set.
    fn round_trips<T: RingMessage + PartialEq>(marked: T) {
        let h = Header::new(Kind::Data, 42, 9).blaming(Some(Role::PlantSim));
        let probe = Header::new(Kind::Probe, 3, 9);
        assert_eq!(*T::only(probe).header(), probe);
        assert_eq!(T::only(probe).with_header(h), T::only(h));
        let m = marked.with_header(h);
        assert_eq!(*m.header(), h);
        assert_ne!(m, T::only(h), "the payload was lost");
        assert_eq!(m.with_header(probe).with_header(h), m);
    }

    #[test]
    fn every_ring_message_keeps_its_payload_under_another_header() {
        round_trips(MeasurementMsg {
            x_e: 1.5,
            late: 1,
            ..Default::default()
        });
        round_trips(TargetMsg {
            f_t: -2.0,
            floors: [1.0, 2.0],
            ..Default::default()
        });
        round_trips(CommandMsg {
            x_c: 0.25,
            a: [1.0, 0.0, 0.0, 3.0],
            ..Default::default()
        });
    }

    #[test]
    fn a_late_code_no_tick_has_reads_as_held() {
        for (code, read) in [(0, 0), (1, 1), (2, 2), (3, 2), (u32::MAX, 2)] {
            let m = MeasurementMsg {
                late: code,
                ..Default::default()
            };
            assert_eq!(m.late(), read, "code {code}");
            let t = TargetMsg {
                late: code,
                ..Default::default()
            };
            assert_eq!(t.tick().late, read, "code {code}");
        }
    }

    #[test]
    fn the_ring_closes_after_three_upstream_hops_and_each_role_has_its_own_service() {
        for r in Role::ALL {
            assert_ne!(r.upstream(), r);
            assert_eq!(r.upstream().upstream().upstream(), r);
            assert_eq!(r.name().parse::<Role>().unwrap(), r);
        }
        let services: Vec<_> = Role::ALL.iter().map(|r| r.output_service()).collect();
        assert_eq!(services, [MEASUREMENT, TARGET, COMMAND]);
    }
}
