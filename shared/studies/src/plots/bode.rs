//! The Bode plot of the rig's models (Fig 6).

use super::axes::*;
use super::lines::*;
use super::{PlotError, PlotResult};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

fn draw_bode<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    x: &[f64],
    panels: &[Panel],
) -> PlotResult {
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
        return Err(PlotError::NoFrequencies {
            stem: stem.to_path_buf(),
        });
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

/// Phase in degrees without the ±180° jumps.
pub(super) fn unwrap_phase_deg(g: &[nalgebra::Complex<f64>]) -> Vec<f64> {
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
