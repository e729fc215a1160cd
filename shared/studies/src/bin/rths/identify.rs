//! `rths identify`: the rig identified from an open-loop chirp (Eq 11).

use crate::error::ToolError;
use rths_model::config::{Config, RigKind};
use rths_studies::identify::{Chirp, better_fit, identified_toml, identify_rig_specimen};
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
    /// The rig to identify (default: the config's; `udp` drives the target `[rig.udp]` names).
    #[arg(long, value_parser = rths_runtime::cli::choice::<RigKind>())]
    rig: Option<RigKind>,
    /// Also refine the model in the time domain (output error, as MATLAB's `tfest`) and print both
    /// fits; identified.toml keeps the better one and says which.
    #[arg(long)]
    output_error: bool,
    /// Output directory for identified.toml.
    #[arg(long, default_value = "runs/identify")]
    out: PathBuf,
}

/// Identifies the config's rig (or `--rig`), writes identified.toml (with `--output-error`, the
/// better of the two fits) and prints it.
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
    if let Some(r) = a.rig {
        config.rig.kind = r;
    }
    let rig_name = config.rig.kind.name();
    let rig_error = |fault| ToolError::Rig {
        rig: rig_name,
        fault,
    };
    let mut rig = rths_runtime::rigs::build(&config).map_err(rig_error)?;
    let chirp = Chirp {
        duration_s: duration,
        amplitude_mm: amplitude,
        ..Default::default()
    };
    let (found, refined, tangent) =
        identify_rig_specimen(&config, &chirp, rig.as_mut(), a.output_error).map_err(rig_error)?;
    let (kept, fit, other) = better_fit(found, refined);
    let text = identified_toml(&kept, fit, other.as_ref(), &chirp, &config);
    std::fs::create_dir_all(&a.out)
        .map_err(ToolError::io(format!("create {}", a.out.display())))?;
    std::fs::write(a.out.join("identified.toml"), &text)
        .map_err(ToolError::io("write identified.toml"))?;
    out!("{text}");
    if a.output_error {
        match other {
            Some((o, f)) => {
                let m = o.model.monic();
                outln!(
                    "# Not written, {}: fit {:.3} %: {:.6e} / (s^3 + {:.6e} s^2 + {:.6e} s + {:.6e})",
                    f.name(),
                    o.fit_pct,
                    m.num[0],
                    m.den[1],
                    m.den[2],
                    m.den[3]
                );
            }
            None => outln!(
                "# output-error refinement: could not start from the model above (written: {})",
                fit.name()
            ),
        }
        outln!(
            "# identified.toml: {} (fit {:.3} %), the better fit",
            fit.name(),
            kept.fit_pct
        );
    }
    // What the specimen showed: a yielding one is stiff at small amplitude and soft at large, a
    // softer spring as soft in both.
    outln!(
        "# Specimen tangent stiffness (loading, {} against x_e): {:.3} kN/mm at small amplitude \
         (|x_e| up to 1/4 of its peak {:.4} mm), {:.3} kN/mm at large (1/2 of it and beyond); \
         the config's k_e {:.3} kN/mm",
        tangent.force,
        tangent.small_kn_per_mm,
        tangent.peak_x_e_mm,
        tangent.large_kn_per_mm,
        config.specimen.stiffness_kn_per_mm
    );
    Ok(())
}
