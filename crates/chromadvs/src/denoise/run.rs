//! `chromadvs filter`: events from any format through the filters to any format, streaming, with
//! the file's metadata and APS frames kept (where the output format holds frames) and a `denoise`
//! entry added to the metadata. With hot-pixel removal the input is read twice, the first time to
//! count events per pixel. With the simulator's labels of the input (`--labels`), every kept and
//! removed event is scored against truth ([`LabelScore`]).

use super::{DenoiseOptions, DenoiseReport, Denoiser, LabelScore, PixelCounts};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::formats::{create_sink, open_source, sink_format, SinkOptions, SourceOptions};
use crate::io::labels::LabelReader;
use std::path::{Path, PathBuf};

/// Events read per batch.
const BATCH_EVENTS: usize = 1 << 16;

/// What to filter and how.
#[derive(Clone, Debug, Default)]
pub struct FilterOptions {
    /// How to read the input.
    pub source: SourceOptions,
    /// How to write the output.
    pub sink: SinkOptions,
    /// The filters.
    pub denoise: DenoiseOptions,
    /// The simulator's noise labels of the input's events (`simulate --noise-labels`).
    pub labels: Option<PathBuf>,
}

/// What a filter run did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FilterReport {
    /// Input format.
    pub input_format: String,
    /// Output format.
    pub output_format: String,
    /// Events read.
    pub events_read: u64,
    /// Events written.
    pub events_written: u64,
    /// APS frames written.
    pub frames_written: u64,
    /// APS frames the output format cannot hold.
    pub frames_dropped: u64,
    /// What each filter removed.
    pub denoise: DenoiseReport,
    /// Kept and removed events per class, with `--labels`.
    pub labels: Option<LabelScore>,
}

/// Filters `input` into `output`. `progress` gets the number of events read so far.
pub fn filter_file(
    input: &Path,
    output: &Path,
    opts: &FilterOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<FilterReport> {
    opts.denoise.validate()?;
    let out_format = sink_format(output, opts.sink.format.as_deref())?;
    // The input is never written over; an existing output is refused before the work, not after it.
    let sink_opts = SinkOptions {
        outputs: opts.sink.outputs.clone().protect(input),
        ..opts.sink.clone()
    };
    sink_opts.outputs.check_file(output)?;
    let mut labels = opts.labels.as_deref().map(LabelReader::open).transpose()?;
    let mut src = open_source(input, &opts.source)?;
    let mut info = src.info().clone();
    let mut batch = EventBatch::with_capacity(BATCH_EVENTS);
    let counts = if opts.denoise.needs_counts() {
        let mut c = PixelCounts::new(info.width, info.height);
        loop {
            batch.clear();
            if src.read_batch(&mut batch, BATCH_EVENTS)? == 0 {
                break;
            }
            c.add(&batch, i64::MIN, i64::MAX);
        }
        src = open_source(input, &opts.source)?;
        Some(c)
    } else {
        None
    };
    let mut denoiser = Denoiser::new(&opts.denoise, info.width, info.height, &info.cfa, counts.as_ref())?;
    info.params.push(("denoise".into(), opts.denoise.describe()));
    let mut sink = create_sink(output, &sink_opts, &info)?;
    let mut report = FilterReport {
        input_format: src.format().to_string(),
        output_format: out_format.to_string(),
        events_read: 0,
        events_written: 0,
        frames_written: 0,
        frames_dropped: 0,
        denoise: denoiser.report(),
        labels: labels.as_ref().map(|_| LabelScore::default()),
    };
    let mut kept = EventBatch::with_capacity(BATCH_EVENTS);
    let mut label_buf = Vec::new();
    loop {
        batch.clear();
        let n = src.read_batch(&mut batch, BATCH_EVENTS)?;
        for f in src.take_frames() {
            if sink.supports_frames() {
                sink.write_aps_frame(&f)?;
                report.frames_written += 1;
            } else {
                report.frames_dropped += 1;
            }
        }
        if n == 0 {
            break;
        }
        report.events_read += n as u64;
        kept.clear();
        denoiser.filter(&batch, &mut kept);
        if let (Some(r), Some(score)) = (labels.as_mut(), report.labels.as_mut()) {
            r.read(n, &mut label_buf)?;
            score.add(&label_buf, denoiser.decisions());
        }
        if !kept.is_empty() {
            sink.write_batch(&kept)?;
            report.events_written += kept.len() as u64;
        }
        progress(report.events_read);
    }
    if let Some(r) = &labels {
        if r.left() > 0 {
            return Err(Error::format(
                opts.labels.as_deref().unwrap_or(Path::new("labels")),
                "end",
                format!(
                    "{} labels but {} events in {}: the labels must come from the same simulation",
                    r.total(),
                    report.events_read,
                    input.display()
                ),
            ));
        }
    }
    sink.finish()?;
    report.denoise = denoiser.report();
    Ok(report)
}
