//! Force-based real-time hybrid simulation (RTHS) of a three-story building with a compliance spring:
//! the one implementation of every model, compensator and criterion, shared by the offline `rths`
//! tool and the three real-time daemons. Units are kN, mm and s throughout.
//!
//! The physics, in the order a tick uses it:
//! - [`config`]: the test configuration, validated before anything runs; [`error`]: input errors;
//!   [`cli`]: the command-line overrides every binary shares.
//! - [`record`]: ground-motion records (CSV, PEER `.AT2`) on the tick grid.
//! - [`lti`]: fixed-step discretisation (RK4 with held inputs, exact ZOH); [`transfer`]: transfer functions.
//! - [`structure`]: the reference structure (M, K, modal C) and its simulation, the ground truth.
//! - [`substructure`]: the numerical substructure (Eq 7) and the target-force rule.
//! - [`rig`]: the rig contract and its rigs: the virtual servo-hydraulic rig with spring and specimen,
//!   the ideal force source, the UDP bridge; [`sensors`]: noise and D/A.
//! - [`compensator`]: none, IFF and AMBC; [`filters`]: backward differences and Butterworth.
//! - [`force_tracking`]: the spring-stiffness estimate and the outer force loop, for every compensator.
//! - [`safety`]: the test's state machine, the rig envelope, health checks, the ramp to a safe hold.
//! - [`simulation`]: the whole virtual test tick by tick; [`metrics`]: J2, A2, τ_d, SNR, J4.
//! - [`output`]: `samples.csv`, `summary.json`, the samples writer; [`model_check`]: MODEL.md's checks.
//!
//! Real time, for the daemons:
//! - [`ipc`]: the ring's messages and every iceoryx2 service; [`daemon`]: start-up, inputs, reports.
//! - [`realtime`]: clock, sleeps, scheduling, locked memory, allocation counting; [`timing`]: histograms.
//! - [`monitor`]: the terminal view of a running test.
//!
//! Studies:
//! - [`identify`]: chirp identification; [`montecarlo`]: Table 4; [`tuning`]: open-loop R2 and the swarm.
//! - [`plots`]: every figure, PNG and SVG.

pub mod cli;
pub mod compensator;
pub mod config;
pub mod daemon;
pub mod error;
pub mod filters;
pub mod fixed_len;
pub mod force_tracking;
pub mod identify;
pub mod ipc;
pub mod lti;
pub mod lti_dyn;
pub mod matrix_file;
pub mod metrics;
pub mod modal;
pub mod model_check;
pub mod monitor;
pub mod montecarlo;
pub mod output;
pub mod plots;
pub mod realtime;
pub mod record;
pub mod rig;
pub mod safety;
pub mod sensors;
pub mod simulation;
pub mod structure;
pub mod structure_config;
pub mod substructure;
pub mod timing;
pub mod transfer;
pub mod tuning;
