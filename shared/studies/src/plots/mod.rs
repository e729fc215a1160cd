//! Figures, each written as PNG and SVG: time histories, synchronisation subspace plots and adaptive
//! parameters of a run (Fig 11), R2 box plots of a Monte Carlo study (Fig 10), the swarm's
//! convergence, and the Bode plot of the rig's models (Fig 6).
//!
//! Long series are drawn through the minimum and maximum of each pixel column ([`decimate`]): every
//! peak stays, a single-tick spike too, and a run's SVGs stay small.
//!
//! One file per family: `axes` the toolkit (ranges and decimation, ticks, labels, colours, the
//! header legend); `lines` stacked line panels and the swarm's convergence; `run` a run's figures,
//! drawn by `history` (time histories, the command), `parameters` (the adaptive parameters),
//! `subspace` and `hysteresis` (the specimen's loop); `bode` (Fig 6); `boxes` (Monte Carlo,
//! Fig 10); `maps` (Fig 9 and the stability maps).

use plotters::prelude::*;
use std::sync::Once;

/// The font of the PNG figures, shipped with the project (DejaVu Sans, see data/fonts).
static FONT: &[u8] = include_bytes!("../../../../data/fonts/DejaVuSans.ttf");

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
        super::register_font();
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

mod axes;
mod bode;
mod boxes;
mod history;
mod hysteresis;
mod lines;
mod maps;
mod parameters;
mod run;
mod subspace;

pub use axes::{XAxis, decimate};
pub use bode::bode;
pub use boxes::{BoxCase, Scale, boxes, montecarlo_figures};
pub use lines::{Panel, convergence, lines};
pub use maps::{Map, StabilityMap, maps, stability_maps};
pub use run::run_figures;
pub use subspace::{Pair, subspace};
