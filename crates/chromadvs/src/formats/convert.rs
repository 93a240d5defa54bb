//! `chromadvs convert`: stream events (and frames where both formats hold them) from one file to another,
//! optionally cut to a time window.

use super::{create_sink, open_source, SinkOptions, SourceOptions};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use std::path::Path;

/// What to convert.
#[derive(Clone, Debug, Default)]
pub struct ConvertOptions {
    /// How to read the input.
    pub source: SourceOptions,
    /// How to write the output.
    pub sink: SinkOptions,
    /// Keep events with `t >= start_us` (µs).
    pub start_us: Option<i64>,
    /// Keep events with `t < end_us` (µs).
    pub end_us: Option<i64>,
}

/// What a conversion did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ConvertReport {
    /// Input format.
    pub input_format: String,
    /// Output format.
    pub output_format: String,
    /// Events read from the input (inside and outside the window).
    pub events_read: u64,
    /// Events written.
    pub events_written: u64,
    /// APS frames written.
    pub frames_written: u64,
    /// APS frames in the input that the output format cannot hold.
    pub frames_dropped: u64,
}

/// Converts `input` to `output`. `progress` gets the number of events read so far after each batch.
pub fn convert(
    input: &Path,
    output: &Path,
    opts: &ConvertOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<ConvertReport> {
    if let (Some(s), Some(e)) = (opts.start_us, opts.end_us) {
        if e <= s {
            return Err(Error::param(
                "--end-us",
                format!("{e} must be later than --start-us {s}"),
            ));
        }
    }
    // Usage errors (an unknown or ambiguous output format) come before reading anything.
    let out_format = super::sink_format(output, opts.sink.format.as_deref())?;
    let mut src = open_source(input, &opts.source)?;
    let info = src.info().clone();
    let mut sink = create_sink(output, &opts.sink, &info)?;
    let mut report = ConvertReport {
        input_format: src.format().to_string(),
        output_format: out_format.to_string(),
        ..Default::default()
    };
    if let Some(s) = opts.start_us {
        src.seek_to_time(s)?;
    }
    let keep = |t: i64| opts.start_us.is_none_or(|s| t >= s) && opts.end_us.is_none_or(|e| t < e);
    let mut batch = EventBatch::with_capacity(1 << 16);
    let mut kept = EventBatch::with_capacity(1 << 16);
    loop {
        batch.clear();
        let n = src.read_batch(&mut batch, 1 << 16)?;
        for f in src.take_frames() {
            let inside = keep(f.t_start_us);
            if inside && sink.supports_frames() {
                sink.write_aps_frame(&f)?;
                report.frames_written += 1;
            } else if inside {
                report.frames_dropped += 1;
            }
        }
        if n == 0 {
            break;
        }
        report.events_read += n as u64;
        progress(report.events_read);
        let all_in = keep(batch.t[0]) && keep(batch.t[n - 1]) && batch.t.windows(2).all(|w| w[0] <= w[1]);
        if all_in {
            sink.write_batch(&batch)?;
            report.events_written += n as u64;
        } else {
            kept.clear();
            for i in 0..n {
                if keep(batch.t[i]) {
                    kept.push(batch.get(i));
                }
            }
            if !kept.is_empty() {
                sink.write_batch(&kept)?;
                report.events_written += kept.len() as u64;
            }
            // Past the end of the window in a time-ordered file: stop reading.
            if let Some(e) = opts.end_us {
                if batch.t.windows(2).all(|w| w[0] <= w[1]) && batch.t[n - 1] >= e && kept.is_empty() {
                    break;
                }
            }
        }
    }
    sink.finish()?;
    Ok(report)
}
