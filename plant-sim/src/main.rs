//! `rths-plant-sim`: the virtual servo-hydraulic rig and its sensors, and the test's only clock.
//!
//! Today this binary checks a test config and builds the virtual rig from the shared library; its
//! 4096 Hz loop over iceoryx2 is not built yet (the offline `rths simulate` runs the same rig).

use clap::Parser;
use rths::config::Config;
use rths::rig::VirtualRig;
use std::path::PathBuf;
use std::process::ExitCode;

/// Command line of the plant daemon.
#[derive(Parser)]
#[command(
    version,
    about = "RTHS virtual rig: servo-valve, actuator, piston, compliance spring, specimen"
)]
struct Args {
    /// The test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match Config::load(&args.config) {
        Ok(c) => {
            let _rig = VirtualRig::new(&c);
            println!(
                "plant-sim: config {} is valid, virtual rig at {} Hz",
                args.config.display(),
                c.test.fs_hz
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
