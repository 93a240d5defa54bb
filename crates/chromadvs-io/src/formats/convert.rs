//! `chromadvs convert`: stream events, frames, IMU samples and triggers (each where both formats hold it)
//! from one file to another, optionally cut to a time window, and report what the output could not hold.
//!
//! The output is never the input: a path that names the input file (also through a link, by device and
//! inode) is refused before anything is read.
//!
//! [`convert_through`] puts an [`EventStage`] between reading and writing (`chromadvs filter`'s
//! denoiser), so a stage that drops events still carries frames, IMU samples and triggers and reports
//! what the output could not hold, through this one loop.

use super::{create_sink, open_source, EventSink, EventSource, SinkOptions, SourceOptions};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use std::path::Path;

/// A stage between reading and writing: it sees every event inside the window, in file order, batch by
/// batch, and passes on the ones to write.
pub trait EventStage {
    /// Entries the stage adds to the output's metadata (`StreamInfo::params`).
    fn params(&self) -> Vec<(String, String)> {
        Vec::new()
    }

    /// Writes into `out` (empty) the events of `batch` to keep.
    fn apply(&mut self, batch: &EventBatch, out: &mut EventBatch) -> Result<()>;
}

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
    /// IMU samples written.
    pub imu_written: u64,
    /// IMU samples in the window that were not written: the output cannot hold them, or the input's
    /// reader only counts them.
    pub imu_dropped: u64,
    /// Triggers written.
    pub triggers_written: u64,
    /// Triggers in the window that were not written.
    pub triggers_dropped: u64,
    /// What was not carried over, one phrase per kind with its count and why (frames, IMU samples and
    /// triggers the output cannot hold or the input's reader only counts, records the reader skipped).
    pub dropped: Vec<String>,
    /// What the output format cannot record of the stream's description (CFA, thresholds).
    pub warnings: Vec<String>,
}

/// Counts of one side stream (IMU samples or triggers) while converting.
#[derive(Default)]
struct SideCount {
    /// Decoded by the reader (inside and outside the window).
    decoded: u64,
    /// Decoded, inside the window, but the output cannot hold them.
    unheld: u64,
}

/// Converts `input` to `output`. `progress` gets the number of events read so far after each batch.
pub fn convert(
    input: &Path,
    output: &Path,
    opts: &ConvertOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<ConvertReport> {
    convert_through(input, output, opts, None, progress)
}

/// [`convert`], with the events inside the window passed through `stage` before they are written.
pub fn convert_through(
    input: &Path,
    output: &Path,
    opts: &ConvertOptions,
    mut stage: Option<&mut dyn EventStage>,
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
    // Usage errors (an unknown or ambiguous output format, an output that is the input or exists) come
    // before reading anything.
    let out_format = super::sink_format(output, opts.sink.format)?;
    let sink_opts = SinkOptions {
        outputs: opts.sink.outputs.clone().protect(input),
        ..opts.sink.clone()
    };
    if out_format != super::Format::Null {
        sink_opts.outputs.check_file(output)?;
    }
    let source_opts = SourceOptions {
        side_streams: true,
        ..opts.source.clone()
    };
    let mut src = open_source(input, &source_opts)?;
    let mut info = src.info().clone();
    if let Some(st) = &stage {
        info.params.extend(st.params());
    }
    let mut sink = create_sink(output, &sink_opts, &info)?;
    let mut report = ConvertReport {
        input_format: src.format().to_string(),
        output_format: out_format.to_string(),
        warnings: super::unrecorded(out_format, &info)
            .into_iter()
            .map(|w| format!("{}: {w}", output.display()))
            .collect(),
        ..Default::default()
    };
    if let Some(s) = opts.start_us {
        src.seek_to_time(s)?;
    }
    let keep = |t: i64| opts.start_us.is_none_or(|s| t >= s) && opts.end_us.is_none_or(|e| t < e);
    let mut batch = EventBatch::with_capacity(1 << 16);
    let mut kept = EventBatch::with_capacity(1 << 16);
    let mut staged = EventBatch::default();
    let (mut imu, mut triggers) = (SideCount::default(), SideCount::default());
    loop {
        crate::io::interrupt::check()?;
        batch.clear();
        let n = src.read_batch(&mut batch, 1 << 16)?;
        carry_side_streams(src.as_mut(), sink.as_mut(), &keep, &mut report, &mut imu, &mut triggers)?;
        if n == 0 {
            break;
        }
        report.events_read += n as u64;
        progress(report.events_read);
        let ordered = batch.t.windows(2).all(|w| w[0] <= w[1]);
        let all_in = keep(batch.t[0]) && keep(batch.t[n - 1]) && ordered;
        if !all_in {
            kept.clear();
            for i in (0..n).filter(|&i| keep(batch.t[i])) {
                kept.push(batch.get(i));
            }
        }
        let inside = if all_in { &batch } else { &kept };
        let written = match stage.as_mut() {
            Some(st) => {
                staged.clear();
                st.apply(inside, &mut staged)?;
                &staged
            }
            None => inside,
        };
        if !written.is_empty() {
            sink.write_batch(written)?;
            report.events_written += written.len() as u64;
        }
        // Past the end of the window in a time-ordered file: stop reading.
        if let Some(e) = opts.end_us {
            if !all_in && ordered && batch.t[n - 1] >= e && kept.is_empty() {
                break;
            }
        }
    }
    // What the reader counted but did not decode is dropped too (as far as the file was read).
    let extras = src.extras();
    let (inf, outf) = (report.input_format.clone(), report.output_format.clone());
    if report.frames_dropped > 0 {
        report.dropped.push(format!(
            "{} APS frames ({outf} cannot hold frames)",
            report.frames_dropped
        ));
    }
    for (what, c, counted, dropped) in [
        ("IMU samples", &imu, extras.imu, &mut report.imu_dropped),
        ("triggers", &triggers, extras.triggers, &mut report.triggers_dropped),
    ] {
        let undecoded = counted.saturating_sub(c.decoded);
        *dropped = c.unheld + undecoded;
        if c.unheld > 0 {
            report
                .dropped
                .push(format!("{} {what} ({outf} cannot hold {what})", c.unheld));
        }
        if undecoded > 0 {
            report.dropped.push(format!(
                "{undecoded} {what} (the {inf} reader counts {what} but does not decode them)"
            ));
        }
    }
    for (kind, n) in &extras.skipped {
        report.dropped.push(format!("{n} {kind} (skipped by the {inf} reader)"));
    }
    sink.finish()?;
    Ok(report)
}

/// Writes the frames, IMU samples and triggers `src` decoded with the last batch into `sink` where it
/// holds them (those inside the window), counting the rest.
fn carry_side_streams(
    src: &mut dyn EventSource,
    sink: &mut dyn EventSink,
    keep: &dyn Fn(i64) -> bool,
    report: &mut ConvertReport,
    imu_count: &mut SideCount,
    trigger_count: &mut SideCount,
) -> Result<()> {
    for f in src.take_frames() {
        let inside = keep(f.t_start_us);
        if inside && sink.supports_frames() {
            sink.write_aps_frame(&f)?;
            report.frames_written += 1;
        } else if inside {
            report.frames_dropped += 1;
        }
    }
    let imu = src.take_imu();
    imu_count.decoded += imu.len() as u64;
    let imu: Vec<_> = imu.into_iter().filter(|s| keep(s.t_us)).collect();
    if !imu.is_empty() {
        if sink.supports_imu() {
            sink.write_imu(&imu)?;
            report.imu_written += imu.len() as u64;
        } else {
            imu_count.unheld += imu.len() as u64;
        }
    }
    let triggers = src.take_triggers();
    trigger_count.decoded += triggers.len() as u64;
    let triggers: Vec<_> = triggers.into_iter().filter(|t| keep(t.t_us)).collect();
    if !triggers.is_empty() {
        if sink.supports_triggers() {
            sink.write_triggers(&triggers)?;
            report.triggers_written += triggers.len() as u64;
        } else {
            trigger_count.unheld += triggers.len() as u64;
        }
    }
    Ok(())
}
