//! Pictures: line plots (QE curves, single-pixel traces) as SVG or PNG, and event frames.
//!
//! Plots are drawn with `plotters` into SVG; PNG output rasterises that SVG with `resvg` using the DejaVu Sans
//! font compiled into the binary, so no system font or library is needed.

pub mod pixel_trace;
pub mod plot;
pub mod qe_plot;
pub mod svg_png;

pub use pixel_trace::{pixel_trace_plot, PixelTraceOptions};
pub use plot::{LinePlot, Series, SeriesStyle};
pub use qe_plot::qe_plot;
