//! `rths check-model`: the model checks, and the Bode plot of Fig 6.

use crate::error::ToolError;
use rths_model::config::Config;
use rths_model::model_check::ModelCheck;
use std::path::PathBuf;

/// The options of `rths check-model`.
#[derive(clap::Args)]
pub struct Args {
    /// The test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    pub config: PathBuf,
    /// Also draw the Bode plot of Fig 6 (bode.png, bode.svg) into this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Prints the checks of the config and draws the Bode plot if asked.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let config = Config::load(&a.config)?;
    print!("{}", ModelCheck::new(&config).report());
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).map_err(ToolError::io(format!("create {}", dir.display())))?;
        rths_studies::bode::draw_fig6(&config, &dir.join("bode")).map_err(ToolError::Figure)?;
        println!("\nBode plot: {}", dir.join("bode.png").display());
    }
    Ok(())
}
