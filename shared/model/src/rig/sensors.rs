//! Sensor noise (seeded band-limited white noise, one stream per channel) and the command's D/A stage.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The measurement channels, each with its own noise stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Load cell on the spring, kN.
    LoadCell = 0,
    /// Piston displacement transducer, mm.
    Piston = 1,
    /// Specimen displacement transducer, mm.
    Specimen = 2,
    /// Specimen velocity, mm/s.
    SpecimenVelocity = 3,
}

/// Band-limited white noise as Simulink's block makes it: a Gaussian sample per tick, held over the
/// tick, with variance P/dt for a noise power P.
#[derive(Debug, Clone)]
pub struct WhiteNoise {
    rng: ChaCha8Rng,
    rms: f64,
}

impl WhiteNoise {
    /// The stream of `channel` under `seed`, for noise power `power` sampled every `dt`.
    pub fn new(seed: u64, channel: Channel, power: f64, dt: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(channel as u64);
        WhiteNoise {
            rng,
            rms: (power / dt).sqrt(),
        }
    }

    /// The rms value of the samples.
    pub fn rms(&self) -> f64 {
        self.rms
    }

    /// The next sample; a silent channel draws nothing.
    #[inline]
    pub fn sample(&mut self) -> f64 {
        if self.rms == 0.0 {
            return 0.0;
        }
        let z: f64 = StandardNormal.sample(&mut self.rng);
        self.rms * z
    }
}

/// A rig's four noisy sensors, with the config's noise powers and seed.
#[derive(Debug, Clone)]
pub struct Sensors {
    load_cell: WhiteNoise,
    piston: WhiteNoise,
    specimen: WhiteNoise,
    specimen_velocity: WhiteNoise,
}

impl Sensors {
    /// The sensors of a config.
    pub fn new(c: &crate::config::Config) -> Self {
        let (seed, dt, n) = (c.test.seed, c.dt(), &c.sensors);
        let channel = |ch, p: f64| WhiteNoise::new(seed, ch, p, dt);
        Sensors {
            load_cell: channel(Channel::LoadCell, n.load_cell_noise_power_kn2_s),
            piston: channel(Channel::Piston, n.piston_noise_power_mm2_s),
            specimen: channel(Channel::Specimen, n.specimen_noise_power_mm2_s),
            specimen_velocity: channel(
                Channel::SpecimenVelocity,
                n.specimen_velocity_noise_power_mm2_per_s,
            ),
        }
    }

    /// Reads the true piston and specimen displacements, specimen velocity and spring force (one
    /// noise sample per channel, always in this order, so the streams stay reproducible).
    #[inline]
    pub fn read(&mut self, x_p: f64, x_e: f64, v_e: f64, force: f64) -> crate::rig::Measurement {
        crate::rig::Measurement {
            x_p: x_p + self.piston.sample(),
            x_e: x_e + self.specimen.sample(),
            v_e: v_e + self.specimen_velocity.sample(),
            f_m: force + self.load_cell.sample(),
        }
    }
}

/// Saturation at ±range and quantisation to a grid of 2^bits levels over the range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dac {
    range: f64,
    lsb: f64,
}

impl Dac {
    /// The converter a `[sensors.dac]` section describes.
    pub fn of_section(s: &crate::config::DacSection) -> Self {
        match s.quantum_mm {
            Some(q) => Dac::with_quantum(s.range_mm, q),
            None => Dac::new(s.range_mm, s.bits),
        }
    }

    /// A converter over ±`range` with `bits` of resolution.
    pub fn new(range: f64, bits: u32) -> Self {
        Dac {
            range,
            lsb: 2.0 * range / 2f64.powi(bits as i32),
        }
    }

    /// A converter over ±`range` quantising to steps of `quantum`.
    pub fn with_quantum(range: f64, quantum: f64) -> Self {
        Dac {
            range,
            lsb: quantum,
        }
    }

    /// The quantisation step.
    pub fn quantum(&self) -> f64 {
        self.lsb
    }

    /// The value the converter puts out for `x`.
    #[inline]
    pub fn convert(&self, x: f64) -> f64 {
        ((x.clamp(-self.range, self.range) / self.lsb).round() * self.lsb)
            .clamp(-self.range, self.range)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_the_rms_of_its_power_and_streams_are_independent() {
        let dt = 1.0 / 4096.0;
        let mut a = WhiteNoise::new(0, Channel::LoadCell, 1.16e-9, dt);
        assert!((a.rms() - 2.18e-3).abs() < 1e-5);
        let mut b = WhiteNoise::new(0, Channel::Piston, 1.16e-9, dt);
        let n = 200_000;
        let (mut ss, mut sab) = (0.0, 0.0);
        for _ in 0..n {
            let (x, y) = (a.sample(), b.sample());
            ss += x * x;
            sab += x * y;
        }
        let rms = (ss / n as f64).sqrt();
        assert!((rms / a.rms() - 1.0).abs() < 0.01, "{rms}");
        let corr = sab / ss;
        assert!(corr.abs() < 0.01, "channels correlate: {corr}");
    }

    #[test]
    fn same_seed_same_noise_other_seed_other_noise() {
        let dt = 1.0 / 4096.0;
        let draw = |seed| {
            let mut w = WhiteNoise::new(seed, Channel::Specimen, 1.0, dt);
            (0..8).map(|_| w.sample()).collect::<Vec<_>>()
        };
        assert_eq!(draw(7), draw(7));
        assert_ne!(draw(7), draw(8));
    }

    #[test]
    fn dac_saturates_and_quantises() {
        let d = Dac::new(3.8, 18);
        let lsb = 7.6 / 262144.0;
        assert_eq!(d.convert(10.0), 3.8);
        assert_eq!(d.convert(-10.0), -3.8);
        let x = 0.123456789;
        assert!((d.convert(x) - x).abs() <= lsb / 2.0 + 1e-15);
        assert!(((d.convert(x) / lsb).round() - d.convert(x) / lsb).abs() < 1e-6);
    }
}
