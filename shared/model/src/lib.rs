//! What a tick of a force-based real-time hybrid simulation (RTHS) computes: the one implementation of
//! every model, compensator and criterion, shared by the offline `rths` tool and the three real-time
//! daemons. No I/O beyond reading a test's inputs, no operating system. Units are kN, mm and s
//! throughout; the physics is derived in `docs/model.md`.
//!
//! In the order a tick uses them:
//! - [`config`]: the test configuration, each section checked beside its struct; [`structure_config`]:
//!   `[structure]`, a shear building of any size or matrix files ([`matrix_file`]: CSV, Matrix Market);
//!   [`fixed_len`]: arrays checked for their length both ways; [`error`]: input errors.
//! - [`record`]: ground-motion records (CSV, PEER `.AT2`); [`record_reading`]: linear or spline
//!   interpolation onto the tick grid, the taper and the at-rest check.
//! - [`lti`]: fixed-step discretisation (RK4 with held inputs, exact ZOH); [`lti_dyn`]: the same for
//!   systems of any size; [`integrators`]: the second-order explicit CR and KR-α steps of the
//!   numerical substructure; [`modal`]: modal form and truncation; [`transfer`]: transfer functions.
//! - [`structure`]: the reference structure (M, K, modal C) and its simulation, the ground truth.
//! - [`substructure`]: the numerical substructure (Eq 7) and the target-force rule; [`coupling_lead`]:
//!   the target force's extrapolation against the coupling delay.
//! - [`rig`]: the rig contract, the virtual servo-hydraulic rig with spring and specimen, the ideal force
//!   source; [`sensors`]: noise and D/A.
//! - [`compensator`]: none, IFF and AMBC; [`filters`]: backward differences and Butterworth.
//! - [`force_tracking`]: the spring-stiffness estimate and the outer force loop, for every compensator.
//! - [`safety`]: the test's state machine, the rig envelope, health checks, the ramp to a safe hold.
//! - [`stages`]: the three stages of a tick (plant, numerical substructure, controller), each a struct
//!   with a `tick`, stepped by the daemons and by [`simulation`], the whole virtual test in one process.
//! - [`metrics`]: J2, A2, τ_d, SNR, J4; [`realizability`]: whether the commands fit a real converter
//!   and actuator; [`output`]: `samples.csv` rows and the run's summary;
//!   [`percentiles`]: timing percentiles as reports give them.
//! - [`model_check`]: the numerical checks of `docs/model.md`; [`stability`]: the hybrid loop's
//!   stability predicted from the model before arming, with its margins.
//! - [`benchmark`]: the displacement-based RTHS benchmark (Silva et al. 2020): plant, building cases, J1-J9.

pub mod benchmark;
pub mod compensator;
pub mod config;
pub mod controller;
pub mod coupling_lead;
pub mod error;
pub mod filters;
pub mod fixed_len;
pub mod force_tracking;
pub mod integrators;
pub mod lti;
pub mod lti_dyn;
pub mod matrix_file;
pub mod metrics;
pub mod modal;
pub mod model_check;
pub mod output;
pub mod percentiles;
pub mod realizability;
pub mod record;
pub mod record_column;
pub mod record_reading;
pub mod rig;
pub mod safety;
pub mod samples_parquet;
pub mod sensors;
pub mod simulation;
pub mod stability;
pub mod stages;
pub mod structure;
pub mod structure_config;
pub mod substructure;
pub mod transfer;
