//! A small line-plot description drawn with plotters: titled axes with units, a legend, lines, steps and
//! markers. Everything else in `rendering` builds a [`LinePlot`] and saves it with [`LinePlot::save`].

use super::svg_png::save_svg_as;
use crate::error::{Error, Result};
use plotters::prelude::*;
use std::path::Path;

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SeriesStyle {
    /// A polyline through the points.
    Line,
    /// A dashed polyline.
    Dashed,
    /// A staircase: the value holds until the next point.
    Step,
    /// Upward triangles at the points (ON events).
    UpMarkers,
    /// Downward triangles at the points (OFF events).
    DownMarkers,
}

/// One named series.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// sRGB colour.
    pub color: (u8, u8, u8),
    /// Drawing style.
    pub style: SeriesStyle,
    /// (x, y) points in data units.
    pub points: Vec<(f64, f64)>,
}

/// A plot: title, axis labels (with units) and series.
#[derive(Clone, Debug)]
pub struct LinePlot {
    /// Title above the plot.
    pub title: String,
    /// X axis label, with its unit, e.g. `wavelength (nm)`.
    pub x_label: String,
    /// Y axis label, with its unit.
    pub y_label: String,
    /// Series in drawing order.
    pub series: Vec<Series>,
    /// X range; `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    /// Y range; `None` fits the data with a margin.
    pub y_range: Option<(f64, f64)>,
    /// Size in pixels.
    pub size: (u32, u32),
}

impl LinePlot {
    /// An empty plot of 800×480 pixels.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> LinePlot {
        LinePlot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            x_range: None,
            y_range: None,
            size: (800, 480),
        }
    }

    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let pts = || self.series.iter().flat_map(|s| s.points.iter());
        let fit = |vals: Vec<f64>, margin: f64| {
            let lo = vals.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            if !lo.is_finite() || !hi.is_finite() {
                return (0.0, 1.0);
            }
            let span = (hi - lo).max(1e-9);
            (lo - margin * span, hi + margin * span)
        };
        let x = self.x_range.unwrap_or_else(|| fit(pts().map(|p| p.0).collect(), 0.0));
        let y = self
            .y_range
            .unwrap_or_else(|| self.clear_legend(x, fit(pts().map(|p| p.1).collect(), 0.05)));
        (x, y)
    }

    /// The plotting area's size in pixels (the drawing less caption, margins and label areas, as
    /// [`LinePlot::draw`] lays them out), and the legend box's (upper right), both estimated from
    /// the fonts: 14 px labels, a 20 px row per series.
    fn layout_px(&self) -> ((f64, f64), (f64, f64)) {
        let (w, h) = (self.size.0 as f64, self.size.1 as f64);
        let area = (w - 12.0 - 28.0 - 64.0, h - 2.0 * 12.0 - 30.0 - 44.0);
        let longest = self.series.iter().map(|s| s.name.chars().count()).max().unwrap_or(0) as f64;
        // 10 px from the plot's corner, an entry's symbol, its text, and padding.
        let legend = (
            10.0 + 30.0 + 8.0 * longest + 10.0,
            10.0 + 20.0 * self.series.len() as f64 + 10.0,
        );
        (area, legend)
    }

    /// Raises the top of the fitted y range `(lo, hi)` just enough that no point under the legend's
    /// columns (the plot's upper right) is drawn behind the legend box: a point at y lies
    /// (top − y) / (top − lo) · H pixels below the top, which must be at least the box height L,
    /// so top ≥ (y − f·lo) / (1 − f) with f = L / H.
    fn clear_legend(&self, (x0, x1): (f64, f64), (lo, hi): (f64, f64)) -> (f64, f64) {
        let ((aw, ah), (lw, lh)) = self.layout_px();
        if self.series.is_empty() || aw <= lw || ah <= 2.0 * lh {
            return (lo, hi);
        }
        let f = lh / ah;
        let x_left = x1 - lw / aw * (x1 - x0);
        let top = self
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|p| p.0 >= x_left)
            .map(|p| (p.1 - f * lo) / (1.0 - f))
            .fold(hi, f64::max);
        (lo, top)
    }

    /// The plot as SVG text.
    pub fn to_svg(&self) -> Result<String> {
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, self.size).into_drawing_area();
            self.draw(&root)
                .map_err(|e| Error::External(format!("plot '{}': {e}", self.title)))?;
            root.present()
                .map_err(|e| Error::External(format!("plot '{}': {e}", self.title)))?;
        }
        Ok(svg)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, plotters::coord::Shift>,
    ) -> std::result::Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
        root.fill(&WHITE).map_err(e)?;
        let ((x0, x1), (y0, y1)) = self.ranges();
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .margin_right(28)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_label_formatter(&|v| tick(*v, x1 - x0))
            .y_label_formatter(&|v| tick(*v, y1 - y0))
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(e)?;
        for s in &self.series {
            let c = RGBColor(s.color.0, s.color.1, s.color.2);
            let pts = s.points.clone();
            let anno = match s.style {
                SeriesStyle::Line => chart.draw_series(LineSeries::new(pts, c.stroke_width(2))).map_err(e)?,
                SeriesStyle::Dashed => chart
                    .draw_series(DashedLineSeries::new(pts, 6, 4, c.stroke_width(2)))
                    .map_err(e)?,
                SeriesStyle::Step => {
                    let mut stair = Vec::with_capacity(pts.len() * 2);
                    for (i, &(x, y)) in pts.iter().enumerate() {
                        if i > 0 {
                            stair.push((x, pts[i - 1].1));
                        }
                        stair.push((x, y));
                    }
                    chart
                        .draw_series(LineSeries::new(stair, c.stroke_width(2)))
                        .map_err(e)?
                }
                SeriesStyle::UpMarkers => chart
                    .draw_series(pts.into_iter().map(|p| TriangleMarker::new(p, 5, c.filled())))
                    .map_err(e)?,
                SeriesStyle::DownMarkers => chart
                    .draw_series(pts.into_iter().map(|(x, y)| {
                        EmptyElement::at((x, y)) + Polygon::new(vec![(-5, -4), (5, -4), (0, 5)], c.filled())
                    }))
                    .map_err(e)?,
            };
            // One element type for every legend entry: a filled polygon (a bar for lines, triangles for markers).
            let shape: Vec<(i32, i32)> = match s.style {
                SeriesStyle::UpMarkers => vec![(5, 5), (15, 5), (10, -5)],
                SeriesStyle::DownMarkers => vec![(5, -5), (15, -5), (10, 5)],
                _ => vec![(0, -1), (20, -1), (20, 1), (0, 1)],
            };
            anno.label(&s.name)
                .legend(move |(x, y)| EmptyElement::at((x, y)) + Polygon::new(shape.clone(), c.filled()));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)?;
        Ok(())
    }

    /// Writes the plot as `.svg` or `.png` (by extension), atomically; `outputs` says whether an existing
    /// file may be replaced.
    pub fn save(&self, path: &Path, outputs: &crate::io::output::Outputs) -> Result<()> {
        save_svg_as(&self.to_svg()?, path, outputs)
    }
}

/// A tick label with as many decimals as the axis span needs (none for a span of 50 or more).
fn tick(v: f64, span: f64) -> String {
    let decimals = if span >= 50.0 {
        0
    } else {
        (2.0 - span.abs().max(1e-12).log10().floor()).clamp(0.0, 6.0) as usize
    };
    format!("{v:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A curve that rises to its maximum at the right edge (as the single-pixel traces often do)
    /// would pass behind the upper-right legend; the fitted range leaves the legend's rows free:
    /// every point under the legend's columns is at least the legend's height below the top.
    #[test]
    fn data_stays_clear_of_the_legend() {
        let mut p = LinePlot::new("trace", "time (s)", "L");
        p.size = (560, 380);
        for (name, k) in [
            ("true brightness L", 1.0),
            ("memorised reference", 0.9),
            ("ON events", 0.8),
        ] {
            p.series.push(Series {
                name: name.into(),
                color: (0, 0, 0),
                style: SeriesStyle::Line,
                points: (0..=100).map(|i| (i as f64 / 100.0, k * i as f64 / 100.0)).collect(),
            });
        }
        let ((x0, x1), (y0, y1)) = p.ranges();
        let ((aw, ah), (lw, lh)) = p.layout_px();
        let below_top_px = |y: f64| (y1 - y) / (y1 - y0) * ah;
        let right_px = |x: f64| (x1 - x) / (x1 - x0) * aw;
        for s in &p.series {
            for &(x, y) in &s.points {
                if right_px(x) <= lw {
                    assert!(below_top_px(y) >= lh - 1e-9, "({x}, {y}) is behind the legend");
                }
            }
        }
        // Without the legend the range is the data's with a 5 % margin.
        assert!(y1 > 1.05 && (y0 + 0.05).abs() < 1e-12);
    }

    #[test]
    fn svg_has_title_axes_and_legend() {
        let mut p = LinePlot::new("Test plot", "time (s)", "L (log units)");
        p.series.push(Series {
            name: "brightness".into(),
            color: (200, 0, 0),
            style: SeriesStyle::Line,
            points: vec![(0.0, 0.0), (1.0, 2.0)],
        });
        p.series.push(Series {
            name: "ON events".into(),
            color: (0, 0, 200),
            style: SeriesStyle::UpMarkers,
            points: vec![(0.5, 1.0)],
        });
        let svg = p.to_svg().unwrap();
        for text in ["Test plot", "time (s)", "L (log units)", "brightness", "ON events"] {
            assert!(svg.contains(text), "missing {text}");
        }
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("p.png");
        p.save(&png, &Default::default()).unwrap();
        let img = image::open(&png).unwrap();
        assert_eq!((img.width(), img.height()), (1600, 960));
        assert!(p.save(&dir.path().join("p.jpg"), &Default::default()).is_err());
    }

    #[test]
    fn tick_labels_use_the_decimals_the_span_needs() {
        assert_eq!(tick(300.0, 800.0), "300");
        assert_eq!(tick(0.5, 1.0), "0.50");
        assert_eq!(tick(0.25, 0.1), "0.250");
    }
}
