//! The lab's PNG figures: the primitives every figure is drawn with ([`figure`]) and the figures
//! of a `delta-logger` run ([`plot`], what `delta-lab plot` writes).

pub mod figure;
mod log_figures;

pub use log_figures::{FIGURE_SIZE, FIGURES, PlotArgs, PlotReport, panel, plot, root, run};
