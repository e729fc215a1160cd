//! The neighbourhood maps of Fig 9: R2 over every pair of the four AMBC gains, the other two held
//! at the config's.

use crate::plots::Map;

/// The grid around a point of log10 Γ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Points per axis (at least 2).
    pub points: usize,
    /// Half-width of each axis, decades of Γ.
    pub span: f64,
}

impl Grid {
    /// The values of one axis centred on `c`.
    pub fn axis(&self, c: f64) -> Vec<f64> {
        (0..self.points)
            .map(|k| c - self.span + 2.0 * self.span * k as f64 / (self.points - 1) as f64)
            .collect()
    }
}

/// The six pairs of gains, (i, j) with i < j.
pub fn pairs() -> Vec<(usize, usize)> {
    (0..4)
        .flat_map(|i| ((i + 1)..4).map(move |j| (i, j)))
        .collect()
}

/// Every point of the maps around `centre`, pair by pair, row by row: the gains of each.
pub fn points(centre: [f64; 4], grid: Grid) -> Vec<[f64; 4]> {
    let mut out = Vec::new();
    for (i, j) in pairs() {
        for x in grid.axis(centre[i]) {
            for y in grid.axis(centre[j]) {
                let mut g = centre;
                g[i] = x;
                g[j] = y;
                out.push(g);
            }
        }
    }
    out
}

/// The maps around `centre` from the R2 of every one of its [`points`] (in their order), and
/// every point as CSV rows (`gain_x,gain_y,log10_gamma_x,log10_gamma_y,r2_pct`).
pub fn maps(centre: [f64; 4], grid: Grid, r2: &[f64]) -> (String, Vec<Map>) {
    let mut csv = String::from("gain_x,gain_y,log10_gamma_x,log10_gamma_y,r2_pct\n");
    let mut maps = Vec::new();
    let mut values = r2.iter();
    for (i, j) in pairs() {
        let (xs, ys) = (grid.axis(centre[i]), grid.axis(centre[j]));
        let mut z = vec![vec![0.0; grid.points]; grid.points];
        for (a, &x) in xs.iter().enumerate() {
            for (b, &y) in ys.iter().enumerate() {
                z[a][b] = values.next().copied().unwrap_or(f64::NAN);
                csv += &format!("{i},{j},{x},{y},{}\n", z[a][b]);
            }
        }
        maps.push(Map {
            title: format!("R2 over log10 Γ{i} and log10 Γ{j}"),
            labels: (format!("log10 Γ{i}"), format!("log10 Γ{j}")),
            x: xs,
            y: ys,
            z,
            mark: (centre[i], centre[j]),
        });
    }
    (csv, maps)
}
