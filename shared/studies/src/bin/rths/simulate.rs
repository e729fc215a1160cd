//! `rths simulate`: the whole virtual test in one process, tick by tick in the daemons' order.

use crate::error::ToolError;
use rths_model::tick::virtual_test::{Ending, ground_reader_checked, run_each};
use rths_results::samples::{Rows, SampleSink};
use rths_results::summary::Summary;
use rths_runtime::cli::ConfigArgs;
use std::path::PathBuf;
use std::time::Instant;

/// The options of `rths simulate`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    config: ConfigArgs,
    /// Write summary.json, the samples and the config used into this directory.
    #[arg(long)]
    out: Option<PathBuf>,

    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Overwrite an earlier run in `--out` (refused otherwise): its files are removed first.
    #[arg(long)]
    replace: bool,
    /// Run even when the hybrid loop is predicted unstable before arming.
    #[arg(long)]
    allow_unstable: bool,
}

/// Runs the test, writes the run directory if asked, prints the summary; a run that ended early
/// (diverged, rig fault, trip) is an error after its samples are written.
pub fn run(args: &Args) -> Result<(), ToolError> {
    let config = args.config.load()?;
    let samples_name = config.output.format.file_name();
    // Tick by tick: the ground motion read as the test asks for it, the samples streamed to disk, the
    // criteria accumulated; a test of any length takes the same memory.
    let (mut ground, warning) = ground_reader_checked(&config)?;
    let warnings: Vec<String> = config.warnings().into_iter().chain(warning).collect();
    for w in &warnings {
        tracing::warn!("{w}");
    }
    let ticks = ground.ticks();
    tracing::info!(
        ticks,
        compensator = config.compensator.kind.name(),
        "simulating"
    );
    // Predicted before anything moves: an unstable loop is refused unless forced.
    let prediction = rths_model::preflight::stability::predict(&config);
    if !args.json {
        outln!("prediction: {}", prediction.line());
    }
    crate::predict::gate(&config, &prediction, args.allow_unstable)?;
    let rig_name = config.rig.kind.name();
    if config.rig.kind == rths_model::config::RigKind::Udp {
        // The arming can take seconds: say what is being waited for before the wait.
        eprintln!(
            "rths: arming the UDP target {} (waiting up to {:.1} s)",
            config.rig.udp.target,
            config.rig.udp.arm_timeout_ms / 1e3
        );
    }
    let rig = rths_runtime::rigs::build(&config).map_err(|fault| ToolError::Rig {
        rig: rig_name,
        fault,
    })?;
    let rows = match &args.out {
        Some(dir) => {
            let what = || format!("write results to {}", dir.display());
            std::fs::create_dir_all(dir).map_err(ToolError::io(what()))?;
            rths_runtime::run_dir::claim_run_dir(dir, args.replace, |_| true)?;
            std::fs::write(dir.join("config.toml"), config.to_toml())
                .map_err(ToolError::io(what()))?;
            let rows = Rows::create(&dir.join(samples_name), config.output.format)
                .map_err(ToolError::io(what()))?;
            Some(rows)
        }
        None => None,
    };
    let mut sink = SampleSink::new(&config, rows);
    let mut write_error = sink.write_header().err();
    let start = Instant::now();
    let (outcome, fault) = run_each(
        &config,
        rig,
        if write_error.is_some() { 0 } else { ticks },
        |k| ground.at(k),
        |s| match sink.push(s) {
            Ok(()) => true,
            Err(e) => {
                write_error = Some(e);
                false
            }
        },
    );
    let what = || match &args.out {
        Some(dir) => format!("write results to {}", dir.display()),
        None => "evaluate the run".into(),
    };
    let closed = match write_error {
        Some(e) => Err(e),
        None => sink.close(),
    };
    if let Err(e) = closed {
        // The test stopped at the failed write; what reached the disk ends on a whole row (a whole
        // row group of a Parquet file, with its footer).
        if let Some(dir) = &args.out {
            let _ = sink.keep_whole_rows(&dir.join(samples_name));
        }
        return Err(ToolError::io(what())(e));
    }
    let assessment = sink.finish_unwritten();
    let mut summary = Summary::of(
        &config,
        &assessment,
        outcome,
        fault.as_ref(),
        start.elapsed().as_secs_f64(),
    );
    summary.prediction = Some(prediction);
    if config.compensator.kind == rths_model::config::CompensatorKind::Ambc {
        summary.prediction_at_end = Some(rths_model::preflight::stability::verdict_at(
            &config,
            assessment.last_parameters,
        ));
    }
    summary.gather_warnings(&warnings);
    if let Some(dir) = &args.out {
        let json =
            serde_json::to_string_pretty(&summary).map_err(|e| ToolError::io(what())(e.into()))?;
        std::fs::write(dir.join("summary.json"), json + "\n").map_err(ToolError::io(what()))?;
        tracing::info!(
            dir = %dir.display(),
            peak_rss_mib = ?rths_runtime::report::peak_rss_mib(),
            "results written"
        );
    }
    if args.json {
        outln!("{}", summary.to_json());
    } else {
        outln!("{} ({:.3} s)", summary.one_line(ticks), summary.wall_time_s);
    }
    if !args.json && summary.ticks > 0 {
        outln!(
            "ground motion: peak {:.4} g ({:.1} mm/s²) applied, {} × the record's",
            summary.pga_applied_g,
            summary.pga_applied_mm_s2,
            config.ground_motion.pga_fraction
        );
        let r = &summary.realizability;
        outln!(
            "commands: peak |x_c| {:.3} mm (x_t {:.3} mm), {} ticks beyond ±{} mm, activity {:.4} mm rms{}, \
             chatter {:.2e} mm rms{}, peak force {:.3} of {} kN; realizable: {} ({})",
            r.peak_x_c_mm,
            r.peak_x_t_mm,
            r.clipped_ticks,
            r.converter_range_mm,
            r.activity_rms_mm,
            r.quiet_tail_activity_rms_mm
                .zip(r.quiet_tail_target_rms_mm)
                .map_or(String::new(), |(a, t)| format!(
                    " ({a:.4} mm in the quiet tail, where x_t rings at {t:.4} mm rms)"
                )),
            r.chatter_rms_mm,
            r.quiet_tail_chatter_rms_mm
                .map_or(String::new(), |a| format!(
                    " ({a:.2e} mm in the quiet tail)"
                )),
            r.peak_force_kn,
            r.actuator_capacity_kn,
            r.realizable,
            r.reason
        );
    }
    if let (false, Some(p)) = (args.json, &summary.prediction_at_end) {
        outln!(
            "prediction at the parameters the test ended with: {}",
            p.line()
        );
    }
    match (outcome, outcome.trip()) {
        (_, Some(t)) => Err(ToolError::Tripped(t)),
        (Ending::RigFault { tick }, _) => Err(ToolError::RigFault {
            rig: rig_name,
            tick: tick as usize,
            fault,
        }),
        (Ending::Diverged { tick }, _) => Err(ToolError::Diverged {
            tick: tick as usize,
            t_s: tick as f64 / config.test.fs_hz,
            bound_mm: config.test.divergence_bound_mm,
        }),
        // An offline run ends completed or at one of the stops above.
        _ => Ok(()),
    }
}
