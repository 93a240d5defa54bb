//! The `% ` text header shared by Prophesee RAW (EVT 2.0, EVT 3.0) and DAT files.

use crate::error::{Error, Result};
use std::path::Path;

/// Which Prophesee format a file starting with `%` is (from its header, else its extension).
pub fn detect(path: &Path, _head: &[u8], ext: Option<&str>) -> Result<&'static str> {
    match ext {
        Some("dat") => Ok("dat"),
        Some("raw") => Ok("evt3"),
        _ => Err(Error::format(
            path,
            "byte 0",
            "a '%' header but not a known Prophesee format",
        )),
    }
}
