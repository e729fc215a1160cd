//! `rths stability-map`: the stable region over (numerical-stiffness factor, spring factor) for each
//! compensator, the config's nominal point marked.

use crate::error::ToolError;
use rayon::prelude::*;
use rths_model::config::{CompensatorKind, Config};
use rths_studies::plots::{StabilityMap, stability_maps};
use std::path::PathBuf;

/// The options of `rths stability-map`.
#[derive(clap::Args)]
pub struct Args {
    /// The test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
    /// Write stability-map.png and .svg into this directory.
    #[arg(long, default_value = "runs/stability-map")]
    out: PathBuf,
    /// Grid points along each factor (log-spaced from 1/4 to 4).
    #[arg(long, default_value_t = 25)]
    points: usize,
}

/// Computes the spectral radius over the grid for none, IFF and AMBC and draws the maps.
pub fn run(a: &Args) -> Result<(), ToolError> {
    if !(2..=200).contains(&a.points) {
        return Err(ToolError::Usage(format!(
            "--points {}: must be in 2..=200",
            a.points
        )));
    }
    let base = Config::load(&a.config)?;
    let grid: Vec<f64> = (0..a.points)
        .map(|i| 4f64.powf(-1.0 + 2.0 * i as f64 / (a.points - 1) as f64))
        .collect();
    let mut maps = Vec::new();
    for kind in [
        CompensatorKind::None,
        CompensatorKind::Iff,
        CompensatorKind::Ambc,
    ] {
        let mut c = base.clone();
        c.compensator.kind = kind;
        let radius: Vec<Vec<f64>> = grid
            .par_iter()
            .map(|&k| {
                grid.iter()
                    .map(|&s| rths_model::preflight::stability::radius_at(&c, k, s))
                    .collect()
            })
            .collect();
        let stable = radius.iter().flatten().filter(|r| **r < 1.0).count();
        outln!(
            "{}: stable at {stable} of {} grid points",
            kind.name(),
            a.points * a.points
        );
        maps.push(StabilityMap {
            title: format!("{} ({})", base.test.name, kind.name()),
            stiffness: grid.clone(),
            spring: grid.clone(),
            radius,
        });
    }
    std::fs::create_dir_all(&a.out)
        .map_err(ToolError::io(format!("create {}", a.out.display())))?;
    let stem = a.out.join("stability-map");
    stability_maps(&stem, &maps, base.test.fs_hz).map_err(ToolError::Figure)?;
    outln!("figure: {}", stem.with_extension("png").display());
    Ok(())
}
