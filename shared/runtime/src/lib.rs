//! The real-time runtime of the three RTHS daemons: what runs around the models at 4096 Hz.
//!
//! - [`tick_loop`]: the one 4096 Hz loop of every daemon (the safety state machine, telemetry,
//!   recording, the report, the stop round the ring), paced by a [`follower`]'s input or by the
//!   [`clock`] (slots, late and skipped ticks, the safe hold); [`loop_end`]: how it ended.
//! - [`daemon`]: what the loop runs with (start-up, the input wait, probes, outputs, statistics);
//!   [`ipc`]: the ring's messages and every iceoryx2 service.
//! - [`realtime`]: clock, sleeps, scheduling, locked memory, allocation counting; [`timing`]: histograms;
//!   [`buckets`]: their coarse copies in telemetry.
//! - [`peer_watch`]: which peers iceoryx2 sees dead, scanned off the loop's thread.
//! - [`recording`]: the test recorded by the controller (samples, running criteria, the summary);
//!   [`recorder`]: the samples writer off the loop's thread; [`report`]: what each daemon writes
//!   when it stops; [`run_dir`]: the merged summary of a run.
//! - [`rigs`]: the rig a config names; [`udp`]: the bridge to an outside real-time target.
//! - [`cli`]: the command line every binary shares; [`error`]: the daemons' errors and the exit codes.
//! - [`prefix_lock`]: which test holds an iceoryx2 prefix (the lock run.sh takes).

pub mod buckets;
pub mod cli;
pub mod clock;
pub mod daemon;
pub mod error;
pub mod follower;
pub mod ipc;
pub mod loop_end;
pub mod peer_watch;
pub mod prefix_lock;
pub mod realtime;
pub mod recorder;
pub mod recording;
pub mod report;
pub mod rigs;
pub mod run_dir;
pub mod tick_loop;
pub mod timing;
pub mod udp;
