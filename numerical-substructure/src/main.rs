//! `rths-numerical-substructure`: floors 2-3 of the building, emitting the target force each tick.
//!
//! Today this binary checks a test config and builds the substructure from the shared library; its
//! 4096 Hz loop over iceoryx2 is not built yet (the offline `rths simulate` runs the same stage).

use clap::Parser;
use rths::config::Config;
use rths::simulation::ground_motion;
use rths::substructure::NumericalSubstructure;
use std::path::PathBuf;
use std::process::ExitCode;

/// Command line of the numerical-substructure daemon.
#[derive(Parser)]
#[command(
    version,
    about = "RTHS numerical substructure: stories 2-3 and the target-force rule"
)]
struct Args {
    /// The test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let checked = Config::load(&args.config).and_then(|c| Ok((ground_motion(&c)?, c)));
    match checked {
        Ok((ag, c)) => {
            let _ns = NumericalSubstructure::new(&c);
            println!(
                "numerical-substructure: config {} is valid, {} ticks of ground motion",
                args.config.display(),
                ag.len()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
