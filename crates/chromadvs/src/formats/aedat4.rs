//! DV AEDAT 4.0.
//!
//! (Being written: the reader and writer are not implemented yet.)

use super::{EventSink, EventSource, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::error::{Error, Result};
use std::path::Path;

/// Opens a reader.
pub fn open(input: Input, _opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    Err(Error::format(
        &input.path,
        "byte 0",
        "aedat4 reader not implemented yet",
    ))
}

/// Creates a writer.
pub fn create(path: &Path, _info: &StreamInfo, _opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    Err(Error::param(
        "output format",
        format!("{}: aedat4 writer not implemented yet", path.display()),
    ))
}
