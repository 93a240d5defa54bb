//! The streaming phase of a reconstruction: the events read before the time grid can be placed
//! ([`Lead`]), then every batch through the [`Binner`] into the method's state, and at each bin end
//! one frame rendered and written ([`Sink`]), all driven by [`Run::run`].

use super::binning::{Binner, EventConsumer, TimeGrid};
use super::colour::Renderer;
use super::integrate::log_from_aps;
use super::model::ReconSensor;
use super::pipeline::{Progress, BATCH_EVENTS, MAX_EVENTS_BEFORE_APS};
use super::state::State;
use crate::denoise::{DenoiseReport, Denoiser};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::formats::EventSource;
use crate::io::frames_out::{FrameWriter, OutFrame};
use crate::simulate::ApsFrame;
use std::ops::Range;

/// What was read before the time grid could be placed: up to the first event and, with `--init aps`,
/// up to the first APS frame.
pub(super) struct Lead {
    /// The events read so far, not yet given to the method.
    pub pending: EventBatch,
    /// Events read from the file so far.
    pub events_read: u64,
    /// The first APS frame (with `--init aps`).
    pub aps_first: Option<ApsFrame>,
    /// APS frames read after it.
    pub aps_later: Vec<ApsFrame>,
}

impl Lead {
    /// Reads `source` until it has an event (or, when `want_aps`, an APS frame) or ends.
    pub fn read(source: &mut dyn EventSource, want_aps: bool) -> Result<Lead> {
        let mut lead = Lead {
            pending: EventBatch::with_capacity(BATCH_EVENTS),
            events_read: 0,
            aps_first: None,
            aps_later: Vec::new(),
        };
        loop {
            let need_more = if want_aps {
                lead.aps_first.is_none()
            } else {
                lead.pending.is_empty()
            };
            if !need_more {
                break;
            }
            let n = source.read_batch(&mut lead.pending, BATCH_EVENTS)?;
            lead.events_read += n as u64;
            if want_aps {
                let mut frames = source.take_frames();
                if lead.aps_first.is_none() && !frames.is_empty() {
                    lead.aps_first = Some(frames.remove(0));
                }
                lead.aps_later.extend(frames);
                if lead.pending.len() > MAX_EVENTS_BEFORE_APS {
                    return Err(Error::param(
                        "--init aps",
                        format!("no APS frame among the first {} events of the file", lead.pending.len()),
                    ));
                }
            }
            if n == 0 {
                break;
            }
        }
        Ok(lead)
    }
}

/// Joins the method to the renderer and the writer at each bin end.
pub(super) struct Sink<'a> {
    pub state: State,
    pub renderer: Renderer,
    pub writer: Box<dyn FrameWriter>,
    /// Also write the mosaic log brightness (folder output).
    pub write_log: bool,
    pub grid: TimeGrid,
    pub rgb: Vec<u8>,
    /// Events read from the file so far.
    pub events_read: u64,
    pub progress: &'a mut dyn FnMut(Progress),
}

impl EventConsumer for Sink<'_> {
    fn events(&mut self, batch: &EventBatch, range: Range<usize>) -> Result<()> {
        self.state.events(batch, range);
        Ok(())
    }

    fn frame(&mut self, index: u64, t_us: i64) -> Result<()> {
        let (log, own) = self.state.frame(t_us)?;
        match own {
            Some(rgb) => {
                self.rgb.clear();
                self.rgb.extend_from_slice(rgb);
            }
            None => {
                self.renderer.srgb(log, &mut self.rgb);
            }
        }
        self.writer.write(&OutFrame {
            t_s: self.grid.time_s(index),
            rgb: &self.rgb,
            log: self.write_log.then_some(log),
        })?;
        (self.progress)(Progress {
            frames: index + 1,
            events: self.events_read,
            warning: None,
        });
        Ok(())
    }
}

/// The streaming loop.
pub(super) struct Run<'a> {
    pub sink: Sink<'a>,
    /// The `--denoise` stage, before the bins.
    pub denoiser: Option<Denoiser>,
    pub binner: Binner,
    /// The sensor model (to read APS anchor frames).
    pub model: &'a ReconSensor,
    /// Each APS frame becomes the complementary filter's anchor.
    pub use_aps: bool,
    /// `--end`, µs.
    pub end_us: Option<i64>,
}

/// What the streaming loop did.
pub(super) struct RunOutcome {
    /// Frames written (the initial frame included).
    pub frames: u64,
    /// Bytes of a single-file output (a GIF), where its writer knows them.
    pub bytes_written: Option<u64>,
    /// Events read from the file.
    pub events_read: u64,
    /// Events the method used.
    pub events_used: u64,
    /// Events left out, by stage, in the order of the stages: denoising, the time window, the
    /// method's own.
    pub dropped: Vec<(String, u64)>,
    /// What the `--denoise` stage did.
    pub denoise: Option<DenoiseReport>,
    /// Events whose time went backwards (kept).
    pub events_out_of_order: u64,
}

impl Run<'_> {
    /// Streams `lead`'s events, then the rest of `source`, to the end; finishes the writer.
    pub fn run(mut self, source: &mut dyn EventSource, lead: Lead) -> Result<RunOutcome> {
        let Lead {
            pending, mut aps_later, ..
        } = lead;
        self.binner.start(&mut self.sink)?;
        let mut batch = pending;
        let mut filtered = EventBatch::default();
        loop {
            if self.use_aps {
                // Anchor frames: each takes effect at the middle of its exposure, so the events up to
                // then are integrated first.
                aps_later.extend(source.take_frames());
                aps_later.sort_by_key(|f| f.t_start_us);
            }
            let kept = match &mut self.denoiser {
                Some(d) => {
                    filtered.clear();
                    d.filter(&batch, &mut filtered);
                    &filtered
                }
                None => &batch,
            };
            if !kept.is_empty() {
                if self.use_aps && !aps_later.is_empty() {
                    push_with_anchors(&mut self.binner, kept, &mut aps_later, self.model, &mut self.sink)?;
                } else {
                    self.binner.push(kept, &mut self.sink)?;
                }
            }
            crate::io::interrupt::check()?;
            batch.clear();
            let n = source.read_batch(&mut batch, BATCH_EVENTS)?;
            if n == 0 {
                break;
            }
            self.sink.events_read += n as u64;
        }
        self.binner.finish(self.end_us, &mut self.sink)?;
        let frames = self.sink.writer.frames();
        let bytes_written = self.sink.writer.bytes_written();
        self.sink.writer.finish()?;
        let denoise = self.denoiser.as_ref().map(|d| d.report());
        let mut dropped: Vec<(String, u64)> = denoise
            .iter()
            .flat_map(|d| d.removed.iter().map(|r| (format!("denoise: {}", r.filter), r.events)))
            .collect();
        dropped.push(("outside the time window".into(), self.binner.events_dropped()));
        let by_method = self.sink.state.dropped();
        let method_dropped: u64 = by_method.iter().map(|d| d.1).sum();
        dropped.extend(by_method);
        Ok(RunOutcome {
            frames,
            bytes_written,
            events_read: self.sink.events_read,
            events_used: self.binner.events_used() - method_dropped,
            dropped,
            denoise,
            events_out_of_order: self.binner.events_out_of_order(),
        })
    }
}

/// Pushes `batch` in pieces so that each APS frame in `frames` becomes the anchor at the middle of
/// its exposure, after the events before it.
fn push_with_anchors(
    binner: &mut Binner,
    batch: &EventBatch,
    frames: &mut Vec<ApsFrame>,
    model: &ReconSensor,
    sink: &mut Sink,
) -> Result<()> {
    let mut from = 0;
    while let Some(f) = frames.first() {
        let mid = (f.t_start_us + f.t_end_us) / 2;
        let cut = from + batch.t[from..].partition_point(|&t| t < mid);
        if cut == batch.len() {
            break;
        }
        push_range(binner, batch, from..cut, sink)?;
        let f = frames.remove(0);
        let log = log_from_aps(&f, model)?;
        sink.state.aps(&log, mid);
        from = cut;
    }
    push_range(binner, batch, from..batch.len(), sink)
}

fn push_range(binner: &mut Binner, batch: &EventBatch, r: Range<usize>, sink: &mut Sink) -> Result<()> {
    if r.is_empty() {
        return Ok(());
    }
    if r.start == 0 && r.end == batch.len() {
        return binner.push(batch, sink);
    }
    let mut part = EventBatch::with_capacity(r.len());
    part.extend_from(batch, r);
    binner.push(&part, sink)
}
