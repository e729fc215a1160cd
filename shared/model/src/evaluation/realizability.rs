//! Whether a run's commands could drive a real rig: the converter's range, the command's activity
//! and the actuator's force capacity, accumulated tick by tick (constant memory, any test length).
//!
//! The RTHS benchmark calls a controller not realizable when its commands leave the D/A converter's
//! range. The verdict here: realizable when every command is finite and within ±range (so the
//! converter never clips) and the measured actuator force stays within the actuator's capacity.
//! The activity, rms(x_c - x_t), says how hard the compensator works beyond the target itself; it
//! includes the lead the plant needs (|1/G| - 1 is 0.34 at the structure's 8 Hz), so it does not
//! vanish while the structure still rings. The chatter, the rms of the command's second difference
//! x_c[k] - 2·x_c[k-1] + x_c[k-2], is what a servo-valve amplifier sees of noise and spikes: a smooth
//! 8 Hz command of 4 mm has 6e-4 mm of it, white noise of rms σ has √6·σ.

use crate::config::RealizabilitySection;
use serde::{Deserialize, Serialize};

/// The verdict and the figures behind it, as the summary holds them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealizabilityReport {
    /// Whether the commands fit the converter and the force the actuator.
    pub realizable: bool,
    /// Why (or why not), one line.
    pub reason: String,
    /// The converter's range ±, mm.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub converter_range_mm: f64,
    /// Peak |x_c|, mm.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub peak_x_c_mm: f64,
    /// Peak |x_t|, mm.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub peak_x_t_mm: f64,
    /// Ticks whose command lay beyond the range (the converter clipped them), or was not finite.
    pub clipped_ticks: u64,
    /// rms of x_c - x_t over the run, mm.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub activity_rms_mm: f64,
    /// Start of the quiet tail, s.
    pub quiet_tail_from_s: Option<f64>,
    /// rms of x_c - x_t over the quiet tail, mm (none without a tail or when the run ended before it).
    pub quiet_tail_activity_rms_mm: Option<f64>,
    /// rms of x_t over the quiet tail, mm: where the structure still rings, a command that tracks
    /// it differs from it by the rig's |1/G - 1| times this.
    #[serde(default)]
    pub quiet_tail_target_rms_mm: Option<f64>,
    /// rms of the command's second difference over the run, mm.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub chatter_rms_mm: f64,
    /// rms of the command's second difference over the quiet tail, mm.
    pub quiet_tail_chatter_rms_mm: Option<f64>,
    /// Peak |f_m|, the measured actuator force, kN.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub peak_force_kn: f64,
    /// The actuator's capacity, kN.
    #[serde(deserialize_with = "crate::evaluation::f64_or_nan")]
    pub actuator_capacity_kn: f64,
}

impl RealizabilityReport {
    /// The verdict of a run that stopped before its end: not realizable whatever its commands so far.
    pub fn stopped(mut self, status: &str) -> Self {
        if self.realizable {
            self.realizable = false;
            self.reason = format!("the run stopped before its end ({status})");
        }
        self
    }
}

/// The realizability check, fed one tick at a time.
#[derive(Debug, Clone)]
pub struct Realizability {
    range: f64,
    capacity: f64,
    tail_from_s: Option<f64>,
    tail_from_tick: u64,
    peak_x_c: f64,
    peak_x_t: f64,
    peak_force: f64,
    clipped: u64,
    sum_sq: f64,
    n: u64,
    tail_sum_sq: f64,
    tail_target_sum_sq: f64,
    tail_n: u64,
    past: [f64; 2],
    chatter_sum_sq: f64,
    tail_chatter_sum_sq: f64,
}

impl Realizability {
    /// The check against a converter of ±`range_mm` at tick rate `fs_hz`.
    pub fn new(s: &RealizabilitySection, range_mm: f64, fs_hz: f64) -> Self {
        Realizability {
            range: range_mm,
            capacity: s.actuator_capacity_kn,
            tail_from_s: s.quiet_tail_from_s,
            tail_from_tick: s
                .quiet_tail_from_s
                .map_or(u64::MAX, |t| (t * fs_hz).ceil() as u64),
            peak_x_c: 0.0,
            peak_x_t: 0.0,
            peak_force: 0.0,
            clipped: 0,
            sum_sq: 0.0,
            n: 0,
            tail_sum_sq: 0.0,
            tail_target_sum_sq: 0.0,
            tail_n: 0,
            past: [0.0; 2],
            chatter_sum_sq: 0.0,
            tail_chatter_sum_sq: 0.0,
        }
    }

    /// The check of a config: its D/A range (whether or not the stage is simulated) and its section.
    pub fn of(c: &crate::config::Config) -> Self {
        Realizability::new(&c.realizability, c.sensors.dac.range_mm, c.test.fs_hz)
    }

    /// Tick `k`: the command `x_c`, the target `x_t` (mm) and the measured force `f_m` (kN).
    #[inline]
    pub fn push(&mut self, k: u64, x_c: f64, x_t: f64, f_m: f64) {
        // A non-finite command counts as clipped and poisons the peak.
        if !x_c.is_finite() || x_c.abs() > self.range {
            self.clipped += 1;
        }
        self.peak_x_c = if x_c.is_finite() {
            self.peak_x_c.max(x_c.abs())
        } else {
            f64::INFINITY
        };
        self.peak_x_t = self.peak_x_t.max(x_t.abs());
        if f_m.is_finite() {
            self.peak_force = self.peak_force.max(f_m.abs());
        }
        let d = x_c - x_t;
        // The commands before the test are the rest position 0, as the rig's are.
        let c2 = x_c - 2.0 * self.past[0] + self.past[1];
        self.past = [x_c, self.past[0]];
        self.sum_sq += d * d;
        self.chatter_sum_sq += c2 * c2;
        self.n += 1;
        if k >= self.tail_from_tick {
            self.tail_sum_sq += d * d;
            self.tail_target_sum_sq += x_t * x_t;
            self.tail_chatter_sum_sq += c2 * c2;
            self.tail_n += 1;
        }
    }

    /// The verdict so far.
    pub fn report(&self) -> RealizabilityReport {
        let rms = |s: f64, n: u64| if n > 0 { (s / n as f64).sqrt() } else { 0.0 };
        let mut why = Vec::new();
        if self.clipped > 0 {
            why.push(format!(
                "{} ticks of x_c beyond the converter's ±{} mm (peak {:.3} mm)",
                self.clipped, self.range, self.peak_x_c
            ));
        }
        if self.peak_force > self.capacity {
            why.push(format!(
                "actuator force {:.3} kN beyond its {} kN capacity",
                self.peak_force, self.capacity
            ));
        }
        let realizable = why.is_empty();
        let reason = if realizable {
            format!(
                "every command within ±{} mm (peak {:.3} mm), force within {} kN (peak {:.3} kN)",
                self.range, self.peak_x_c, self.capacity, self.peak_force
            )
        } else {
            why.join("; ")
        };
        RealizabilityReport {
            realizable,
            reason,
            converter_range_mm: self.range,
            peak_x_c_mm: self.peak_x_c,
            peak_x_t_mm: self.peak_x_t,
            clipped_ticks: self.clipped,
            activity_rms_mm: rms(self.sum_sq, self.n),
            quiet_tail_from_s: self.tail_from_s,
            quiet_tail_activity_rms_mm: (self.tail_n > 0)
                .then(|| rms(self.tail_sum_sq, self.tail_n)),
            quiet_tail_target_rms_mm: (self.tail_n > 0)
                .then(|| rms(self.tail_target_sum_sq, self.tail_n)),
            chatter_rms_mm: rms(self.chatter_sum_sq, self.n),
            quiet_tail_chatter_rms_mm: (self.tail_n > 0)
                .then(|| rms(self.tail_chatter_sum_sq, self.tail_n)),
            peak_force_kn: self.peak_force,
            actuator_capacity_kn: self.capacity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(tail: Option<f64>) -> Realizability {
        Realizability::new(
            &RealizabilitySection {
                quiet_tail_from_s: tail,
                actuator_capacity_kn: 8.9,
            },
            3.8,
            10.0,
        )
    }

    #[test]
    fn commands_within_range_are_realizable_and_activity_is_the_rms_difference() {
        let mut r = check(Some(1.0));
        // 2 s at 10 Hz: x_c - x_t = 0.3 for the first second, 0.1 for the second (the tail).
        for k in 0..20 {
            let d = if k < 10 { 0.3 } else { 0.1 };
            r.push(k, 1.0 + d, 1.0, 2.0);
        }
        let rep = r.report();
        assert!(rep.realizable, "{}", rep.reason);
        assert_eq!(rep.clipped_ticks, 0);
        assert!((rep.activity_rms_mm - ((0.09 + 0.01) / 2.0f64).sqrt()).abs() < 1e-12);
        assert!((rep.quiet_tail_activity_rms_mm.unwrap() - 0.1).abs() < 1e-12);
        assert!((rep.peak_x_c_mm - 1.3).abs() < 1e-12 && rep.peak_force_kn == 2.0);
    }

    #[test]
    fn a_command_beyond_the_range_or_not_finite_is_not_realizable() {
        let mut r = check(None);
        r.push(0, 3.8, 0.0, 0.0); // exactly at the range: the converter still takes it
        assert!(r.report().realizable);
        r.push(1, -3.9, 0.0, 0.0);
        let rep = r.report();
        assert!(!rep.realizable && rep.clipped_ticks == 1, "{rep:?}");
        assert!(rep.reason.contains("±3.8") && rep.quiet_tail_activity_rms_mm.is_none());
        r.push(2, f64::NAN, 0.0, 0.0);
        assert_eq!(r.report().clipped_ticks, 2);
    }

    #[test]
    fn chatter_is_zero_for_a_ramp_and_sqrt6_sigma_for_white_noise() {
        let mut r = check(Some(0.0));
        for k in 0..100 {
            r.push(k, 0.01 * k as f64, 0.0, 0.0); // a ramp from rest: one kink at its start
        }
        let one_kink = (0.01f64.powi(2) / 100.0).sqrt();
        assert!((r.report().chatter_rms_mm - one_kink).abs() < 1e-12);
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut r = check(Some(0.0));
        for k in 0..200_000 {
            let x: f64 = StandardNormal.sample(&mut rng);
            r.push(k, 0.1 * x, 0.0, 0.0);
        }
        let c = r.report().quiet_tail_chatter_rms_mm.unwrap();
        assert!((c / (0.1 * 6f64.sqrt()) - 1.0).abs() < 0.01, "{c}");
    }

    #[test]
    fn a_run_that_stopped_is_not_realizable_whatever_its_commands() {
        let mut r = check(None);
        r.push(0, 1.0, 1.0, 0.0);
        let rep = r.report().stopped("envelope-trip");
        assert!(
            !rep.realizable && rep.reason.contains("envelope-trip"),
            "{rep:?}"
        );
        // A verdict that was already negative keeps its own reason.
        r.push(1, 5.0, 0.0, 0.0);
        let rep = r.report().stopped("envelope-trip");
        assert!(rep.reason.contains("beyond the converter"), "{rep:?}");
    }

    #[test]
    fn force_beyond_capacity_is_not_realizable() {
        let mut r = check(None);
        r.push(0, 0.0, 0.0, -9.0);
        let rep = r.report();
        assert!(!rep.realizable && rep.reason.contains("8.9 kN"), "{rep:?}");
    }

    #[test]
    fn bad_settings_are_rejected_naming_the_key() {
        let s = RealizabilitySection {
            quiet_tail_from_s: Some(-1.0),
            actuator_capacity_kn: 8.9,
        };
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .contains("quiet_tail_from_s")
        );
        let s = RealizabilitySection {
            quiet_tail_from_s: None,
            actuator_capacity_kn: 0.0,
        };
        assert!(s.validate().unwrap_err().to_string().contains("capacity"));
    }
}
