//! Safety: the test's state machine, the rig envelope, the online health checks and the ramp to a
//! safe hold. One implementation for the offline test and the three daemons.
//!
//! ```text
//!  Idle ──arm──▶ Armed ──start barrier──▶ RampIn ──tick 0──▶ Running ──last tick / stop──▶ RampOut ──▶ Done
//!                                                              │
//!                                        envelope or health trip, peer failure, overrun abort
//!                                                              ▼
//!                                                            Abort ──ramp held──▶ Latched
//! ```
//!
//! - Idle: the process is up, the config loaded. Armed: the rig is armed and at rest.
//! - RampIn: the ring warms up (probe rounds); the rig holds its rest position, no command reaches it.
//! - Running: one command per tick. RampOut: after the last tick or a stop request (Ctrl-C, SIGTERM),
//!   the command ramps from the last one to the piston's measured position and is held there.
//! - Abort: a latched fault (the rig left its envelope, a health check tripped, a peer failed): the same
//!   ramp to a safe hold, then Latched — final; only a new test clears it. Done is the clean end.

//!
//! A stop before the rig was armed (a bad start, a signal while waiting) goes from Idle straight to
//! Done or Latched: there is nothing to ramp. Every transition goes through [`TestState::next`];
//! any other is refused as [`IllegalTransition`].

mod envelope;
mod health;
mod ramp;
mod state;

pub use envelope::{Envelope, Limit, Trip};
pub use health::Health;
pub use ramp::Ramp;
pub use state::{IllegalTransition, SafetyEvent, StateMachine, TestState};
