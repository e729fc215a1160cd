//! `rths rig-server`: a rig served over UDP, the stand-in for an external real-time target.

use crate::error::ToolError;
use rths_model::config::{Config, RigKind};
use rths_model::rig::{IdealRig, Rig, VirtualRig};
use rths_runtime::udp::ServeOptions;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The options of `rths rig-server`.
#[derive(clap::Args)]
pub struct Args {
    /// The test config (TOML): the served rig's model, noise and seed.
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
    /// The rig behind the socket.
    #[arg(long, value_parser = rths_runtime::cli::choice::<RigKind>(), default_value = "virtual")]
    rig: RigKind,
    /// Address to listen on, host:port.
    #[arg(long, default_value = "127.0.0.1:47100")]
    listen: String,
    /// Exit after the first test is disarmed.
    #[arg(long)]
    once: bool,
}

/// Serves tests until Ctrl-C (or the first one with `--once`) and says what it served.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let config = Config::load(&a.config)?;
    let socket = std::net::UdpSocket::bind(&a.listen).map_err(|source| ToolError::Listen {
        addr: a.listen.clone(),
        source,
    })?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;
    let kind = a.rig;
    let mut make = || -> Box<dyn Rig> {
        match kind {
            RigKind::Ideal => Box::new(IdealRig::new(&config)),
            // A UDP server serves the simulated rig: it is the stand-in for the external target.
            RigKind::Virtual | RigKind::Udp => Box::new(VirtualRig::new(&config)),
        }
    };
    let options = ServeOptions::of(&config, a.once).map_err(ToolError::Serve)?;
    eprintln!(
        "serving the {} rig on {} ({}, envelope {})",
        kind.name(),
        a.listen,
        if options.auth.keyed() {
            "keyed"
        } else {
            "no key"
        },
        if options.envelope.is_some() {
            "on"
        } else {
            "off"
        }
    );
    let stats =
        rths_runtime::udp::serve(&socket, &mut make, &stop, &options).map_err(ToolError::Serve)?;
    eprintln!(
        "served {} test(s), {} steps, {} datagrams refused, {} envelope trips, {} lapsed",
        stats.tests, stats.steps, stats.refused, stats.trips, stats.lapsed
    );
    if stats.held > 0 {
        eprintln!(
            "held the last command over {} ticks whose steps were lost on the way",
            stats.held
        );
    }
    Ok(())
}
