//! `chromadvs.Events`: an event stream in memory as four NumPy columns (t µs int64, x and y uint16,
//! p uint8 with 1 = ON) and the stream's metadata (size, CFA, thresholds, sensor, parameters).
//!
//! The columns are handed to NumPy without a copy: a batch's `t`, `x` and `y` vectors become the
//! arrays' buffers (`p` is converted from `bool` once). Slicing by index or time gives views of the
//! same arrays. APS frames (with `aps_fps`, or read from a file that holds them) travel with the
//! events: every selection keeps them, `between` only those whose exposure ends in its window.

use chromadvs::event::ApsFrame;
use chromadvs::formats::StreamInfo;
use chromadvs::sensor::Cfa;
use chromadvs::EventBatch;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::exceptions::{PyIndexError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySlice, PyTuple};
use std::sync::Arc;

/// Events in memory with their stream's metadata.
#[pyclass(module = "chromadvs._chromadvs", name = "Events", frozen)]
pub struct Events {
    t: Py<PyArray1<i64>>,
    x: Py<PyArray1<u16>>,
    y: Py<PyArray1<u16>>,
    p: Py<PyArray1<u8>>,
    info: Arc<StreamInfo>,
    /// APS frames, in time order.
    aps: Arc<Vec<ApsFrame>>,
}

impl Events {
    /// Moves `batch`'s columns into NumPy arrays.
    pub fn from_batch(py: Python<'_>, batch: EventBatch, info: Arc<StreamInfo>) -> Events {
        let p = bools_as_bytes(batch.p);
        Events {
            t: PyArray1::from_vec(py, batch.t).unbind(),
            x: PyArray1::from_vec(py, batch.x).unbind(),
            y: PyArray1::from_vec(py, batch.y).unbind(),
            p: PyArray1::from_vec(py, p).unbind(),
            info,
            aps: Arc::default(),
        }
    }

    /// The same events with `frames` as their APS frames.
    pub fn with_aps(self, frames: Vec<ApsFrame>) -> Events {
        Events {
            aps: Arc::new(frames),
            ..self
        }
    }

    /// The APS frames, in time order.
    pub fn aps(&self) -> &[ApsFrame] {
        &self.aps
    }

    /// The stream's metadata.
    pub fn info(&self) -> &StreamInfo {
        &self.info
    }

    /// The events as a batch (a copy, for writers and the library's methods).
    pub fn to_batch(&self, py: Python<'_>) -> PyResult<EventBatch> {
        let (t, x, y, p) = self.columns(py)?;
        Ok(EventBatch {
            t: t.as_slice()?.to_vec(),
            x: x.as_slice()?.to_vec(),
            y: y.as_slice()?.to_vec(),
            p: p.as_slice()?.iter().map(|&v| v != 0).collect(),
        })
    }

    #[allow(clippy::type_complexity)]
    fn columns<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        PyReadonlyArray1<'py, i64>,
        PyReadonlyArray1<'py, u16>,
        PyReadonlyArray1<'py, u16>,
        PyReadonlyArray1<'py, u8>,
    )> {
        Ok((
            self.t.bind(py).try_readonly()?,
            self.x.bind(py).try_readonly()?,
            self.y.bind(py).try_readonly()?,
            self.p.bind(py).try_readonly()?,
        ))
    }

    /// The four columns, read-only, for the representations and writers.
    #[allow(clippy::type_complexity)]
    pub fn readonly<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        PyReadonlyArray1<'py, i64>,
        PyReadonlyArray1<'py, u16>,
        PyReadonlyArray1<'py, u16>,
        PyReadonlyArray1<'py, u8>,
    )> {
        self.columns(py)
    }

    /// The events `key` selects (a slice: views of the columns).
    fn select(&self, py: Python<'_>, key: &Bound<'_, PyAny>) -> PyResult<Events> {
        fn pick<'py, T: numpy::Element>(
            a: &Bound<'py, PyArray1<T>>,
            key: &Bound<'py, PyAny>,
        ) -> PyResult<Py<PyArray1<T>>> {
            Ok(a.as_any().get_item(key)?.downcast_into::<PyArray1<T>>()?.unbind())
        }
        Ok(Events {
            t: pick(self.t.bind(py), key)?,
            x: pick(self.x.bind(py), key)?,
            y: pick(self.y.bind(py), key)?,
            p: pick(self.p.bind(py), key)?,
            info: self.info.clone(),
            aps: self.aps.clone(),
        })
    }
}

/// `v` as its bytes (0 or 1), without a copy.
fn bools_as_bytes(v: Vec<bool>) -> Vec<u8> {
    let mut v = std::mem::ManuallyDrop::new(v);
    let (ptr, len, cap) = (v.as_mut_ptr(), v.len(), v.capacity());
    // SAFETY: `bool` has the size and alignment of `u8` and its values (0, 1) are valid `u8`s, so the
    // allocation, length and capacity of the `Vec<bool>` describe a valid `Vec<u8>`; `v` is not used
    // or dropped again.
    unsafe { Vec::from_raw_parts(ptr as *mut u8, len, cap) }
}

/// The CFA a Python caller names (`"RGBW"`-style rows separated by `/`, e.g. `"RG/GB"`).
pub fn parse_cfa(text: &str) -> PyResult<Cfa> {
    Cfa::parse(text).map_err(|e| PyValueError::new_err(e.to_string()))
}

#[pymethods]
impl Events {
    /// Events from four columns (copied): t in µs (non-decreasing), x, y, p (1 = ON), and the sensor's
    /// width, height and CFA (e.g. `"RG/GB"`; default no colour filters).
    #[new]
    #[pyo3(signature = (t, x, y, p, width, height, cfa = "W", theta_on = None, theta_off = None, sensor = ""))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        t: PyReadonlyArray1<'_, i64>,
        x: PyReadonlyArray1<'_, u16>,
        y: PyReadonlyArray1<'_, u16>,
        p: &Bound<'_, PyAny>,
        width: usize,
        height: usize,
        cfa: &str,
        theta_on: Option<f64>,
        theta_off: Option<f64>,
        sensor: &str,
    ) -> PyResult<Events> {
        let p: Vec<bool> = p.call_method1("astype", ("bool",))?.extract()?;
        let (t, x, y) = (t.as_slice()?.to_vec(), x.as_slice()?.to_vec(), y.as_slice()?.to_vec());
        if x.len() != t.len() || y.len() != t.len() || p.len() != t.len() {
            return Err(PyValueError::new_err(format!(
                "columns of different lengths: t {}, x {}, y {}, p {}",
                t.len(),
                x.len(),
                y.len(),
                p.len()
            )));
        }
        if let Some(i) = t.windows(2).position(|w| w[1] < w[0]) {
            return Err(PyValueError::new_err(format!(
                "t must be non-decreasing: t[{}] = {} after t[{i}] = {}",
                i + 1,
                t[i + 1],
                t[i]
            )));
        }
        let mut info = StreamInfo::new(width, height, parse_cfa(cfa)?);
        if let Some(i) = (0..t.len()).find(|&i| !info.contains(x[i], y[i])) {
            return Err(PyValueError::new_err(format!(
                "event {i} at ({}, {}) is off the {width}x{height} sensor",
                x[i], y[i]
            )));
        }
        info.theta_on = theta_on.unwrap_or(info.theta_on);
        info.theta_off = theta_off.unwrap_or(info.theta_off);
        info.sensor_name = sensor.to_string();
        Ok(Events::from_batch(py, EventBatch { t, x, y, p }, Arc::new(info)))
    }

    /// Times, µs (int64), non-decreasing.
    #[getter]
    fn t(&self, py: Python<'_>) -> Py<PyArray1<i64>> {
        self.t.clone_ref(py)
    }

    /// Columns, 0 = left (uint16).
    #[getter]
    fn x(&self, py: Python<'_>) -> Py<PyArray1<u16>> {
        self.x.clone_ref(py)
    }

    /// Rows, 0 = top (uint16).
    #[getter]
    fn y(&self, py: Python<'_>) -> Py<PyArray1<u16>> {
        self.y.clone_ref(py)
    }

    /// Polarities, 1 = ON, 0 = OFF (uint8).
    #[getter]
    fn p(&self, py: Python<'_>) -> Py<PyArray1<u8>> {
        self.p.clone_ref(py)
    }

    /// The CFA channel of each event (uint8: 0 R, 1 G, 2 B, 3 W), from (x, y) and the sensor's CFA.
    #[getter]
    fn channel<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u8>>> {
        let x = self.x.bind(py).try_readonly()?;
        let y = self.y.bind(py).try_readonly()?;
        let cfa = &self.info.cfa;
        let out: Vec<u8> = (x.as_array().iter().zip(y.as_array().iter()))
            .map(|(&x, &y)| cfa.channel_at(x as usize, y as usize).index() as u8)
            .collect();
        Ok(PyArray1::from_vec(py, out))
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

    /// The colour filter array, rows separated by `/` (e.g. `"RG/GB"`, `"W"` for none).
    #[getter]
    fn cfa(&self) -> String {
        self.info.cfa.to_string()
    }

    /// Nominal ON threshold, log units.
    #[getter]
    fn theta_on(&self) -> f64 {
        self.info.theta_on
    }

    /// Nominal OFF threshold, log units.
    #[getter]
    fn theta_off(&self) -> f64 {
        self.info.theta_off
    }

    /// Sensor name (empty when unknown).
    #[getter]
    fn sensor(&self) -> &str {
        &self.info.sensor_name
    }

    /// Every recorded parameter (name → value as text), as the file headers hold them.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in &self.info.params {
            d.set_item(k, v)?;
        }
        Ok(d)
    }

    fn __len__(&self, py: Python<'_>) -> usize {
        self.t.bind(py).len()
    }

    /// `events[i]`: the tuple (t, x, y, p); `events[a:b]` or a boolean / index array: `Events`.
    fn __getitem__(&self, py: Python<'_>, key: &Bound<'_, PyAny>) -> PyResult<PyObject> {
        if let Ok(i) = key.extract::<isize>() {
            let n = self.__len__(py) as isize;
            let j = if i < 0 { i + n } else { i };
            if j < 0 || j >= n {
                return Err(PyIndexError::new_err(format!("event {i} out of range ({n} events)")));
            }
            let (t, x, y, p) = self.columns(py)?;
            let j = j as usize;
            let tuple = PyTuple::new(
                py,
                [
                    t.as_array()[j].into_pyobject(py)?.into_any(),
                    x.as_array()[j].into_pyobject(py)?.into_any(),
                    y.as_array()[j].into_pyobject(py)?.into_any(),
                    p.as_array()[j].into_pyobject(py)?.into_any(),
                ],
            )?;
            return Ok(tuple.into_any().unbind());
        }
        if key.is_instance_of::<PySlice>() || key.hasattr("dtype")? {
            return Ok(self.select(py, key)?.into_pyobject(py)?.into_any().unbind());
        }
        Err(PyTypeError::new_err(
            "events index must be an int, a slice or a NumPy index array",
        ))
    }

    /// The events with `t0_us <= t < t1_us` (views).
    fn between(&self, py: Python<'_>, t0_us: i64, t1_us: i64) -> PyResult<Events> {
        let t = self.t.bind(py).try_readonly()?;
        let t = t.as_slice()?;
        let a = t.partition_point(|&v| v < t0_us);
        let b = t.partition_point(|&v| v < t1_us).max(a);
        let slice = PySlice::new(py, a as isize, b as isize, 1);
        let mut out = self.select(py, slice.as_any())?;
        if !self.aps.is_empty() {
            let inside = |f: &&ApsFrame| (t0_us..t1_us).contains(&f.t_end_us);
            out.aps = Arc::new(self.aps.iter().filter(inside).cloned().collect());
        }
        Ok(out)
    }

    /// APS frames as (N, H, W) uint16 digital numbers (0 .. 2**aps_bits − 1; a copy); (0, H, W)
    /// without frames.
    #[getter]
    fn aps_frames<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u16>>> {
        let (w, h) = (self.info.width, self.info.height);
        let mut values = Vec::with_capacity(self.aps.len() * w * h);
        for f in self.aps.iter() {
            if (f.width, f.height) != (w, h) {
                return Err(PyValueError::new_err(format!(
                    "APS frame {} is {}x{}, the sensor {w}x{h}",
                    f.index, f.width, f.height
                )));
            }
            values.extend_from_slice(&f.values);
        }
        let a =
            Array3::from_shape_vec((self.aps.len(), h, w), values).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(a.into_pyarray(py))
    }

    /// APS exposure times as (N, 2) int64 µs: start and end of each frame's exposure.
    #[getter]
    fn aps_times_us<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let flat: Vec<i64> = self.aps.iter().flat_map(|f| [f.t_start_us, f.t_end_us]).collect();
        let a = Array2::from_shape_vec((self.aps.len(), 2), flat).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(a.into_pyarray(py))
    }

    /// ADC bits of the APS values (0 without frames).
    #[getter]
    fn aps_bits(&self) -> u32 {
        self.aps.first().map_or(0, |f| f.bits)
    }

    /// A structured array with tonic's field names: `t` (int64 µs), `x`, `y` (int16) and `p` (bool, True = ON).
    fn to_numpy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let np = py.import("numpy")?;
        let dtype = np.call_method1("dtype", (vec![("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("p", "?")],))?;
        let n = self.__len__(py);
        let out = np.call_method1("empty", (n, dtype))?;
        for (name, col) in [
            ("t", self.t.bind(py).as_any()),
            ("x", self.x.bind(py).as_any()),
            ("y", self.y.bind(py).as_any()),
            ("p", self.p.bind(py).as_any()),
        ] {
            out.set_item(name, col)?;
        }
        Ok(out)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Events({} events, {}x{}, cfa {}, sensor {:?}{})",
            self.__len__(py),
            self.info.width,
            self.info.height,
            self.info.cfa,
            self.info.sensor_name,
            match self.aps.len() {
                0 => String::new(),
                n => format!(", {n} APS frames"),
            }
        )
    }
}
