//! The paper's single-pixel view: one pixel's brightness L over time (from the simulator's ground truth), the
//! memorised reference level the events imply, and its ON and OFF events.

use super::plot::{LinePlot, Series, SeriesStyle};
use super::qe_plot::channel_color;
use crate::error::{Error, Result, ResultExt};
use crate::event::EventBatch;
use crate::formats::{open_source, SourceOptions};
use crate::io::npy::read_npy_f32;
use std::path::{Path, PathBuf};

/// What to plot.
#[derive(Clone, Debug, Default)]
pub struct PixelTraceOptions {
    /// Column of the pixel.
    pub x: usize,
    /// Row of the pixel.
    pub y: usize,
    /// The simulator's `--save-frames` folder, for the true brightness (optional).
    pub truth: Option<PathBuf>,
    /// ON threshold, log units, overriding the file's metadata.
    pub theta_on: Option<f64>,
    /// OFF threshold, log units, overriding the file's metadata.
    pub theta_off: Option<f64>,
    /// How to open the event file.
    pub source: SourceOptions,
}

/// Reads `DIR/timestamps.txt` and the pixel's value in every `DIR/log/NNNNNN.npy`: (t in s, L) pairs.
pub fn truth_trace(dir: &Path, x: usize, y: usize) -> Result<Vec<(f64, f64)>> {
    let ts_path = dir.join("timestamps.txt");
    let text = std::fs::read_to_string(&ts_path).at(&ts_path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().filter(|l| !l.trim().is_empty()).enumerate() {
        let t: f64 = line
            .trim()
            .parse()
            .map_err(|_| Error::format(&ts_path, format!("line {}", i + 1), format!("'{line}' is not a time")))?;
        let npy = dir.join("log").join(format!("{i:06}.npy"));
        let (shape, data) = read_npy_f32(&npy)?;
        if shape.len() != 2 || x >= shape[1] || y >= shape[0] {
            return Err(Error::param(
                "--x/--y",
                format!(
                    "({x}, {y}) is outside the {:?} brightness frames in {}",
                    shape,
                    npy.display()
                ),
            ));
        }
        out.push((t, data[y * shape[1] + x] as f64));
    }
    Ok(out)
}

/// Builds the trace plot for one pixel of `events`.
pub fn pixel_trace_plot(events: &Path, opts: &PixelTraceOptions) -> Result<LinePlot> {
    let mut src = open_source(events, &opts.source)?;
    let info = src.info().clone();
    if opts.x >= info.width || opts.y >= info.height {
        return Err(Error::param(
            "--x/--y",
            format!(
                "({}, {}) is outside the {}x{} sensor",
                opts.x, opts.y, info.width, info.height
            ),
        ));
    }
    let theta_on = opts.theta_on.unwrap_or(info.theta_on);
    let theta_off = opts.theta_off.unwrap_or(info.theta_off);
    if theta_on <= 0.0 || theta_off <= 0.0 {
        return Err(Error::param(
            "--theta-on/--theta-off",
            format!("{} records no thresholds; give them", events.display()),
        ));
    }
    let (px, py) = (opts.x as u16, opts.y as u16);
    let mut pixel_events: Vec<(f64, bool)> = Vec::new();
    let mut batch = EventBatch::with_capacity(1 << 16);
    loop {
        batch.clear();
        if src.read_batch(&mut batch, 1 << 16)? == 0 {
            break;
        }
        for i in 0..batch.len() {
            if batch.x[i] == px && batch.y[i] == py {
                pixel_events.push((batch.t[i] as f64 * 1e-6, batch.p[i]));
            }
        }
    }
    let truth = opts
        .truth
        .as_deref()
        .map(|d| truth_trace(d, opts.x, opts.y))
        .transpose()?;
    let ch = info.cfa.channel_at(opts.x, opts.y);
    let color = channel_color(ch);
    let mut p = LinePlot::new(
        &format!(
            "pixel ({}, {}), channel {}: {} events",
            opts.x,
            opts.y,
            ch.letter(),
            pixel_events.len()
        ),
        "time (s)",
        "brightness L = ln(I + ε) (log units)",
    );
    // The reference starts at the true brightness when known, else at 0 (events give only changes).
    let (t0, l0) = match &truth {
        Some(tr) if !tr.is_empty() => tr[0],
        _ => (pixel_events.first().map_or(0.0, |e| e.0), 0.0),
    };
    let mut reference = vec![(t0, l0)];
    let (mut on, mut off) = (Vec::new(), Vec::new());
    let mut level = l0;
    for &(t, is_on) in &pixel_events {
        level += if is_on { theta_on } else { -theta_off };
        reference.push((t, level));
        if is_on {
            on.push((t, level));
        } else {
            off.push((t, level));
        }
    }
    let t_end = truth
        .as_ref()
        .and_then(|tr| tr.last().map(|q| q.0))
        .unwrap_or(t0)
        .max(reference.last().map_or(t0, |r| r.0));
    reference.push((t_end, level));
    if let Some(tr) = truth {
        p.series.push(Series {
            name: "true brightness L".into(),
            color: (30, 30, 30),
            style: SeriesStyle::Line,
            points: tr,
        });
    }
    p.series.push(Series {
        name: "memorised reference".into(),
        color,
        style: SeriesStyle::Step,
        points: reference,
    });
    p.series.push(Series {
        name: format!("ON events (θ_ON {theta_on})"),
        color: (0, 150, 0),
        style: SeriesStyle::UpMarkers,
        points: on,
    });
    p.series.push(Series {
        name: format!("OFF events (θ_OFF {theta_off})"),
        color: (200, 0, 0),
        style: SeriesStyle::DownMarkers,
        points: off,
    });
    Ok(p)
}
