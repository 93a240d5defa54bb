//! `chromadvs filter`: events from any format through the filters to any format, streaming. It is a
//! conversion ([`crate::formats::convert_through`]) with the [`Denoiser`] as its stage, so the file's
//! metadata, APS frames, IMU samples and triggers are carried where the output holds them, and what it
//! cannot hold is reported; a `denoise` entry is added to the metadata. With hot-pixel removal the
//! input is read twice, the first time to count events per pixel. With the simulator's labels of the
//! input (`--labels`), every kept and removed event is scored against truth ([`LabelScore`]).

use super::{DenoiseOptions, DenoiseReport, Denoiser, LabelScore, PixelCounts};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::formats::{convert_through, open_source, ConvertOptions, ConvertReport, EventStage, SinkOptions};
use crate::formats::{SourceOptions, StreamInfo};
use crate::io::labels::LabelReader;
use std::path::{Path, PathBuf};

/// Events read per batch of the counting pass.
const BATCH_EVENTS: usize = 1 << 16;

/// Bytes of filter state per pixel, for the memory budget: per-pixel counts (2 × u32), the
/// refractory filter's last time (i64), the background-activity filter's two i32 time planes and the
/// hot-pixel mask, rounded up for the activity filter's halo rows.
pub const STATE_BYTES_PER_PIXEL: u64 = 32;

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

/// What a filter run did: the conversion's report (events read and written, frames, IMU samples and
/// triggers carried or dropped) and the filters'.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FilterReport {
    /// The conversion: what was read, written and not carried over.
    #[serde(flatten)]
    pub convert: ConvertReport,
    /// What each filter removed.
    pub denoise: DenoiseReport,
    /// Kept and removed events per class, with `--labels`.
    pub labels: Option<LabelScore>,
}

/// Reserves the filters' state for the sensor `info` gives against the run's memory budget.
pub fn reserve_state(info: &StreamInfo, source: &SourceOptions, what: &str) -> Result<()> {
    source
        .limits
        .reserve(
            (info.width * info.height) as u64 * STATE_BYTES_PER_PIXEL,
            format!("{what}: denoising its {}x{} sensor", info.width, info.height),
        )
        .map_err(|e| e.with_hint("if the file's header gives the wrong size, pass the real one with --sensor-size WxH"))
}

/// The denoiser as a conversion stage, scoring its decisions against the labels.
struct DenoiseStage {
    denoiser: Denoiser,
    /// The filters and their settings, for the output's metadata.
    described: String,
    labels: Option<(LabelReader, LabelScore)>,
    label_buf: Vec<u8>,
    events_in: u64,
}

impl EventStage for DenoiseStage {
    fn params(&self) -> Vec<(String, String)> {
        vec![("denoise".into(), self.described.clone())]
    }

    fn apply(&mut self, batch: &EventBatch, out: &mut EventBatch) -> Result<()> {
        self.events_in += batch.len() as u64;
        self.denoiser.filter(batch, out);
        if let Some((reader, score)) = &mut self.labels {
            reader.read(batch.len(), &mut self.label_buf)?;
            score.add(&self.label_buf, self.denoiser.decisions());
        }
        Ok(())
    }
}

/// Filters `input` into `output`. `progress` gets the number of events read so far.
pub fn filter_file(
    input: &Path,
    output: &Path,
    opts: &FilterOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<FilterReport> {
    opts.denoise.validate()?;
    // Usage errors (the output's format, an output that exists or is the input) come before the
    // counting pass reads the whole input.
    crate::formats::sink_format(output, opts.sink.format)?;
    opts.sink.outputs.clone().protect(input).check_file(output)?;
    let labels = opts.labels.as_deref().map(LabelReader::open).transpose()?;
    let (info, counts) = count_pass(input, opts)?;
    let mut stage = DenoiseStage {
        denoiser: Denoiser::new(&opts.denoise, info.width, info.height, &info.cfa, counts.as_ref())?,
        described: opts.denoise.describe(),
        labels: labels.map(|r| (r, LabelScore::default())),
        label_buf: Vec::new(),
        events_in: 0,
    };
    let convert_opts = ConvertOptions {
        source: opts.source.clone(),
        sink: opts.sink.clone(),
        ..Default::default()
    };
    let convert = convert_through(input, output, &convert_opts, Some(&mut stage), progress)?;
    let labels = match stage.labels {
        Some((reader, _)) if reader.left() > 0 => {
            return Err(Error::format(
                opts.labels.as_deref().unwrap_or(Path::new("labels")),
                "end",
                format!(
                    "{} labels but {} events in {}: the labels must come from the same simulation",
                    reader.total(),
                    stage.events_in,
                    input.display()
                ),
            ))
        }
        Some((_, score)) => Some(score),
        None => None,
    };
    Ok(FilterReport {
        convert,
        denoise: stage.denoiser.report(),
        labels,
    })
}

/// The input's description, with the filters' state reserved, and with hot-pixel removal the
/// per-pixel counts of a first pass over the whole file.
fn count_pass(input: &Path, opts: &FilterOptions) -> Result<(StreamInfo, Option<PixelCounts>)> {
    let mut src = open_source(input, &opts.source)?;
    let info = src.info().clone();
    reserve_state(&info, &opts.source, &input.display().to_string())?;
    if !opts.denoise.needs_counts() {
        return Ok((info, None));
    }
    let mut counts = PixelCounts::new(info.width, info.height);
    let mut batch = EventBatch::with_capacity(BATCH_EVENTS);
    loop {
        crate::io::interrupt::check()?;
        batch.clear();
        if src.read_batch(&mut batch, BATCH_EVENTS)? == 0 {
            break;
        }
        counts.add(&batch, i64::MIN, i64::MAX);
    }
    Ok((info, Some(counts)))
}
