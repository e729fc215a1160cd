//! Panels of lines against a common x: the panel and its frame, stacked panels, the swarm's
//! convergence.

use super::PlotResult;
use super::axes::*;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Named series against a common x, drawn as lines in one panel.
pub struct Panel<'a> {
    /// Panel title.
    pub title: String,
    /// Label of the y axis.
    pub y_label: String,
    /// (name, values, colour) of each line.
    pub lines: Vec<(&'a str, &'a [f64], RGBColor)>,
    /// Draw the y axis to at most ± this, the values beyond at its edge (the title says so and gives
    /// the peak): single-tick spikes that would flatten the rest.
    pub clip: Option<f64>,
}

impl<'a> Panel<'a> {
    /// A panel of these lines, coloured in order.
    pub fn new(title: impl Into<String>, y_label: &str, lines: &[(&'a str, &'a [f64])]) -> Self {
        Panel {
            title: title.into(),
            y_label: y_label.into(),
            lines: lines
                .iter()
                .enumerate()
                .map(|(i, (n, v))| (*n, *v, COLOURS[i % COLOURS.len()]))
                .collect(),
            clip: None,
        }
    }
}

/// A line of a panel: its name, values and colour.
pub(super) type Line<'a> = (&'a str, &'a [f64], RGBColor);

/// What a panel's x axis shows: the values, the part drawn, how ticked, its label and a stretch to
/// shade.
pub(super) struct Frame<'a> {
    pub(super) x: &'a [f64],
    pub(super) span: (f64, f64),
    pub(super) axis: XAxis,
    pub(super) label: &'a str,
    pub(super) shade: Option<(f64, f64)>,
}

/// One panel of lines over the frame's span, decimated to its pixel columns; its legend in its
/// header when asked.
pub(super) fn draw_panel<DB: DrawingBackend<ErrorType: 'static>>(
    area: &DrawingArea<DB, Shift>,
    frame: &Frame,
    p: &Panel,
    legend: bool,
) -> PlotResult {
    let (x0, x1) = frame.span;
    let columns = area.dim_in_pixel().0 as usize;
    let mut series: Vec<Vec<(f64, f64)>> = p
        .lines
        .iter()
        .map(|(_, v, _)| decimate(frame.x, v, x0, x1, columns))
        .collect();
    let (mut y0, mut y1) = range(series.iter().flatten().map(|p| p.1));
    let mut title = p.title.clone();
    if let Some(limit) = p.clip {
        let peak = series
            .iter()
            .flatten()
            .map(|p| p.1.abs())
            .fold(0.0, f64::max);
        if peak > limit {
            y0 = y0.max(-1.05 * limit);
            y1 = y1.min(1.05 * limit);
            for pt in series.iter_mut().flatten() {
                pt.1 = pt.1.clamp(y0, y1);
            }
            let u = &p.y_label;
            title += &format!(" (axis cut at ±{limit:.2} {u}; peak {peak:.1} {u})");
        }
    }
    let x_ticks = frame.axis.ticks(x0, x1);
    let y_ticks = linear_ticks(y0, y1, 6.0);
    let mut chart = ChartBuilder::on(area)
        .caption(&title, ("sans-serif", 17))
        .margin(8)
        .margin_right(16)
        .x_label_area_size(36)
        .y_label_area_size(80)
        .build_cartesian_2d(axis(x0, x1, &x_ticks), axis(y0, y1, &y_ticks))?;
    let x_step = x_ticks
        .bold
        .windows(2)
        .map(|w| w[1] - w[0])
        .next()
        .unwrap_or(x1 - x0);
    let x_linear = linear_label(x0, x1, x_step);
    let axis_kind = frame.axis;
    let x_fmt = move |v: &f64| match axis_kind {
        XAxis::Linear => x_linear(v),
        XAxis::Decades => log_label(*v),
        XAxis::Integers => format!("{v:.0}"),
    };
    let y_step = y_ticks
        .bold
        .windows(2)
        .map(|w| w[1] - w[0])
        .next()
        .unwrap_or(y1 - y0);
    let y_fmt = linear_label(y0, y1, y_step);
    chart
        .configure_mesh()
        .x_desc(frame.label)
        .y_desc(&p.y_label)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .draw()?;
    if let Some((a, b)) = frame.shade {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(a.max(x0), y0), (b.min(x1), y1)],
            SHADE.mix(0.25).filled(),
        )))?;
    }
    for (points, (_, _, colour)) in series.into_iter().zip(&p.lines) {
        chart.draw_series(LineSeries::new(points, colour.stroke_width(1)))?;
    }
    if legend {
        let entries: Vec<(&str, RGBColor)> = p.lines.iter().map(|(n, _, c)| (*n, *c)).collect();
        header_legend(area, &entries)?;
    }
    Ok(())
}

fn draw_lines<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x: &[f64],
    x_label: &str,
    x_axis: XAxis,
    panels: &[Panel],
) -> PlotResult {
    let root = if title.is_empty() {
        root.clone()
    } else {
        root.titled(title, ("sans-serif", 20))?
    };
    let areas = root.split_evenly((panels.len(), 1));
    let exact = x
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (x0, x1) = match x_axis {
        _ if exact.0.partial_cmp(&exact.1) != Some(std::cmp::Ordering::Less) => {
            range(x.iter().copied())
        }
        XAxis::Linear => range(x.iter().copied()),
        // Frequencies start and end on the data; generations get a little room.
        XAxis::Decades => exact,
        XAxis::Integers => (exact.0 - 0.3, exact.1 + 0.3),
    };
    let frame = Frame {
        x,
        span: (x0, x1),
        axis: x_axis,
        label: x_label,
        shade: None,
    };
    for (area, p) in areas.iter().zip(panels) {
        draw_panel(area, &frame, p, true)?;
    }
    Ok(())
}

/// Stacked panels of line series against `x` (adaptive parameters, the command, convergence), under
/// `title` (none when empty).
pub fn lines(
    stem: &Path,
    title: &str,
    x: &[f64],
    x_label: &str,
    x_axis: XAxis,
    panels: &[Panel],
) -> PlotResult {
    let header = if title.is_empty() { 0 } else { 36 };
    both!(
        stem,
        (1200, header + 300 * panels.len() as u32),
        draw_lines(title, x, x_label, x_axis, panels)
    )
}

/// The lines of these names and values, coloured in order.
pub(super) fn named<'a>(names: &[&'a str], values: &'a [Vec<f64>]) -> Vec<Line<'a>> {
    names
        .iter()
        .zip(values)
        .enumerate()
        .map(|(i, (n, v))| (*n, v.as_slice(), COLOURS[i % COLOURS.len()]))
        .collect()
}

/// The swarm's convergence: best R2 so far and the generation's mean R2, one tick per generation
/// (or per 2, 5, 10, … of them).
pub fn convergence(out: &Path, history: &[(f64, f64)]) -> PlotResult {
    let g: Vec<f64> = (1..=history.len()).map(|i| i as f64).collect();
    let best: Vec<f64> = history.iter().map(|h| h.0).collect();
    let mean: Vec<f64> = history.iter().map(|h| h.1.min(100.0)).collect();
    lines(
        &out.join("convergence"),
        "",
        &g,
        "generation",
        XAxis::Integers,
        &[
            Panel::new("Best R2 of the swarm", "R2 [%]", &[("best", &best)]),
            Panel::new(
                "Mean R2 of the generation (capped at 100 %)",
                "R2 [%]",
                &[("mean", &mean)],
            ),
        ],
    )
}
