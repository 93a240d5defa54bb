//! Event sinks (and, later, sources) for every file format, behind one trait each.
//!
//! A sink receives the stream's [`StreamInfo`] when it is created and then time-ordered
//! [`EventBatch`]es. Sinks that write files write to `NAME.partial` and rename on
//! [`EventSink::finish`], so a failed run never leaves a half-written file under the final name.
//! A new format is one new file here implementing [`EventSink`] plus one line in [`create_sink`].

pub mod counting;
pub mod text;

use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::sensor::Cfa;
use crate::simulate::ApsFrame;
use std::path::Path;

pub use counting::CountingSink;
pub use text::TextSink;

/// What travels with an event stream: sensor geometry, CFA, thresholds and every parameter used.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamInfo {
    /// Sensor width, pixels.
    pub width: usize,
    /// Sensor height, pixels.
    pub height: usize,
    /// Colour filter array (all W for a mono sensor).
    pub cfa: Cfa,
    /// Sensor name.
    pub sensor_name: String,
    /// Nominal ON threshold, log units.
    pub theta_on: f64,
    /// Nominal OFF threshold, log units.
    pub theta_off: f64,
    /// Every other parameter as (key, value) text, in order, for headers.
    pub params: Vec<(String, String)>,
    /// The program that made the stream, e.g. `chromadvs 0.1.0`.
    pub tool: String,
}

impl StreamInfo {
    /// A minimal description for a sensor of the given size and CFA.
    pub fn new(width: usize, height: usize, cfa: Cfa) -> StreamInfo {
        StreamInfo {
            width,
            height,
            cfa,
            sensor_name: String::new(),
            theta_on: 0.0,
            theta_off: 0.0,
            params: Vec::new(),
            tool: format!("chromadvs {}", env!("CARGO_PKG_VERSION")),
        }
    }
}

/// Where events go.
pub trait EventSink {
    /// Writes a batch; batches arrive in time order.
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()>;

    /// Writes an APS frame. Formats without room for frames return an error saying so; callers check
    /// [`EventSink::supports_frames`] first.
    fn write_aps_frame(&mut self, _frame: &ApsFrame) -> Result<()> {
        Err(Error::param("output format", "this format cannot hold APS frames"))
    }

    /// True when the format can hold APS frames.
    fn supports_frames(&self) -> bool {
        false
    }

    /// Flushes and, for files, renames the temporary file to its final name.
    fn finish(self: Box<Self>) -> Result<()>;
}

/// Output formats this build can write.
pub const SINK_FORMATS: &[&str] = &["txt", "null"];

/// The format named by `format`, or else by the extension of `path`.
pub fn sink_format(path: &Path, format: Option<&str>) -> Result<String> {
    if let Some(f) = format {
        return Ok(f.to_ascii_lowercase());
    }
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
    {
        Some(e) => Ok(e),
        None => Err(Error::param(
            "output",
            format!(
                "{}: no extension to tell the format from; add one or pass --format ({})",
                path.display(),
                SINK_FORMATS.join(", ")
            ),
        )),
    }
}

/// Creates the sink for `path` (format from `format` or the extension).
pub fn create_sink(path: &Path, format: Option<&str>, info: &StreamInfo) -> Result<Box<dyn EventSink>> {
    let f = sink_format(path, format)?;
    match f.as_str() {
        "txt" | "text" => Ok(Box::new(TextSink::create(path, info)?)),
        "null" => Ok(Box::new(CountingSink::default())),
        other => Err(Error::param(
            "output format",
            format!(
                "'{other}' for {} (this build writes: {})",
                path.display(),
                SINK_FORMATS.join(", ")
            ),
        )),
    }
}
