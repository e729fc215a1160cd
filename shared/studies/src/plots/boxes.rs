//! Box plots: the R2 and criteria of a Monte Carlo study (Fig 10).

use super::PlotResult;
use super::axes::*;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One box plot panel: its title and (label, values) of each box.
pub type BoxCase<'a> = (&'a str, Vec<(String, Vec<f64>)>);

/// The upper end of a box plot's whisker: the largest value within 1.5 IQR above the third quartile.
pub(super) fn upper_whisker(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return f64::NEG_INFINITY;
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((p * (v.len() - 1) as f64).round()) as usize];
    let limit = q(0.75) + 1.5 * (q(0.75) - q(0.25));
    v.iter()
        .rev()
        .copied()
        .find(|&x| x <= limit)
        .unwrap_or(q(0.75))
}

/// How the values of a box plot are put on its y axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scale {
    /// Linear from 0 (or the lowest value) to the highest whisker.
    Linear,
    /// Logarithmic over every value: cases decades apart share one panel.
    Log,
}

impl Scale {
    /// Where `v` goes on the axis.
    fn at(self, v: f64) -> f64 {
        match self {
            Scale::Linear => v,
            Scale::Log => v.max(1e-12).log10(),
        }
    }
}

/// One box of a box plot: quartiles, whiskers at 1.5 IQR, and the outliers, computed on the values
/// and drawn where `scale` puts them.
pub(super) fn draw_box<DB: DrawingBackend<ErrorType: 'static>>(
    chart: &mut ChartContext<DB, Coords>,
    x: f64,
    values: &[f64],
    colour: RGBColor,
    scale: Scale,
) -> PlotResult {
    let mut v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return Ok(());
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        let i = p * (v.len() - 1) as f64;
        let (a, b) = (v[i.floor() as usize], v[i.ceil() as usize]);
        a + (b - a) * (i - i.floor())
    };
    let (q1, q2, q3) = (q(0.25), q(0.5), q(0.75));
    let iqr = q3 - q1;
    let lo = v
        .iter()
        .copied()
        .find(|&x| x >= q1 - 1.5 * iqr)
        .unwrap_or(q1);
    let hi = v
        .iter()
        .rev()
        .copied()
        .find(|&x| x <= q3 + 1.5 * iqr)
        .unwrap_or(q3);
    let at = |y: f64| scale.at(y);
    let w = 0.15;
    chart.draw_series(std::iter::once(Rectangle::new(
        [(x - w, at(q1)), (x + w, at(q3))],
        colour.mix(0.3).filled(),
    )))?;
    chart.draw_series(std::iter::once(Rectangle::new(
        [(x - w, at(q1)), (x + w, at(q3))],
        colour.stroke_width(1),
    )))?;
    let segments = [
        vec![(x - w, at(q2)), (x + w, at(q2))],
        vec![(x, at(q3)), (x, at(hi))],
        vec![(x, at(q1)), (x, at(lo))],
    ];
    chart.draw_series(
        segments
            .into_iter()
            .map(|p| PathElement::new(p, colour.stroke_width(2))),
    )?;
    // Outliers beyond the panel's top are counted at the top edge rather than squashing the boxes.
    let top = chart.y_range().end;
    chart.draw_series(
        v.iter()
            .filter(|&&y| (y < lo || y > hi) && at(y) <= top)
            .map(|&y| Cross::new((x, at(y)), 3, colour)),
    )?;
    let above = v.iter().filter(|&&y| at(y) > top).count();
    if above > 0 {
        let label = format!("{above} above ▲");
        chart.draw_series(std::iter::once(Text::new(
            label,
            (x - w, top),
            ("sans-serif", 13).into_font().color(&colour),
        )))?;
    }
    Ok(())
}

fn draw_boxes<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    y_label: &str,
    cases: &[BoxCase],
    scale: Scale,
) -> PlotResult {
    let areas = root.split_evenly((1, cases.len()));
    for (ci, (area, (case, groups))) in areas.iter().zip(cases).enumerate() {
        let all = || groups.iter().flat_map(|(_, v)| v.iter().copied());
        let (y0, y1, ticks) = match scale {
            Scale::Linear => {
                let (y0, y_max) = range(all());
                // Top of the panel: the highest upper whisker with some room, or the data when it is
                // lower.
                let whisker = groups
                    .iter()
                    .map(|(_, v)| upper_whisker(v))
                    .fold(f64::NEG_INFINITY, f64::max);
                let y1 = if whisker.is_finite() {
                    (whisker + 0.3 * (whisker - y0.max(0.0))).min(y_max)
                } else {
                    y_max
                };
                let y0 = y0.max(0.0);
                (y0, y1, linear_ticks(y0, y1, 8.0))
            }
            Scale::Log => {
                // Every value in the panel, a tenth of a decade of room either side.
                let (lo, hi) = range(all().filter(|v| *v > 0.0).map(|v| v.log10()));
                let (y0, y1) = (lo - 0.1, hi + 0.1);
                (y0, y1, log_ticks(y0, y1))
            }
        };
        let labels: Vec<String> = groups.iter().map(|(l, _)| l.clone()).collect();
        let x_ticks = Ticks {
            bold: (0..groups.len()).map(|i| i as f64).collect(),
            light: Vec::new(),
        };
        let mut chart = ChartBuilder::on(area)
            .caption(*case, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(
                axis(-0.5, groups.len() as f64 - 0.5, &x_ticks),
                axis(y0, y1, &ticks),
            )?;
        let step = ticks
            .bold
            .windows(2)
            .map(|w| w[1] - w[0])
            .next()
            .unwrap_or(y1 - y0);
        let linear = linear_label(y0, y1, step);
        let y_fmt = move |v: &f64| match scale {
            Scale::Linear => linear(v),
            Scale::Log => log_label(*v),
        };
        chart
            .configure_mesh()
            .x_label_formatter(&|x| {
                labels
                    .get(x.round().max(0.0) as usize)
                    .cloned()
                    .unwrap_or_default()
            })
            .y_label_formatter(&y_fmt)
            .y_desc(y_label)
            .draw()?;
        for (i, (_, v)) in groups.iter().enumerate() {
            draw_box(
                &mut chart,
                i as f64,
                v,
                COLOURS[(ci + 1) % COLOURS.len()],
                scale,
            )?;
        }
    }
    Ok(())
}

/// Box plots of a criterion: one panel per case, one box per group (Fig 10), on a linear or a log
/// axis.
pub fn boxes(stem: &Path, y_label: &str, cases: &[BoxCase], scale: Scale) -> PlotResult {
    both!(
        stem,
        (420 * cases.len() as u32, 480),
        draw_boxes(y_label, cases, scale)
    )
}

/// R2 box plots of a Monte Carlo study, one panel per case and one box per level (Fig 10), and A2, J2
/// and J4 of every case side by side at the highest level, on a log axis (the uncompensated case is
/// two decades above the others).
pub fn montecarlo_figures(out: &Path, r: &crate::montecarlo::MonteCarloStudyResult) -> PlotResult {
    let mut cases: Vec<BoxCase> = Vec::new();
    for row in &r.table {
        let values: Vec<f64> = r
            .runs
            .iter()
            .filter(|x| {
                x.compensator == row.compensator
                    && x.level_pct == row.level_pct
                    && x.diverged_at_tick.is_none()
            })
            .map(|x| x.metrics.j2_pct)
            .collect();
        let group = (format!("{} %", row.level_pct), values);
        match cases.iter_mut().find(|(c, _)| *c == row.compensator) {
            Some((_, groups)) => groups.push(group),
            None => cases.push((row.compensator, vec![group])),
        }
    }
    boxes(
        &out.join("r2-boxplot"),
        "J2 per run (R2 is their mean) [%]",
        &cases,
        Scale::Linear,
    )?;
    // The force and end-to-end errors of every case side by side, at the highest level.
    let Some(level) = r.table.iter().map(|row| row.level_pct).reduce(f64::max) else {
        return Ok(());
    };
    type Criterion = fn(&rths_model::evaluation::metrics::Metrics) -> f64;
    let criteria: [(&str, Criterion); 3] = [
        ("A2", |m| m.a2_pct),
        ("J2", |m| m.j2_pct),
        ("J4", |m| m.j4_pct),
    ];
    type Groups = Vec<(String, Vec<f64>)>;
    let panels: Vec<(String, Groups)> = criteria
        .iter()
        .map(|(name, f)| {
            let groups = r
                .table
                .iter()
                .filter(|row| row.level_pct == level)
                .map(|row| {
                    let values = r
                        .runs
                        .iter()
                        .filter(|x| {
                            x.compensator == row.compensator
                                && x.level_pct == level
                                && x.diverged_at_tick.is_none()
                        })
                        .map(|x| f(&x.metrics))
                        .collect();
                    (row.compensator.to_string(), values)
                })
                .collect();
            (format!("{name} at {level} %"), groups)
        })
        .collect();
    let panels: Vec<BoxCase> = panels
        .iter()
        .map(|(t, g)| (t.as_str(), g.clone()))
        .collect();
    boxes(
        &out.join("criteria-boxplot"),
        "per run [%] (completed runs), log scale",
        &panels,
        Scale::Log,
    )
}
