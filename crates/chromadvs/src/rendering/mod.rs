//! Pictures: line plots (QE curves, single-pixel traces) as SVG or PNG, and event frames (`render`).
//!
//! Plots are drawn with `plotters` into SVG; PNG output rasterises that SVG with `resvg` using the DejaVu Sans
//! font compiled into the binary, so no system font or library is needed.

pub mod event_frames;
pub mod pixel_trace;
pub mod plot;
pub mod qe_plot;
pub mod render;
pub mod svg_png;

pub use event_frames::{EventFrame, RenderMode};
pub use pixel_trace::{pixel_trace_plot, PixelTraceOptions};
pub use plot::{LinePlot, Series, SeriesStyle};
pub use qe_plot::qe_plot;
pub use render::{render, RenderOptions, RenderReport, Window};
