//! What a finished (or running) test is judged by.
//!
//! - [`metrics`]: J2, A2, τ_d, SNR and J4, accumulated tick by tick.
//! - [`realizability`]: whether the commands fit a real converter and actuator.

pub mod metrics;
pub mod realizability;

use serde::{Deserialize, Deserializer};

/// A number of a summary: JSON has no NaN or infinity, so they are written as null and read back
/// as NaN.
pub fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}
