//! Figures, each written as PNG and SVG: time histories, synchronisation subspace plots and adaptive
//! parameters of a run (Fig 11), R2 box plots of a Monte Carlo study (Fig 10), the swarm's
//! convergence, and the Bode plot of the rig's models (Fig 6).

use plotters::coord::Shift;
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

/// One panel of a box plot: its title and (label, values) of each box.
pub type BoxCase<'a> = (&'a str, Vec<(String, Vec<f64>)>);

/// Named series against a common x, drawn as lines in one panel.
pub struct Panel<'a> {
    /// Panel title.
    pub title: String,
    /// Label of the y axis.
    pub y_label: String,
    /// (name, values) of each line.
    pub lines: Vec<(&'a str, &'a [f64])>,
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(0, 0, 0),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

fn draw_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    x: &[f64],
    x_label: &str,
    log_x: bool,
    panels: &[Panel],
) -> Result<(), String> {
    let areas = root.split_evenly((panels.len(), 1));
    let (x0, x1) = range(x.iter().copied());
    for (area, p) in areas.iter().zip(panels) {
        let (y0, y1) = range(p.lines.iter().flat_map(|(_, v)| v.iter().copied()));
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| e.to_string())?;
        // Parameters that drift by 1e-5 of their value, or tiny values, need scientific labels.
        let scientific = (y1 - y0) < 1e-3 * y0.abs().max(y1.abs()) || y0.abs().max(y1.abs()) < 1e-3;
        let decimals = (2.0 - (y1 - y0).log10().floor()).clamp(0.0, 8.0) as usize;
        let y_fmt = |v: &f64| {
            if scientific {
                format!("{v:.3e}")
            } else {
                format!("{v:.decimals$}")
            }
        };
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(&p.y_label)
            .x_label_formatter(&|v: &f64| {
                if log_x {
                    format!("{:.3}", 10f64.powf(*v))
                } else {
                    format!("{v:.1}")
                }
            })
            .y_label_formatter(&y_fmt)
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, (name, v)) in p.lines.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            chart
                .draw_series(LineSeries::new(
                    x.iter().copied().zip(v.iter().copied()),
                    colour.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Stacked panels of line series against `x` (time histories, adaptive parameters).
pub fn lines(stem: &Path, x: &[f64], x_label: &str, panels: &[Panel]) -> PlotResult {
    both!(
        stem,
        (1200, 300 * panels.len() as u32),
        draw_lines(x, x_label, false, panels)
    )
}

/// Bode plot (Fig 6): magnitude in dB and phase in degrees of each response, log frequency axis.
pub fn bode(
    stem: &Path,
    f_hz: &[f64],
    curves: &[(&str, Vec<nalgebra::Complex<f64>>)],
) -> PlotResult {
    let x: Vec<f64> = f_hz.iter().map(|f| f.log10()).collect();
    let mag: Vec<Vec<f64>> = curves
        .iter()
        .map(|(_, g)| g.iter().map(|v| 20.0 * v.norm().log10()).collect())
        .collect();
    let phase: Vec<Vec<f64>> = curves.iter().map(|(_, g)| unwrap_phase_deg(g)).collect();
    let panels = [
        Panel {
            title: "Magnitude".into(),
            y_label: "dB".into(),
            lines: curves
                .iter()
                .zip(&mag)
                .map(|((n, _), m)| (*n, m.as_slice()))
                .collect(),
        },
        Panel {
            title: "Phase".into(),
            y_label: "deg".into(),
            lines: curves
                .iter()
                .zip(&phase)
                .map(|((n, _), p)| (*n, p.as_slice()))
                .collect(),
        },
    ];
    both!(
        stem,
        (1000, 800),
        draw_lines(&x, "frequency [Hz]", true, &panels)
    )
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
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name}: measured vs target"), ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, lo..hi)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("target")
            .y_desc("measured")
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(vec![(lo, lo), (hi, hi)], BLACK))
            .map_err(|e| e.to_string())?;
        let step = (target.len() / 20_000).max(1);
        chart
            .draw_series(
                target
                    .iter()
                    .zip(measured.iter())
                    .step_by(step)
                    .map(|(t, m)| Circle::new((*t, *m), 1, COLOURS[1].filled())),
            )
            .map_err(|e| e.to_string())?;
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

/// One box of a box plot: quartiles, whiskers at 1.5 IQR, and the outliers.
fn draw_box<DB: DrawingBackend>(
    chart: &mut ChartContext<
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    x: f64,
    values: &[f64],
    colour: RGBColor,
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
    let w = 0.15;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(x - w, q1), (x + w, q3)],
            colour.mix(0.3).filled(),
        )))
        .map_err(err)?;
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(x - w, q1), (x + w, q3)],
            colour.stroke_width(1),
        )))
        .map_err(err)?;
    let segments = [
        vec![(x - w, q2), (x + w, q2)],
        vec![(x, q3), (x, hi)],
        vec![(x, q1), (x, lo)],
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
                .filter(|&&y| (y < lo || y > hi) && y <= top)
                .map(|&y| Cross::new((x, y), 3, colour)),
        )
        .map_err(err)?;
    let above = v.iter().filter(|&&y| y > top).count();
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
) -> Result<(), String> {
    let areas = root.split_evenly((1, cases.len()));
    for (ci, (area, (case, groups))) in areas.iter().zip(cases).enumerate() {
        let (y0, y_max) = range(groups.iter().flat_map(|(_, v)| v.iter().copied()));
        // Top of the panel: the highest upper whisker with some room, or the data when it is lower.
        let whisker = groups
            .iter()
            .map(|(_, v)| upper_whisker(v))
            .fold(f64::NEG_INFINITY, f64::max);
        let y1 = if whisker.is_finite() {
            (whisker + 0.3 * (whisker - y0.max(0.0))).min(y_max)
        } else {
            y_max
        };
        let labels: Vec<String> = groups.iter().map(|(l, _)| l.clone()).collect();
        let mut chart = ChartBuilder::on(area)
            .caption(*case, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5..(groups.len() as f64 - 0.5), y0.max(0.0)..y1)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_labels(groups.len())
            .x_label_formatter(&|x| {
                labels
                    .get(x.round().max(0.0) as usize)
                    .cloned()
                    .unwrap_or_default()
            })
            .y_desc(y_label)
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, (_, v)) in groups.iter().enumerate() {
            draw_box(&mut chart, i as f64, v, COLOURS[(ci + 1) % COLOURS.len()])?;
        }
    }
    Ok(())
}

/// Box plots of a criterion: one panel per case, one box per group (Fig 10).
pub fn boxes(stem: &Path, y_label: &str, cases: &[BoxCase]) -> PlotResult {
    both!(
        stem,
        (420 * cases.len() as u32, 480),
        draw_boxes(y_label, cases)
    )
}

/// The figures of a run directory, into `<dir>/figures/`: time histories of force and displacement
/// with their errors, the adaptive parameters, the synchronisation subspace plots. Returns the files.
pub fn run_figures(dir: &Path) -> Result<Vec<std::path::PathBuf>, String> {
    let (t, s) = rths_model::output::read_samples(&dir.join("samples.csv"))?;
    if s.is_empty() {
        return Err(format!("{}: samples.csv has no rows", dir.display()));
    }
    let out = dir.join("figures");
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let col = |f: fn(&rths_model::simulation::Sample) -> f64| s.iter().map(f).collect::<Vec<f64>>();
    let (f_t, f_m, x_t, x_p, x_e, x1) = (
        col(|s| s.f_t),
        col(|s| s.f_m),
        col(|s| s.x_t),
        col(|s| s.x_p),
        col(|s| s.x_e),
        col(|s| s.x1_ref),
    );
    let f_err: Vec<f64> = f_m.iter().zip(&f_t).map(|(m, t)| m - t).collect();
    let x_err: Vec<f64> = x_p.iter().zip(&x_t).map(|(m, t)| m - t).collect();
    let e_err: Vec<f64> = x_e.iter().zip(&x1).map(|(m, t)| m - t).collect();
    let history = out.join("time-histories");
    lines(
        &history,
        &t,
        "time [s]",
        &[
            Panel {
                title: "Force: target f_t and measured f_m".into(),
                y_label: "kN".into(),
                lines: vec![("f_t", &f_t), ("f_m", &f_m)],
            },
            Panel {
                title: "Force error f_m - f_t".into(),
                y_label: "kN".into(),
                lines: vec![("error", &f_err)],
            },
            Panel {
                title: "Displacement: target x_t and piston x_p".into(),
                y_label: "mm".into(),
                lines: vec![("x_t", &x_t), ("x_p", &x_p)],
            },
            Panel {
                title: "Displacement error x_p - x_t".into(),
                y_label: "mm".into(),
                lines: vec![("error", &x_err)],
            },
            Panel {
                title: "Specimen x_e against the reference structure's x1".into(),
                y_label: "mm".into(),
                lines: vec![("x1 reference", &x1), ("x_e", &x_e)],
            },
            Panel {
                title: "End-to-end error x_e - x1".into(),
                y_label: "mm".into(),
                lines: vec![("error", &e_err)],
            },
        ],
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
    let panels: Vec<Panel> = (0..4)
        .map(|i| Panel {
            title: format!(
                "Compensator parameter {} (start {:.4e})",
                names[i], s[0].a[i]
            ),
            y_label: "change [%]".into(),
            lines: vec![(names[i], &a[i])],
        })
        .collect();
    lines(&params, &t, "time [s]", &panels)?;
    // What the converter must put out: the command against the target it compensates.
    let x_c = col(|s| s.x_c);
    let activity: Vec<f64> = x_c.iter().zip(&x_t).map(|(c, t)| c - t).collect();
    let command = out.join("command");
    lines(
        &command,
        &t,
        "time [s]",
        &[
            Panel {
                title: "Command x_c against the target x_t".into(),
                y_label: "mm".into(),
                lines: vec![("x_t", &x_t), ("x_c", &x_c)],
            },
            Panel {
                title: "Command activity x_c - x_t".into(),
                y_label: "mm".into(),
                lines: vec![("x_c - x_t", &activity)],
            },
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
/// and J4 of every case side by side at the highest level.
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
    )?;
    // The force and end-to-end errors of every case side by side, at the highest level.
    let Some(level) = r.table.iter().map(|row| row.level_pct).reduce(f64::max) else {
        return Ok(());
    };
    type Criterion = fn(&rths_model::metrics::Metrics) -> f64;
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
        "per run [%] (completed runs)",
        &panels,
    )
}

/// The swarm's convergence: best R2 so far and the generation's mean R2.
pub fn convergence(out: &Path, history: &[(f64, f64)]) -> PlotResult {
    let g: Vec<f64> = (1..=history.len()).map(|i| i as f64).collect();
    let best: Vec<f64> = history.iter().map(|h| h.0).collect();
    let mean: Vec<f64> = history.iter().map(|h| h.1.min(100.0)).collect();
    lines(
        &out.join("convergence"),
        &g,
        "generation",
        &[
            Panel {
                title: "Best R2 of the swarm".into(),
                y_label: "R2 [%]".into(),
                lines: vec![("best", &best)],
            },
            Panel {
                title: "Mean R2 of the generation (capped at 100 %)".into(),
                y_label: "R2 [%]".into(),
                lines: vec![("mean", &mean)],
            },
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

fn draw_maps<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    maps: &[Map],
) -> Result<(), String> {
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
        // Colour by log10 R2 from 0.1 % (dark) to 100 % and more (yellow), as Fig 9.
        let colour = |r: f64| {
            let t = ((r.max(0.1).log10() + 1.0) / 3.0).clamp(0.0, 1.0);
            use plotters::style::colors::colormaps::ViridisRGB;
            ViridisRGB::get_color(t)
        };
        let cells =
            m.x.iter()
                .enumerate()
                .flat_map(|(i, &x)| m.y.iter().enumerate().map(move |(j, &y)| (i, j, x, y)));
        chart
            .draw_series(cells.map(|(i, j, x, y)| {
                Rectangle::new(
                    [(x - hx, y - hy), (x + hx, y + hy)],
                    colour(m.z[i][j]).filled(),
                )
            }))
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(std::iter::once(Cross::new(m.mark, 6, RED.stroke_width(2))))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The neighbourhood maps of Fig 9 (viridis of log10 R2, 0.1 % to 100 %; the tuned point in red).
pub fn maps(stem: &Path, maps: &[Map]) -> PlotResult {
    let rows = maps.len().div_ceil(3) as u32;
    both!(stem, (1200, 400 * rows.max(1)), draw_maps(maps))
}
