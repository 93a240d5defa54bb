//! NumPy `.npy` structured event arrays and `.npz` archives.
//!
//! (Being written: the reader and writer are not implemented yet.)

use super::{EventSink, EventSource, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::error::{Error, Result};
use std::path::Path;

/// Opens an `.npy` reader.
pub fn open_npy(input: Input, _opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    Err(Error::format(&input.path, "byte 0", "npy reader not implemented yet"))
}

/// Opens an `.npz` reader.
pub fn open_npz(input: Input, _opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    Err(Error::format(&input.path, "byte 0", "npz reader not implemented yet"))
}

/// Creates an `.npy` writer.
pub fn create_npy(path: &Path, _info: &StreamInfo, _opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    Err(Error::param(
        "output format",
        format!("{}: npy writer not implemented yet", path.display()),
    ))
}

/// Creates an `.npz` writer.
pub fn create_npz(path: &Path, _info: &StreamInfo, _opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    Err(Error::param(
        "output format",
        format!("{}: npz writer not implemented yet", path.display()),
    ))
}
