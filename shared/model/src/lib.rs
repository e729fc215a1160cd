//! What a tick of a force-based real-time hybrid simulation (RTHS) computes: the one implementation of
//! every model, compensator and criterion, shared by the offline `rths` tool and the three real-time
//! daemons. It reads a test's inputs (config, records, matrix files) and writes nothing: results on
//! disk are the `rths-results` crate's. Units are kN, mm and s throughout; the physics is derived in
//! `docs/model.md`.
//!
//! The modules in the order a tick uses them; each uses only those above it (checked by
//! `tests/it/layout.rs`):
//! - [`error`]: input errors, naming the file or key and the value.
//! - [`numerics`]: discretisation, the explicit integrators, linear blocks, filters.
//! - [`config`]: the test's inputs as given (config, matrix files), every section checked beside its
//!   struct.
//! - [`hysteresis`]: hysteretic restoring forces (the Bouc-Wen law), integrated by their owners.
//! - [`ground_motion`]: records (CSV, PEER `.AT2`), their columns, reading onto the tick grid.
//! - [`structure`]: the building (shear building or matrix files), its modes, the reference.
//! - [`substructure`]: the numerical substructure, the target rule, the coupling lead.
//! - [`rig`]: the rig contract, the virtual servo-hydraulic rig, the ideal rig, the sensors.
//! - [`safety`]: the test's state machine, the rig envelope, health checks, the ramp to a safe hold.
//! - [`control`]: the controller: compensators (none, IFF, AMBC) and force tracking.
//! - [`evaluation`]: J2, A2, τ_d, SNR, J4 and realizability.
//! - [`silva2020`]: the displacement-based RTHS benchmark problem (Silva et al. 2020): plant, its
//!   rigs, building cases, J1-J9.
//! - [`tick`]: the three stages of a tick and the whole virtual test in one process.
//! - [`preflight`]: what is checked before arming: the model's numbers and the loop's stability.

pub mod config;
pub mod control;
pub mod error;
pub mod evaluation;
pub mod ground_motion;
pub mod hysteresis;
pub mod numerics;
pub mod preflight;
pub mod rig;
pub mod safety;
pub mod silva2020;
pub mod structure;
pub mod substructure;
pub mod tick;
