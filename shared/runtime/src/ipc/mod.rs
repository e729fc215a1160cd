//! The messages of the tick ring and the construction of every iceoryx2 service, once for all daemons.
//!
//! Per tick k: plant-sim publishes the measurement y_k → numerical-substructure publishes the target
//! f_t,k → controller publishes the command x_c,k → plant-sim applies it over [k, k+1). Each pub-sub
//! service is paired with an event service of the same name, so a consumer can block until a sample
//! arrives instead of polling.
//!
//! - [`messages`]: the ring's messages ([`MeasurementMsg`], [`TargetMsg`], [`CommandMsg`]) and their
//!   wire codes ([`Kind`], [`StopReason`], [`Header`]); [`roles`]: the daemons in ring order and
//!   their services; [`telemetry`]: what each daemon publishes beside the ring.
//! - [`ports`]: the ends of a channel, [`Sender`] and [`Receiver`].
//! - [`nodes`]: a daemon's [`node`]; which daemons iceoryx2 sees alive or dead; cleaning dead nodes.
//! - [`housekeeping`]: /dev/shm: [`check_shm_files`], [`remove_shm_leftovers`].
//! - [`config`]: the iceoryx2 config of a prefix ([`ipc_config`], [`root_dir`]) and [`IpcError`].

pub mod config;
pub mod housekeeping;
pub mod messages;
pub mod nodes;
pub mod ports;
pub mod roles;
pub mod telemetry;

pub use config::*;
pub use housekeeping::*;
pub use messages::*;
pub use nodes::*;
pub use ports::*;
pub use roles::*;
pub use telemetry::*;
