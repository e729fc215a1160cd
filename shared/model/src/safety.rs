//! Safety: the test's state machine, the rig envelope, the online health checks and the ramp to a
//! safe hold. One implementation for the offline test and the three daemons.
//!
//! ```text
//!  Idle ──arm──▶ Armed ──start barrier──▶ RampIn ──tick 0──▶ Running ──last tick / stop──▶ RampOut ──▶ Done
//!                                                              │
//!                                        envelope or health trip, peer failure, overrun abort
//!                                                              ▼
//!                                                            Abort ──ramp held──▶ Latched
//! ```
//!
//! - Idle: the process is up, the config loaded. Armed: the rig is armed and at rest.
//! - RampIn: the ring warms up (probe rounds); the rig holds its rest position, no command reaches it.
//! - Running: one command per tick. RampOut: after the last tick or a stop request (Ctrl-C, SIGTERM),
//!   the command ramps from the last one to the piston's measured position and is held there.
//! - Abort: a latched fault (the rig left its envelope, a health check tripped, a peer failed): the same
//!   ramp to a safe hold, then Latched — final; only a new test clears it. Done is the clean end.

use crate::config::{EnvelopeSection, HealthSection};
use crate::rig::Measurement;

/// The state of a test, as every daemon reports it.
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
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
#[repr(u32)]
pub enum TestState {
    /// Started, config loaded.
    #[default]
    Idle = 0,
    /// Rig armed, at rest.
    Armed = 1,
    /// The ring warms up; the rig holds.
    RampIn = 2,
    /// Ticking.
    Running = 3,
    /// Ramping to a hold after a clean end or a stop request.
    RampOut = 4,
    /// Ramping to a safe hold after a latched fault.
    Abort = 5,
    /// Ended cleanly.
    Done = 6,
    /// Ended on a latched fault.
    Latched = 7,
}

impl TestState {
    /// Decodes a state code (unknown codes read as Latched: the safe assumption).
    pub fn from_code(c: u32) -> Self {
        match c {
            0 => TestState::Idle,
            1 => TestState::Armed,
            2 => TestState::RampIn,
            3 => TestState::Running,
            4 => TestState::RampOut,
            5 => TestState::Abort,
            6 => TestState::Done,
            _ => TestState::Latched,
        }
    }

    /// The name in telemetry and summaries.
    pub fn name(self) -> &'static str {
        self.into()
    }
}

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

/// Two sums over the last `n` ticks, updated in O(1) from a preallocated ring.
#[derive(Debug, Clone)]
struct Window {
    values: Vec<[f64; 2]>,
    sums: [f64; 2],
    next: usize,
    full: bool,
}

impl Window {
    fn new(n: usize) -> Self {
        Window {
            values: vec![[0.0; 2]; n.max(1)],
            sums: [0.0; 2],
            next: 0,
            full: false,
        }
    }

    #[inline]
    fn push(&mut self, v: [f64; 2]) {
        let old = self.values[self.next];
        for ((sum, x), o) in self.sums.iter_mut().zip(&v).zip(&old) {
            *sum += x - o;
        }
        self.values[self.next] = v;
        self.next += 1;
        if self.next == self.values.len() {
            self.next = 0;
            self.full = true;
            // Re-sum once per window, so rounding does not accumulate over a long test.
            self.sums = [0.0; 2];
            for v in &self.values {
                for (sum, x) in self.sums.iter_mut().zip(v) {
                    *sum += x;
                }
            }
        }
    }
}

/// The online health checks the controller runs every tick; each can be switched off.
#[derive(Debug, Clone)]
pub struct Health {
    s: HealthSection,
    a_ini: [f64; 4],
    j2: Window,
    ti: Window,
    last: Option<(f64, f64)>,
}

impl Health {
    /// The checks of a section at tick rate `fs_hz`; `a_ini` is what AMBC parameter growth is measured
    /// against.
    pub fn new(s: &HealthSection, fs_hz: f64, a_ini: [f64; 4]) -> Self {
        let n = (s.window_s * fs_hz).round().max(1.0) as usize;
        Health {
            s: s.clone(),
            a_ini,
            j2: Window::new(n),
            ti: Window::new(n),
            last: None,
        }
    }

    /// The running J2 over the window, %, once the window is full and the target moves enough.
    pub fn running_j2_pct(&self) -> Option<f64> {
        let [err2, target2] = self.j2.sums;
        (self.j2.full && self.target_moves()).then(|| 100.0 * (err2 / target2).sqrt())
    }

    /// The normalised tracking indicator over the window, in [-1, 1]: the signed area of the loop of
    /// measured against target force over the total area swept; negative when the measured force lags
    /// the target (the rig then feeds energy into the hybrid structure).
    pub fn tracking_indicator(&self) -> Option<f64> {
        let [area, swept] = self.ti.sums;
        (self.ti.full && swept > 0.0 && self.target_moves()).then(|| area / swept)
    }

    /// Whether the rms of x_t over the window reaches `min_rms_mm` (below it, noise only).
    fn target_moves(&self) -> bool {
        let n = self.j2.values.len() as f64;
        (self.j2.sums[1] / n).sqrt() >= self.s.min_rms_mm
    }

    /// One tick: target and measured displacement [x_t, x_p], target and measured force [f_t, f_m],
    /// the compensator's parameters A (their growth is checked only for an adaptive compensator).
    #[inline]
    pub fn step(
        &mut self,
        k: u64,
        [x_t, x_p]: [f64; 2],
        [f_t, f_m]: [f64; 2],
        a: &[f64; 4],
        adaptive: bool,
    ) -> Result<(), Trip> {
        let trip = |limit, value, bound| Trip {
            limit,
            tick: k,
            value,
            bound,
        };
        if adaptive && self.s.ambc_growth > 0.0 {
            for (ai, a0) in a.iter().zip(&self.a_ini) {
                let growth = ai.abs() / a0.abs().max(f64::MIN_POSITIVE);
                if !growth.is_finite() || growth > self.s.ambc_growth {
                    return Err(trip(Limit::AmbcParameters, growth, self.s.ambc_growth));
                }
            }
        }
        self.j2.push([(x_p - x_t).powi(2), x_t * x_t]);
        if let Some((ft0, fm0)) = self.last {
            let (dt, dm) = (f_t - ft0, f_m - fm0);
            self.ti
                .push([f_m * dt - f_t * dm, (f_m * dt).abs() + (f_t * dm).abs()]);
        }
        self.last = Some((f_t, f_m));
        if self.s.running_j2_pct > 0.0
            && let Some(j2) = self.running_j2_pct()
            && j2 > self.s.running_j2_pct
        {
            return Err(trip(Limit::RunningJ2, j2, self.s.running_j2_pct));
        }
        if self.s.tracking_indicator_min < 0.0
            && let Some(ti) = self.tracking_indicator()
            && ti < self.s.tracking_indicator_min
        {
            return Err(trip(
                Limit::TrackingIndicator,
                ti,
                self.s.tracking_indicator_min,
            ));
        }
        Ok(())
    }
}

/// A linear ramp of the command from where it is to a hold position, then the hold.
#[derive(Debug, Clone, Copy)]
pub struct Ramp {
    from: f64,
    to: f64,
    ticks: u64,
    k: u64,
}

impl Ramp {
    /// From the last command `from` to the hold `to` over `ticks` ticks.
    pub fn new(from: f64, to: f64, ticks: u64) -> Self {
        Ramp {
            from,
            to,
            ticks: ticks.max(1),
            k: 0,
        }
    }

    /// The next command, and whether the ramp has reached the hold.
    #[inline]
    pub fn step(&mut self) -> (f64, bool) {
        self.k = (self.k + 1).min(self.ticks);
        let s = self.k as f64 / self.ticks as f64;
        (self.from + (self.to - self.from) * s, self.k == self.ticks)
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

    fn health(s: HealthSection) -> Health {
        Health::new(&s, 4096.0, [1.0, 0.02, 8e-5, 2e-7])
    }

    #[test]
    fn running_j2_trips_on_poor_tracking_and_not_on_good() {
        let s = HealthSection {
            running_j2_pct: 20.0,
            ..HealthSection::default()
        };
        let a = [1.0, 0.02, 8e-5, 2e-7];
        let mut h = health(s.clone());
        for k in 0..4096 * 3 {
            let x = (k as f64 * 0.01).sin();
            h.step(k, [x, 0.99 * x], [x, x], &a, true).unwrap();
        }
        assert!((h.running_j2_pct().unwrap() - 1.0).abs() < 0.01);
        let mut h = health(s);
        let tripped = (0..4096 * 3).find_map(|k| {
            let x = (k as f64 * 0.01).sin();
            h.step(k, [x, 0.5 * x], [x, x], &a, true).err()
        });
        assert_eq!(tripped.unwrap().limit, Limit::RunningJ2);
    }

    #[test]
    fn tracking_indicator_is_negative_for_a_lagging_force_and_trips() {
        let s = HealthSection {
            tracking_indicator_min: -0.3,
            ..HealthSection::default()
        };
        let a = [1.0, 0.02, 8e-5, 2e-7];
        let w = 2.0 * std::f64::consts::PI * 2.0 / 4096.0;
        let mut lead = health(s.clone());
        for k in 0..4096 * 2 {
            let t = k as f64 * w;
            lead.step(k, [t.sin(); 2], [t.sin(), (t + 0.1).sin()], &a, false)
                .unwrap();
        }
        assert!(lead.tracking_indicator().unwrap() > 0.0);
        let mut lag = health(s);
        let tripped = (0..4096 * 2).find_map(|k| {
            let t = k as f64 * w;
            lag.step(k, [t.sin(); 2], [t.sin(), (t - 0.8).sin()], &a, false)
                .err()
        });
        assert_eq!(tripped.unwrap().limit, Limit::TrackingIndicator);
    }

    #[test]
    fn ambc_growth_trips_only_for_an_adaptive_compensator() {
        let mut h = health(HealthSection::default());
        let grown = [1.0, 0.02 * 100.0, 8e-5, 2e-7];
        assert!(h.step(0, [0.0; 2], [0.0; 2], &grown, false).is_ok());
        let t = h.step(1, [0.0; 2], [0.0; 2], &grown, true).unwrap_err();
        assert_eq!(t.limit, Limit::AmbcParameters);
    }

    #[test]
    fn ramp_reaches_the_hold_and_stays() {
        let mut r = Ramp::new(2.0, 1.0, 4);
        let steps: Vec<(f64, bool)> = (0..6).map(|_| r.step()).collect();
        assert_eq!(steps[0], (1.75, false));
        assert_eq!(steps[3], (1.0, true));
        assert_eq!(steps[5], (1.0, true));
    }

    #[test]
    fn states_round_trip_through_their_codes() {
        for s in [
            TestState::Idle,
            TestState::Armed,
            TestState::RampIn,
            TestState::Running,
            TestState::RampOut,
            TestState::Abort,
            TestState::Done,
            TestState::Latched,
        ] {
            assert_eq!(TestState::from_code(s as u32), s);
        }
        assert_eq!(TestState::from_code(99), TestState::Latched);
    }
}
