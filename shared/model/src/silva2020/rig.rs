//! The rigs of a displacement-based test (docs/model.md §8): the RTHS benchmark's plant (servo-valve,
//! actuator with CSI, force capacity, specimen; [`crate::silva2020::DisplacementPlant`]) behind its
//! sensors and converters, and the perfect displacement rig (the specimen at the command exactly).
//!
//! There is no spring: the actuator drives the specimen directly, so the piston and the specimen move
//! together. A [`Measurement`] carries the one displacement transducer's reading x_m (after its A/D)
//! as both `x_p` and `x_e`, the specimen's velocity (noise from the velocity channel, none by
//! default; the benchmark measures none and the numerical substructure does not use it) as `v_e`, and
//! the force transducer's reading of the actuator force on the specimen as `f_m`.

use crate::config::Config;
use crate::hysteresis::BoucWen;
use crate::rig::sensors::{Dac, Sensors};
use crate::rig::{Command, Measurement, Reading, Rig, RigFault};
use crate::silva2020::{DisplacementPlant, PlantParameters, Specimen};

impl PlantParameters {
    /// The benchmark plant a config describes: `[actuator]` (its piston mass unused: no spring),
    /// the true `[specimen]`, and `[realizability] actuator_capacity_kn` as the force limit.
    pub fn of_config(c: &Config) -> Self {
        let (a, s) = (&c.actuator, &c.specimen);
        PlantParameters {
            a1_beta0: a.a1_beta0,
            a2_kn_per_mm: a.a2_kn_s_per_mm,
            a3_per_s: a.a3_per_s,
            beta1_per_s: a.beta1_per_s,
            beta2_per_s2: a.beta2_per_s2,
            specimen: Specimen {
                mass_kn_s2_per_mm: s.mass_kn_s2_per_mm,
                damping_kn_s_per_mm: s.damping_kn_s_per_mm,
                stiffness_kn_per_mm: s.stiffness_kn_per_mm,
            },
            force_limit_kn: c.realizability.actuator_capacity_kn,
            gain: PlantParameters::nominal().gain,
        }
    }
}

/// One displacement transducer read as the measurement of a spring-less rig; `hysteresis`: a
/// hysteretic specimen's restoring force and z (NaN for a linear one, as before).
#[inline]
fn read(
    sensors: &mut Sensors,
    adc: Option<&Dac>,
    [x, v, force]: [f64; 3],
    hysteresis: Option<(f64, f64)>,
) -> Reading {
    let (f_r, z) = hysteresis.unwrap_or((f64::NAN, f64::NAN));
    // One noise sample per channel in the usual order; the piston channel's is not used.
    let m = sensors.read(x, x, v, force);
    let x_m = adc.map_or(m.x_e, |a| a.convert(m.x_e));
    Reading {
        measurement: Measurement {
            x_p: x_m,
            x_e: x_m,
            v_e: m.v_e,
            f_m: m.f_m,
        },
        f_true: force,
        f_r,
        z,
    }
}

fn refuse_non_finite(command: &Command) -> Result<(), RigFault> {
    if command.x_c.is_finite() {
        Ok(())
    } else {
        Err(RigFault::Tripped(format!(
            "command {} mm at tick {}",
            command.x_c, command.tick
        )))
    }
}

/// The benchmark's plant in the rig: the command through the D/A, the displacement through the A/D
/// (both `[sensors.dac]` when enabled), the force and displacement transducers' noise.
#[derive(Debug, Clone)]
pub struct BenchmarkRig {
    plant: DisplacementPlant,
    sensors: Sensors,
    converter: Option<Dac>,
}

impl BenchmarkRig {
    /// The benchmark rig of a config at rest.
    pub fn new(c: &Config) -> Self {
        Self::of_plant(c, &PlantParameters::of_config(c))
    }

    /// The rig of the plant `p` with a config's sensors, converters and integrator; a hysteretic
    /// `[specimen]` carries its law on the plant's specimen stiffness.
    pub fn of_plant(c: &Config, p: &PlantParameters) -> Self {
        let law = c
            .specimen
            .hysteretic()
            .map(|h| BoucWen::new(p.specimen.stiffness_kn_per_mm, h));
        BenchmarkRig {
            plant: DisplacementPlant::with_law(p, c.dt(), c.test.integrator, law),
            sensors: Sensors::new(c),
            converter: c
                .sensors
                .dac
                .enabled
                .then(|| Dac::of_section(&c.sensors.dac)),
        }
    }
}

impl BenchmarkRig {
    /// The rig as a linear block over inputs [x_c, f_t] (below the force limit, converters and noise
    /// left out), outputs the measurement [x_p, x_e, ẋ_e, f_m].
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        self.plant
            .linear()
            .outputs_as(&nalgebra::DMatrix::from_row_slice(
                4,
                3,
                &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            ))
            .inputs_as(&nalgebra::DMatrix::from_row_slice(1, 2, &[1.0, 0.0]))
    }
}

impl Rig for BenchmarkRig {
    fn name(&self) -> &'static str {
        "benchmark"
    }

    fn arm(&mut self) -> Result<(), RigFault> {
        Ok(())
    }

    #[inline]
    fn measure(&mut self, _tick: u64) -> Result<Reading, RigFault> {
        let o = self.plant.output();
        Ok(read(
            &mut self.sensors,
            self.converter.as_ref(),
            [o.x_mm, o.v_mm_per_s, o.force_kn],
            self.plant.hysteresis(),
        ))
    }

    #[inline]
    fn apply(&mut self, command: &Command) -> Result<(), RigFault> {
        refuse_non_finite(command)?;
        let u = self
            .converter
            .as_ref()
            .map_or(command.x_c, |d| d.convert(command.x_c));
        self.plant.tick(u);
        Ok(())
    }

    fn disarm(&mut self) {}
}

/// The perfect displacement rig: the specimen sits exactly at the last command, no actuator
/// dynamics, no delay but the tick's hold; its force is the true specimen's
/// me·ẍ + ce·ẋ + ke·x with ẋ, ẍ the backward differences of the commands. What remains of J4 is
/// the partition's coupling error alone.
#[derive(Debug, Clone)]
pub struct IdealDisplacementRig {
    specimen: [f64; 3],
    /// The last three commands applied, newest first.
    x: [f64; 3],
    dt: f64,
    sensors: Sensors,
}

impl IdealDisplacementRig {
    /// The ideal rig of a config at rest (its true specimen, its sensor noise and seed).
    pub fn new(c: &Config) -> Self {
        let s = &c.specimen;
        IdealDisplacementRig {
            specimen: [
                s.mass_kn_s2_per_mm,
                s.damping_kn_s_per_mm,
                s.stiffness_kn_per_mm,
            ],
            x: [0.0; 3],
            dt: c.dt(),
            sensors: Sensors::new(c),
        }
    }
}

impl IdealDisplacementRig {
    /// The rig as a linear block over inputs [x_c, f_t]: state the last three commands, outputs the
    /// measurement [x_p, x_e, ẋ_e, f_m] (noise left out).
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        use nalgebra::DMatrix;
        let h = 1.0 / self.dt;
        let [me, ce, ke] = self.specimen;
        let phi = DMatrix::from_row_slice(3, 3, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let gamma = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let force = [
            me * h * h + ce * h + ke,
            -2.0 * me * h * h - ce * h,
            me * h * h,
        ];
        #[rustfmt::skip]
        let c = DMatrix::from_row_slice(4, 3, &[
            1.0, 0.0, 0.0,
            1.0, 0.0, 0.0,
            h, -h, 0.0,
            force[0], force[1], force[2],
        ]);
        crate::numerics::block::LinearBlock::new(phi, gamma, c, DMatrix::zeros(4, 2))
    }
}

impl Rig for IdealDisplacementRig {
    fn name(&self) -> &'static str {
        "ideal"
    }

    fn arm(&mut self) -> Result<(), RigFault> {
        Ok(())
    }

    #[inline]
    fn measure(&mut self, _tick: u64) -> Result<Reading, RigFault> {
        let [x0, x1, x2] = self.x;
        let v = (x0 - x1) / self.dt;
        let a = (x0 - 2.0 * x1 + x2) / (self.dt * self.dt);
        let [me, ce, ke] = self.specimen;
        Ok(read(
            &mut self.sensors,
            None,
            [x0, v, me * a + ce * v + ke * x0],
            None,
        ))
    }

    #[inline]
    fn apply(&mut self, command: &Command) -> Result<(), RigFault> {
        refuse_non_finite(command)?;
        self.x = [command.x_c, self.x[0], self.x[1]];
        Ok(())
    }

    fn disarm(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::ReferenceSimulation;

    fn config(name: &str) -> Config {
        let path = format!("{}/../../configs/{name}", env!("CARGO_MANIFEST_DIR"));
        Config::load(std::path::Path::new(&path)).expect("a shipped config")
    }

    #[test]
    fn the_hysteretic_benchmark_carries_the_law_in_the_plant_and_in_the_reference() {
        let c = config("benchmark-hysteretic.toml");
        assert!(c.partition.is_displacement());
        let mut rig = BenchmarkRig::new(&c);
        let mut reference = ReferenceSimulation::of_config(&c);
        let (mut z_rig, mut z_ref) = (0.0f64, 0.0f64);
        for k in 0..2 * 4096u64 {
            let t = k as f64 / c.test.fs_hz;
            // 3 mm at 1 Hz, the reference under a ground motion of the same period.
            let w = 2.0 * std::f64::consts::PI;
            let r = rig.measure(k).expect("a reading");
            assert!(r.f_r.is_finite() && r.z.is_finite(), "tick {k}");
            z_rig = z_rig.max(r.z.abs());
            rig.apply(&Command {
                tick: k,
                x_c: 3.0 * (w * t).sin(),
                f_t: 0.0,
            })
            .expect("a finite command");
            assert!(reference.restoring_force().is_finite());
            reference.step(3000.0 * (w * t).sin());
            // z = (f_r − α·k_e·x_1) / ((1 − α)·k_e), α = 0.1, k_e = 1.19 kN/mm.
            let f_elastic = 0.1 * 1.19 * reference.displacement(0);
            z_ref = z_ref.max((reference.restoring_force() - f_elastic).abs() / (0.9 * 1.19));
        }
        // Both yield: z reaches D_y = 1 mm, recovered in the reference from its restoring force.
        assert!(z_rig > 0.95 && z_rig <= 1.0 + 1e-9, "rig: peak |z| {z_rig}");
        assert!(
            z_ref > 0.95 && z_ref <= 1.0 + 1e-9,
            "reference: peak |z| {z_ref}"
        );
        // The linear case keeps NaN for both, as its samples always had.
        let linear = config("benchmark-case1.toml");
        let r = BenchmarkRig::new(&linear).measure(0).expect("a reading");
        assert!(r.f_r.is_nan() && r.z.is_nan());
        assert!(
            ReferenceSimulation::of_config(&linear)
                .restoring_force()
                .is_nan()
        );
    }
}
