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
use chromadvs::reconstruct::complementary::Anchor;
use chromadvs::reconstruct::pipeline::{reconstruct_into, FrameOutput, FrameTimes};
use chromadvs::reconstruct::{
    DemosaicMethod, InitSpec, MemorySource, Method, ReconstructOptions, SensorFallback, WhiteBalance,
};
use numpy::ndarray::{Array1, Array3, Array4};
use numpy::{IntoPyArray, PyArray1, PyArray3, PyArray4};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The keywords of `chromadvs.reconstruct`: the CLI's flags under their long names.
#[derive(Default)]
pub struct Keywords<'a> {
    /// `--method`: naive, poisson, complementary or learned (`None`: complementary).
    pub method: Option<&'a str>,
    /// `--bin-ms`: bin length, ms, one output frame per bin.
    pub bin_ms: Option<f64>,
    /// `--frame-times`: one output frame at each of these times, s, instead of bins.
    pub frame_times_s: Option<Vec<f64>>,
    /// `--start`: time of the initial frame, s.
    pub start_s: Option<f64>,
    /// `--end`: reconstruct up to this time, s.
    pub end_s: Option<f64>,
    /// `--init`: white, gray, aps or a file (a `.npy` log mosaic or an image).
    pub init: Option<&'a str>,
    /// `--white-balance`: paper, grey-world or none.
    pub white_balance: Option<&'a str>,
    /// `--demosaic`: bilinear, malvar or rgbw.
    pub demosaic: Option<&'a str>,
    /// `--crosstalk`: undo or keep the sensor model's channel crosstalk.
    pub crosstalk: Option<&'a str>,
    /// `--cutoff-hz`: complementary filter cutoff frequency, Hz.
    pub cutoff_hz: Option<f64>,
    /// `--anchor`: what the complementary filter relaxes towards: median, init or frames.
    pub anchor: Option<&'a str>,
    /// `--denoise`: a filter list as for `chromadvs filter --method`, or none.
    pub denoise: Option<&'a str>,
    /// `--iterations`: Poisson solve / re-derive / blend rounds.
    pub iterations: Option<usize>,
    /// `--blend`: Poisson weight of the re-derived gradient against the noisy one, 0..1.
    pub blend: Option<f64>,
    /// `--screen`: screening weight λ of the screened Poisson equation.
    pub screen: Option<f64>,
    /// `--shrink`: Poisson soft threshold of the gradient cleaning, in thresholds.
    pub shrink: Option<f64>,
    /// `--support-ms`: Poisson support window of the time-surface noise test, ms.
    pub support_ms: Option<f64>,
    /// `--auto-thresholds`: balance ON and OFF per pixel so its net change is zero.
    pub auto_thresholds: bool,
    /// `--balance`: manual correction factor on θ_OFF.
    pub balance: Option<f64>,
    /// `--sensor`: a preset name or TOML file for what the event file does not record.
    pub sensor: Option<&'a str>,
    /// `--theta-on`: ON threshold, log units.
    pub theta_on: Option<f64>,
    /// `--theta-off`: OFF threshold, log units.
    pub theta_off: Option<f64>,
}

/// The options `chromadvs reconstruct` builds from the same flags.
fn options(k: Keywords<'_>) -> chromadvs::Result<ReconstructOptions> {
    let d = ReconstructOptions::default();
    let sensor = k.sensor.map(load_sensor).transpose()?;
    let mut poisson = d.poisson.clone();
    poisson.iterations = k.iterations.unwrap_or(poisson.iterations);
    poisson.blend = k.blend.unwrap_or(poisson.blend);
    poisson.screen = k.screen.unwrap_or(poisson.screen);
    poisson.shrink = k.shrink.unwrap_or(poisson.shrink);
    if let Some(ms) = k.support_ms {
        if !(ms >= 0.0 && ms.is_finite()) {
            return Err(chromadvs::Error::param("support_ms", format!("{ms} (must be >= 0)")));
        }
        poisson.support_us = Some((ms * 1000.0).round() as i64);
    }
    let undo_crosstalk = match k.crosstalk.map(|c| c.trim().to_ascii_lowercase()).as_deref() {
        None | Some("undo") => true,
        Some("keep") => false,
        Some(other) => {
            return Err(chromadvs::Error::param(
                "crosstalk",
                format!("'{other}' (use undo or keep)"),
            ))
        }
    };
    Ok(ReconstructOptions {
        method: k
            .method
            .map(Method::parse)
            .transpose()?
            .unwrap_or_else(Method::blind_default),
        bin_ms: k.bin_ms.unwrap_or(d.bin_ms),
        frame_times: k.frame_times_s.map(FrameTimes::Seconds),
        start_s: k.start_s,
        end_s: k.end_s,
        init: k
            .init
            .map(InitSpec::parse)
            .transpose()?
            .unwrap_or_else(InitSpec::blind_default),
        init_defaulted: k.init.is_none(),
        white_balance: WhiteBalance::parse(k.white_balance.unwrap_or("paper"))?,
        demosaic: k.demosaic.map(DemosaicMethod::parse).transpose()?,
        undo_crosstalk,
        cutoff_hz: k.cutoff_hz.unwrap_or(d.cutoff_hz),
        anchor: k.anchor.map(Anchor::parse).transpose()?,
        denoise: DenoiseOptions {
            filters: DenoiseOptions::parse_filters(k.denoise.unwrap_or("none"), "denoise")?,
            ..DenoiseOptions::default()
        },
        poisson,
        auto_thresholds: k.auto_thresholds,
        balance: k.balance.unwrap_or(d.balance),
        sensor: SensorFallback {
            sensor,
            theta_on: k.theta_on,
            theta_off: k.theta_off,
        },
        ..d
    })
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
    let opts = options(Keywords {
        method,
        bin_ms,
        frame_times_s,
        start_s,
        end_s,
        init,
        white_balance,
        demosaic,
        crosstalk,
        cutoff_hz,
        anchor,
        denoise,
        iterations,
        blend,
        screen,
        shrink,
        support_ms,
        auto_thresholds,
        balance,
        sensor,
        theta_on,
        theta_off,
    })
    .py()?;
    let batch = events.to_batch(py)?;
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
                Ok(Box::new(MemorySource::new(info.clone(), batch.clone(), Vec::new())))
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
