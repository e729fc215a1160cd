//! The hybrid loop's stability predicted from the model before a test is armed: the closed-loop map
//! of one tick, composed exactly as the stages step it (docs/model.md §9), its least stable mode, and
//! the margins on the spring, on the numerical substructure's stiffness and on added delay.
//!
//! - [`linear`]: a block's tick as a linear map, and the compositions;
//! - [`LoopMap`]: the closed loop z⁺ = Φ z + Γ ẍg of a config, with the rows that read its signals;
//! - [`Prediction`]: the spectral radius, the least stable mode and where it lives, the margins.

mod predict;

pub use predict::{Margins, Mode, Part, Prediction, predict, predict_with, radius_at, verdict_at};

use crate::config::{Config, RigKind};
use crate::control::ControlLaw;
use crate::numerics::block::LinearBlock;
use crate::rig::{IdealRig, VirtualRig};
use crate::silva2020::{BenchmarkRig, IdealDisplacementRig};
use crate::structure::Structure;
use crate::substructure::{DisplacementSubstructure, NumericalSubstructure};
use nalgebra::{DMatrix, DVector};

/// Measurement signals in the loop's order: [x_p, x_e, ẋ_e, f_m].
pub const MEASUREMENT: usize = 4;
/// Target signals in the loop's order: [x_t, v_t, a_t, f_t] (the force partition fills f_t only).
pub const TARGET: usize = 4;

/// The three stages of a config as linear blocks, before the loop is closed.
#[derive(Debug, Clone)]
pub struct Stages {
    /// The rig: inputs [x_c, f_t], outputs the measurement.
    pub rig: LinearBlock,
    /// The numerical substructure: inputs [ẍg, measurement], outputs the target.
    pub substructure: LinearBlock,
    /// The controller: inputs [target, measurement], outputs [x_c, x_t].
    pub controller: LinearBlock,
}

impl Stages {
    /// The stages of a config at rest, the AMBC frozen at its initial parameters. A `udp` rig is
    /// predicted with the config's own rig model (the virtual rig it stands in for).
    pub fn of_config(c: &Config) -> Self {
        Self::with_controller(c, &ControlLaw::new(c, c.compensator.kind))
    }

    /// The same with the controller given (its AMBC at other parameters).
    pub fn with_controller(c: &Config, controller: &ControlLaw) -> Self {
        Stages {
            rig: rig_of(c),
            substructure: substructure_of(c),
            controller: controller.linear(),
        }
    }
}

/// The rig a config's run steps, as a linear block.
pub fn rig_of(c: &Config) -> LinearBlock {
    match (c.rig.kind, c.partition.is_displacement()) {
        (RigKind::Ideal, false) => IdealRig::new(c).linear(),
        (RigKind::Ideal, true) => IdealDisplacementRig::new(c).linear(),
        (_, false) => VirtualRig::new(c).linear(),
        (_, true) => BenchmarkRig::new(c).linear(),
    }
}

/// The numerical substructure of a config's partition, as a linear block over [ẍg, measurement]
/// with the target as outputs.
pub fn substructure_of(c: &Config) -> LinearBlock {
    substructure_scaled(c, 1.0)
}

/// The same with the numerical substructure's stiffness scaled by `factor`: the structure's K less
/// the specimen's nominal stiffness at the interface, scaled (the damping matrix kept).
pub fn substructure_scaled(c: &Config, factor: f64) -> LinearBlock {
    let mut s = Structure::from_section(&c.structure);
    if factor != 1.0 {
        let i = c.structure.interface();
        let ke = c.substructure.specimen_stiffness_kn_per_mm;
        s.k *= factor;
        s.k[(i, i)] += (1.0 - factor) * ke;
    }
    if c.partition.is_displacement() {
        as_stage(c, DisplacementSubstructure::of_structure(c, &s).linear())
    } else {
        as_stage(c, NumericalSubstructure::of_structure(c, &s).linear())
    }
}

/// A substructure's own block (inputs [ẍg, x_e, ẋ_e] → f_t, or [ẍg, f_m] → target) on the loop's
/// signals: inputs [ẍg, measurement], outputs the target.
pub fn as_stage(c: &Config, own: LinearBlock) -> LinearBlock {
    let m = 1 + MEASUREMENT;
    if c.partition.is_displacement() {
        own.inputs_as(&select(&[0, 4], m))
    } else {
        let to_target = DMatrix::from_column_slice(TARGET, 1, &[0.0, 0.0, 0.0, 1.0]);
        own.inputs_as(&select(&[0, 2, 3], m)).outputs_as(&to_target)
    }
}

/// The truncated substructure `ns` with its stiffness scaled by `f`, from the modes (ω, shapes) of
/// its nominal (M, K): the modes of (M, f·K) are ω·√f with the same shapes. The same wiring as
/// [`NumericalSubstructure::split`]'s truncated form, which it reproduces at f = 1.
pub fn modal_substructure(
    c: &Config,
    split: &crate::substructure::Split,
    kept: usize,
    omega: &DVector<f64>,
    shapes: &DMatrix<f64>,
    f: f64,
) -> LinearBlock {
    let ns = split.with_stiffness(f);
    let modal = crate::structure::modal::ModalModel::with_modes(
        &(omega * f.sqrt()),
        shapes,
        kept,
        &ns.c_n,
        &ns.forcing(),
        &ns.rule.k_n,
        &ns.rule.c_n,
        c.dt(),
        c.substructure.method(c.test.integrator),
    )
    .linear();
    let r = &ns.rule;
    let direct = DMatrix::from_row_slice(1, 3, &[-r.m1, -r.k_e, -r.c_e]);
    let own = LinearBlock::new(modal.phi, modal.gamma, -modal.c, direct - modal.d);
    let lead = crate::substructure::coupling_lead::CouplingLead::of_config(c);
    as_stage(c, own.then(&lead.linear()))
}

/// Rows picking `cols` out of `m` signals.
fn select(cols: &[usize], m: usize) -> DMatrix<f64> {
    DMatrix::from_fn(cols.len(), m, |r, k| if cols[r] == k { 1.0 } else { 0.0 })
}

/// Where each stage's states sit in the closed loop's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Rig states: `rig.0 .. rig.0 + rig.1`.
    pub rig: (usize, usize),
    /// Numerical substructure states.
    pub substructure: (usize, usize),
    /// Controller states (compensator, filters, force loop).
    pub controller: (usize, usize),
    /// The added delay's states.
    pub delay: (usize, usize),
}

/// The closed loop of one tick, z⁺ = Φ z + Γ ẍg, and the rows that read the tick's signals from
/// [z; ẍg].
#[derive(Debug, Clone)]
pub struct LoopMap {
    /// The loop's state transition.
    pub phi: DMatrix<f64>,
    /// The ground's input.
    pub gamma: DVector<f64>,
    /// Where each stage's states sit.
    pub layout: Layout,
    /// The measurement [x_p, x_e, ẋ_e, f_m] at the tick, over [z; ẍg].
    pub measurement: DMatrix<f64>,
    /// The target [x_t, v_t, a_t, f_t] emitted at the tick.
    pub target: DMatrix<f64>,
    /// The controller's [x_c, x_t] at the tick.
    pub command: DMatrix<f64>,
}

impl LoopMap {
    /// Closes the loop of `s` in the stages' order: the rig's measurement, the substructure's target
    /// from it, the controller's command from both, the rig stepped under the command; with `delay`
    /// ticks (≥ 0, fractional by linear interpolation between held commands) added before the rig.
    pub fn close(s: &Stages, delay: f64) -> Self {
        let (nr, nn, nc) = (
            s.rig.states(),
            s.substructure.states(),
            s.controller.states(),
        );
        let delay = delay.max(0.0);
        let whole = delay.floor() as usize;
        let frac = delay - whole as f64;
        let depth = whole + usize::from(frac > 0.0);
        let rig_in = s.rig.inputs();
        let nd = depth * rig_in;
        let layout = Layout {
            rig: (0, nr),
            substructure: (nr, nn),
            controller: (nr + nn, nc),
            delay: (nr + nn + nc, nd),
        };
        let n = nr + nn + nc + nd;
        let cols = n + 1; // the last column is the ground acceleration
        let place = |m: &DMatrix<f64>, at: usize| {
            let mut out = DMatrix::zeros(m.nrows(), cols);
            out.view_mut((0, at), m.shape()).copy_from(m);
            out
        };
        let measurement = place(&s.rig.c, layout.rig.0);
        let mut u_n = DMatrix::zeros(1 + MEASUREMENT, cols);
        u_n[(0, n)] = 1.0;
        u_n.rows_mut(1, MEASUREMENT).copy_from(&measurement);
        let target = place(&s.substructure.c, layout.substructure.0) + &s.substructure.d * &u_n;
        let mut u_c = DMatrix::zeros(TARGET + MEASUREMENT, cols);
        u_c.rows_mut(0, TARGET).copy_from(&target);
        u_c.rows_mut(TARGET, MEASUREMENT).copy_from(&measurement);
        let command = place(&s.controller.c, layout.controller.0) + &s.controller.d * &u_c;
        // The rig's inputs of this tick, [x_c, f_t], and of the ticks before (the delay line).
        let mut now = DMatrix::zeros(rig_in, cols);
        now.row_mut(0).copy_from(&command.row(0));
        if rig_in > 1 {
            now.row_mut(1).copy_from(&target.row(TARGET - 1));
        }
        let past = |i: usize| -> DMatrix<f64> {
            if i == 0 {
                now.clone()
            } else {
                let mut p = DMatrix::zeros(rig_in, cols);
                for r in 0..rig_in {
                    p[(r, layout.delay.0 + (i - 1) * rig_in + r)] = 1.0;
                }
                p
            }
        };
        let applied = if frac > 0.0 {
            past(whole) * (1.0 - frac) + past(whole + 1) * frac
        } else {
            past(whole)
        };
        let mut next = DMatrix::zeros(n, cols);
        let rig_next = place(&s.rig.phi, layout.rig.0) + &s.rig.gamma * &applied;
        next.rows_mut(layout.rig.0, nr).copy_from(&rig_next);
        let ns_next =
            place(&s.substructure.phi, layout.substructure.0) + &s.substructure.gamma * &u_n;
        next.rows_mut(layout.substructure.0, nn).copy_from(&ns_next);
        let c_next = place(&s.controller.phi, layout.controller.0) + &s.controller.gamma * &u_c;
        next.rows_mut(layout.controller.0, nc).copy_from(&c_next);
        for i in 0..depth {
            let from = if i == 0 { now.clone() } else { past(i) };
            next.rows_mut(layout.delay.0 + i * rig_in, rig_in)
                .copy_from(&from);
        }
        LoopMap {
            phi: next.columns(0, n).into_owned(),
            gamma: next.column(n).into_owned(),
            layout,
            measurement,
            target,
            command,
        }
    }

    /// Number of states of the closed loop.
    pub fn states(&self) -> usize {
        self.phi.nrows()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::CompensatorKind;
    use crate::config::tests_support::{benchmark, paper, shipped};
    use crate::tick::virtual_test::VirtualTest;

    /// A config as the prediction sees it: no noise, no converter, the AMBC not adapting, no checks.
    fn quiet(mut c: Config) -> Config {
        c.sensors.silence();
        c.sensors.dac.enabled = false;
        c.compensator.ambc.log10_gamma = [-400.0; 4];
        c.health.enabled = false;
        c.rig.envelope.enabled = false;
        c.test.divergence_bound_mm = 1e9;
        c
    }

    /// The closed loop stepped from rest under `ag` against the stages stepped by `VirtualTest`:
    /// the largest difference in x_c, x_p and f_t over the largest value of each.
    fn mismatch(c: &Config, ticks: usize) -> f64 {
        let map = LoopMap::close(&Stages::of_config(c), 0.0);
        let rig = match c.rig.kind {
            RigKind::Ideal => crate::tick::ideal_rig(c),
            _ => crate::tick::virtual_rig(c),
        };
        let mut test = VirtualTest::with_rig(c, rig);
        let mut z = DVector::zeros(map.states());
        let (mut worst, mut scale) = ([0.0f64; 3], [0.0f64; 3]);
        for k in 0..ticks {
            let t = k as f64 / c.test.fs_hz;
            let ag = 3000.0 * (2.0 * std::f64::consts::PI * 7.0 * t).sin() * (-0.5 * t).exp()
                + 800.0 * (2.0 * std::f64::consts::PI * 61.0 * t).sin();
            let s = test.tick(k as u64, ag).expect("a quiet test runs");
            let mut za = DVector::zeros(map.states() + 1);
            za.rows_mut(0, map.states()).copy_from(&z);
            za[map.states()] = ag;
            let got = [
                (map.command.row(0) * &za)[0],
                (map.measurement.row(0) * &za)[0],
                (map.target.row(TARGET - 1) * &za)[0],
            ];
            let want = [s.x_c, s.x_p, s.f_t];
            for j in 0..3 {
                worst[j] = worst[j].max((got[j] - want[j]).abs());
                scale[j] = scale[j].max(want[j].abs());
            }
            z = &map.phi * &z + &map.gamma * ag;
        }
        (0..3)
            .map(|j| worst[j] / scale[j].max(1e-300))
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_closed_loop_steps_as_the_stages_do_for_every_compensator_and_partition() {
        let mut cases = Vec::new();
        for kind in [
            CompensatorKind::None,
            CompensatorKind::Iff,
            CompensatorKind::Ambc,
        ] {
            let mut c = quiet(paper());
            c.compensator.kind = kind;
            cases.push((format!("paper {kind:?}"), c.clone()));
            // The settings a lab adds: filtered derivatives, the coupling lead, the force loop.
            c.compensator.derivatives.lowpass_hz = [0.0, 400.0, 300.0];
            c.substructure.coupling.enabled = true;
            c.substructure.coupling.lowpass_hz = 400.0;
            c.compensator.force_loop.enabled = true;
            c.compensator.force_loop.limit_mm = 1e9; // the clamp is not linear
            cases.push((
                format!("paper {kind:?} filtered, lead, force loop"),
                c.clone(),
            ));
            let mut b = quiet(benchmark(1));
            b.compensator.kind = kind;
            cases.push((format!("benchmark case 1 {kind:?}"), b));
        }
        for partition in [paper(), benchmark(2)] {
            let mut ideal = quiet(partition);
            ideal.rig.kind = RigKind::Ideal;
            ideal.compensator.kind = CompensatorKind::None;
            cases.push((format!("{}, ideal rig", ideal.test.name), ideal));
        }
        cases.extend(integrator_cases());
        for (name, c) in cases {
            let e = mismatch(&c, 3000);
            assert!(e < 1e-9, "{name}: relative mismatch {e:e}");
        }
    }

    /// The numerical substructure stepped by CR and by KR-α (ρ∞ = 0.5): dense, truncated with the
    /// modes coupled by damping, and as independent 2- or 3-state modal blocks; both partitions.
    fn integrator_cases() -> Vec<(String, Config)> {
        use crate::config::SubstructureIntegrator;
        let with = |mut c: Config, integrator: SubstructureIntegrator| {
            c.substructure.integrator = Some(integrator);
            c.substructure.rho_infinity =
                (integrator == SubstructureIntegrator::KrAlpha).then_some(0.5);
            c.validate().expect("a valid integrator");
            c
        };
        // shear20 with Rayleigh damping: the numerical modes step as independent blocks.
        let mut rayleigh = shipped("shear20");
        rayleigh.structure.damping_ratio.clear();
        rayleigh.structure.rayleigh_alpha_per_s = Some(0.126);
        rayleigh.structure.rayleigh_beta_s = Some(3.3855e-5);
        let mut cases = Vec::new();
        for integrator in [SubstructureIntegrator::Cr, SubstructureIntegrator::KrAlpha] {
            let mut paper_none = paper();
            paper_none.compensator.kind = CompensatorKind::None;
            let mut lead = paper();
            lead.substructure.coupling.enabled = true;
            let mut shear20 = shipped("shear20");
            shear20.structure.truncation_hz = Some(150.0);
            let mut all_kept = rayleigh.clone();
            all_kept.structure.truncation_hz = Some(1e6);
            let mut truncated = rayleigh.clone();
            truncated.structure.truncation_hz = Some(150.0);
            let mut ideal = benchmark(2);
            ideal.rig.kind = RigKind::Ideal;
            ideal.compensator.kind = CompensatorKind::None;
            for (name, c, decoupled) in [
                ("paper, exact, AMBC", paper(), false),
                ("paper, exact, none", paper_none, false),
                ("paper, exact, lead", lead, false),
                ("shear20, exact", shipped("shear20"), false),
                ("shear20, truncated, coupled", shear20, false),
                ("shear20 Rayleigh, every mode kept", all_kept, true),
                ("shear20 Rayleigh, truncated", truncated, true),
                ("benchmark case 1", benchmark(1), false),
                ("benchmark case 2, ideal rig", ideal, false),
            ] {
                let c = quiet(with(c, integrator));
                if !c.partition.is_displacement() {
                    assert_eq!(
                        NumericalSubstructure::new(&c).decoupled(),
                        decoupled,
                        "{name}"
                    );
                }
                cases.push((format!("{name}, {integrator:?}"), c));
            }
        }
        cases
    }
}

#[cfg(test)]
mod scaled_tests {
    use super::*;

    #[test]
    fn the_truncated_model_rebuilt_from_its_modes_is_the_substructure_it_stands_for() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/shear20.toml");
        let c = Config::load(&path).unwrap();
        assert!(c.structure.truncation_hz.is_some());
        let own = substructure_of(&c);
        let s = Structure::from_section(&c.structure);
        let split = crate::substructure::Split::of(
            &s,
            c.structure.interface(),
            c.substructure.specimen_damping_kn_s_per_mm,
            c.substructure.specimen_stiffness_kn_per_mm,
        );
        let (omega, shapes) = crate::structure::modes(&split.m_n, &split.k_n);
        let kept = NumericalSubstructure::new(&c).modes_integrated();
        let rebuilt = modal_substructure(&c, &split, kept, &omega, &shapes, 1.0);
        let u: Vec<Vec<f64>> = (0..2000)
            .map(|k| {
                let t = k as f64 / 4096.0;
                vec![
                    2000.0 * (9.0 * t).sin(),
                    0.0,
                    0.05 * (19.0 * t).sin(),
                    0.0,
                    0.0,
                ]
            })
            .collect();
        let (a, b) = (own.simulate(&u), rebuilt.simulate(&u));
        let scale = a.iter().map(|y| y[3].abs()).fold(0.0, f64::max);
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x[3] - y[3]).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-9 * scale, "{worst} of {scale}");
    }
}
