//! The reconstruction run: events from an [`EventSource`] through the chosen method, one frame per
//! bin, rendered to sRGB and written by a [`FrameWriter`], in bounded memory.
//!
//! Order of work: resolve the sensor model ([`ReconSensor::resolve`]) from the file's metadata and the
//! fallbacks; with `--auto-thresholds`, count ON and OFF events per pixel in a first pass; read up to
//! the first event (or the first APS frame with `--init aps`) to place the time grid; then stream:
//! each batch is split at bin boundaries ([`Binner`]), each run of events updates the method's
//! per-pixel state, and each bin end renders and writes one frame. Folder output also gets the
//! method's mosaic log brightness L (`log/NNNNNN.npy`, before demosaicking) for `eval --raw`.

use super::binning::{Binner, EventConsumer, TimeGrid};
use super::colour::{Ccm, Renderer, WhiteBalance};
use super::complementary::{Anchor, Complementary};
use super::demosaic::{DemosaicMethod, Demosaicker};
use super::integrate::{initial_log, log_from_aps, InitSpec, Integrator};
use super::model::{ReconSensor, SensorFallback};
use super::poisson::{PoissonOptions, PoissonState};
use super::thresholds::{BalanceReport, EventCounts, Thresholds};
use super::Method;
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::formats::{open_source, EventSource, SourceOptions, StreamInfo};
use crate::io::frames_out::{open_writer, output_kind, FrameWriter, OutFrame, OutputKind, WriterOptions, GIF_MAX_FPS};
use crate::simulate::ApsFrame;
use std::ops::Range;
use std::path::Path;
use std::time::Instant;

/// Events read per batch.
pub const BATCH_EVENTS: usize = 1 << 16;
/// Most events held while waiting for the first APS frame with `--init aps`.
pub const MAX_EVENTS_BEFORE_APS: usize = 1 << 26;

/// Every option of a reconstruction.
#[derive(Clone, Debug)]
pub struct ReconstructOptions {
    /// `--method`.
    pub method: Method,
    /// `--bin-ms`: bin length t_b, ms (default 2: 500 frames/s).
    pub bin_ms: f64,
    /// `--start`: time of the initial frame, s (default: the bin holding the first event, on a grid
    /// of multiples of t_b; with `--init aps`, the middle of the first APS exposure).
    pub start_s: Option<f64>,
    /// `--end`: last time reconstructed, s (default: the last event).
    pub end_s: Option<f64>,
    /// `--auto-thresholds`.
    pub auto_thresholds: bool,
    /// `--balance`: factor on θ_OFF.
    pub balance: f64,
    /// `--init`.
    pub init: InitSpec,
    /// `--demosaic` (None: Malvar for Bayer, gradient-corrected for RGBW, else bilinear).
    pub demosaic: Option<DemosaicMethod>,
    /// `--white-balance`.
    pub white_balance: WhiteBalance,
    /// `--ccm`: colour-correction matrix applied after white balance.
    pub ccm: Option<Ccm>,
    /// Options of the Poisson method.
    pub poisson: PoissonOptions,
    /// `--cutoff-hz` of the complementary filter.
    pub cutoff_hz: f64,
    /// `--anchor` of the complementary filter (None: APS frames with `--init aps`, else the median).
    pub anchor: Option<Anchor>,
    /// `--sensor`, `--theta-on`, `--theta-off`.
    pub sensor: SensorFallback,
    /// Reader options (format, sensor size, CFA to assume).
    pub source: SourceOptions,
    /// `--playback-fps` for GIF and video (None: real time, at most 50 frames/s).
    pub playback_fps: Option<f64>,
    /// `--scale`: magnification of GIF and video output.
    pub scale: usize,
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        ReconstructOptions {
            method: Method::Naive,
            bin_ms: 2.0,
            start_s: None,
            end_s: None,
            auto_thresholds: false,
            balance: 1.0,
            init: InitSpec::White,
            demosaic: None,
            white_balance: WhiteBalance::Paper,
            ccm: None,
            poisson: PoissonOptions::default(),
            cutoff_hz: super::complementary::DEFAULT_CUTOFF_HZ,
            anchor: None,
            sensor: SensorFallback::default(),
            source: SourceOptions::default(),
            playback_fps: None,
            scale: 1,
        }
    }
}

/// A progress report after each frame.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Frames written.
    pub frames: u64,
    /// Events read.
    pub events: u64,
}

/// What a finished reconstruction did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ReconstructReport {
    /// Method name.
    pub method: &'static str,
    /// Input file format.
    pub input_format: String,
    /// Output: `folder`, `gif` or `video`.
    pub output_kind: &'static str,
    /// Sensor size.
    pub width: usize,
    /// Sensor height.
    pub height: usize,
    /// CFA.
    pub cfa: String,
    /// Demosaicking used.
    pub demosaic: &'static str,
    /// White balance used.
    pub white_balance: &'static str,
    /// Initial frame.
    pub init: String,
    /// Frames written.
    pub frames: u64,
    /// Time of the first and last frame, s.
    pub t_first_s: f64,
    /// Time of the last frame, s.
    pub t_last_s: f64,
    /// Bin length, ms.
    pub bin_ms: f64,
    /// Events read from the file.
    pub events_read: u64,
    /// Events used.
    pub events_used: u64,
    /// Events before the initial frame or after `--end`.
    pub events_dropped: u64,
    /// Events whose time went backwards (kept).
    pub events_out_of_order: u64,
    /// Nominal θ_ON, θ_OFF per channel (R, G, B, W).
    pub theta_on: [f64; 4],
    /// Nominal θ_OFF per channel.
    pub theta_off: [f64; 4],
    /// The balance estimate, with `--auto-thresholds`.
    pub balance: Option<BalanceReport>,
    /// Wall time, s.
    pub wall_s: f64,
    /// Remarks (fallbacks taken).
    pub notes: Vec<String>,
}

impl ReconstructReport {
    /// A few lines for the terminal.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "{}: {} frames of {}x{} ({} CFA, {} demosaic, {} white balance) from {:.6} s to {:.6} s every {} ms; \
             init {}\n",
            self.method,
            self.frames,
            self.width,
            self.height,
            self.cfa,
            self.demosaic,
            self.white_balance,
            self.t_first_s,
            self.t_last_s,
            self.bin_ms,
            self.init
        );
        s.push_str(&format!(
            "events: {} read ({}), {} used, {} outside the time window",
            self.events_read, self.input_format, self.events_used, self.events_dropped
        ));
        if self.events_out_of_order > 0 {
            s.push_str(&format!(", {} out of time order", self.events_out_of_order));
        }
        s.push_str(&format!(
            "; {:.2} s wall ({:.0} frames/s)\n",
            self.wall_s,
            self.frames as f64 / self.wall_s.max(1e-9)
        ));
        if let Some(b) = &self.balance {
            s.push_str("auto thresholds: theta_off/theta_on pooled per channel");
            for (k, ch) in ["R", "G", "B", "W"].iter().enumerate() {
                if b.own_estimate[k] + b.pooled[k] > 0 {
                    s.push_str(&format!(
                        " {ch} {:.3} ({} pixels own, {} pooled)",
                        b.channel_ratio[k], b.own_estimate[k], b.pooled[k]
                    ));
                }
            }
            s.push('\n');
        }
        for n in &self.notes {
            s.push_str(&format!("note: {n}\n"));
        }
        s
    }
}

/// Events already in memory as an [`EventSource`] (tests, benchmarks, in-process simulation).
pub struct MemorySource {
    info: StreamInfo,
    events: EventBatch,
    frames: Vec<ApsFrame>,
    pos: usize,
}

impl MemorySource {
    /// A source yielding `events` (time-ordered) for a stream described by `info`, with optional APS
    /// frames delivered after the first batch.
    pub fn new(info: StreamInfo, events: EventBatch, frames: Vec<ApsFrame>) -> MemorySource {
        MemorySource {
            info,
            events,
            frames,
            pos: 0,
        }
    }
}

impl EventSource for MemorySource {
    fn format(&self) -> &'static str {
        "memory"
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let end = (self.pos + max.max(1)).min(self.events.len());
        let r = self.pos..end;
        out.t.extend_from_slice(&self.events.t[r.clone()]);
        out.x.extend_from_slice(&self.events.x[r.clone()]);
        out.y.extend_from_slice(&self.events.y[r.clone()]);
        out.p.extend_from_slice(&self.events.p[r]);
        let n = end - self.pos;
        self.pos = end;
        Ok(n)
    }

    fn take_frames(&mut self) -> Vec<ApsFrame> {
        std::mem::take(&mut self.frames)
    }
}

/// The per-pixel state of the chosen method.
enum State {
    Naive(Integrator),
    Poisson(Box<PoissonState>),
    Complementary(Box<Complementary>),
}

impl State {
    fn events(&mut self, b: &EventBatch, r: Range<usize>) {
        match self {
            State::Naive(s) => s.add(b, r),
            State::Poisson(s) => s.events(b, r),
            State::Complementary(s) => s.events(b, r),
        }
    }

    fn aps(&mut self, log: &[f32], t_us: i64) {
        if let State::Complementary(s) = self {
            s.set_anchor(log, t_us);
        }
    }

    fn frame(&mut self, t_us: i64) -> &[f32] {
        match self {
            State::Naive(s) => &s.log,
            State::Poisson(s) => s.frame(t_us),
            State::Complementary(s) => s.frame(t_us),
        }
    }
}

/// Joins the method to the renderer and the writer at each bin end.
struct Sink<'a> {
    state: State,
    renderer: Renderer,
    writer: Box<dyn FrameWriter>,
    write_log: bool,
    grid: TimeGrid,
    rgb: Vec<u8>,
    events_read: u64,
    progress: &'a mut dyn FnMut(Progress),
}

impl EventConsumer for Sink<'_> {
    fn events(&mut self, batch: &EventBatch, range: Range<usize>) -> Result<()> {
        self.state.events(batch, range);
        Ok(())
    }

    fn frame(&mut self, index: u64, t_us: i64) -> Result<()> {
        let log = self.state.frame(t_us);
        self.renderer.srgb(log, &mut self.rgb);
        self.writer.write(&OutFrame {
            t_s: self.grid.time_s(index),
            rgb: &self.rgb,
            log: self.write_log.then_some(log),
        })?;
        (self.progress)(Progress {
            frames: index + 1,
            events: self.events_read,
        });
        Ok(())
    }
}

fn us_of(s: f64, flag: &str) -> Result<i64> {
    if !s.is_finite() || s.abs() > 9.0e12 {
        return Err(Error::param(flag, format!("{s} s (must be a finite time)")));
    }
    Ok((s * 1e6).round() as i64)
}

/// Reconstructs `input` (an event file) into `output` (a folder, `.gif` or video).
pub fn reconstruct(
    input: &Path,
    output: &Path,
    opts: &ReconstructOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<ReconstructReport> {
    let mut source_opts = opts.source.clone();
    if source_opts.cfa.is_none() {
        source_opts.cfa = opts.sensor.sensor.as_ref().map(|s| s.cfa.clone());
    }
    let input = input.to_path_buf();
    let mut open = move || open_source(&input, &source_opts);
    reconstruct_stream(&mut open, output, opts, progress)
}

/// Reconstructs the stream `open` yields (called once, or twice with `--auto-thresholds`) into
/// `output`.
pub fn reconstruct_stream(
    open: &mut dyn FnMut() -> Result<Box<dyn EventSource>>,
    output: &Path,
    opts: &ReconstructOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<ReconstructReport> {
    let start = Instant::now();
    let kind = output_kind(output)?;
    if !(opts.bin_ms > 0.0 && opts.bin_ms.is_finite()) {
        return Err(Error::param("--bin-ms", format!("{} (must be > 0)", opts.bin_ms)));
    }
    let bin_us = (opts.bin_ms * 1000.0).round() as i64;
    if bin_us < 1 {
        return Err(Error::param(
            "--bin-ms",
            format!("{} ms is below the 1 µs time resolution", opts.bin_ms),
        ));
    }
    let start_us = opts.start_s.map(|s| us_of(s, "--start")).transpose()?;
    let end_us = opts.end_s.map(|s| us_of(s, "--end")).transpose()?;
    if let (Some(a), Some(b)) = (start_us, end_us) {
        if b <= a {
            return Err(Error::param("--end", "must come after --start"));
        }
    }
    if !(opts.cutoff_hz >= 0.0 && opts.cutoff_hz.is_finite()) {
        return Err(Error::param(
            "--cutoff-hz",
            format!("{} (must be >= 0)", opts.cutoff_hz),
        ));
    }
    opts.poisson.validate()?;

    let mut source = open()?;
    let info = source.info().clone();
    let model = ReconSensor::resolve(&info, &opts.sensor)?;
    let mut notes = model.notes.clone();
    let demosaic_method = opts.demosaic.unwrap_or_else(|| DemosaicMethod::default_for(&model.cfa));
    let demosaicker = Demosaicker::new(demosaic_method, &model.cfa, model.width, model.height)?;
    if opts.white_balance == WhiteBalance::Paper && !model.cfa.channels().contains(&crate::sensor::Channel::W) {
        notes.push("no W pixels: the paper's white balance applies grey world (Eq. 2) only".into());
    }

    // Step 2: thresholds, with a counting pass for --auto-thresholds.
    let mut thresholds = Thresholds::nominal(&model);
    let mut balance = None;
    if opts.auto_thresholds {
        let mut counts = EventCounts::new(model.width, model.height);
        let mut b = EventBatch::with_capacity(BATCH_EVENTS);
        let (lo, hi) = (start_us.unwrap_or(i64::MIN), end_us.unwrap_or(i64::MAX));
        loop {
            b.clear();
            if source.read_batch(&mut b, BATCH_EVENTS)? == 0 {
                break;
            }
            counts.add(&b, lo, hi);
        }
        let (t, r) = Thresholds::balanced(&model, &counts);
        thresholds = t;
        balance = Some(r);
        source = open()?;
    }
    thresholds = thresholds.with_balance(opts.balance)?;

    // Read up to the first event (and, for --init aps, the first APS frame) to place the grid.
    let mut pending = EventBatch::with_capacity(BATCH_EVENTS);
    let mut events_read = 0u64;
    let mut aps_first: Option<ApsFrame> = None;
    let mut aps_later: Vec<ApsFrame> = Vec::new();
    loop {
        let need_more = if opts.init == InitSpec::Aps {
            aps_first.is_none()
        } else {
            pending.is_empty()
        };
        if !need_more {
            break;
        }
        let n = source.read_batch(&mut pending, BATCH_EVENTS)?;
        events_read += n as u64;
        if opts.init == InitSpec::Aps {
            let mut frames = source.take_frames();
            if aps_first.is_none() && !frames.is_empty() {
                aps_first = Some(frames.remove(0));
            }
            aps_later.extend(frames);
            if pending.len() > MAX_EVENTS_BEFORE_APS {
                return Err(Error::param(
                    "--init aps",
                    format!("no APS frame among the first {} events of the file", pending.len()),
                ));
            }
        }
        if n == 0 {
            break;
        }
    }
    let (init_log, grid) = match opts.init {
        InitSpec::Aps => {
            let f = aps_first
                .as_ref()
                .ok_or_else(|| Error::param("--init aps", "the event file holds no APS frames"))?;
            let mid = (f.t_start_us + f.t_end_us) / 2;
            let origin = start_us.unwrap_or(mid);
            (log_from_aps(f, &model)?, TimeGrid::new(origin, bin_us)?)
        }
        _ => {
            let origin = match (start_us, pending.t.first()) {
                (Some(s), _) => TimeGrid::new(s, bin_us)?,
                (None, Some(&t0)) => TimeGrid::aligned(t0, bin_us)?,
                (None, None) => return Err(Error::param("input", "the event file holds no events to reconstruct")),
            };
            (initial_log(&opts.init, &model)?, origin)
        }
    };

    let anchor = match (opts.anchor, &opts.init) {
        (Some(Anchor::Frames), i) if *i != InitSpec::Aps => {
            return Err(Error::param(
                "--anchor",
                "frames needs --init aps (the APS frames of the event file)",
            ))
        }
        (Some(a), _) => a,
        (None, InitSpec::Aps) => Anchor::Frames,
        (None, _) => Anchor::Median,
    };
    let state = match opts.method {
        Method::Naive => State::Naive(Integrator::new(init_log, thresholds, model.width)),
        Method::Poisson => State::Poisson(Box::new(PoissonState::new(
            &model,
            init_log,
            thresholds,
            &opts.poisson,
        )?)),
        Method::Complementary => State::Complementary(Box::new(Complementary::new(
            &model,
            init_log,
            thresholds,
            opts.cutoff_hz,
            anchor,
            grid.origin_us,
        ))),
    };
    let playback = match opts.playback_fps {
        Some(f) => f,
        None => (1000.0 / opts.bin_ms).min(GIF_MAX_FPS),
    };
    let writer = open_writer(
        output,
        &WriterOptions {
            width: model.width,
            height: model.height,
            playback_fps: playback,
            scale: opts.scale,
        },
    )?;
    let renderer = Renderer::new(&model, demosaicker, opts.white_balance, opts.ccm);
    let mut sink = Sink {
        state,
        renderer,
        writer,
        write_log: kind == OutputKind::Folder,
        grid,
        rgb: Vec::new(),
        events_read,
        progress,
    };
    let mut binner = Binner::new(grid, end_us.unwrap_or(i64::MAX));
    binner.start(&mut sink)?;
    let use_aps = anchor == Anchor::Frames && opts.method == Method::Complementary;
    let mut batch = pending;
    loop {
        if use_aps {
            // Anchor frames: each takes effect at the middle of its exposure, so the events up to
            // then are integrated first.
            aps_later.extend(source.take_frames());
            aps_later.sort_by_key(|f| f.t_start_us);
        }
        if !batch.is_empty() {
            if use_aps && !aps_later.is_empty() {
                push_with_anchors(&mut binner, &batch, &mut aps_later, &model, &mut sink)?;
            } else {
                binner.push(&batch, &mut sink)?;
            }
        }
        batch.clear();
        let n = source.read_batch(&mut batch, BATCH_EVENTS)?;
        if n == 0 {
            break;
        }
        sink.events_read += n as u64;
        events_read += n as u64;
    }
    binner.finish(end_us, &mut sink)?;
    let frames = sink.writer.frames();
    sink.writer.finish()?;
    if binner.events_out_of_order() > 0 {
        notes.push(format!(
            "{} events came earlier than the event before them; they were kept in the bin being filled",
            binner.events_out_of_order()
        ));
    }
    Ok(ReconstructReport {
        method: opts.method.name(),
        input_format: source.format().to_string(),
        output_kind: match kind {
            OutputKind::Folder => "folder",
            OutputKind::Gif => "gif",
            OutputKind::Video => "video",
        },
        width: model.width,
        height: model.height,
        cfa: model.cfa.to_string(),
        demosaic: demosaic_method.name(),
        white_balance: opts.white_balance.name(),
        init: opts.init.describe(),
        frames,
        t_first_s: grid.time_s(0),
        t_last_s: grid.time_s(frames.saturating_sub(1)),
        bin_ms: bin_us as f64 / 1000.0,
        events_read,
        events_used: binner.events_used(),
        events_dropped: binner.events_dropped(),
        events_out_of_order: binner.events_out_of_order(),
        theta_on: model.theta_on,
        theta_off: model.theta_off,
        balance,
        wall_s: start.elapsed().as_secs_f64(),
        notes,
    })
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
    let part = EventBatch {
        t: batch.t[r.clone()].to_vec(),
        x: batch.x[r.clone()].to_vec(),
        y: batch.y[r.clone()].to_vec(),
        p: batch.p[r].to_vec(),
    };
    binner.push(&part, sink)
}
