//! The time histories of a run (force, displacement, command, each with its error, beside a zoom on
//! the peak response) and the command against its target.

use super::axes::*;
use super::lines::*;
use super::run::column;
use super::{PlotError, PlotResult};
use plotters::coord::Shift;
use plotters::prelude::*;
use rths_model::tick::virtual_test::Sample;
use std::path::{Path, PathBuf};

/// The zoom window of the time histories: `width` seconds around the peak of |x_t|, inside the record.
pub(super) fn zoom_window(t: &[f64], x_t: &[f64], width: f64) -> (f64, f64) {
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
pub(super) struct HistoryRow<'a> {
    full: Panel<'a>,
    zoom: Panel<'a>,
}

/// A row of the time histories with these lines, titled `full` and `zoomed`.
pub(super) fn history_row<'a>(
    full: &str,
    zoomed: &str,
    unit: &str,
    lines: &[Line<'a>],
) -> HistoryRow<'a> {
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

fn draw_history<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    t: &[f64],
    zoom: (f64, f64),
    rows: &[HistoryRow],
) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 22))?;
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

/// The time histories of force, displacement and command with their errors, each beside a zoom on
/// the peak response, into `<out>/time-histories`; returns its stem.
pub(super) fn time_histories(
    out: &Path,
    title: &str,
    t: &[f64],
    s: &[Sample],
) -> Result<PathBuf, PlotError> {
    let (f_t, f_m, x_t, x_p, x_e, x1, x_c) = (
        column(s, |s| s.f_t),
        column(s, |s| s.f_m),
        column(s, |s| s.x_t),
        column(s, |s| s.x_p),
        column(s, |s| s.x_e),
        column(s, |s| s.x1_ref),
        column(s, |s| s.x_c),
    );
    let f_err: Vec<f64> = f_m.iter().zip(&f_t).map(|(m, t)| m - t).collect();
    let x_err: Vec<f64> = x_p.iter().zip(&x_t).map(|(m, t)| m - t).collect();
    let e_err: Vec<f64> = x_e.iter().zip(&x1).map(|(m, t)| m - t).collect();
    // 1.5 s around the peak target: a few cycles, where the lag of x_p behind x_t shows.
    let zoom = zoom_window(t, &x_t, 1.5);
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
            // The target drawn last, over the measurement, as x_t over x_c below.
            &[("f_m", &f_m, red), ("f_t", &f_t, black)],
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
            &[("x_p", &x_p, red), ("x_t", &x_t, black)],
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
            &[("x_e", &x_e, red), ("x1 reference", &x1, blue)],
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
        draw_history(title, t, zoom, &rows)
    )?;
    Ok(history)
}

/// What the converter must put out: the command against the target it compensates, and their
/// difference, into `<out>/command`; returns its stem.
pub(super) fn command(
    out: &Path,
    title: &str,
    t: &[f64],
    s: &[Sample],
) -> Result<PathBuf, PlotError> {
    let (x_t, x_c) = (column(s, |s| s.x_t), column(s, |s| s.x_c));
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
        title,
        t,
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
    Ok(command)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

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
