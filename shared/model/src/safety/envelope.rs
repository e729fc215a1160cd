//! The rig's envelope and the latched fault a limit raises.

use crate::config::EnvelopeSection;
use crate::rig::Measurement;

/// What tripped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// |x_p| above the piston stroke.
    Stroke,
    /// |ẋ_p| above the piston velocity limit.
    Velocity,
    /// |f_m| above the actuator's force capacity.
    Force,
    /// |x_c| above the command range.
    Command,
    /// |x_e| above the specimen's displacement limit.
    Specimen,
    /// A measurement or command that is not a number.
    NonFinite,
    /// An AMBC parameter grew beyond its bound.
    AmbcParameters,
    /// The running J2 over the window is above its threshold.
    RunningJ2,
    /// The tracking indicator says the rig injects energy.
    TrackingIndicator,
}

impl Limit {
    /// The name in logs, reports and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Limit::Stroke => "piston stroke |x_p|",
            Limit::Velocity => "piston velocity |v_p|",
            Limit::Force => "actuator force |f_m|",
            Limit::Command => "command range |x_c|",
            Limit::Specimen => "specimen displacement |x_e|",
            Limit::NonFinite => "non-finite signal",
            Limit::AmbcParameters => "AMBC parameter growth",
            Limit::RunningJ2 => "running J2",
            Limit::TrackingIndicator => "tracking indicator",
        }
    }

    /// Whether this is an envelope limit (the rig's), as opposed to a health check (the test's).
    pub fn is_envelope(self) -> bool {
        matches!(
            self,
            Limit::Stroke
                | Limit::Velocity
                | Limit::Force
                | Limit::Command
                | Limit::Specimen
                | Limit::NonFinite
        )
    }
}

/// A latched fault: which limit, at which tick, the value against its bound.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{}", self.words())]
pub struct Trip {
    /// What tripped.
    pub limit: Limit,
    /// The tick whose signal tripped it.
    pub tick: u64,
    /// The offending value.
    pub value: f64,
    /// The bound it crossed.
    pub bound: f64,
}

impl Trip {
    /// The trip in words: the limit, the value against its bound, the tick.
    fn words(&self) -> String {
        match self.limit {
            Limit::NonFinite => format!(
                "{} ({}) at tick {}",
                self.limit.name(),
                self.value,
                self.tick
            ),
            Limit::TrackingIndicator => format!(
                "{} {:.3} below {:.3} at tick {} (the rig injects energy)",
                self.limit.name(),
                self.value,
                self.bound,
                self.tick
            ),
            _ => format!(
                "{} = {:.4} beyond its limit {} at tick {}",
                self.limit.name(),
                self.value,
                self.bound,
                self.tick
            ),
        }
    }
}

/// The rig's envelope, checked by the host on every measurement and command, for every rig.
#[derive(Debug, Clone)]
pub struct Envelope {
    s: EnvelopeSection,
    fs: f64,
    last_x_p: Option<f64>,
}

impl Envelope {
    /// The envelope of a config section at tick rate `fs_hz`.
    pub fn new(s: &EnvelopeSection, fs_hz: f64) -> Self {
        Envelope {
            s: s.clone(),
            fs: fs_hz,
            last_x_p: None,
        }
    }

    /// Checks the measurement of tick `k` (the piston velocity from the last two measurements).
    #[inline]
    pub fn check_measurement(&mut self, k: u64, m: &Measurement) -> Result<(), Trip> {
        let trip = |limit, value, bound| Trip {
            limit,
            tick: k,
            value,
            bound,
        };
        for v in [m.x_p, m.x_e, m.v_e, m.f_m] {
            if !v.is_finite() {
                return Err(trip(Limit::NonFinite, v, 0.0));
            }
        }
        if m.x_p.abs() > self.s.stroke_mm {
            return Err(trip(Limit::Stroke, m.x_p, self.s.stroke_mm));
        }
        if let Some(last) = self.last_x_p {
            let v = (m.x_p - last) * self.fs;
            if v.abs() > self.s.velocity_mm_per_s {
                return Err(trip(Limit::Velocity, v, self.s.velocity_mm_per_s));
            }
        }
        self.last_x_p = Some(m.x_p);
        if m.f_m.abs() > self.s.force_kn {
            return Err(trip(Limit::Force, m.f_m, self.s.force_kn));
        }
        if m.x_e.abs() > self.s.specimen_mm {
            return Err(trip(Limit::Specimen, m.x_e, self.s.specimen_mm));
        }
        Ok(())
    }

    /// Checks the command for tick `k`.
    #[inline]
    pub fn check_command(&self, k: u64, x_c: f64) -> Result<(), Trip> {
        let trip = |limit, bound| Trip {
            limit,
            tick: k,
            value: x_c,
            bound,
        };
        if !x_c.is_finite() {
            return Err(trip(Limit::NonFinite, 0.0));
        }
        if x_c.abs() > self.s.command_mm {
            return Err(trip(Limit::Command, self.s.command_mm));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn envelope() -> Envelope {
        Envelope::new(&EnvelopeSection::default(), 4096.0)
    }

    fn at(x_p: f64, f_m: f64) -> Measurement {
        Measurement {
            x_p,
            x_e: 0.0,
            v_e: 0.0,
            f_m,
        }
    }

    #[test]
    fn each_envelope_limit_trips_and_names_itself() {
        let s = EnvelopeSection::default();
        let mut e = envelope();
        assert!(e.check_measurement(0, &at(1.0, 1.0)).is_ok());
        let t = e
            .check_measurement(1, &at(1.0, s.force_kn + 0.1))
            .unwrap_err();
        assert_eq!((t.limit, t.tick), (Limit::Force, 1));
        // A jump of 1 mm in one tick is 4096 mm/s.
        let t = e.check_measurement(2, &at(2.0, 0.0)).unwrap_err();
        assert_eq!(t.limit, Limit::Velocity);
        let mut e = envelope();
        let t = e
            .check_measurement(0, &at(s.stroke_mm + 0.5, 0.0))
            .unwrap_err();
        assert_eq!(t.limit, Limit::Stroke);
        assert!(t.to_string().contains("piston stroke"), "{t}");
        let m = Measurement {
            x_e: s.specimen_mm * 2.0,
            ..Default::default()
        };
        assert_eq!(
            envelope().check_measurement(0, &m).unwrap_err().limit,
            Limit::Specimen
        );
        let m = Measurement {
            f_m: f64::NAN,
            ..Default::default()
        };
        assert_eq!(
            envelope().check_measurement(0, &m).unwrap_err().limit,
            Limit::NonFinite
        );
        assert_eq!(
            e.check_command(5, s.command_mm * 1.01).unwrap_err().limit,
            Limit::Command
        );
        assert!(e.check_command(5, s.command_mm * 0.99).is_ok());
    }
}
