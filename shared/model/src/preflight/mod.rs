//! What is checked from the model before a test is armed.
//!
//! - [`model_check`]: the numerical checks of `docs/model.md` (frequencies, Eqs 10-20, Table 4).
//! - [`stability`]: the hybrid loop's stability predicted from the model, with its margins.

pub mod model_check;
pub mod stability;
