//! HDF5 event layouts.
//!
//! (Being written: the reader and writer are not implemented yet.)

use super::{EventSink, EventSource, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::error::{Error, Result};
use std::path::Path;

/// Opens a reader, detecting the layout.
pub fn open(input: Input, _opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    Err(Error::format(&input.path, "byte 0", "HDF5 reader not implemented yet"))
}

/// Creates a writer for `layout` (`h5`, `h5-v2e` or `h5-dsec`).
pub fn create(path: &Path, layout: &str, _info: &StreamInfo, _opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    Err(Error::param(
        "output format",
        format!("{}: {layout} writer not implemented yet", path.display()),
    ))
}
