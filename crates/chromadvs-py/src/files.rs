//! `chromadvs.read`, `chromadvs.open` and `chromadvs.write`: every event format the CLI reads and
//! writes, through chromadvs-io's sources and sinks. Reading and writing run with the GIL released.

use crate::error::IntoPy;
use crate::events::{parse_cfa, Events};
use chromadvs::event::ApsFrame;
use chromadvs::formats::{self, Compression, EventSource, Format, SinkOptions, SourceOptions, StreamInfo};
use chromadvs::io::output::Outputs;
use chromadvs::EventBatch;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// Source options from the Python keywords.
fn source_options(
    format: Option<String>,
    sensor_size: Option<(usize, usize)>,
    cfa: Option<&str>,
    topic: Option<String>,
    frames_topic: Option<String>,
) -> PyResult<SourceOptions> {
    Ok(SourceOptions {
        format: format.as_deref().map(Format::parse).transpose().py()?,
        sensor_size,
        cfa: cfa.map(parse_cfa).transpose()?,
        topic,
        frames_topic,
        ..SourceOptions::default()
    })
}

/// Reads the whole file at `path`.
#[pyfunction]
#[pyo3(signature = (path, format = None, sensor_size = None, cfa = None, topic = None, frames_topic = None))]
#[allow(clippy::too_many_arguments)] // the Python keywords
pub fn read(
    py: Python<'_>,
    path: PathBuf,
    format: Option<String>,
    sensor_size: Option<(usize, usize)>,
    cfa: Option<&str>,
    topic: Option<String>,
    frames_topic: Option<String>,
) -> PyResult<Events> {
    let opts = source_options(format, sensor_size, cfa, topic, frames_topic)?;
    let (batch, aps, info) = py
        .allow_threads(|| -> chromadvs::Result<(EventBatch, Vec<ApsFrame>, StreamInfo)> {
            let mut src = formats::open_source(&path, &opts)?;
            let (all, aps) = formats::read_all_pipelined(src.as_mut())?;
            Ok((all, aps, src.info().clone()))
        })
        .py()?;
    Ok(Events::from_batch(py, batch, Arc::new(info)).with_aps(aps))
}

/// A file opened for reading in chunks of `n_events` events or of `window_us` µs; each chunk
/// carries the APS frames decoded while reading it.
#[pyclass(module = "chromadvs._chromadvs", name = "Reader")]
pub struct Reader {
    /// The decoder (a `Mutex` because Python objects may be shared between threads).
    source: Mutex<Box<dyn EventSource>>,
    info: Arc<StreamInfo>,
    n_events: usize,
    window_us: Option<i64>,
    /// Events read but not yet handed out (time windows).
    pending: EventBatch,
    /// APS frames decoded but not yet handed out (with the next chunk).
    pending_aps: Vec<ApsFrame>,
    /// End of the next time window, µs.
    window_end: Option<i64>,
    done: bool,
}

#[pymethods]
impl Reader {
    #[new]
    #[pyo3(signature = (path, n_events = None, window_us = None, format = None, sensor_size = None, cfa = None,
        topic = None, frames_topic = None))]
    #[allow(clippy::too_many_arguments)] // the Python keywords
    fn new(
        py: Python<'_>,
        path: PathBuf,
        n_events: Option<usize>,
        window_us: Option<i64>,
        format: Option<String>,
        sensor_size: Option<(usize, usize)>,
        cfa: Option<&str>,
        topic: Option<String>,
        frames_topic: Option<String>,
    ) -> PyResult<Reader> {
        if n_events == Some(0) || window_us.is_some_and(|w| w <= 0) {
            return Err(PyValueError::new_err("n_events and window_us must be positive"));
        }
        if n_events.is_some() && window_us.is_some() {
            return Err(PyValueError::new_err("give n_events or window_us, not both"));
        }
        let opts = source_options(format, sensor_size, cfa, topic, frames_topic)?;
        let source = py.allow_threads(|| formats::open_source(&path, &opts)).py()?;
        let info = Arc::new(source.info().clone());
        Ok(Reader {
            source: Mutex::new(source),
            info,
            n_events: n_events.unwrap_or(1 << 20),
            window_us,
            pending: EventBatch::default(),
            pending_aps: Vec::new(),
            window_end: None,
            done: false,
        })
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&mut self, py: Python<'_>) -> PyResult<Option<Events>> {
        let batch = match self.window_us {
            None => self.next_count(py)?,
            Some(w) => self.next_window(py, w)?,
        };
        let aps = std::mem::take(&mut self.pending_aps);
        Ok(batch.map(|b| Events::from_batch(py, b, self.info.clone()).with_aps(aps)))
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

    /// The format read (e.g. `"aedat4"`).
    #[getter]
    fn format(&self) -> &'static str {
        self.source.lock().map(|s| s.format().name()).unwrap_or("")
    }
}
impl Reader {
    fn fill(&mut self, py: Python<'_>, want: usize) -> PyResult<()> {
        let source = self
            .source
            .get_mut()
            .map_err(|_| PyValueError::new_err("reader poisoned by an earlier panic"))?;
        let (pending, pending_aps) = (&mut self.pending, &mut self.pending_aps);
        let mut done = self.done;
        py.allow_threads(|| -> chromadvs::Result<()> {
            while !done && pending.len() < want {
                if source.read_batch(pending, want - pending.len())? == 0 {
                    done = true;
                }
                pending_aps.extend(source.take_frames());
            }
            Ok(())
        })
        .py()?;
        self.done = done;
        Ok(())
    }

    fn next_count(&mut self, py: Python<'_>) -> PyResult<Option<EventBatch>> {
        self.fill(py, self.n_events)?;
        if self.pending.is_empty() {
            return Ok(None);
        }
        Ok(Some(std::mem::take(&mut self.pending)))
    }

    fn next_window(&mut self, py: Python<'_>, w: i64) -> PyResult<Option<EventBatch>> {
        loop {
            if self.pending.is_empty() {
                self.fill(py, 1 << 16)?;
                if self.pending.is_empty() {
                    return Ok(None);
                }
            }
            let end = *self.window_end.get_or_insert(self.pending.t[0] + w);
            let cut = self.pending.t.partition_point(|&t| t < end);
            if cut < self.pending.len() || self.done {
                let out = self.pending.slice(0..cut);
                self.pending = self.pending.slice(cut..self.pending.len());
                self.window_end = Some(end + w);
                return Ok(Some(out));
            }
            let more = self.pending.len() + (1 << 16);
            self.fill(py, more)?;
        }
    }
}

/// Writes `events` to `path` in `format` (default: from the extension), with their APS frames where
/// the format holds frames; returns how many frames the format could not hold (the Python wrapper
/// warns about them).
#[pyfunction]
#[pyo3(signature = (events, path, format = None, compression = None, overwrite = false))]
pub fn write(
    py: Python<'_>,
    events: &Events,
    path: PathBuf,
    format: Option<String>,
    compression: Option<String>,
    overwrite: bool,
) -> PyResult<usize> {
    let batch = events.to_batch(py)?;
    let info = events.info().clone();
    let format = format.as_deref().map(Format::parse).transpose().py()?;
    let target = Format::for_output(&path, format).py()?;
    let compression = compression
        .as_deref()
        .map(|c| Compression::parse(c, target))
        .transpose()
        .py()?;
    let opts = SinkOptions {
        format,
        compression,
        outputs: Outputs::new(overwrite),
        ..Default::default()
    };
    let aps = events.aps();
    py.allow_threads(|| -> chromadvs::Result<usize> {
        let mut sink = formats::create_sink(&path, &opts, &info)?;
        if !sink.supports_frames() {
            sink.write_batch(&batch)?;
            sink.finish()?;
            return Ok(aps.len());
        }
        // Each frame after the events up to its exposure's end, as the simulator writes them.
        let mut from = 0;
        for f in aps {
            let to = from + batch.t[from..].partition_point(|&t| t <= f.t_end_us);
            sink.write_batch(&batch.slice(from..to))?;
            sink.write_aps_frame(f)?;
            from = to;
        }
        sink.write_batch(&batch.slice(from..batch.len()))?;
        sink.finish()?;
        Ok(0)
    })
    .py()
}
