//! `chromadvs.simulate` and `chromadvs.Simulator`: frames (NumPy arrays) or any input the CLI takes
//! (a path, `stimulus:NAME`) to colour events, with every `chromadvs simulate` option as a keyword.
//!
//! Options arrive as JSON (the Python wrapper serialises the keywords) and are read into the CLI's
//! own [`SimulateOptions`] (same names, same defaults, unknown names refused), so the two interfaces
//! cannot drift apart. Each frame is simulated with the GIL released; between frames the caller's
//! signals are checked, so Ctrl-C stops a long run within a frame.

use crate::error::IntoPy;
use crate::events::Events;
use chromadvs::config::{run_stream_info, SimulateOptions};
use chromadvs::event::ApsFrame;
use chromadvs::formats::StreamInfo;
use chromadvs::frames::{Frame, FrameView, Pixels, PixelsView};
use chromadvs::sensor::Sensor;
use chromadvs::simulate::SimulationConfig;
use chromadvs::simulate::Simulator as Core;
use chromadvs::EventBatch;
use numpy::{PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::sync::Arc;

/// `SimulateOptions` from the JSON of the Python keywords.
fn options(json: &str) -> PyResult<SimulateOptions> {
    serde_json::from_str(json).map_err(|e| PyValueError::new_err(format!("simulate options: {e}")))
}

/// A rayon pool of `threads` threads, or `None` for the global pool (all cores).
fn pool(threads: Option<usize>) -> PyResult<Option<rayon::ThreadPool>> {
    match threads {
        Some(0) => Err(PyValueError::new_err("threads: 0 (must be at least 1)")),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(Some)
            .map_err(|e| PyValueError::new_err(format!("cannot start {n} threads: {e}"))),
        None => Ok(None),
    }
}

/// Calls `f` with one frame of `array` ((H, W, 3) or (H, W), uint8, uint16 or float32) as the
/// simulator's input: a C-contiguous RGB array, or a C-contiguous (H, W) uint8 one (grey, weighted as
/// R = G = B), is read in place; other arrays (strided, or grey uint16 / float32, which the sensor
/// model takes as RGB) are copied once into a frame first.
fn with_frame<R>(
    array: &Bound<'_, PyAny>,
    t_s: f64,
    width: usize,
    height: usize,
    f: impl FnOnce(FrameView<'_>) -> PyResult<R>,
) -> PyResult<R> {
    let shape: Vec<usize> = array
        .getattr("shape")?
        .extract()
        .map_err(|_| PyTypeError::new_err("a frame must be a NumPy array"))?;
    let grey = match shape.as_slice() {
        [h, w] if (*w, *h) == (width, height) => true,
        [h, w, 3] if (*w, *h) == (width, height) => false,
        _ => {
            return Err(PyValueError::new_err(format!(
                "frame of shape {shape:?}: expected ({height}, {width}, 3) or ({height}, {width})"
            )))
        }
    };
    if !(t_s.is_finite() && t_s >= 0.0) {
        return Err(PyValueError::new_err(format!(
            "frame time {t_s} s: must be finite and >= 0"
        )));
    }
    let frame = |pixels| FrameView {
        t_s,
        width,
        height,
        pixels,
    };
    let owned = |pixels: Pixels| Frame {
        t_s,
        width,
        height,
        pixels,
    };
    if let Ok(a) = array.downcast::<PyArrayDyn<u8>>() {
        let guard = a.try_readonly()?;
        return match (guard.as_slice(), grey) {
            (Ok(v), true) => f(frame(PixelsView::Grey8(v))),
            (Ok(v), false) => f(frame(PixelsView::Rgb8(v))),
            (Err(_), true) => f(owned(Pixels::Grey8(guard.as_array().iter().copied().collect())).view()),
            (Err(_), false) => f(owned(Pixels::Rgb8(guard.as_array().iter().copied().collect())).view()),
        };
    }
    if let Ok(a) = array.downcast::<PyArrayDyn<u16>>() {
        let guard = a.try_readonly()?;
        return match (guard.as_slice(), grey) {
            (Ok(v), false) => f(frame(PixelsView::Rgb16(v))),
            _ => f(owned(Pixels::Rgb16(rgb_values(&guard, grey))).view()),
        };
    }
    if let Ok(a) = array.downcast::<PyArrayDyn<f32>>() {
        let guard = a.try_readonly()?;
        return match (guard.as_slice(), grey) {
            (Ok(v), false) => f(frame(PixelsView::RgbF32(v))),
            _ => f(owned(Pixels::RgbF32(rgb_values(&guard, grey))).view()),
        };
    }
    let dtype = array.getattr("dtype")?.str()?.to_string();
    Err(PyTypeError::new_err(format!(
        "frames of dtype {dtype}: use uint8, uint16 or float32 (1.0 = full scale)"
    )))
}

/// The values of `a` as interleaved RGB (grey values repeated three times), in row-major order.
fn rgb_values<T: numpy::Element + Copy>(a: &PyReadonlyArrayDyn<'_, T>, grey: bool) -> Vec<T> {
    let v = a.as_array();
    if grey {
        v.iter().flat_map(|&g| [g, g, g]).collect()
    } else {
        v.iter().copied().collect()
    }
}

/// A streaming simulator: frames in one by one, events out.
#[pyclass(module = "chromadvs._chromadvs", name = "Simulator")]
pub struct Simulator {
    core: Core,
    info: Arc<StreamInfo>,
    pool: Option<rayon::ThreadPool>,
    last_t: Option<f64>,
}

impl Simulator {
    fn create(options_json: &str, width: Option<usize>, height: Option<usize>) -> PyResult<Simulator> {
        let opts = options(options_json)?;
        let mut sensor = opts.resolve_sensor().py()?;
        if let (Some(w), Some(h)) = (width, height) {
            sensor = sensor.with_size(w, h);
        }
        let config = opts.resolve_config().py()?;
        let info = run_stream_info(&sensor, &config, opts.realism().py()?, "NumPy frames (Python)");
        Simulator::from_parts(sensor, config, info, pool(opts.threads)?)
    }

    fn from_parts(
        sensor: Sensor,
        config: SimulationConfig,
        info: StreamInfo,
        pool: Option<rayon::ThreadPool>,
    ) -> PyResult<Simulator> {
        let core = Core::new(sensor, config).py()?;
        let info = Arc::new(info);
        Ok(Simulator {
            core,
            info,
            pool,
            last_t: None,
        })
    }

    /// Simulates one frame with the GIL released: its events and the APS frames it completed.
    fn step(&mut self, py: Python<'_>, frame: FrameView<'_>) -> PyResult<(EventBatch, Vec<ApsFrame>)> {
        let (mut out, mut aps) = (EventBatch::default(), Vec::new());
        self.step_into(py, frame, &mut out, &mut aps)?;
        Ok((out, aps))
    }

    /// Simulates one frame with the GIL released, appending its events to `out` and the APS frames
    /// it completed (with `aps_fps`) to `aps`.
    fn step_into(
        &mut self,
        py: Python<'_>,
        frame: FrameView<'_>,
        out: &mut EventBatch,
        aps: &mut Vec<ApsFrame>,
    ) -> PyResult<()> {
        if let Some(t) = self.last_t {
            if frame.t_s <= t {
                return Err(PyValueError::new_err(format!(
                    "frame time {} s: must be after the previous frame's {t} s",
                    frame.t_s
                )));
            }
        }
        self.last_t = Some(frame.t_s);
        let (core, pool) = (&mut self.core, &self.pool);
        py.allow_threads(|| {
            let mut run = || core.process_view(frame, out, aps);
            match pool {
                Some(p) => p.install(run),
                None => run(),
            }
        })
        .py()
    }
}

#[pymethods]
impl Simulator {
    #[new]
    #[pyo3(signature = (options_json, width, height))]
    fn new(options_json: &str, width: usize, height: usize) -> PyResult<Simulator> {
        Simulator::create(options_json, Some(width), Some(height))
    }

    /// Simulates `frame` at `t_s` seconds; returns the events since the previous frame.
    fn feed(&mut self, py: Python<'_>, frame: &Bound<'_, PyAny>, t_s: f64) -> PyResult<Events> {
        let (w, h) = (self.info.width, self.info.height);
        let (batch, aps) = with_frame(frame, t_s, w, h, |f| self.step(py, f))?;
        Ok(Events::from_batch(py, batch, self.info.clone()).with_aps(aps))
    }

    /// Ends the stream: events still held back (the last frame's ordering window).
    fn finish(&mut self, py: Python<'_>) -> Events {
        let mut out = EventBatch::default();
        self.core.finish(&mut out);
        Events::from_batch(py, out, self.info.clone())
    }

    /// Sensor width, pixels.
    #[getter]
    fn width(&self) -> usize {
        self.info.width
    }

    /// Sensor height, pixels.
    #[getter]
    fn height(&self) -> usize {
        self.info.height
    }

    /// Frames simulated so far.
    #[getter]
    fn frames(&self) -> u64 {
        self.core.frames()
    }
}

/// Grows `all` once for the frames still to come, from the events per frame so far (plus 10 %), so
/// the columns are not copied again and again as they double.
fn reserve_ahead(all: &mut EventBatch, done: usize, total: usize) {
    let expect = all.len() / done * total + all.len() / done * total / 10;
    if expect > all.t.capacity() {
        let more = expect - all.len();
        all.t.reserve_exact(more);
        all.x.reserve_exact(more);
        all.y.reserve_exact(more);
        all.p.reserve_exact(more);
    }
}

/// Simulates a whole array of frames `(T, H, W[, 3])` at `times_s`.
#[pyfunction]
#[pyo3(signature = (frames, times_s, options_json, progress = None))]
pub fn simulate_array(
    py: Python<'_>,
    frames: &Bound<'_, PyAny>,
    times_s: Vec<f64>,
    options_json: &str,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<Events> {
    let shape: Vec<usize> = frames.getattr("shape")?.extract()?;
    if shape.len() < 3 || shape.len() > 4 || (shape.len() == 4 && shape[3] != 3) {
        return Err(PyValueError::new_err(format!(
            "frames of shape {shape:?}: expected (T, H, W, 3) or (T, H, W)"
        )));
    }
    if times_s.len() != shape[0] {
        return Err(PyValueError::new_err(format!(
            "{} frame times for {} frames",
            times_s.len(),
            shape[0]
        )));
    }
    let mut sim = Simulator::create(options_json, Some(shape[2]), Some(shape[1]))?;
    let (mut all, mut aps) = (EventBatch::default(), Vec::new());
    for (k, &t) in times_s.iter().enumerate() {
        with_frame(&frames.get_item(k)?, t, shape[2], shape[1], |f| {
            sim.step_into(py, f, &mut all, &mut aps)
        })?;
        reserve_ahead(&mut all, k + 1, shape[0]);
        py.check_signals()?;
        if let Some(cb) = &progress {
            cb.call1((k + 1, shape[0]))?;
        }
    }
    sim.core.finish(&mut all);
    Ok(Events::from_batch(py, all, sim.info.clone()).with_aps(aps))
}

/// Simulates any input the CLI reads (`stimulus:NAME`, an image folder, a GIF, a video).
#[pyfunction]
#[pyo3(signature = (input, options_json, progress = None))]
pub fn simulate_input(
    py: Python<'_>,
    input: &str,
    options_json: &str,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<Events> {
    let mut opts = options(options_json)?;
    opts.input = Some(input.to_string());
    // The events stay in memory: the output is only named for the checks `prepare` makes.
    opts.output = Some("events.null".into());
    opts.format = Some("null".into());
    let mut prepared = opts.prepare().py()?;
    let total = prepared.source.len_hint();
    let info = prepared.stream_info();
    let pool = pool(prepared.threads)?;
    let mut sim = Simulator::from_parts(prepared.sensor.clone(), prepared.config.clone(), info, pool)?;
    let (mut all, mut aps) = (EventBatch::default(), Vec::new());
    let mut k = 0usize;
    loop {
        let next = py.allow_threads(|| prepared.source.next_frame()).py()?;
        let Some(frame) = next else { break };
        sim.step_into(py, frame.view(), &mut all, &mut aps)?;
        py.check_signals()?;
        k += 1;
        if let Some(cb) = &progress {
            cb.call1((k, total))?;
        }
    }
    sim.core.finish(&mut all);
    Ok(Events::from_batch(py, all, sim.info.clone()).with_aps(aps))
}

/// Benchmark support (`scripts/bench_python.py`): converts every frame first, then times the
/// library's `Simulator` alone on them, keeping the events in one batch, and returns (seconds,
/// events): the in-memory speed the Python path is compared with in the same process.
#[pyfunction]
pub fn _bench_library_simulate(
    py: Python<'_>,
    frames: &Bound<'_, PyAny>,
    times_s: Vec<f64>,
    options_json: &str,
) -> PyResult<(f64, usize)> {
    let shape: Vec<usize> = frames.getattr("shape")?.extract()?;
    let mut sim = Simulator::create(options_json, Some(shape[2]), Some(shape[1]))?;
    let all: Vec<Frame> = (0..shape[0])
        .map(|k| {
            with_frame(&frames.get_item(k)?, times_s[k], shape[2], shape[1], |f| {
                Ok(Frame {
                    t_s: f.t_s,
                    width: f.width,
                    height: f.height,
                    pixels: f.pixels.to_pixels(),
                })
            })
        })
        .collect::<PyResult<_>>()?;
    let (core, pool) = (&mut sim.core, &sim.pool);
    py.allow_threads(|| {
        let start = std::time::Instant::now();
        // The events are kept in one batch, as a Rust caller holding a video's events in memory would.
        let mut out = EventBatch::default();
        let mut aps = Vec::new();
        let mut run = || -> chromadvs::Result<()> {
            for f in &all {
                core.process_frame(f, &mut out, &mut aps)?;
            }
            core.finish(&mut out);
            Ok(())
        };
        match pool {
            Some(p) => p.install(run),
            None => run(),
        }
        .map(|_| (start.elapsed().as_secs_f64(), out.len()))
    })
    .py()
}
