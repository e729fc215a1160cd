//! The responses of Fig 6: the actuator alone, on the specimen, with the compliance spring, and
//! the IFF's model of it, from 0.1 to 31.6 Hz.

use crate::plots::PlotResult;
use nalgebra::Complex;
use rths_model::config::Config;
use rths_model::numerics::transfer::TransferFunction;
use rths_model::rig::{RigModel, actuator_against_spring, bare_actuator};
use std::path::Path;

/// The frequencies of Fig 6, Hz: 301 points, log-spaced from 0.1 Hz over 2.5 decades.
pub fn frequencies_hz() -> Vec<f64> {
    (0..=300)
        .map(|i| 10f64.powf(-1.0 + 2.5 * i as f64 / 300.0))
        .collect()
}

/// The four responses of Fig 6 at `f_hz`, each with its legend.
pub fn fig6_curves(config: &Config, f_hz: &[f64]) -> Vec<(&'static str, Vec<Complex<f64>>)> {
    let act = &config.actuator;
    let g_ini = bare_actuator(act);
    let g_e = actuator_against_spring(act, config.specimen.stiffness_kn_per_mm);
    let rig = RigModel::from_config(config);
    let iff = &config.compensator.iff;
    let g_est = TransferFunction::new(vec![iff.model_gain], iff.model_denominator.to_vec());
    vec![
        (
            "G_ini: actuator alone",
            f_hz.iter().map(|&x| g_ini.at_hz(x)).collect(),
        ),
        (
            "G_e: actuator on the specimen",
            f_hz.iter().map(|&x| g_e.at_hz(x)).collect(),
        ),
        (
            "G_p: with the compliance spring",
            f_hz.iter().map(|&x| rig.piston_response_at_hz(x)).collect(),
        ),
        (
            "G_est: the IFF model",
            f_hz.iter().map(|&x| g_est.at_hz(x)).collect(),
        ),
    ]
}

/// Draws Fig 6 of `config` as `stem`.png and `stem`.svg.
pub fn draw_fig6(config: &Config, stem: &Path) -> PlotResult {
    let f = frequencies_hz();
    crate::plots::bode(stem, &f, &fig6_curves(config, &f))
}
