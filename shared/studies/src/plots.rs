//! Figures, each written as PNG and SVG: time histories, synchronisation subspace plots and adaptive
//! parameters of a run (Fig 11), R2 box plots of a Monte Carlo study (Fig 10), the swarm's
//! convergence, and the Bode plot of the rig's models (Fig 6).
//!
//! Long series are drawn through the minimum and maximum of each pixel column ([`decimate`]): every
//! peak stays, a single-tick spike too, and a run's SVGs stay small.

use plotters::coord::Shift;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

/// The font of the PNG figures, shipped with the project (DejaVu Sans, see data/fonts).
static FONT: &[u8] = include_bytes!("../../../data/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// A plotting failure, with the file it concerns.
pub type PlotResult = Result<(), String>;

/// Draws one figure into `<stem>.png` and `<stem>.svg` by calling the same generic drawing
/// function on both backends.
macro_rules! both {
    ($stem:expr, $size:expr, $draw:ident ( $($arg:expr),* )) => {{
        register_font();
        let png = $stem.with_extension("png");
        {
            let root = BitMapBackend::new(&png, $size).into_drawing_area();
            root.fill(&WHITE).map_err(|e| e.to_string())?;
            $draw(&root, $($arg),*)?;
            root.present().map_err(|e| format!("{}: {e}", png.display()))?;
        }
        let svg = $stem.with_extension("svg");
        let root = SVGBackend::new(&svg, $size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        $draw(&root, $($arg),*)?;
        root.present().map_err(|e| format!("{}: {e}", svg.display()))
    }};
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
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
fn thin_scatter(a: &[f64], b: &[f64], lo: f64, hi: f64, cells: usize) -> Vec<(f64, f64)> {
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
struct Ticks {
    bold: Vec<f64>,
    light: Vec<f64>,
}

/// 1, 2 or 5 × 10^k: the round step that cuts `span` into about `count` parts.
fn nice_step(span: f64, count: f64) -> f64 {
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
fn multiples(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).take(1000).map(|i| i as f64 * step).collect()
}

/// Round ticks of a linear axis, about `count` labelled.
fn linear_ticks(lo: f64, hi: f64, count: f64) -> Ticks {
    let step = nice_step(hi - lo, count);
    Ticks {
        bold: multiples(lo, hi, step),
        light: multiples(lo, hi, step / 5.0),
    }
}

/// Ticks of an axis of log10 values: the decades labelled (with 2 and 5 when it spans under two
/// decades), 2…9 of each decade light.
fn log_ticks(lo: f64, hi: f64) -> Ticks {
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
fn integer_ticks(lo: f64, hi: f64) -> Ticks {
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
fn log_label(v: f64) -> String {
    let x = 10f64.powf(v);
    let decimals = (-x.log10() - 1e-9).ceil().max(0.0) as usize;
    format!("{x:.decimals$}")
}

/// The labels of a linear axis over [lo, hi] ticked every `step`.
fn linear_label(lo: f64, hi: f64, step: f64) -> impl Fn(&f64) -> String {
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
struct Axis {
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
fn axis(lo: f64, hi: f64, ticks: &Ticks) -> Axis {
    Axis {
        lo,
        hi,
        ticks: ticks.clone(),
    }
}

/// The coordinates of every chart here but the maps: both axes with their own ticks.
type Coords = Cartesian2d<Axis, Axis>;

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
    fn ticks(self, lo: f64, hi: f64) -> Ticks {
        match self {
            XAxis::Linear => linear_ticks(lo, hi, 10.0),
            XAxis::Decades => log_ticks(lo, hi),
            XAxis::Integers => integer_ticks(lo, hi),
        }
    }
}

/// One box plot panel: its title and (label, values) of each box.
pub type BoxCase<'a> = (&'a str, Vec<(String, Vec<f64>)>);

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

const COLOURS: [RGBColor; 6] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

/// The colour of the command x_c wherever it is drawn.
const COMMAND: RGBColor = COLOURS[3];

/// The shade of the zoom window on the full records.
const SHADE: RGBColor = RGBColor(255, 190, 60);

/// What a panel's x axis shows: the values, the part drawn, how ticked, its label and a stretch to
/// shade.
struct Frame<'a> {
    x: &'a [f64],
    span: (f64, f64),
    axis: XAxis,
    label: &'a str,
    shade: Option<(f64, f64)>,
}

/// A row of legend entries (a short line in the colour, the name), right-aligned at the top of
/// `area`: in the panel's header, beside its title, never over the data.
fn header_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(&str, RGBColor)],
) -> Result<(), String> {
    let font = TextStyle::from(("sans-serif", 14).into_font());
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let mut x = area.dim_in_pixel().0 as i32 - 20;
    for (name, colour) in entries.iter().rev() {
        let (w, _) = area.estimate_text_size(name, &font).map_err(err)?;
        // The estimate runs a little short of what is drawn.
        x -= (1.15 * w as f64) as i32 + 4;
        area.draw(&Text::new(name.to_string(), (x, 6), font.clone()))
            .map_err(err)?;
        x -= 26;
        area.draw(&PathElement::new(
            vec![(x, 13), (x + 20, 13)],
            colour.stroke_width(2),
        ))
        .map_err(err)?;
        x -= 16;
    }
    Ok(())
}

/// One panel of lines over the frame's span, decimated to its pixel columns; its legend in its
/// header when asked.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    frame: &Frame,
    p: &Panel,
    legend: bool,
) -> Result<(), String> {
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
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let mut chart = ChartBuilder::on(area)
        .caption(&title, ("sans-serif", 17))
        .margin(8)
        .margin_right(16)
        .x_label_area_size(36)
        .y_label_area_size(80)
        .build_cartesian_2d(axis(x0, x1, &x_ticks), axis(y0, y1, &y_ticks))
        .map_err(err)?;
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
        .draw()
        .map_err(err)?;
    if let Some((a, b)) = frame.shade {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a.max(x0), y0), (b.min(x1), y1)],
                SHADE.mix(0.25).filled(),
            )))
            .map_err(err)?;
    }
    for (points, (_, _, colour)) in series.into_iter().zip(&p.lines) {
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(1)))
            .map_err(err)?;
    }
    if legend {
        let entries: Vec<(&str, RGBColor)> = p.lines.iter().map(|(n, _, c)| (*n, *c)).collect();
        header_legend(area, &entries)?;
    }
    Ok(())
}

fn draw_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x: &[f64],
    x_label: &str,
    x_axis: XAxis,
    panels: &[Panel],
) -> Result<(), String> {
    let root = if title.is_empty() {
        root.clone()
    } else {
        root.titled(title, ("sans-serif", 20))
            .map_err(|e| e.to_string())?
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

fn draw_bode<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    x: &[f64],
    panels: &[Panel],
) -> Result<(), String> {
    // The legend in a row of its own above both panels: the curves fill every corner.
    let (top, rest) = root.split_vertically(30);
    if let Some(p) = panels.first() {
        let entries: Vec<(&str, RGBColor)> = p.lines.iter().map(|(n, _, c)| (*n, *c)).collect();
        header_legend(&top, &entries)?;
    }
    let areas = rest.split_evenly((panels.len(), 1));
    let frame = Frame {
        x,
        span: (x[0], x[x.len() - 1]),
        axis: XAxis::Decades,
        label: "frequency [Hz]",
        shade: None,
    };
    for (area, p) in areas.iter().zip(panels) {
        draw_panel(area, &frame, p, false)?;
    }
    Ok(())
}

/// Bode plot (Fig 6): magnitude in dB and phase in degrees of each response, log frequency axis
/// ticked at decades, the legend above the panels.
pub fn bode(
    stem: &Path,
    f_hz: &[f64],
    curves: &[(&str, Vec<nalgebra::Complex<f64>>)],
) -> PlotResult {
    if f_hz.is_empty() {
        return Err(format!("{}: no frequencies", stem.display()));
    }
    let x: Vec<f64> = f_hz.iter().map(|f| f.log10()).collect();
    let mag: Vec<Vec<f64>> = curves
        .iter()
        .map(|(_, g)| g.iter().map(|v| 20.0 * v.norm().log10()).collect())
        .collect();
    let phase: Vec<Vec<f64>> = curves.iter().map(|(_, g)| unwrap_phase_deg(g)).collect();
    let names: Vec<&str> = curves.iter().map(|(n, _)| *n).collect();
    let panels = [
        Panel {
            title: "Magnitude".into(),
            y_label: "dB".into(),
            lines: named(&names, &mag),
            clip: None,
        },
        Panel {
            title: "Phase".into(),
            y_label: "deg".into(),
            lines: named(&names, &phase),
            clip: None,
        },
    ];
    both!(stem, (1000, 830), draw_bode(&x, &panels))
}

/// The lines of these names and values, coloured in order.
fn named<'a>(names: &[&'a str], values: &'a [Vec<f64>]) -> Vec<Line<'a>> {
    names
        .iter()
        .zip(values)
        .enumerate()
        .map(|(i, (n, v))| (*n, v.as_slice(), COLOURS[i % COLOURS.len()]))
        .collect()
}

/// Phase in degrees without the ±180° jumps.
fn unwrap_phase_deg(g: &[nalgebra::Complex<f64>]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::with_capacity(g.len());
    let mut offset = 0.0;
    for v in g {
        let p = v.arg().to_degrees();
        if let Some(&last) = out.last() {
            offset -= 360.0 * ((p + offset - last) / 360.0).round();
        }
        out.push(p + offset);
    }
    out
}

fn draw_subspace<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    pairs: &[(&str, &[f64], &[f64])],
) -> Result<(), String> {
    let areas = root.split_evenly((1, pairs.len()));
    for (area, (name, target, measured)) in areas.iter().zip(pairs) {
        let (lo, hi) = range(target.iter().chain(measured.iter()).copied());
        let ticks = linear_ticks(lo, hi, 6.0);
        let step = ticks
            .bold
            .windows(2)
            .map(|w| w[1] - w[0])
            .next()
            .unwrap_or(hi - lo);
        let fmt = linear_label(lo, hi, step);
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name}: measured vs target"), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(axis(lo, hi, &ticks), axis(lo, hi, &ticks))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("target")
            .y_desc("measured")
            .x_label_formatter(&fmt)
            .y_label_formatter(&fmt)
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(vec![(lo, lo), (hi, hi)], BLACK))
            .map_err(err)?;
        // One dot per 4 × 4 pixels, each as wide: what overlapping dots would have drawn anyway, and
        // at most ~22 000 dots a panel however widely the loop spreads.
        let cells = (area.dim_in_pixel().0 / 4) as usize;
        chart
            .draw_series(
                thin_scatter(target, measured, lo, hi, cells)
                    .into_iter()
                    .map(|p| Circle::new(p, 2, COLOURS[1].filled())),
            )
            .map_err(err)?;
    }
    Ok(())
}

/// Synchronisation subspace plots (measured against target) side by side, with the 1:1 line.
pub fn subspace(stem: &Path, pairs: &[(&str, &[f64], &[f64])]) -> PlotResult {
    both!(stem, (600 * pairs.len() as u32, 600), draw_subspace(pairs))
}

/// The upper end of a box plot's whisker: the largest value within 1.5 IQR above the third quartile.
fn upper_whisker(values: &[f64]) -> f64 {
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
fn draw_box<DB: DrawingBackend>(
    chart: &mut ChartContext<DB, Coords>,
    x: f64,
    values: &[f64],
    colour: RGBColor,
    scale: Scale,
) -> Result<(), String> {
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
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(x - w, at(q1)), (x + w, at(q3))],
            colour.mix(0.3).filled(),
        )))
        .map_err(err)?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(x - w, at(q1)), (x + w, at(q3))],
            colour.stroke_width(1),
        )))
        .map_err(err)?;
    let segments = [
        vec![(x - w, at(q2)), (x + w, at(q2))],
        vec![(x, at(q3)), (x, at(hi))],
        vec![(x, at(q1)), (x, at(lo))],
    ];
    chart
        .draw_series(
            segments
                .into_iter()
                .map(|p| PathElement::new(p, colour.stroke_width(2))),
        )
        .map_err(err)?;
    // Outliers beyond the panel's top are counted at the top edge rather than squashing the boxes.
    let top = chart.y_range().end;
    chart
        .draw_series(
            v.iter()
                .filter(|&&y| (y < lo || y > hi) && at(y) <= top)
                .map(|&y| Cross::new((x, at(y)), 3, colour)),
        )
        .map_err(err)?;
    let above = v.iter().filter(|&&y| at(y) > top).count();
    if above > 0 {
        let label = format!("{above} above ▲");
        chart
            .draw_series(std::iter::once(Text::new(
                label,
                (x - w, top),
                ("sans-serif", 13).into_font().color(&colour),
            )))
            .map_err(err)?;
    }
    Ok(())
}

fn draw_boxes<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    y_label: &str,
    cases: &[BoxCase],
    scale: Scale,
) -> Result<(), String> {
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
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
        let mut chart = ChartBuilder::on(area)
            .caption(*case, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(
                axis(-0.5, groups.len() as f64 - 0.5, &x_ticks),
                axis(y0, y1, &ticks),
            )
            .map_err(err)?;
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
            .draw()
            .map_err(err)?;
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

/// The case and criteria of a run from its summary.json, for the figures' titles; the directory's
/// name when it has none.
fn run_title(dir: &Path) -> String {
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

/// The zoom window of the time histories: `width` seconds around the peak of |x_t|, inside the record.
fn zoom_window(t: &[f64], x_t: &[f64], width: f64) -> (f64, f64) {
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let peak = x_t
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .map_or(0, |(i, _)| i);
    let width = width.min(t1 - t0);
    let start = (t[peak] - 0.5 * width).clamp(t0, t1 - width);
    (start, start + width)
}

/// One row of the time histories: the whole record (left, the zoom window shaded) and the zoom
/// window (right).
struct HistoryRow<'a> {
    full: Panel<'a>,
    zoom: Panel<'a>,
}

/// A line of a panel: its name, values and colour.
type Line<'a> = (&'a str, &'a [f64], RGBColor);

/// A row of the time histories with these lines, titled `full` and `zoomed`.
fn history_row<'a>(full: &str, zoomed: &str, unit: &str, lines: &[Line<'a>]) -> HistoryRow<'a> {
    let panel = |title: &str| Panel {
        title: title.into(),
        y_label: unit.into(),
        lines: lines.to_vec(),
        clip: None,
    };
    HistoryRow {
        full: panel(full),
        zoom: panel(zoomed),
    }
}

fn draw_history<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    t: &[f64],
    zoom: (f64, f64),
    rows: &[HistoryRow],
) -> Result<(), String> {
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| e.to_string())?;
    let full_span = range(t.iter().copied());
    let areas = root.split_evenly((rows.len(), 1));
    for (area, row) in areas.iter().zip(rows) {
        let width = area.dim_in_pixel().0;
        let (left, right) = area.split_horizontally(width * 2 / 3);
        let full = Frame {
            x: t,
            span: full_span,
            axis: XAxis::Linear,
            label: "time [s]",
            shade: Some(zoom),
        };
        draw_panel(&left, &full, &row.full, true)?;
        let zoomed = Frame {
            x: t,
            span: zoom,
            axis: XAxis::Linear,
            label: "time [s]",
            shade: None,
        };
        draw_panel(&right, &zoomed, &row.zoom, false)?;
    }
    Ok(())
}

/// The figures of a run directory, into `<dir>/figures/`: time histories of force, displacement and
/// command with their errors, each beside a zoom on the peak response; the adaptive parameters; the
/// command against its target; the synchronisation subspace plots. Returns the files.
pub fn run_figures(dir: &Path) -> Result<Vec<std::path::PathBuf>, String> {
    let path = rths_results::samples::samples_file(dir);
    let (t, s) = rths_results::samples::read_samples(&path)?;
    if s.is_empty() {
        return Err(format!("{}: no rows", path.display()));
    }
    let out = dir.join("figures");
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let title = run_title(dir);
    let col = |f: fn(&rths_model::tick::virtual_test::Sample) -> f64| {
        s.iter().map(f).collect::<Vec<f64>>()
    };
    let (f_t, f_m, x_t, x_p, x_e, x1, x_c) = (
        col(|s| s.f_t),
        col(|s| s.f_m),
        col(|s| s.x_t),
        col(|s| s.x_p),
        col(|s| s.x_e),
        col(|s| s.x1_ref),
        col(|s| s.x_c),
    );
    let f_err: Vec<f64> = f_m.iter().zip(&f_t).map(|(m, t)| m - t).collect();
    let x_err: Vec<f64> = x_p.iter().zip(&x_t).map(|(m, t)| m - t).collect();
    let e_err: Vec<f64> = x_e.iter().zip(&x1).map(|(m, t)| m - t).collect();
    // 1.5 s around the peak target: a few cycles, where the lag of x_p behind x_t shows.
    let zoom = zoom_window(&t, &x_t, 1.5);
    let near = format!("{:.2}-{:.2} s", zoom.0, zoom.1);
    // The command's single-tick spikes (tens of mm under IFF/AMBC) would flatten x_t in the zoom:
    // its axis there is cut at twice the target's peak in the window, and the title says so.
    let peak_x_t_zoom = t
        .iter()
        .zip(&x_t)
        .filter(|(ti, _)| **ti >= zoom.0 && **ti <= zoom.1)
        .map(|(_, v)| v.abs())
        .fold(0.0, f64::max);
    let [black, red, blue, ..] = COLOURS;
    let mut command = history_row(
        "Command x_c and target x_t",
        &format!("{}, {near}", "x_c, x_t"),
        "mm",
        // x_t drawn last, over the command it is compared with.
        &[("x_c", &x_c, COMMAND), ("x_t", &x_t, black)],
    );
    command.zoom.clip = Some(2.0 * peak_x_t_zoom.max(1e-6));
    let rows = [
        history_row(
            "Force: target f_t and measured f_m",
            &format!("{}, {near}", "f_t, f_m"),
            "kN",
            &[("f_t", &f_t, black), ("f_m", &f_m, red)],
        ),
        history_row(
            "Force error f_m - f_t",
            &format!("{}, {near}", "f_m - f_t"),
            "kN",
            &[("f_m - f_t", &f_err, black)],
        ),
        history_row(
            "Displacement: target x_t and piston x_p",
            &format!("{}, {near}", "x_t, x_p"),
            "mm",
            &[("x_t", &x_t, black), ("x_p", &x_p, red)],
        ),
        history_row(
            "Displacement error x_p - x_t",
            &format!("{}, {near}", "x_p - x_t"),
            "mm",
            &[("x_p - x_t", &x_err, black)],
        ),
        command,
        history_row(
            "Specimen x_e against the reference structure's x1",
            &format!("{}, {near}", "x1, x_e"),
            "mm",
            &[("x1 reference", &x1, blue), ("x_e", &x_e, red)],
        ),
        history_row(
            "End-to-end error x_e - x1",
            &format!("{}, {near}", "x_e - x1"),
            "mm",
            &[("x_e - x1", &e_err, black)],
        ),
    ];
    let history = out.join("time-histories");
    both!(
        history,
        (1500, 40 + 250 * rows.len() as u32),
        draw_history(&title, &t, zoom, &rows)
    )?;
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
    lines(&params, &title, &t, "time [s]", XAxis::Linear, &panels)?;
    // What the converter must put out: the command against the target it compensates.
    let activity: Vec<f64> = x_c.iter().zip(&x_t).map(|(c, t)| c - t).collect();
    let command = out.join("command");
    let mut against = Panel::new(
        "Command x_c against the target x_t",
        "mm",
        &[("x_c", &x_c), ("x_t", &x_t)],
    );
    // x_t drawn last, over the command; x_c in its colour of the time histories.
    against.lines[0].2 = COMMAND;
    against.lines[1].2 = COLOURS[0];
    lines(
        &command,
        &title,
        &t,
        "time [s]",
        XAxis::Linear,
        &[
            against,
            Panel::new(
                "Command activity x_c - x_t",
                "mm",
                &[("x_c - x_t", &activity)],
            ),
        ],
    )?;
    let ssp = out.join("subspace");
    subspace(
        &ssp,
        &[
            ("force [kN]", &f_t, &f_m),
            ("displacement [mm]", &x_t, &x_p),
            ("command x_c [mm]", &x_t, &x_c),
        ],
    )?;
    Ok([history, params, command, ssp]
        .iter()
        .flat_map(|p| [p.with_extension("png"), p.with_extension("svg")])
        .collect())
}

/// R2 box plots of a Monte Carlo study, one panel per case and one box per level (Fig 10), and A2, J2
/// and J4 of every case side by side at the highest level, on a log axis (the uncompensated case is
/// two decades above the others).
pub fn montecarlo_figures(out: &Path, r: &crate::montecarlo::StudyResult) -> PlotResult {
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

/// One map of Fig 9: R2 over a grid of two log10 gains, and the point the others are fixed at.
pub struct Map {
    /// Title.
    pub title: String,
    /// Axis labels.
    pub labels: (String, String),
    /// Grid values of the two gains.
    pub x: Vec<f64>,
    /// Grid values of the second gain.
    pub y: Vec<f64>,
    /// R2 at (x[i], y[j]) as z[i][j], %.
    pub z: Vec<Vec<f64>>,
    /// The tuned gains, marked.
    pub mark: (f64, f64),
}

/// The colour of R2 = `r` % on the maps: viridis of log10 R2 from 0.1 % (dark) to 100 % and more
/// (yellow), as Fig 9.
fn map_colour(r: f64) -> RGBColor {
    use plotters::style::colors::colormaps::ViridisRGB;
    ViridisRGB::get_color(((r.max(0.1).log10() + 1.0) / 3.0).clamp(0.0, 1.0))
}

fn draw_maps<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    maps: &[Map],
) -> Result<(), String> {
    let (root, bar) = root.split_horizontally(root.dim_in_pixel().0 - 130);
    draw_colour_bar(&bar)?;
    let cols = 3.min(maps.len()).max(1);
    let rows = maps.len().div_ceil(cols);
    let areas = root.split_evenly((rows, cols));
    for (area, m) in areas.iter().zip(maps) {
        let half = |v: &[f64]| {
            if v.len() > 1 {
                0.5 * (v[1] - v[0])
            } else {
                0.5
            }
        };
        let (hx, hy) = (half(&m.x), half(&m.y));
        let mut chart = ChartBuilder::on(area)
            .caption(&m.title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(44)
            .build_cartesian_2d(
                (m.x[0] - hx)..(m.x[m.x.len() - 1] + hx),
                (m.y[0] - hy)..(m.y[m.y.len() - 1] + hy),
            )
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&m.labels.0)
            .y_desc(&m.labels.1)
            .draw()
            .map_err(|e| e.to_string())?;
        let cells =
            m.x.iter()
                .enumerate()
                .flat_map(|(i, &x)| m.y.iter().enumerate().map(move |(j, &y)| (i, j, x, y)));
        chart
            .draw_series(cells.map(|(i, j, x, y)| {
                Rectangle::new(
                    [(x - hx, y - hy), (x + hx, y + hy)],
                    map_colour(m.z[i][j]).filled(),
                )
            }))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(std::iter::once(Cross::new(m.mark, 6, RED.stroke_width(2))))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The maps' colour scale: R2 from 0.1 % to 100 % and more, on a log axis.
fn draw_colour_bar<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (lo, hi) = (-1.0, 2.0);
    let none = Ticks {
        bold: Vec::new(),
        light: Vec::new(),
    };
    let ticks = log_ticks(lo, hi);
    let mut chart = ChartBuilder::on(area)
        .caption("R2 [%]", ("sans-serif", 16))
        .margin(10)
        .margin_top(30)
        .margin_bottom(40)
        .set_label_area_size(LabelAreaPosition::Right, 56)
        .build_cartesian_2d(axis(0.0, 1.0, &none), axis(lo, hi, &ticks))
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .y_label_style(("sans-serif", 14))
        .y_label_formatter(&|v: &f64| {
            if *v >= hi - 1e-9 {
                format!("≥ {}", log_label(*v))
            } else {
                log_label(*v)
            }
        })
        .draw()
        .map_err(err)?;
    let steps = 150;
    let dv = (hi - lo) / steps as f64;
    chart
        .draw_series((0..steps).map(|i| {
            let v = lo + i as f64 * dv;
            Rectangle::new(
                [(0.0, v), (1.0, v + dv)],
                map_colour(10f64.powf(v + 0.5 * dv)).filled(),
            )
        }))
        .map_err(err)?;
    Ok(())
}

/// The neighbourhood maps of Fig 9 (viridis of log10 R2, 0.1 % to 100 %, with its colour bar; the
/// tuned point in red).
pub fn maps(stem: &Path, maps: &[Map]) -> PlotResult {
    let rows = maps.len().div_ceil(3) as u32;
    both!(stem, (1330, 400 * rows.max(1)), draw_maps(maps))
}

/// One stability map: the spectral radius over (numerical-stiffness factor, spring factor).
#[derive(Debug, Clone)]
pub struct StabilityMap {
    /// Title (the compensator).
    pub title: String,
    /// The numerical-stiffness factors of the grid (x), ascending.
    pub stiffness: Vec<f64>,
    /// The spring factors of the grid (y), ascending.
    pub spring: Vec<f64>,
    /// The spectral radius at (stiffness[i], spring[j]) as radius[i][j].
    pub radius: Vec<Vec<f64>>,
}

/// A cell's colour: green where the loop is stable (darker the faster it decays), red where it grows.
fn stability_colour(rho: f64, fs: f64) -> RGBColor {
    let rate = rho.max(1e-300).ln() * fs; // 1/s
    let t = (rate.abs() / 20.0).clamp(0.0, 1.0);
    if rate < 0.0 {
        RGBColor(
            (200.0 - 150.0 * t) as u8,
            (235.0 - 80.0 * t) as u8,
            (200.0 - 150.0 * t) as u8,
        )
    } else {
        RGBColor(
            (250.0 - 70.0 * t) as u8,
            (170.0 - 150.0 * t) as u8,
            (160.0 - 140.0 * t) as u8,
        )
    }
}

fn draw_stability_maps<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    maps: &[StabilityMap],
    fs: f64,
) -> Result<(), String> {
    let areas = root.split_evenly((1, maps.len().max(1)));
    for (area, m) in areas.iter().zip(maps) {
        let lx: Vec<f64> = m.stiffness.iter().map(|v| v.log10()).collect();
        let ly: Vec<f64> = m.spring.iter().map(|v| v.log10()).collect();
        let half = |v: &[f64]| {
            if v.len() > 1 {
                0.5 * (v[1] - v[0])
            } else {
                0.5
            }
        };
        let (hx, hy) = (half(&lx), half(&ly));
        let mut chart = ChartBuilder::on(area)
            .caption(&m.title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(
                (lx[0] - hx)..(lx[lx.len() - 1] + hx),
                (ly[0] - hy)..(ly[ly.len() - 1] + hy),
            )
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("numerical stiffness factor")
            .y_desc("true spring factor")
            .x_label_formatter(&|v: &f64| format!("{:.2}", 10f64.powf(*v)))
            .y_label_formatter(&|v: &f64| format!("{:.2}", 10f64.powf(*v)))
            .draw()
            .map_err(|e| e.to_string())?;
        let cells = lx
            .iter()
            .enumerate()
            .flat_map(|(i, &x)| ly.iter().enumerate().map(move |(j, &y)| (i, j, x, y)));
        chart
            .draw_series(cells.map(|(i, j, x, y)| {
                Rectangle::new(
                    [(x - hx, y - hy), (x + hx, y + hy)],
                    stability_colour(m.radius[i][j], fs).filled(),
                )
            }))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(std::iter::once(Cross::new(
                (0.0, 0.0),
                7,
                BLACK.stroke_width(2),
            )))
            .map_err(|e| e.to_string())?
            .label("the config's nominal point")
            .legend(|(x, y)| Cross::new((x, y), 5, BLACK.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The stable region of each compensator over (numerical-stiffness factor, spring factor): green
/// stable, red unstable (shade: the least stable mode's rate, to ±20 1/s), the nominal point marked.
pub fn stability_maps(stem: &Path, maps: &[StabilityMap], fs: f64) -> PlotResult {
    both!(
        stem,
        (450 * maps.len().max(1) as u32, 430),
        draw_stability_maps(maps, fs)
    )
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

    #[test]
    fn the_zoom_window_is_centred_on_the_peak_and_stays_inside_the_record() {
        let t: Vec<f64> = (0..4096 * 10).map(|i| i as f64 / 4096.0).collect();
        let mut x = vec![0.0; t.len()];
        x[4096 * 7] = -3.0;
        let (a, b) = zoom_window(&t, &x, 1.5);
        assert!(
            (a - 6.25).abs() < 1e-9 && (b - 7.75).abs() < 1e-9,
            "{a}..{b}"
        );
        x[10] = 5.0;
        let (a, b) = zoom_window(&t, &x, 1.5);
        assert!(a == 0.0 && (b - 1.5).abs() < 1e-9, "{a}..{b}");
    }
}
