//! Python bindings of chromadvs: the extension module `chromadvs._chromadvs`, wrapped by the Python
//! package `python/chromadvs` (keywords, docstrings, type stubs). Only translation lives here: every
//! model, format and check is the library's.
//!
//! | file | job |
//! |---|---|
//! | [`evaluate`] | `evaluate`: `chromadvs eval`'s report for folders or arrays |
//! | [`events`] | `Events`: NumPy columns and stream metadata |
//! | [`simulate`] | `simulate` on arrays or any CLI input, the streaming `Simulator` |
//! | [`files`] | `read`, `open` (chunked `Reader`), `write` for every format |
//! | [`reconstruct`] | `reconstruct`: frames in memory from the library's pipeline |
//! | [`represent`] | histograms, voxel grid, time surface |
//! | [`error`] | library errors as `ValueError` / `OSError` / `KeyboardInterrupt` |

#![deny(missing_docs)]

pub mod error;
pub mod evaluate;
pub mod events;
pub mod files;
pub mod reconstruct;
pub mod represent;
pub mod simulate;

use pyo3::prelude::*;

#[pymodule]
fn _chromadvs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<events::Events>()?;
    m.add_class::<simulate::Simulator>()?;
    m.add_class::<files::Reader>()?;
    m.add_function(wrap_pyfunction!(simulate::simulate_array, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate_input, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::_bench_library_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(files::read, m)?)?;
    m.add_function(wrap_pyfunction!(reconstruct::reconstruct, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(files::write, m)?)?;
    m.add_function(wrap_pyfunction!(represent::histogram, m)?)?;
    m.add_function(wrap_pyfunction!(represent::channel_histogram, m)?)?;
    m.add_function(wrap_pyfunction!(represent::voxel_grid, m)?)?;
    m.add_function(wrap_pyfunction!(represent::time_surface, m)?)?;
    Ok(())
}
