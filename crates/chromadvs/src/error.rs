//! The library's error type: every failure names the file (or parameter), the place and the problem,
//! so the CLI can print it on one line.

use std::path::{Path, PathBuf};

/// Result alias used throughout the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong, with enough context for a one-line message.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An I/O failure on a named file.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Content of a named file is malformed; `place` says where (line, frame, byte offset).
    #[error("{path}: {place}: {problem}")]
    Format {
        path: PathBuf,
        place: String,
        problem: String,
    },
    /// A parameter (CLI flag, config key, sensor field) has a bad value.
    #[error("invalid {name}: {problem}")]
    Parameter { name: String, problem: String },
    /// An external program (e.g. ffmpeg) is missing or failed.
    #[error("{0}")]
    External(String),
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// A format error in `path` at `place`.
    pub fn format(path: impl AsRef<Path>, place: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::Format {
            path: path.as_ref().to_path_buf(),
            place: place.into(),
            problem: problem.into(),
        }
    }

    /// A bad parameter value.
    pub fn param(name: impl Into<String>, problem: impl Into<String>) -> Self {
        Error::Parameter {
            name: name.into(),
            problem: problem.into(),
        }
    }
}
