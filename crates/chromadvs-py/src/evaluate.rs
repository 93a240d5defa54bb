//! `chromadvs.evaluate`: the numbers `chromadvs eval` gives, by the library's own evaluation. Frames
//! given as arrays are first written as the folder layout `eval` reads (8-bit sRGB PNG and
//! `timestamps.txt`, in a temporary folder), so every metric, the time matching and the report are the
//! CLI's, not a second implementation.

use crate::error::IntoPy;
use chromadvs::evaluate::{evaluate as run_eval, EvalOptions};
use chromadvs::frames::stimulus::checker::Motion;
use chromadvs::io::frames_out::{open_writer, OutFrame, WriterOptions};
use chromadvs::io::output::Outputs;
use numpy::{PyArray4, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// Writes `frames` (N, H, W, 3) uint8 sRGB at `times_s` as an `eval` folder at `dir`.
fn write_folder(frames: &Bound<'_, PyArray4<u8>>, times_s: &[f64], dir: &Path) -> PyResult<()> {
    let shape = frames.shape().to_vec();
    if shape[3] != 3 || shape[0] != times_s.len() {
        return Err(PyValueError::new_err(format!(
            "frames of shape {shape:?} with {} times: expected (N, H, W, 3) and N times",
            times_s.len()
        )));
    }
    let view = frames.try_readonly()?;
    let data = view.as_slice()?;
    let (h, w) = (shape[1], shape[2]);
    let mut writer = open_writer(
        dir,
        &WriterOptions {
            width: w,
            height: h,
            playback_fps: 30.0,
            scale: 1,
            outputs: Outputs::new(false),
            gif_stride: 1,
        },
    )
    .py()?;
    for (k, &t) in times_s.iter().enumerate() {
        writer
            .write(&OutFrame {
                t_s: t,
                rgb: &data[k * w * h * 3..(k + 1) * w * h * 3],
                log: None,
            })
            .py()?;
    }
    writer.finish().py()
}

/// A folder path, or arrays written into `tmp/name`.
fn folder(what: &Bound<'_, PyAny>, times_s: Option<Vec<f64>>, tmp: &Path, name: &str) -> PyResult<PathBuf> {
    if let Ok(p) = what.extract::<PathBuf>() {
        return Ok(p);
    }
    let frames = what
        .downcast::<PyArray4<u8>>()
        .map_err(|_| PyValueError::new_err(format!("{name}: a folder path or a (N, H, W, 3) uint8 array")))?;
    let times = times_s.ok_or_else(|| PyValueError::new_err(format!("{name}_times_s: needed with {name} frames")))?;
    let dir = tmp.join(name);
    write_folder(frames, &times, &dir)?;
    Ok(dir)
}

/// Scores `recon` against `truth` (folders, or uint8 sRGB arrays with their times); returns the
/// report as JSON text (the `--json` of `chromadvs eval`).
#[pyfunction]
#[pyo3(signature = (recon, truth, recon_times_s = None, truth_times_s = None, checker = None, raw = false,
    fit_luma = false, tolerance_ms = 1.0))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    py: Python<'_>,
    recon: &Bound<'_, PyAny>,
    truth: &Bound<'_, PyAny>,
    recon_times_s: Option<Vec<f64>>,
    truth_times_s: Option<Vec<f64>>,
    checker: Option<&str>,
    raw: bool,
    fit_luma: bool,
    tolerance_ms: f64,
) -> PyResult<String> {
    let tmp = std::env::temp_dir().join(format!("chromadvs-eval-{}-{}", std::process::id(), unique()));
    std::fs::create_dir_all(&tmp)
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", tmp.display())))?;
    let result = (|| {
        let recon = folder(recon, recon_times_s, &tmp, "recon")?;
        let truth = folder(truth, truth_times_s, &tmp, "truth")?;
        let mut opts = EvalOptions::new(truth, recon);
        opts.checker = checker.map(Motion::from_stimulus).transpose().py()?;
        opts.raw = raw;
        opts.fit_luma = fit_luma;
        opts.tolerance_s = tolerance_ms / 1e3;
        let report = py.allow_threads(|| run_eval(&opts, &|_, _| {})).py()?;
        serde_json::to_string(&report).map_err(|e| PyValueError::new_err(e.to_string()))
    })();
    let _ = std::fs::remove_dir_all(&tmp);
    result
}

fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    N.fetch_add(1, Ordering::Relaxed)
}
