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
use std::path::{Path, PathBuf};
use std::sync::Once;

/// The font of the PNG figures, shipped with the project (DejaVu Sans, see data/fonts).
static FONT: &[u8] = include_bytes!("../../../../data/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// plotters could not draw the figure, or write it to its file.
    #[error("{}{source}", in_file(path.as_deref()))]
    Draw {
        /// The figure's file, once known (set where the figure is drawn into its files).
        path: Option<PathBuf>,
        /// What plotters or its backend said.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A Bode plot given no frequencies.
    #[error("{}: no frequencies", stem.display())]
    NoFrequencies {
        /// The figure's path without its extension.
        stem: PathBuf,
    },
    /// A samples file without a row to draw.
    #[error("{}: no rows", path.display())]
    NoRows {
        /// The samples file.
        path: PathBuf,
    },
    /// The directory of the figures could not be created.
    #[error("cannot create {}: {source}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The samples could not be read.
    #[error(transparent)]
    Samples(#[from] rths_results::ResultsError),
}

// Every drawing call fails with the backend's error inside plotters' own: one conversion, so that a
// drawing function's `?` keeps it as the source.
impl<E: std::error::Error + Send + Sync + 'static> From<DrawingAreaErrorKind<E>> for PlotError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        PlotError::Draw {
            path: None,
            source: Box::new(e),
        }
    }
}

impl PlotError {
    /// The same error, naming the figure's file `path` if it does not name one yet.
    fn at(self, path: &Path) -> Self {
        match self {
            PlotError::Draw { path: None, source } => PlotError::Draw {
                path: Some(path.to_path_buf()),
                source,
            },
            e => e,
        }
    }
}

/// `<path>: ` for a figure's file, or nothing.
fn in_file(path: Option<&Path>) -> String {
    path.map_or_else(String::new, |p| format!("{}: ", p.display()))
}

/// A figure drawn, or why not.
pub type PlotResult = Result<(), PlotError>;

/// Draws one figure into `<stem>.png` and `<stem>.svg` by calling the same generic drawing
/// function on both backends.
macro_rules! both {
    ($stem:expr, $size:expr, $draw:ident ( $($arg:expr),* )) => {{
        super::register_font();
        let png = $stem.with_extension("png");
        {
            let root = BitMapBackend::new(&png, $size).into_drawing_area();
            let at = |e: super::PlotError| e.at(&png);
            root.fill(&WHITE).map_err(|e| at(e.into()))?;
            $draw(&root, $($arg),*).map_err(at)?;
            root.present().map_err(|e| at(e.into()))?;
        }
        let svg = $stem.with_extension("svg");
        let root = SVGBackend::new(&svg, $size).into_drawing_area();
        let at = |e: super::PlotError| e.at(&svg);
        root.fill(&WHITE).map_err(|e| at(e.into()))?;
        $draw(&root, $($arg),*).map_err(at)?;
        root.present().map_err(|e| at(e.into()))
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
