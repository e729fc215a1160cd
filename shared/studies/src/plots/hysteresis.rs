//! The specimen's hysteresis loop: its restoring force f_r against its displacement x_e, the hybrid
//! test's beside the reference structure's.

use super::axes::*;
use super::{PlotError, PlotResult};
use plotters::coord::Shift;
use plotters::prelude::*;
use rths_model::config::Config;
use rths_model::hysteresis::BoucWen;
use rths_model::tick::virtual_test::Sample;
use std::path::Path;

/// The colour of the hybrid test's loop.
const HYBRID: RGBColor = COLOURS[1];

/// The colour of the reference structure's loop.
const REFERENCE: RGBColor = COLOURS[2];

/// A loop to draw: its legend, the displacements (x) and forces (y), its colour.
pub(super) type Loop<'a> = (String, &'a [f64], &'a [f64], RGBColor);

/// The points of a path (a[i], b[i]) kept when it has moved half a pixel or more since the last
/// kept one, on a plot of `width` × `height` pixels over `x` × `y`: the line looks the same and a
/// whole record's loop stays a small SVG. Non-finite points are left out.
pub(super) fn thin_path(
    a: &[f64],
    b: &[f64],
    x: (f64, f64),
    y: (f64, f64),
    size: (u32, u32),
) -> Vec<(f64, f64)> {
    let sx = f64::from(size.0) / (x.1 - x.0).max(f64::MIN_POSITIVE);
    let sy = f64::from(size.1) / (y.1 - y.0).max(f64::MIN_POSITIVE);
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (&p, &q) in a.iter().zip(b) {
        if !(p.is_finite() && q.is_finite()) {
            continue;
        }
        match out.last() {
            Some(&(lp, lq)) if ((p - lp) * sx).abs() < 0.5 && ((q - lq) * sy).abs() < 0.5 => {}
            _ => out.push((p, q)),
        }
    }
    out
}

/// The reference structure's specimen force along the displacements `x` (mm) of its specimen story:
/// the law of the config driven through them from rest. Bouc-Wen is rate-independent (dz/dx =
/// A − β·sign(dx)·|z|^(n−1)·z − γ·|z|^n), so the path alone gives z: four RK4 steps a tick.
pub(super) fn replay(law: &BoucWen, x: &[f64]) -> Vec<f64> {
    let mut z = 0.0;
    let mut last = x.first().copied().unwrap_or(0.0);
    x.iter()
        .map(|&xi| {
            if xi.is_finite() && last.is_finite() {
                let h = (xi - last) / 4.0;
                // ż/ẋ at unit velocity in the direction of travel.
                let s = if h < 0.0 { -1.0 } else { 1.0 };
                let dz = |z: f64| law.z_rate(s, z) * s;
                for _ in 0..4 {
                    let k1 = dz(z);
                    let k2 = dz(z + 0.5 * h * k1);
                    let k3 = dz(z + 0.5 * h * k2);
                    let k4 = dz(z + h * k3);
                    z += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                }
            }
            last = xi;
            law.force(xi, z)
        })
        .collect()
}

fn draw_hysteresis<DB: DrawingBackend<ErrorType: 'static>>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    loops: &[Loop],
) -> PlotResult {
    let root = root.titled(title, ("sans-serif", 20))?;
    let (top, area) = root.split_vertically(30);
    let entries: Vec<(&str, RGBColor)> =
        loops.iter().map(|(n, _, _, c)| (n.as_str(), *c)).collect();
    header_legend(&top, &entries)?;
    let (x0, x1) = range(loops.iter().flat_map(|l| l.1.iter().copied()));
    let (y0, y1) = range(loops.iter().flat_map(|l| l.2.iter().copied()));
    let (xt, yt) = (linear_ticks(x0, x1, 8.0), linear_ticks(y0, y1, 8.0));
    let step = |t: &Ticks, span: f64| {
        t.bold
            .windows(2)
            .map(|w| w[1] - w[0])
            .next()
            .unwrap_or(span)
    };
    let (xf, yf) = (
        linear_label(x0, x1, step(&xt, x1 - x0)),
        linear_label(y0, y1, step(&yt, y1 - y0)),
    );
    let mut chart = ChartBuilder::on(&area)
        .margin(10)
        .margin_right(20)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(axis(x0, x1, &xt), axis(y0, y1, &yt))?;
    chart
        .configure_mesh()
        .x_desc("specimen displacement [mm]")
        .y_desc("restoring force f_r [kN]")
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .draw()?;
    let size = area.dim_in_pixel();
    for (_, x, f, colour) in loops {
        let points = thin_path(x, f, (x0, x1), (y0, y1), size);
        chart.draw_series(LineSeries::new(points, colour.stroke_width(1)))?;
    }
    Ok(())
}

/// The specimen's hysteresis loop into `<out>/hysteresis` when the run's config has a hysteretic
/// specimen and its samples carry f_r: the hybrid test's f_r against x_e, and the reference
/// structure's (its f_r is not recorded: the config's law replayed along the reference's
/// displacement of the specimen story, when the samples carry it). Returns the stem, or `None`
/// when there is no loop to draw.
pub(super) fn hysteresis(
    out: &Path,
    title: &str,
    config: Option<&Config>,
    s: &[Sample],
) -> Result<Option<std::path::PathBuf>, PlotError> {
    let Some(c) = config else {
        return Ok(None);
    };
    let Some(h) = c.specimen.hysteretic() else {
        return Ok(None);
    };
    if !s.iter().any(|r| r.f_r.is_finite()) {
        return Ok(None);
    }
    let x_e: Vec<f64> = s.iter().map(|r| r.x_e).collect();
    let f_r: Vec<f64> = s.iter().map(|r| r.f_r).collect();
    // The reference's displacement of the specimen story: DOFs 1 to 3 are in the samples.
    let x_ref: Option<Vec<f64>> = match c.structure.interface() {
        0 => Some(s.iter().map(|r| r.x1_ref).collect()),
        j @ (1 | 2) => Some(s.iter().map(|r| r.floors_ref[j - 1]).collect()),
        _ => None,
    };
    let dof = c.structure.interface() + 1;
    let law = BoucWen::new(c.specimen.stiffness_kn_per_mm, h);
    let f_ref = x_ref.as_ref().map(|x| replay(&law, x));
    let mut loops: Vec<Loop> = vec![("hybrid: f_r against x_e".into(), &x_e, &f_r, HYBRID)];
    match (&x_ref, &f_ref) {
        (Some(x), Some(f)) => loops.push((
            format!("reference: the law along its x{dof} (its f_r is not recorded)"),
            x,
            f,
            REFERENCE,
        )),
        _ => {
            loops[0].0 +=
                &format!(" (the reference's x{dof} is not in the samples: no reference loop)")
        }
    }
    let stem = out.join("hysteresis");
    let title = format!("Specimen hysteresis: {title}");
    both!(stem, (1000, 800), draw_hysteresis(&title, &loops))?;
    Ok(Some(stem))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn wall() -> BoucWen {
        BoucWen {
            k: 10.79,
            alpha: 0.1,
            a: 1.0,
            beta: 78.125,
            gamma: 78.125,
            n: 2.0,
        }
    }

    #[test]
    fn the_replayed_law_yields_at_its_yield_displacement_and_unloads_elastically() {
        let law = wall();
        let dy = law.yield_displacement();
        // Out to 5 D_y and back to 3 D_y.
        let mut x: Vec<f64> = (0..=500).map(|i| 5.0 * dy * f64::from(i) / 500.0).collect();
        x.extend((1..=100).map(|i| 5.0 * dy - 2.0 * dy * f64::from(i) / 100.0));
        let f = replay(&law, &x);
        // Near rest the tangent is k; far past yield it is α·k, and z has saturated at D_y.
        let slope = |i: usize| (f[i + 1] - f[i]) / (x[i + 1] - x[i]);
        assert!((slope(0) - law.k).abs() < 0.02 * law.k, "{}", slope(0));
        assert!(
            (slope(480) - law.alpha * law.k).abs() < 0.05 * law.k,
            "{}",
            slope(480)
        );
        let peak = law.force(5.0 * dy, dy);
        assert!((f[500] - peak).abs() < 1e-3 * peak, "{} {peak}", f[500]);
        // Reversal: elastic again.
        assert!((slope(501) - law.k).abs() < 0.05 * law.k, "{}", slope(501));
    }

    #[test]
    fn a_thinned_path_keeps_its_ends_and_drops_points_closer_than_half_a_pixel() {
        let a: Vec<f64> = (0..10_000).map(|i| f64::from(i) / 10_000.0).collect();
        let b: Vec<f64> = a.iter().map(|v| v * v).collect();
        let p = thin_path(&a, &b, (0.0, 1.0), (0.0, 1.0), (100, 100));
        assert!(p.len() < 400 && p.len() > 100, "{}", p.len());
        assert_eq!(p[0], (0.0, 0.0));
        assert!(p.windows(2).all(|w| w[1].0 > w[0].0));
    }
}
