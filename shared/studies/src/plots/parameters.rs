//! The adaptive parameters of a run, each as its change from its first value.

use super::PlotError;
use super::axes::*;
use super::lines::*;
use rths_model::tick::virtual_test::Sample;
use std::path::{Path, PathBuf};

/// The compensator's parameters a0..a3, each as its change from the first tick's value in %, into
/// `<out>/parameters`; returns its stem.
pub(super) fn parameters(
    out: &Path,
    title: &str,
    t: &[f64],
    s: &[Sample],
) -> Result<PathBuf, PlotError> {
    // Each parameter as its change from the first tick's value, in %: they differ by seven decades.
    let a: Vec<Vec<f64>> = (0..4)
        .map(|i| {
            let a0 = s[0].a[i];
            s.iter()
                .map(|r| {
                    if a0 != 0.0 {
                        100.0 * (r.a[i] / a0 - 1.0)
                    } else {
                        r.a[i]
                    }
                })
                .collect()
        })
        .collect();
    let params = out.join("parameters");
    let names = ["a0", "a1", "a2", "a3"];
    let units = ["", " s", " s²", " s³"];
    let panels: Vec<Panel> = (0..4)
        .map(|i| {
            Panel::new(
                format!(
                    "Compensator parameter {} (start {:.4e}{})",
                    names[i], s[0].a[i], units[i]
                ),
                "change [%]",
                &[(names[i], &a[i])],
            )
        })
        .collect();
    lines(&params, title, t, "time [s]", XAxis::Linear, &panels)?;
    Ok(params)
}
