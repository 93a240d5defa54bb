//! `chromadvs.reconstruct`: colour frames from events in memory, by the library's streaming
//! pipeline (the same code as `chromadvs reconstruct`), the frames kept in memory instead of a
//! folder. The keywords are the CLI's flags under their long names (`bin_ms`, `init`, `denoise`,
//! `support_ms`, ...); `--frame-times FILE` takes the times themselves here (`frame_times_s`);
//! not offered: `--ccm` (a file), the GIF/video options (`--scale`, `--playback-fps`) and
//! `--summary-json` (the summary is returned).

use crate::error::IntoPy;
use crate::events::Events;
use chromadvs::config::load_sensor;
use chromadvs::denoise::DenoiseOptions;
use chromadvs::formats::EventSource;
use chromadvs::io::frames_out::MemoryFrames;
use chromadvs::reconstruct::pipeline::{reconstruct_into, FrameOutput, FrameTimes};
use chromadvs::reconstruct::{MemorySource, ReconstructChoices, Spelling};
use numpy::ndarray::{Array1, Array3, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray3, PyArray4};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Event denoising from the `denoise` keyword (filter names, each with its defaults).
fn denoise_options(names: Option<&str>) -> chromadvs::Result<Option<DenoiseOptions>> {
    names
        .map(|n| {
            Ok(DenoiseOptions {
                filters: DenoiseOptions::parse_filters(n, "denoise")?,
                ..DenoiseOptions::default()
            })
        })
        .transpose()
}

/// Reconstructs `events`; returns (frames (N, H, W, 3) uint8 sRGB, times_s (N,) float64, log
/// (N, H, W) float32 mosaic log brightness, summary dict).
#[pyfunction]
#[pyo3(signature = (events, method = None, bin_ms = None, frame_times_s = None, start_s = None, end_s = None,
    init = None, white_balance = None, demosaic = None, crosstalk = None, cutoff_hz = None, anchor = None,
    denoise = None, iterations = None, blend = None, screen = None, shrink = None, support_ms = None,
    auto_thresholds = false, balance = None, sensor = None, theta_on = None, theta_off = None))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn reconstruct<'py>(
    py: Python<'py>,
    events: &Events,
    method: Option<&str>,
    bin_ms: Option<f64>,
    frame_times_s: Option<Vec<f64>>,
    start_s: Option<f64>,
    end_s: Option<f64>,
    init: Option<&str>,
    white_balance: Option<&str>,
    demosaic: Option<&str>,
    crosstalk: Option<&str>,
    cutoff_hz: Option<f64>,
    anchor: Option<&str>,
    denoise: Option<&str>,
    iterations: Option<usize>,
    blend: Option<f64>,
    screen: Option<f64>,
    shrink: Option<f64>,
    support_ms: Option<f64>,
    auto_thresholds: bool,
    balance: Option<f64>,
    sensor: Option<&str>,
    theta_on: Option<f64>,
    theta_off: Option<f64>,
) -> PyResult<(
    Bound<'py, PyArray4<u8>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray3<f32>>,
    Bound<'py, PyDict>,
)> {
    let owned = |s: Option<&str>| s.map(str::to_string);
    // The library's choices: the CLI accepts and refuses the same ones.
    let opts = ReconstructChoices {
        method: owned(method),
        bin_ms,
        frame_times: frame_times_s.map(FrameTimes::Seconds),
        start_s,
        end_s,
        init: owned(init),
        white_balance: owned(white_balance),
        demosaic: owned(demosaic),
        crosstalk: owned(crosstalk),
        ccm_given: false,
        cutoff_hz,
        anchor: owned(anchor),
        denoise: denoise_options(denoise).py()?,
        iterations,
        blend,
        screen,
        shrink,
        support_ms,
        auto_thresholds,
        balance,
        sensor: sensor.map(load_sensor).transpose().py()?,
        theta_on,
        theta_off,
    }
    .options(Spelling::Python)
    .py()?;
    let batch = events.to_batch(py)?;
    let aps = events.aps().to_vec();
    let mut info = events.info().clone();
    if let Some(s) = &opts.sensor.sensor {
        if info.cfa.is_mono() {
            info.cfa = s.cfa.clone();
        }
    }
    let (w, h) = (info.width, info.height);
    let store = MemoryFrames::new();
    let writer = store.clone();
    let report = py
        .allow_threads(move || {
            // Called once, or twice with auto_thresholds (a first pass over the same events).
            let mut open = move || -> chromadvs::Result<Box<dyn EventSource>> {
                Ok(Box::new(MemorySource::new(info.clone(), batch.clone(), aps.clone())))
            };
            reconstruct_into(&mut open, FrameOutput::Memory(writer), &opts, &mut |_| {})
        })
        .py()?;
    let frames = store.take();
    let n = frames.t_s.len();
    let rgb = Array4::from_shape_vec((n, h, w, 3), frames.rgb)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    let log = if frames.log.len() == n * w * h {
        Array3::from_shape_vec((n, h, w), frames.log)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?
    } else {
        Array3::zeros((0, h, w))
    };
    let summary = PyDict::new(py);
    summary.set_item("method", report.method)?;
    summary.set_item("init", &report.init)?;
    summary.set_item("init_is_guess", report.init_is_guess)?;
    summary.set_item("demosaic", report.demosaic)?;
    summary.set_item("white_balance", report.white_balance)?;
    summary.set_item("frames", report.frames)?;
    Ok((
        rgb.into_pyarray(py),
        Array1::from_vec(frames.t_s).into_pyarray(py),
        log.into_pyarray(py),
        summary,
    ))
}
