//! The numerical tools every model steps with: fixed-step discretisation of linear blocks, the
//! explicit integrators of the numerical substructure, linear blocks, filters, transfer functions.
//!
//! - [`lti`]: fixed-step discretisation of small blocks (RK4 with held inputs, exact ZOH);
//!   [`dense`]: the same for blocks whose size is data.
//! - [`integrators`]: the second-order explicit CR and KR-α steps.
//! - [`block`]: one tick of a stage as a discrete linear block, composed into the closed loop.
//! - [`filters`]: backward differences and Butterworth low-passes; [`transfer`]: transfer functions.
//! - [`sparse`]: compressed-row products for the nonlinear steps; [`banded`]: band Cholesky
//!   solves for their explicit integrators.
//! - [`percentiles`]: percentiles as timing reports give them.

pub mod banded;
pub mod block;
pub mod dense;
pub mod filters;
pub mod integrators;
pub mod lti;
pub mod percentiles;
pub mod sparse;
pub mod transfer;
