//! chromadvs errors as Python exceptions: a file that cannot be read or written is `OSError`, bad
//! content or a bad parameter `ValueError`, a stopped run `KeyboardInterrupt`; the message is the
//! CLI's one line (file, place, problem).

use chromadvs::Error;
use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

/// The Python exception for `e`.
pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Io { .. } => PyOSError::new_err(msg),
        Error::Format { .. } | Error::Parameter { .. } | Error::Limit { .. } => PyValueError::new_err(msg),
        Error::Interrupted { .. } => PyKeyboardInterrupt::new_err(msg),
        Error::External(_) => PyRuntimeError::new_err(msg),
        #[allow(unreachable_patterns)]
        _ => PyRuntimeError::new_err(msg),
    }
}

/// `Result<T, chromadvs::Error>` → `PyResult<T>`.
pub trait IntoPy<T> {
    /// The value, or the error as a Python exception.
    fn py(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPy<T> for Result<T, Error> {
    fn py(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}
