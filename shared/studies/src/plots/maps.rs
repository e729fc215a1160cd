//! Maps over two parameters: the R2 neighbourhood maps of Fig 9 and the stability maps.

use super::PlotResult;
use super::axes::*;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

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
pub(super) fn map_colour(r: f64) -> RGBColor {
    use plotters::style::colors::colormaps::ViridisRGB;
    ViridisRGB::get_color(((r.max(0.1).log10() + 1.0) / 3.0).clamp(0.0, 1.0))
}

fn draw_maps<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    maps: &[Map],
) -> PlotResult {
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
            )?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&m.labels.0)
            .y_desc(&m.labels.1)
            .draw()?;
        let cells =
            m.x.iter()
                .enumerate()
                .flat_map(|(i, &x)| m.y.iter().enumerate().map(move |(j, &y)| (i, j, x, y)));
        chart.draw_series(cells.map(|(i, j, x, y)| {
            Rectangle::new(
                [(x - hx, y - hy), (x + hx, y + hy)],
                map_colour(m.z[i][j]).filled(),
            )
        }))?;
        chart.draw_series(std::iter::once(Cross::new(m.mark, 6, RED.stroke_width(2))))?;
    }
    Ok(())
}

/// The maps' colour scale: R2 from 0.1 % to 100 % and more, on a log axis.
pub(super) fn draw_colour_bar<DB: DrawingBackend<ErrorType: 'static>>(
    area: &DrawingArea<DB, Shift>,
) -> PlotResult {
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
        .build_cartesian_2d(axis(0.0, 1.0, &none), axis(lo, hi, &ticks))?;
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
        .draw()?;
    let steps = 150;
    let dv = (hi - lo) / steps as f64;
    chart.draw_series((0..steps).map(|i| {
        let v = lo + i as f64 * dv;
        Rectangle::new(
            [(0.0, v), (1.0, v + dv)],
            map_colour(10f64.powf(v + 0.5 * dv)).filled(),
        )
    }))?;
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
pub(super) fn stability_colour(rho: f64, fs: f64) -> RGBColor {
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

fn draw_stability_maps<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    maps: &[StabilityMap],
    fs: f64,
) -> PlotResult {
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
            )?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("numerical stiffness factor")
            .y_desc("true spring factor")
            .x_label_formatter(&|v: &f64| format!("{:.2}", 10f64.powf(*v)))
            .y_label_formatter(&|v: &f64| format!("{:.2}", 10f64.powf(*v)))
            .draw()?;
        let cells = lx
            .iter()
            .enumerate()
            .flat_map(|(i, &x)| ly.iter().enumerate().map(move |(j, &y)| (i, j, x, y)));
        chart.draw_series(cells.map(|(i, j, x, y)| {
            Rectangle::new(
                [(x - hx, y - hy), (x + hx, y + hy)],
                stability_colour(m.radius[i][j], fs).filled(),
            )
        }))?;
        chart
            .draw_series(std::iter::once(Cross::new(
                (0.0, 0.0),
                7,
                BLACK.stroke_width(2),
            )))?
            .label("the config's nominal point")
            .legend(|(x, y)| Cross::new((x, y), 5, BLACK.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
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
