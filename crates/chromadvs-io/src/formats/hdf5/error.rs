//! The container's own error: what went wrong in an HDF5 file (the place, the problem and its kind,
//! or the I/O failure or memory limit met reading it), with nothing about events. The event layouts
//! (`ours`, `v2e`, `dsec`, `source`) turn it into the crate's [`Error`] where they call the container,
//! through `From`, keeping the message the user sees.

use crate::error::{Error, ErrorKind};
use std::fmt;
use std::path::PathBuf;

/// Result alias of the container code.
pub(crate) type Result<T, E = Hdf5Error> = std::result::Result<T, E>;

/// A failure of the HDF5 container code.
#[derive(Debug)]
pub(crate) enum Hdf5Error {
    /// The file's content is malformed, cut short or unsupported at `place` (a byte offset).
    Format {
        path: PathBuf,
        place: String,
        problem: String,
        kind: ErrorKind,
    },
    /// Reading or writing the file failed.
    Io { path: PathBuf, source: std::io::Error },
    /// The run's memory budget refused a buffer the file asked for, or a writer refused a parameter
    /// (already the crate's error: the budget and the parameters are not the container's).
    Outside(Error),
}

impl Hdf5Error {
    /// A malformed-content error at `place` of `path`.
    pub(crate) fn format(path: impl Into<PathBuf>, place: impl Into<String>, problem: impl Into<String>) -> Self {
        Hdf5Error::Format {
            path: path.into(),
            place: place.into(),
            problem: problem.into(),
            kind: ErrorKind::Malformed,
        }
    }

    /// The same error with `kind` (for a format error; others keep theirs).
    pub(crate) fn with_kind(self, kind: ErrorKind) -> Self {
        match self {
            Hdf5Error::Format {
                path, place, problem, ..
            } => Hdf5Error::Format {
                path,
                place,
                problem,
                kind,
            },
            other => other,
        }
    }

    /// What kind of failure this is.
    #[cfg(test)]
    pub(crate) fn kind(&self) -> ErrorKind {
        match self {
            Hdf5Error::Format { kind, .. } => *kind,
            Hdf5Error::Io { .. } => ErrorKind::Io,
            Hdf5Error::Outside(e) => e.kind(),
        }
    }
}

/// An I/O result of the container, on its file.
pub(crate) trait IoAt<T> {
    /// The I/O error, if any, as an [`Hdf5Error::Io`] on `path`.
    fn at(self, path: &std::path::Path) -> Result<T>;
}

impl<T> IoAt<T> for std::io::Result<T> {
    fn at(self, path: &std::path::Path) -> Result<T> {
        self.map_err(|source| Hdf5Error::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

impl From<Error> for Hdf5Error {
    fn from(e: Error) -> Self {
        match e {
            Error::Io { path, source } => Hdf5Error::Io { path, source },
            other => Hdf5Error::Outside(other),
        }
    }
}

impl From<Hdf5Error> for Error {
    fn from(e: Hdf5Error) -> Self {
        match e {
            Hdf5Error::Format {
                path,
                place,
                problem,
                kind,
            } => Error::format_of(kind, path, place, problem),
            Hdf5Error::Io { path, source } => Error::Io { path, source },
            Hdf5Error::Outside(e) => e,
        }
    }
}

impl fmt::Display for Hdf5Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The words of the crate's error, which this becomes at the adapters.
        match self {
            Hdf5Error::Format {
                path,
                place,
                problem,
                kind,
            } => Error::format_of(*kind, path, place.as_str(), problem.as_str()).fmt(f),
            Hdf5Error::Io { path, source } => write!(
                f,
                "{}: {source}",
                crate::error::escape_controls(&path.to_string_lossy())
            ),
            Hdf5Error::Outside(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for Hdf5Error {}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn conversion_keeps_the_kind_and_the_words() {
        let e = Hdf5Error::format("f.h5", "byte 96", "object header is truncated").with_kind(ErrorKind::Truncated);
        assert_eq!(e.kind(), ErrorKind::Truncated);
        let shown = e.to_string();
        let crate_err = Error::from(e);
        assert_eq!(crate_err.kind(), ErrorKind::Truncated);
        assert_eq!(crate_err.to_string(), shown);
        assert_eq!(shown, "f.h5: byte 96: object header is truncated");
        // Malformed unless told otherwise.
        assert_eq!(Hdf5Error::format("f.h5", "byte 0", "x").kind(), ErrorKind::Malformed);

        let io: Result<()> = Err(std::io::Error::other("disk gone")).at(Path::new("g.h5"));
        let io = io.unwrap_err();
        assert_eq!(io.kind(), ErrorKind::Io);
        let shown = io.to_string();
        let crate_err = Error::from(io);
        assert!(matches!(&crate_err, Error::Io { path, .. } if path == Path::new("g.h5")));
        assert_eq!(crate_err.to_string(), shown);

        // The budget's and the parameters' errors pass through unchanged.
        let p = Hdf5Error::from(Error::param("HDF5 writer", "too many members"));
        assert_eq!(p.kind(), ErrorKind::Parameter);
        assert_eq!(Error::from(p).to_string(), "invalid HDF5 writer: too many members");
    }
}
