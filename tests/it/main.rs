//! The integration tests, one binary: each module holds what one file of tests/ held before, and
//! [`common`] the helpers they share. They drive the real binaries of this build (`rths` and the
//! three daemons) from the workspace root.
//!
//! All of them run as threads of this one process: a test that starts the daemons, `scripts/run.sh`,
//! a rig-server or a scope, or that times how fast something stops, holds [`common::bench`] for
//! its whole length.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod common;

mod bad_input;
mod cluster;
#[cfg(feature = "mpi")]
mod cluster_mpi;
mod daemons;
mod faults;
mod faults_launcher;
mod faults_results;
mod faults_udp;
mod hysteretic_story;
mod layout;
mod models;
mod nonlinear_spring;
mod readme;
mod realizable;
mod scope;
mod settings;
mod simulate;
mod stability;
mod studies;
