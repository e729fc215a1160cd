//! The figures of a run directory, from its samples: time histories, adaptive parameters, the
//! command, subspace plots, the specimen's hysteresis loop.

use super::PlotError;
use super::subspace::subspace;
use super::{history, parameters};
use rths_model::tick::virtual_test::Sample;
use std::path::Path;

/// One column of the samples.
pub(super) fn column(s: &[Sample], f: fn(&Sample) -> f64) -> Vec<f64> {
    s.iter().map(f).collect()
}

/// The case and criteria of a run from its summary.json, for the figures' titles; the directory's
/// name when it has none.
pub(super) fn run_title(dir: &Path) -> String {
    let name = dir
        .file_name()
        .map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into());
    let summary = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let Some(v) = summary else {
        return format!("run {name}");
    };
    let text = |k: &str| v.get(k).and_then(serde_json::Value::as_str);
    let mut title = text("compensator").unwrap_or("run").to_string();
    if let Some(test) = text("test") {
        title += &format!(" ({test})");
    }
    let criteria: Vec<String> = [("J2", "j2_pct"), ("A2", "a2_pct"), ("J4", "j4_pct")]
        .iter()
        .filter_map(|(label, key)| {
            let x = v.get(*key)?.as_f64()?;
            Some(format!("{label} {x:.3} %"))
        })
        .collect();
    if !criteria.is_empty() {
        title += &format!(": {}", criteria.join(", "));
    }
    if let Some(status) = text("status").filter(|s| *s != "completed") {
        title += &format!(" [{status}]");
    }
    title
}

/// The figures of a run directory, into `<dir>/figures/`: time histories of force, displacement and
/// command with their errors, each beside a zoom on the peak response; the adaptive parameters; the
/// command against its target; the synchronisation subspace plots; the specimen's hysteresis loop
/// when the run's config.toml has a hysteretic specimen. Returns the files.
pub fn run_figures(dir: &Path) -> Result<Vec<std::path::PathBuf>, PlotError> {
    let path = rths_results::samples::samples_file(dir);
    let (t, s) = rths_results::samples::read_samples(&path)?;
    if s.is_empty() {
        return Err(PlotError::NoRows { path });
    }
    let out = dir.join("figures");
    std::fs::create_dir_all(&out).map_err(|source| PlotError::CreateDir {
        path: out.clone(),
        source,
    })?;
    let title = run_title(dir);
    let history = history::time_histories(&out, &title, &t, &s)?;
    let params = parameters::parameters(&out, &title, &t, &s)?;
    let command = history::command(&out, &title, &t, &s)?;
    let (f_t, f_m, x_t, x_p, x_c) = (
        column(&s, |s| s.f_t),
        column(&s, |s| s.f_m),
        column(&s, |s| s.x_t),
        column(&s, |s| s.x_p),
        column(&s, |s| s.x_c),
    );
    let ssp = out.join("subspace");
    subspace(
        &ssp,
        &[
            ("force [kN]", "measured", &f_t, &f_m),
            ("displacement [mm]", "measured", &x_t, &x_p),
            // Not a measurement: what the compensator sent for that target.
            ("command x_c [mm]", "command", &x_t, &x_c),
        ],
    )?;
    // The specimen's loop, when the run's config (beside its samples) has a hysteretic specimen.
    let config = rths_model::config::Config::load(&dir.join("config.toml")).ok();
    let loop_ = super::hysteresis::hysteresis(&out, &title, config.as_ref(), &s)?;
    Ok([history, params, command, ssp]
        .into_iter()
        .chain(loop_)
        .flat_map(|p| [p.with_extension("png"), p.with_extension("svg")])
        .collect())
}
