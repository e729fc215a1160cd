//! `rths-controller`: turns the target force into the target displacement and compensates it.
//!
//! Today this binary checks a test config and builds the controller stage from the shared library;
//! its 4096 Hz loop over iceoryx2 is not built yet (the offline `rths simulate` runs the same stage).

use clap::Parser;
use rths::config::Config;
use rths::simulation::Controller;
use std::path::PathBuf;
use std::process::ExitCode;

/// Command line of the controller daemon.
#[derive(Parser)]
#[command(
    version,
    about = "RTHS controller stage: force to displacement, then none / IFF / AMBC"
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
            let _stage = Controller::new(&c, c.compensator.kind);
            println!(
                "controller: config {} is valid, compensator {}",
                args.config.display(),
                c.compensator.kind.name()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
