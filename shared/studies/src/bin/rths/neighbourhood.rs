//! `rths neighbourhood`: the neighbourhood maps of Fig 9.

use crate::error::ToolError;
use rths_model::config::Config;
use rths_studies::neighbourhood::{Grid, maps, points};
use rths_studies::tuning::{Calibration, r2_batch};
use std::path::PathBuf;

/// The options of `rths neighbourhood`.
#[derive(clap::Args)]
pub struct Args {
    /// The test config (TOML); its log10_gamma is the point mapped around.
    #[arg(long, default_value = "configs/paper.toml")]
    config: PathBuf,
    /// Calibration samples (Table 3) per grid point.
    #[arg(long, default_value_t = 20)]
    samples: usize,
    /// Grid points per axis.
    #[arg(long, default_value_t = 11)]
    grid: usize,
    /// Half-width of each axis in decades of Γ.
    #[arg(long, default_value_t = 2.0)]
    span: f64,
    /// Scored window of the record, s (start,end).
    #[arg(long, value_delimiter = ',', default_value = "5,12")]
    window: Vec<f64>,
    /// Seed of the samples and the noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where the simulations go: threads, ranks.
    #[command(flatten)]
    cluster: crate::cluster::Options,
    /// Output directory: maps.csv and the figure.
    #[arg(long, default_value = "runs/neighbourhood")]
    out: PathBuf,
}

/// Maps R2 around the config's gains, writes maps.csv and the figure.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let (window, span) = (&a.window, a.span);
    if a.samples == 0
        || a.grid < 2
        || !(span.is_finite() && span > 0.0)
        || window.len() != 2
        || window[0] >= window[1]
    {
        return Err(ToolError::Usage(
            "--samples ≥ 1, --grid ≥ 2, --span > 0 and --window start,end increasing".into(),
        ));
    }
    let config = Config::load(&a.config)?;
    ToolError::force_based_only(&config, &a.config, "neighbourhood")?;
    let ag = rths_model::tick::virtual_test::ground_motion(&config)?;
    let fs = config.test.fs_hz;
    let win = (
        (window[0] * fs) as usize,
        ((window[1] * fs) as usize).min(ag.len()),
    );
    let draws = rths_studies::tuning::table3_samples(a.samples, a.seed);
    let grid = Grid {
        points: a.grid,
        span,
    };
    let workers = a.cluster.workers()?;
    let centre = config.compensator.ambc.log10_gamma;
    let gains = points(centre, grid);
    let sims = (gains.len() * a.samples) as u64;
    let bar = crate::progress::Progress::shown(workers.is_root(), sims, "simulations");
    let set = Calibration {
        base: &config,
        ag: &ag,
        samples: &draws,
        window: win,
    };
    let r2 =
        r2_batch(&workers, &set, &gains, &|| bar.inc(), "the maps").map_err(ToolError::Study)?;
    bar.finish();
    if !workers.is_root() {
        return Ok(());
    }
    let points = gains.len();
    let (csv, maps) = maps(centre, grid, &r2);
    let out = &a.out;
    std::fs::create_dir_all(out).map_err(ToolError::io(format!("create {}", out.display())))?;
    std::fs::write(out.join("maps.csv"), csv).map_err(ToolError::io("write maps.csv"))?;
    rths_studies::plots::maps(&out.join("neighbourhood"), &maps).map_err(ToolError::Figure)?;
    outln!(
        "{points} grid points × {} samples around log10 Γ = {:?}: {}",
        a.samples,
        config.compensator.ambc.log10_gamma,
        out.join("neighbourhood.png").display()
    );
    Ok(())
}
