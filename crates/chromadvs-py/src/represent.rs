//! Event representations for learning pipelines, as NumPy arrays (shapes and dtypes in each
//! function's doc): per-polarity histograms, per-CFA-channel histograms, E2VID's voxel grid and a
//! time surface. Each runs over the events once with the GIL released.

use crate::events::Events;
use numpy::ndarray::{Array3, Array4};
use numpy::{IntoPyArray, PyArray3, PyArray4};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The columns of `events` as slices, borrowed for `f` (with the GIL released).
fn with_columns<R: Send>(
    py: Python<'_>,
    events: &Events,
    f: impl FnOnce(&[i64], &[u16], &[u16], &[u8]) -> R + Send,
) -> PyResult<R> {
    let (t, x, y, p) = events.readonly(py)?;
    let (t, x, y, p) = (t.as_slice()?, x.as_slice()?, y.as_slice()?, p.as_slice()?);
    Ok(py.allow_threads(|| f(t, x, y, p)))
}

/// The time bin of `t` among `bins` equal bins over [t0, t1] (the last bin includes t1).
fn bin_of(t: i64, t0: i64, t1: i64, bins: usize) -> usize {
    let span = (t1 - t0).max(1) as f64;
    (((t - t0) as f64 / span * bins as f64) as usize).min(bins - 1)
}

fn time_range(t: &[i64]) -> (i64, i64) {
    (t.first().copied().unwrap_or(0), t.last().copied().unwrap_or(0))
}

/// Event counts `(n_time_bins, 2, height, width)` uint32, polarity index 0 = OFF, 1 = ON, the
/// events' time span cut into `n_time_bins` equal bins (tonic's `ToFrame` layout).
#[pyfunction]
#[pyo3(signature = (events, n_time_bins = 1))]
pub fn histogram<'py>(py: Python<'py>, events: &Events, n_time_bins: usize) -> PyResult<Bound<'py, PyArray4<u32>>> {
    if n_time_bins == 0 {
        return Err(PyValueError::new_err("n_time_bins must be at least 1"));
    }
    let (w, h) = (events.info().width, events.info().height);
    let out = with_columns(py, events, |t, x, y, p| {
        let mut a = Array4::<u32>::zeros((n_time_bins, 2, h, w));
        let (t0, t1) = time_range(t);
        for i in 0..t.len() {
            a[[
                bin_of(t[i], t0, t1, n_time_bins),
                p[i].min(1) as usize,
                y[i] as usize,
                x[i] as usize,
            ]] += 1;
        }
        a
    })?;
    Ok(out.into_pyarray(py))
}

/// Event counts per CFA channel `(4, 2, height, width)` uint32: channel index 0 R, 1 G, 2 B, 3 W
/// (each pixel counts only in its own channel's plane), polarity 0 = OFF, 1 = ON.
#[pyfunction]
pub fn channel_histogram<'py>(py: Python<'py>, events: &Events) -> PyResult<Bound<'py, PyArray4<u32>>> {
    let (w, h) = (events.info().width, events.info().height);
    let cfa = events.info().cfa.clone();
    let out = with_columns(py, events, |t, x, y, p| {
        let mut a = Array4::<u32>::zeros((4, 2, h, w));
        for i in 0..t.len() {
            let c = cfa.channel_at(x[i] as usize, y[i] as usize).index();
            a[[c, p[i].min(1) as usize, y[i] as usize, x[i] as usize]] += 1;
        }
        a
    })?;
    Ok(out.into_pyarray(py))
}

/// E2VID's voxel grid `(n_bins, height, width)` float32: each event adds its polarity (+1 ON, −1 OFF)
/// to the two bins nearest its normalised time τ = (n_bins − 1)(t − t0)/(t1 − t0), weighted
/// bilinearly (1 − |τ − b|).
#[pyfunction]
#[pyo3(signature = (events, n_bins = 5))]
pub fn voxel_grid<'py>(py: Python<'py>, events: &Events, n_bins: usize) -> PyResult<Bound<'py, PyArray3<f32>>> {
    if n_bins < 2 {
        return Err(PyValueError::new_err("n_bins must be at least 2"));
    }
    let (w, h) = (events.info().width, events.info().height);
    let out = with_columns(py, events, |t, x, y, p| {
        let mut a = Array3::<f32>::zeros((n_bins, h, w));
        let (t0, t1) = time_range(t);
        let span = (t1 - t0).max(1) as f64;
        for i in 0..t.len() {
            let tau = (t[i] - t0) as f64 / span * (n_bins - 1) as f64;
            let b0 = (tau.floor() as usize).min(n_bins - 2);
            let f = (tau - b0 as f64) as f32;
            let s = if p[i] != 0 { 1.0 } else { -1.0 };
            let (yy, xx) = (y[i] as usize, x[i] as usize);
            a[[b0, yy, xx]] += s * (1.0 - f);
            a[[b0 + 1, yy, xx]] += s * f;
        }
        a
    })?;
    Ok(out.into_pyarray(py))
}

/// A time surface `(2, height, width)` float32 at `t_ref_us` (default: the last event's time):
/// exp(−(t_ref − t_last) / tau_us) of each pixel's last event of each polarity (index 0 OFF,
/// 1 ON), 0 where a pixel had none; events after `t_ref_us` are ignored.
#[pyfunction]
#[pyo3(signature = (events, tau_us = 50_000.0, t_ref_us = None))]
pub fn time_surface<'py>(
    py: Python<'py>,
    events: &Events,
    tau_us: f64,
    t_ref_us: Option<i64>,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    if !(tau_us > 0.0 && tau_us.is_finite()) {
        return Err(PyValueError::new_err(format!("tau_us {tau_us}: must be > 0")));
    }
    let (w, h) = (events.info().width, events.info().height);
    let out = with_columns(py, events, |t, x, y, p| {
        let t_ref = t_ref_us.unwrap_or_else(|| time_range(t).1);
        let mut last = vec![i64::MIN; 2 * w * h];
        for i in 0..t.len() {
            if t[i] > t_ref {
                break;
            }
            last[p[i].min(1) as usize * w * h + y[i] as usize * w + x[i] as usize] = t[i];
        }
        let v: Vec<f32> = last
            .iter()
            .map(|&tl| {
                if tl == i64::MIN {
                    0.0
                } else {
                    (-((t_ref - tl) as f64) / tau_us).exp() as f32
                }
            })
            .collect();
        Array3::from_shape_vec((2, h, w), v).expect("2 x h x w values")
    })?;
    Ok(out.into_pyarray(py))
}
