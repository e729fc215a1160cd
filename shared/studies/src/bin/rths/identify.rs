//! `rths identify`: the rig identified from an open-loop chirp (Eq 11).

use crate::error::ToolError;
use rths_model::config::Config;
use rths_studies::identify::{Chirp, identified_toml, identify};
use std::path::PathBuf;

/// The options of `rths identify`.
#[derive(clap::Args)]
pub struct Args {
    /// The test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
    /// Chirp length, s.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Chirp amplitude, mm.
    #[arg(long, default_value_t = 1.0)]
    amplitude: f64,
    /// Seed of the sensor noise.
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory for identified.toml.
    #[arg(long, default_value = "runs/identify")]
    out: PathBuf,
}

/// Identifies the config's rig, writes identified.toml and prints it.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let (duration, amplitude) = (a.duration, a.amplitude);
    if !(duration.is_finite() && duration >= 10.0 && amplitude.is_finite() && amplitude > 0.0) {
        return Err(ToolError::Usage(format!(
            "--duration {duration} must be at least 10 s and --amplitude {amplitude} positive"
        )));
    }
    let mut config = Config::load(&a.config)?;
    if let Some(s) = a.seed {
        config.test.seed = s;
    }
    let chirp = Chirp {
        duration_s: duration,
        amplitude_mm: amplitude,
        ..Default::default()
    };
    let text = identified_toml(&identify(&config, &chirp), &chirp, &config);
    std::fs::create_dir_all(&a.out)
        .map_err(ToolError::io(format!("create {}", a.out.display())))?;
    std::fs::write(a.out.join("identified.toml"), &text)
        .map_err(ToolError::io("write identified.toml"))?;
    print!("{text}");
    Ok(())
}
