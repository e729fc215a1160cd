//! Synchronisation subspace plots: each measured signal (or the command) against its target, with
//! the 1:1 line.

use super::PlotResult;
use super::axes::*;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

fn draw_subspace<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    pairs: &[Pair],
) -> PlotResult {
    let areas = root.split_evenly((1, pairs.len()));
    for (area, (name, what, target, measured)) in areas.iter().zip(pairs) {
        let (lo, hi) = range(target.iter().chain(measured.iter()).copied());
        let ticks = linear_ticks(lo, hi, 6.0);
        let step = ticks
            .bold
            .windows(2)
            .map(|w| w[1] - w[0])
            .next()
            .unwrap_or(hi - lo);
        let fmt = linear_label(lo, hi, step);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name}: {what} vs target"), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(axis(lo, hi, &ticks), axis(lo, hi, &ticks))?;
        chart
            .configure_mesh()
            .x_desc("target")
            .y_desc(*what)
            .x_label_formatter(&fmt)
            .y_label_formatter(&fmt)
            .draw()?;
        chart.draw_series(LineSeries::new(vec![(lo, lo), (hi, hi)], BLACK))?;
        // One dot per 4 × 4 pixels, each as wide: what overlapping dots would have drawn anyway, and
        // at most ~22 000 dots a panel however widely the loop spreads.
        let cells = (area.dim_in_pixel().0 / 4) as usize;
        chart.draw_series(
            thin_scatter(target, measured, lo, hi, cells)
                .into_iter()
                .map(|p| Circle::new(p, 2, COLOURS[1].filled())),
        )?;
    }
    Ok(())
}

/// One subspace panel: its name, what its y axis shows ("measured", "command"), the target (x) and
/// that signal (y).
pub type Pair<'a> = (&'a str, &'a str, &'a [f64], &'a [f64]);

/// Synchronisation subspace plots (each signal against its target) side by side, with the 1:1 line.
pub fn subspace(stem: &Path, pairs: &[Pair]) -> PlotResult {
    both!(stem, (600 * pairs.len() as u32, 600), draw_subspace(pairs))
}
