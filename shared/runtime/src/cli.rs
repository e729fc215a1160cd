//! Command-line pieces every binary shares: the config overrides of a run.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use rths_model::config::{CompensatorKind, Config, Integrator, Overrun, Pacing, absolute};
use rths_model::error::InputError;
use std::path::PathBuf;
use std::str::FromStr;

/// A command-line value that is one of an enum's names (its config names, listed in `--help`).
pub fn choice<T>() -> impl TypedValueParser<Value = T>
where
    T: FromStr + strum::VariantNames + Clone + Send + Sync + 'static,
    T::Err: std::error::Error + Send + Sync + 'static,
{
    PossibleValuesParser::new(T::VARIANTS).try_map(|s| s.parse::<T>())
}

/// A config file and what the command line changes in it.
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArgs {
    /// The test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    pub config: PathBuf,
    /// Compensator (default: the config's).
    #[arg(long, value_parser = choice::<CompensatorKind>())]
    pub compensator: Option<CompensatorKind>,
    /// Seed of the sensor noise (default: the config's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Ground-motion record, a two-column CSV or a PEER .AT2 file (default: the config's).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Fraction of the record's PGA to apply (default: the config's).
    #[arg(long)]
    pub scale: Option<f64>,
    /// Run only the first SECONDS of the record.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Discretisation (default: the config's).
    #[arg(long, value_parser = choice::<Integrator>())]
    pub integrator: Option<Integrator>,
    /// Switch every sensor's noise off.
    #[arg(long)]
    pub no_noise: bool,
    /// The rig behind the plant (default: the config's).
    #[arg(long, value_parser = choice::<rths_model::config::RigKind>())]
    pub rig: Option<rths_model::config::RigKind>,
    /// Switch on force tracking: spring estimate, coupling lead and the robust AMBC law.
    #[arg(long)]
    pub force_tracking: bool,
    /// The samples file's format, samples.csv or samples.parquet (default: the config's
    /// `[output] format`, csv).
    #[arg(long, value_parser = choice::<rths_model::config::SampleFormat>())]
    pub format: Option<rths_model::config::SampleFormat>,
}

/// The real-time settings the command line can change.
#[derive(Debug, Clone, clap::Args)]
pub struct RealtimeArgs {
    /// Wall-clock or free pacing (default: the config's).
    #[arg(long, value_parser = choice::<Pacing>())]
    pub pacing: Option<Pacing>,
    /// What the rig does on a late command (default: the config's).
    #[arg(long, value_parser = choice::<Overrun>())]
    pub overrun: Option<Overrun>,
    /// The CPU to pin all three daemons to, or `none` for no pinning (default: the config's
    /// `[realtime] cpu`). scripts/run.sh holds each pinned CPU for its test: a second test on a CPU
    /// a running test holds is refused.
    #[arg(long, value_name = "N|none")]
    pub cpu: Option<CpuPin>,
}

/// A CPU to pin to (`--cpu N`), or none (`--cpu none`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CpuPin(pub Option<usize>);

impl FromStr for CpuPin {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "none" {
            return Ok(CpuPin(None));
        }
        s.parse().map(|n| CpuPin(Some(n))).map_err(|_| {
            format!("`{s}` is not a CPU: give its number (0, 1, …), or `none` for no pinning")
        })
    }
}

impl ConfigArgs {
    /// Loads the config, applies the overrides and validates the result.
    pub fn load(&self) -> Result<Config, InputError> {
        let mut c = Config::load(&self.config)?;
        if let Some(k) = self.compensator {
            c.compensator.kind = k;
        }
        if let Some(s) = self.seed {
            c.test.seed = s;
        }
        if let Some(r) = &self.record {
            c.ground_motion.record = absolute(r);
        }
        if let Some(s) = self.scale {
            c.ground_motion.pga_fraction = s;
        }
        if let Some(d) = self.duration {
            c.test.duration_s = Some(d);
        }
        if let Some(i) = self.integrator {
            c.test.integrator = i;
        }
        if self.no_noise {
            c.sensors.silence();
        }
        if let Some(r) = self.rig {
            c.rig.kind = r;
        }
        if self.force_tracking {
            c.enable_force_tracking(true);
        }
        if let Some(f) = self.format {
            c.output.format = f;
        }
        c.validate().map_err(|e| match e {
            InputError::Invalid { key, value, reason } => InputError::Invalid {
                key: format!("{key} (after command-line overrides)"),
                value,
                reason,
            },
            other => other,
        })?;
        Ok(c)
    }
}

impl RealtimeArgs {
    /// Applies the overrides to a loaded config.
    pub fn apply(&self, c: &mut Config) {
        if let Some(p) = self.pacing {
            c.realtime.pacing = p;
        }
        if let Some(o) = self.overrun {
            c.realtime.overrun = o;
        }
        if let Some(CpuPin(cpu)) = self.cpu {
            c.realtime.cpu = cpu;
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_cpu_is_a_number_or_none() {
        assert_eq!("1".parse::<CpuPin>(), Ok(CpuPin(Some(1))));
        assert_eq!("none".parse::<CpuPin>(), Ok(CpuPin(None)));
        assert!(
            "-1".parse::<CpuPin>()
                .unwrap_err()
                .contains("`-1` is not a CPU")
        );
    }
}
