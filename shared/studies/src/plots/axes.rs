//! The toolkit of every figure: data ranges and decimation, round ticks on linear, log and whole
//! number axes, their labels, the axis type that puts ticks where it is told, colours and the
//! header legend.

use super::PlotResult;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;

/// The range of the finite values, 5 % of its width added either side ([-1, 1] when there are none).
pub(super) fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = 0.05 * (hi - lo).max(1e-12);
    (lo - pad, hi + pad)
}

/// The points of `(x, y)` with x in [x0, x1], reduced to the minimum and the maximum of each of
/// `columns` equal columns (in their order): a line through them looks the same at that width and
/// keeps every peak. Non-finite values are left out.
pub fn decimate(x: &[f64], y: &[f64], x0: f64, x1: f64, columns: usize) -> Vec<(f64, f64)> {
    type Point = (usize, f64, f64);
    let columns = columns.max(1);
    let width = (x1 - x0).max(f64::MIN_POSITIVE);
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(2 * columns + 2);
    let flush = |out: &mut Vec<(f64, f64)>, (_, lo, hi): (usize, Point, Point)| {
        let (a, b) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
        out.push((a.1, a.2));
        if b.0 != a.0 {
            out.push((b.1, b.2));
        }
    };
    let mut column: Option<(usize, Point, Point)> = None;
    for (i, (&xi, &yi)) in x.iter().zip(y).enumerate() {
        if !((x0..=x1).contains(&xi) && yi.is_finite()) {
            continue;
        }
        let c = (((xi - x0) / width * columns as f64) as usize).min(columns - 1);
        let p = (i, xi, yi);
        match &mut column {
            Some((cc, lo, hi)) if *cc == c => {
                if yi < lo.2 {
                    *lo = p;
                }
                if yi > hi.2 {
                    *hi = p;
                }
            }
            _ => {
                if let Some(done) = column.take() {
                    flush(&mut out, done);
                }
                column = Some((c, p, p));
            }
        }
    }
    if let Some(done) = column {
        flush(&mut out, done);
    }
    out
}

/// The points of a trajectory (a[i], b[i]) in [lo, hi]², at most one per cell of a `cells` × `cells`
/// grid: the dots a scatter plot would draw on top of each other are drawn once.
pub(super) fn thin_scatter(
    a: &[f64],
    b: &[f64],
    lo: f64,
    hi: f64,
    cells: usize,
) -> Vec<(f64, f64)> {
    let cells = cells.max(1);
    let width = (hi - lo).max(f64::MIN_POSITIVE);
    let cell = |v: f64| (((v - lo) / width * cells as f64).max(0.0) as usize).min(cells - 1);
    let mut seen = vec![false; cells * cells];
    a.iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .filter_map(|(&x, &y)| {
            let k = cell(x) * cells + cell(y);
            (!seen[k]).then(|| {
                seen[k] = true;
                (x, y)
            })
        })
        .collect()
}

/// The tick marks of an axis, in its units: labelled (bold) points and the light grid between.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Ticks {
    pub(super) bold: Vec<f64>,
    pub(super) light: Vec<f64>,
}

/// 1, 2 or 5 × 10^k: the round step that cuts `span` into about `count` parts.
pub(super) fn nice_step(span: f64, count: f64) -> f64 {
    let raw = (span / count).max(1e-300);
    let magnitude = 10f64.powf(raw.log10().floor());
    let r = raw / magnitude;
    let m = if r <= 1.0 {
        1.0
    } else if r <= 2.0 {
        2.0
    } else if r <= 5.0 {
        5.0
    } else {
        10.0
    };
    m * magnitude
}

/// The multiples of `step` in [lo, hi].
pub(super) fn multiples(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).take(1000).map(|i| i as f64 * step).collect()
}

/// Round ticks of a linear axis, about `count` labelled.
pub(super) fn linear_ticks(lo: f64, hi: f64, count: f64) -> Ticks {
    let step = nice_step(hi - lo, count);
    Ticks {
        bold: multiples(lo, hi, step),
        light: multiples(lo, hi, step / 5.0),
    }
}

/// Ticks of an axis of log10 values: the decades labelled (with 2 and 5 when it spans under two
/// decades), 2…9 of each decade light.
pub(super) fn log_ticks(lo: f64, hi: f64) -> Ticks {
    let decades = (lo.floor() as i64)..=(hi.ceil() as i64);
    let at = |ms: &[f64]| -> Vec<f64> {
        decades
            .clone()
            .flat_map(|k| ms.iter().map(move |m| k as f64 + m.log10()))
            .filter(|v| *v >= lo && *v <= hi)
            .collect()
    };
    let bold = if hi - lo < 2.0 {
        at(&[1.0, 2.0, 5.0])
    } else {
        at(&[1.0])
    };
    Ticks {
        bold,
        light: at(&[2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]),
    }
}

/// Whole numbers in [lo, hi], every one or every 2, 5, 10, … so that about ten are labelled.
pub(super) fn integer_ticks(lo: f64, hi: f64) -> Ticks {
    let step = nice_step(hi - lo, 10.0).max(1.0).round();
    Ticks {
        bold: multiples(lo, hi, step),
        light: if step > 1.0 {
            multiples(lo, hi, 1.0)
        } else {
            Vec::new()
        },
    }
}

/// The label of a point of a log10 axis: its value, with as many decimals as it needs (0.1, 2, 100).
pub(super) fn log_label(v: f64) -> String {
    let x = 10f64.powf(v);
    let decimals = (-x.log10() - 1e-9).ceil().max(0.0) as usize;
    format!("{x:.decimals$}")
}

/// The labels of a linear axis over [lo, hi] ticked every `step`.
pub(super) fn linear_label(lo: f64, hi: f64, step: f64) -> impl Fn(&f64) -> String {
    let big = lo.abs().max(hi.abs());
    // Parameters that drift by 1e-5 of their value, or tiny values, need scientific labels.
    let scientific = (hi - lo) < 1e-3 * big || big < 1e-3;
    let decimals = (-step.log10().floor()).clamp(0.0, 8.0) as usize;
    move |v: &f64| {
        if scientific {
            format!("{v:.3e}")
        } else {
            // No "-0.0" at the origin.
            let v = if v.abs() < 1e-9 * step { 0.0 } else { *v };
            format!("{v:.decimals$}")
        }
    }
}

/// A linear f64 axis that puts its tick marks and grid where it is told (decades, whole numbers),
/// not where plotters would.
#[derive(Debug, Clone)]
pub(super) struct Axis {
    lo: f64,
    hi: f64,
    ticks: Ticks,
}

impl Ranged for Axis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        // As plotters' own f64 axis maps.
        let r = (value - self.lo) / (self.hi - self.lo);
        let pixels = f64::from(limit.1 - limit.0);
        if !r.is_finite() {
            return limit.0;
        }
        limit.0 + (pixels * r + 1e-3).floor() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.ticks.light.clone()
        } else {
            self.ticks.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// An axis over [lo, hi] with these ticks.
pub(super) fn axis(lo: f64, hi: f64, ticks: &Ticks) -> Axis {
    Axis {
        lo,
        hi,
        ticks: ticks.clone(),
    }
}

/// The coordinates of every chart here but the maps: both axes with their own ticks.
pub(super) type Coords = Cartesian2d<Axis, Axis>;

/// How an x axis is read and ticked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum XAxis {
    /// Linear, round ticks.
    Linear,
    /// The values are log10 of the quantity; ticks at decades, labelled with the quantity.
    Decades,
    /// Whole numbers only (generations).
    Integers,
}

impl XAxis {
    pub(super) fn ticks(self, lo: f64, hi: f64) -> Ticks {
        match self {
            XAxis::Linear => linear_ticks(lo, hi, 10.0),
            XAxis::Decades => log_ticks(lo, hi),
            XAxis::Integers => integer_ticks(lo, hi),
        }
    }
}

/// The colours of lines in order: black, red, blue, green, purple, orange.
pub(super) const COLOURS: [RGBColor; 6] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

/// The colour of the command x_c wherever it is drawn.
pub(super) const COMMAND: RGBColor = COLOURS[3];

/// The shade of the zoom window on the full records.
pub(super) const SHADE: RGBColor = RGBColor(255, 190, 60);

/// A row of legend entries (a short line in the colour, the name), right-aligned at the top of
/// `area`: in the panel's header, beside its title, never over the data.
pub(super) fn header_legend<DB: DrawingBackend<ErrorType: 'static>>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(&str, RGBColor)],
) -> PlotResult {
    let font = TextStyle::from(("sans-serif", 14).into_font());
    let mut x = area.dim_in_pixel().0 as i32 - 20;
    for (name, colour) in entries.iter().rev() {
        let (w, _) = area.estimate_text_size(name, &font)?;
        // The estimate runs a little short of what is drawn.
        x -= (1.15 * w as f64) as i32 + 4;
        area.draw(&Text::new(name.to_string(), (x, 6), font.clone()))?;
        x -= 26;
        area.draw(&PathElement::new(
            vec![(x, 13), (x + 20, 13)],
            colour.stroke_width(2),
        ))?;
        x -= 16;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn decimation_keeps_a_single_tick_spike_and_at_most_two_points_a_column() {
        let x: Vec<f64> = (0..100_000).map(|i| i as f64 / 4096.0).collect();
        let mut y: Vec<f64> = x.iter().map(|t| (2.0 * t).sin()).collect();
        y[54_321] = 60.0;
        y[12_345] = -70.0;
        let (x0, x1) = (x[0], x[x.len() - 1]);
        let d = decimate(&x, &y, x0, x1, 1000);
        assert!(d.len() <= 2000, "{} points", d.len());
        assert!(d.len() > 1000, "{} points", d.len());
        assert!(d.contains(&(x[54_321], 60.0)) && d.contains(&(x[12_345], -70.0)));
        // In time order, so that the line goes where the series goes.
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn decimation_keeps_only_the_window_and_leaves_short_series_whole() {
        let x: Vec<f64> = (0..50).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| v * v).collect();
        assert_eq!(decimate(&x, &y, 0.0, 49.0, 1000).len(), 50);
        let d = decimate(&x, &y, 10.0, 20.0, 1000);
        assert_eq!(d.first(), Some(&(10.0, 100.0)));
        assert_eq!(d.last(), Some(&(20.0, 400.0)));
    }

    #[test]
    fn log_axes_are_ticked_at_decades_and_labelled_with_the_value() {
        let t = log_ticks(-1.0, 2.5f64.log10() + 1.0);
        let labels: Vec<String> = t.bold.iter().map(|v| log_label(*v)).collect();
        assert_eq!(labels, ["0.1", "1", "10"]);
        let narrow = log_ticks(-0.5, 1.2);
        let labels: Vec<String> = narrow.bold.iter().map(|v| log_label(*v)).collect();
        assert_eq!(labels, ["0.5", "1", "2", "5", "10"]);
    }

    #[test]
    fn generations_are_ticked_at_whole_numbers_only() {
        let few = integer_ticks(0.8, 6.2);
        assert_eq!(few.bold, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let many = integer_ticks(0.0, 50.0);
        assert!(many.bold.iter().all(|g| g.fract() == 0.0) && many.bold.len() <= 11);
    }
}
