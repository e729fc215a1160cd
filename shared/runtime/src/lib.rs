//! The real-time runtime of the three RTHS daemons: what runs around the models at 4096 Hz.
//!
//! - [`ipc`]: the ring's messages and every iceoryx2 service; [`daemon`]: the stage skeleton every
//!   daemon runs (start-up, inputs, probes, stops, telemetry, loop statistics, the report) and the
//!   followers' loop; [`clock`]: the clock's loop on the same pieces (pacing, late and skipped
//!   ticks, the safe hold).
//! - [`realtime`]: clock, sleeps, scheduling, locked memory, allocation counting; [`timing`]: histograms;
//!   [`buckets`]: their coarse copies in telemetry.
//! - [`peer_watch`]: which peers iceoryx2 sees dead, scanned off the loop's thread.
//! - [`recorder`]: the samples writer off the loop's thread; [`report`]: what each daemon writes when
//!   it stops; [`run_dir`]: the merged summary of a run.
//! - [`rigs`]: the rig a config names; [`udp`]: the bridge to an outside real-time target.
//! - [`cli`]: the command line every binary shares; [`error`]: the daemons' errors and the exit codes.
//! - [`bench_lock`]: which test holds a bench's iceoryx2 prefix.

pub mod bench_lock;
pub mod buckets;
pub mod cli;
pub mod clock;
pub mod daemon;
pub mod error;
pub mod ipc;
pub mod peer_watch;
pub mod realtime;
pub mod recorder;
pub mod report;
pub mod rigs;
pub mod run_dir;
pub mod timing;
pub mod udp;
