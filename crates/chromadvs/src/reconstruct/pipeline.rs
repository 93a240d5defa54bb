//! The reconstruction run: events from an [`EventSource`] through the chosen method, one frame per
//! bin, rendered to sRGB and written by a [`FrameWriter`], in bounded memory.
//!
//! Order of work: resolve the sensor model ([`ReconSensor::resolve`]) from the file's metadata and the
//! fallbacks; with `--auto-thresholds`, count ON and OFF events per pixel in a first pass; read up to
//! the first event (or the first APS frame with `--init aps`) to place the time grid; then stream:
//! each batch is split at bin boundaries ([`Binner`]), each run of events updates the method's
//! per-pixel state, and each bin end renders and writes one frame. Folder output also gets the
//! method's mosaic log brightness L (`log/NNNNNN.npy`, before demosaicking) for `eval --raw`.
//!
//! [`reconstruct_stream`] is that sequence of phases: the options checked once (`Checked`), the
//! sensor model and the thresholds, the lead-in read and the initial frame, the method's state
//! (`State::new`), the streaming loop (`Run::run`) and the report (`ReconstructReport::new`).

use super::binning::{Binner, TimeGrid};
use super::colour::{Ccm, Renderer, WhiteBalance};
use super::complementary::Anchor;
use super::demosaic::{DemosaicMethod, Demosaicker};
use super::integrate::{initial_log, log_from_aps, InitSpec};
use super::model::{ReconSensor, SensorFallback};
use super::poisson::PoissonOptions;
use super::state::State;
use super::stream::{Lead, Run, Sink};
use super::thresholds::{BalanceReport, Thresholds};
use super::Method;
use crate::denoise::{DenoiseOptions, Denoiser, PixelCounts};
use crate::error::{Error, Result, ResultExt};
use crate::event::EventBatch;
use crate::formats::{open_source, EventSource, SourceOptions, StreamInfo};
use crate::frames::folder::parse_timestamps;
use crate::io::frames_out::{
    open_writer, output_kind, FrameWriter, MemoryFrames, OutputKind, WriterOptions, GIF_MAX_FPS,
};
use crate::io::output::Outputs;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use super::memory::MemorySource;
pub use super::report::ReconstructReport;

/// Events read per batch.
pub const BATCH_EVENTS: usize = 1 << 16;
/// Most events held while waiting for the first APS frame with `--init aps`.
pub const MAX_EVENTS_BEFORE_APS: usize = 1 << 26;

/// Every option of a reconstruction.
#[derive(Clone, Debug)]
pub struct ReconstructOptions {
    /// `--method`.
    pub method: Method,
    /// `--bin-ms`: bin length t_b, ms (default 2: 500 frames/s); need not be a whole number of µs.
    pub bin_ms: f64,
    /// `--frame-times`: one output frame at each of these times instead of the regular bins (frame 0,
    /// the initial frame, at the first).
    pub frame_times: Option<FrameTimes>,
    /// `--start`: time of the initial frame, s (default: the bin holding the first event, on a grid
    /// of multiples of t_b; with `--init aps`, the middle of the first APS exposure).
    pub start_s: Option<f64>,
    /// `--end`: last time reconstructed, s (default: the last event).
    pub end_s: Option<f64>,
    /// `--denoise`: filters run on the events before the bins (no filter by default).
    pub denoise: DenoiseOptions,
    /// `--auto-thresholds`.
    pub auto_thresholds: bool,
    /// `--balance`: factor on θ_OFF.
    pub balance: f64,
    /// `--init`.
    pub init: InitSpec,
    /// True when the caller named no start (`--init`) and `init` is [`InitSpec::blind_default`]:
    /// the summary says so.
    pub init_defaulted: bool,
    /// `--demosaic` (None: Malvar for Bayer, gradient-corrected for RGBW, else bilinear).
    pub demosaic: Option<DemosaicMethod>,
    /// `--white-balance`.
    pub white_balance: WhiteBalance,
    /// `--crosstalk undo` (true, the default): the sensor model's channel crosstalk is undone
    /// before the white balance ([`super::colour`], step 3), where the CFA has R, G and B.
    pub undo_crosstalk: bool,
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
    /// How the output is written (`--overwrite`, inputs protected).
    pub outputs: Outputs,
}

impl Default for ReconstructOptions {
    fn default() -> Self {
        ReconstructOptions {
            method: Method::Naive,
            bin_ms: 2.0,
            frame_times: None,
            start_s: None,
            end_s: None,
            denoise: DenoiseOptions {
                filters: Vec::new(),
                ..DenoiseOptions::default()
            },
            auto_thresholds: false,
            balance: 1.0,
            init: InitSpec::White,
            init_defaulted: false,
            demosaic: None,
            white_balance: WhiteBalance::Paper,
            undo_crosstalk: true,
            ccm: None,
            poisson: PoissonOptions::default(),
            cutoff_hz: super::complementary::DEFAULT_CUTOFF_HZ,
            anchor: None,
            sensor: SensorFallback::default(),
            source: SourceOptions::default(),
            playback_fps: None,
            scale: 1,
            outputs: Outputs::default(),
        }
    }
}

/// Memory a reconstruction needs per sensor pixel, bytes, by method: about 1.5 times the peak resident
/// memory measured at 2000 × 1000 (`/usr/bin/time -f %M chromadvs reconstruct` of a three-event file whose
/// header gives that size): naive 43, poisson 102, complementary 59 bytes per pixel; learned: its
/// input, state, activations and output come to about 200 bytes per pixel (estimated from the tensor
/// sizes in [`super::learned`], not measured), plus the events of one bin; plus
/// [`crate::rendering::render::RENDER_BYTES_PER_OUTPUT_PIXEL`] per pixel of a magnified GIF or video.
pub fn bytes_per_pixel(method: Method) -> u64 {
    match method {
        Method::Naive => 64,
        Method::Poisson => 160,
        Method::Complementary => 96,
        Method::Learned => 200,
    }
}

/// Where `--frame-times` come from.
#[derive(Clone, Debug, PartialEq)]
pub enum FrameTimes {
    /// A text file, one time in seconds per line (a `timestamps.txt`; `#` comments and blank lines
    /// skipped).
    File(PathBuf),
    /// Times in seconds.
    Seconds(Vec<f64>),
}

impl FrameTimes {
    /// The times in µs, rounded to the event clock; errors name the file and line.
    pub fn read_us(&self) -> Result<Vec<i64>> {
        let secs = match self {
            FrameTimes::File(p) => {
                let text = std::fs::read_to_string(p).at(p)?;
                parse_timestamps(p, &text)?
            }
            FrameTimes::Seconds(v) => v.clone(),
        };
        secs.iter().map(|&s| us_of(s, "--frame-times")).collect()
    }

    /// For messages: the file, or how many times were given.
    pub fn describe(&self) -> String {
        match self {
            FrameTimes::File(p) => p.display().to_string(),
            FrameTimes::Seconds(v) => format!("{} times", v.len()),
        }
    }
}

/// A progress report after each frame, or (with `frames` 0) a warning before the first.
#[derive(Clone, Debug)]
pub struct Progress {
    /// Frames written.
    pub frames: u64,
    /// Events read.
    pub events: u64,
    /// A warning to show now, before the output is written (also among the summary's notes): the
    /// estimate that a GIF will be huge ([`gif_size_warning`]).
    pub warning: Option<String>,
}

/// The options checked once, before anything is read, in the units the run works in.
pub(super) struct Checked {
    /// What `output` is.
    pub kind: OutputKind,
    /// `--bin-ms`, µs (not necessarily whole).
    pub bin_us: f64,
    /// `--frame-times`, µs.
    pub frame_times_us: Option<Vec<i64>>,
    /// `--start`, µs.
    pub start_us: Option<i64>,
    /// `--end`, µs.
    pub end_us: Option<i64>,
}

impl Checked {
    /// Checks every option of `opts` that needs no input, and the output's kind.
    pub fn new(opts: &ReconstructOptions, kind: OutputKind) -> Result<Checked> {
        if !(opts.bin_ms > 0.0 && opts.bin_ms.is_finite()) {
            return Err(Error::param("--bin-ms", format!("{} (must be > 0)", opts.bin_ms)));
        }
        let bin_us = opts.bin_ms * 1000.0;
        if bin_us < 1.0 {
            return Err(Error::param(
                "--bin-ms",
                format!("{} ms is below the 1 µs time resolution", opts.bin_ms),
            ));
        }
        let frame_times_us = opts.frame_times.as_ref().map(FrameTimes::read_us).transpose()?;
        if frame_times_us.is_some() && (opts.start_s.is_some() || opts.end_s.is_some()) {
            return Err(Error::param(
                "--frame-times",
                "cannot be combined with --start or --end (the list sets every frame time)",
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
        opts.denoise.validate()?;
        if opts.method == Method::Learned {
            if matches!(opts.init, InitSpec::File(_) | InitSpec::Aps) {
                return Err(Error::param(
                    "--init",
                    "the learned method starts blind (from events alone); --init FILE|aps applies to naive, \
                     poisson and complementary",
                ));
            }
            if opts.ccm.is_some() || opts.demosaic.is_some() {
                return Err(Error::param(
                    "--ccm/--demosaic",
                    "the learned method outputs sRGB itself; they apply to naive, poisson and complementary",
                ));
            }
        }
        if let (Some(Anchor::Frames), false) = (opts.anchor, opts.init == InitSpec::Aps) {
            return Err(Error::param(
                "--anchor",
                "frames needs --init aps (the APS frames of the event file)",
            ));
        }
        Ok(Checked {
            kind,
            bin_us,
            frame_times_us,
            start_us,
            end_us,
        })
    }

    /// The complementary filter's anchor: `--anchor`, else the APS frames with `--init aps`, else the
    /// median.
    fn anchor(opts: &ReconstructOptions) -> Anchor {
        match (opts.anchor, &opts.init) {
            (Some(a), _) => a,
            (None, InitSpec::Aps) => Anchor::Frames,
            (None, _) => Anchor::Median,
        }
    }
}

fn us_of(s: f64, flag: &str) -> Result<i64> {
    if !s.is_finite() || s.abs() > 9.0e12 {
        return Err(Error::param(flag, format!("{s} s (must be a finite time)")));
    }
    Ok((s * 1e6).round() as i64)
}

/// What the run resolved before streaming: the report needs it.
pub(super) struct Resolved {
    pub model: ReconSensor,
    pub demosaic: DemosaicMethod,
    pub kind: OutputKind,
    pub grid: TimeGrid,
    pub input_format: String,
    pub balance: Option<BalanceReport>,
    pub notes: Vec<String>,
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
    let mut opts = opts.clone();
    opts.outputs = opts.outputs.protect(input);
    if let InitSpec::File(f) = &opts.init {
        opts.outputs = opts.outputs.protect(f);
    }
    let path = input.to_path_buf();
    let mut open = move || open_source(&path, &source_opts);
    reconstruct_stream(&mut open, output, &opts, progress).map_err(|e| e.in_file(input))
}

/// Reconstructs the stream `open` yields (called once, or twice with `--auto-thresholds`) into
/// `output`.
pub fn reconstruct_stream(
    open: &mut dyn FnMut() -> Result<Box<dyn EventSource>>,
    output: &Path,
    opts: &ReconstructOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<ReconstructReport> {
    reconstruct_into(open, FrameOutput::Path(output), opts, progress)
}

/// Where a reconstruction's frames go.
pub enum FrameOutput<'a> {
    /// A folder, `.gif` or video ([`open_writer`] picks the writer).
    Path(&'a Path),
    /// Frames kept in memory (the Python bindings): each frame with its log mosaic, as a folder gets.
    Memory(MemoryFrames),
}

/// Reconstructs the stream `open` yields into `output` (a path or memory).
pub fn reconstruct_into(
    open: &mut dyn FnMut() -> Result<Box<dyn EventSource>>,
    output: FrameOutput<'_>,
    opts: &ReconstructOptions,
    progress: &mut dyn FnMut(Progress),
) -> Result<ReconstructReport> {
    let started = Instant::now();
    let kind = match &output {
        FrameOutput::Path(p) => output_kind(p)?,
        FrameOutput::Memory(_) => OutputKind::Folder,
    };
    let checked = Checked::new(opts, kind)?;
    let mut source = open()?;
    reserve_memory(source.info(), opts)?;
    let model = ReconSensor::resolve(source.info(), &opts.sensor)?;
    let mut notes = model.notes.clone();
    let demosaic = opts.demosaic.unwrap_or_else(|| DemosaicMethod::default_for(&model.cfa));
    let demosaicker = Demosaicker::new(demosaic, &model.cfa, model.width, model.height)?;
    if opts.method != Method::Learned
        && opts.white_balance == WhiteBalance::Paper
        && !model.cfa.channels().contains(&crate::sensor::Channel::W)
    {
        notes.push("no W pixels: the paper's white balance applies grey world (Eq. 2) only".into());
    }
    let (thresholds, balance, counts) = first_pass(&mut source, open, &model, opts, &checked)?;
    let denoiser = (!opts.denoise.filters.is_empty())
        .then(|| Denoiser::new(&opts.denoise, model.width, model.height, &model.cfa, counts.as_ref()))
        .transpose()?;
    let lead = Lead::read(&mut *source, opts.init == InitSpec::Aps)?;
    let (init_log, grid) = initial_frame(&lead, opts, &model, &checked)?;
    let anchor = Checked::anchor(opts);
    let state = State::new(opts, &model, init_log, thresholds, anchor, &grid)?;
    let mut renderer = Renderer::new(&model, demosaicker, opts.white_balance, opts.ccm);
    if opts.undo_crosstalk {
        // A CFA without all of R, G and B (mono) has no crosstalk among them to undo.
        if let Ok(m) = Ccm::from_sensor(&model) {
            renderer.undo_crosstalk(m);
        }
    }
    if let Some(d) = &denoiser {
        renderer.set_mask(d.hot_pixels().to_vec());
    }
    let (playback, gif_stride) = playback(opts, grid.bin_us(), checked.kind, &mut notes);
    if checked.kind == OutputKind::Gif {
        let frames = match &checked.frame_times_us {
            Some(t) => Some(t.len() as u64),
            None => checked
                .end_us
                .map(|end| ((end - grid.origin_us()) as f64 / grid.bin_us()).floor().max(0.0) as u64 + 1),
        };
        let pixels = (model.width * model.height * opts.scale * opts.scale) as u64;
        let path = match &output {
            FrameOutput::Path(p) => *p,
            FrameOutput::Memory(_) => Path::new(""),
        };
        if let Some(w) = frames.and_then(|n| gif_size_warning(path, n.div_ceil(gif_stride as u64), pixels)) {
            notes.push(w.clone());
            progress(Progress {
                frames: 0,
                events: lead.events_read,
                warning: Some(w),
            });
        }
    }
    let path = match &output {
        FrameOutput::Path(p) => Some(*p),
        FrameOutput::Memory(_) => None,
    };
    let writer: Box<dyn FrameWriter> = match output {
        FrameOutput::Path(p) => open_writer(
            p,
            &WriterOptions {
                width: model.width,
                height: model.height,
                playback_fps: playback,
                scale: opts.scale,
                outputs: opts.outputs.clone(),
                gif_stride,
            },
        )?,
        FrameOutput::Memory(m) => Box::new(m),
    };
    let run = Run {
        sink: Sink {
            state,
            renderer,
            writer,
            write_log: checked.kind == OutputKind::Folder,
            grid: grid.clone(),
            rgb: Vec::new(),
            events_read: lead.events_read,
            progress,
        },
        denoiser,
        binner: Binner::new(grid.clone(), checked.end_us.unwrap_or(i64::MAX)),
        model: &model,
        use_aps: anchor == Anchor::Frames && opts.method == Method::Complementary,
        end_us: checked.end_us,
    };
    let outcome = run.run(&mut *source, lead)?;
    if let Some(note) = path.and_then(|p| size_note(p, outcome.bytes_written)) {
        notes.push(note);
    }
    let setup = Resolved {
        model,
        demosaic,
        kind: checked.kind,
        grid,
        input_format: source.format().to_string(),
        balance,
        notes,
    };
    Ok(ReconstructReport::new(
        opts,
        setup,
        &outcome,
        started.elapsed().as_secs_f64(),
    ))
}

/// Reserves the memory the run needs for the sensor `info` gives, against the budget in
/// `opts.source.limits`, before anything sized by the header is allocated.
fn reserve_memory(info: &StreamInfo, opts: &ReconstructOptions) -> Result<()> {
    let scale = opts.scale.clamp(1, 64) as u64;
    let denoise = if opts.denoise.filters.is_empty() {
        0
    } else {
        crate::denoise::STATE_BYTES_PER_PIXEL
    };
    let per_pixel = bytes_per_pixel(opts.method)
        + denoise
        + crate::rendering::render::RENDER_BYTES_PER_OUTPUT_PIXEL * scale * scale;
    opts.source
        .limits
        .reserve(
            (info.width * info.height) as u64 * per_pixel,
            format!(
                "reconstructing its {}x{} sensor ({})",
                info.width,
                info.height,
                opts.method.name()
            ),
        )
        .map_err(|e| {
            e.with_hint(
                "if the file's header gives the wrong size, pass the real one with --sensor-size WxH, or convert \
                 a crop of the events first",
            )
        })
}

/// GIF files above this size get a note in the summary, bytes.
pub const GIF_LARGE_BYTES: u64 = 20_000_000;

/// Playback rate and GIF frame stride. Without `--playback-fps` a GIF plays in real time: when the
/// bins are shorter than a GIF frame can be ([`GIF_MAX_FPS`]), every k-th bin is written (with a
/// note) instead of playing 2 ms bins in 10× slow motion, which made a 4 s clip a 53 MB GIF.
/// Videos play at the bin rate, at most [`GIF_MAX_FPS`].
fn playback(opts: &ReconstructOptions, bin_us: f64, kind: OutputKind, notes: &mut Vec<String>) -> (f64, usize) {
    let real = 1e6 / bin_us.max(1.0);
    match (opts.playback_fps, kind) {
        (Some(f), _) => (f, 1),
        (None, OutputKind::Gif) if real > GIF_MAX_FPS => {
            let stride = (real / GIF_MAX_FPS).ceil() as usize;
            notes.push(format!(
                "GIF: every {stride}th bin of {} ms, in real time at {:.1} frames/s (--playback-fps F writes every bin, in slow motion)",
                bin_us / 1000.0,
                real / stride as f64
            ));
            (real / stride as f64, stride)
        }
        _ => (real.min(GIF_MAX_FPS), 1),
    }
}

/// Bytes per output pixel and frame that a reconstruction's GIF takes, about: the most measured
/// (0.48 for the naive Fig. 4 protocol at 120 × 80, 51 frames; 0.26 for carphone on davis346-color,
/// 120 frames).
pub const GIF_BYTES_PER_PIXEL: f64 = 0.5;

/// A warning, before anything is written, when a GIF of `frames` frames of `pixels` output pixels
/// would be larger than [`GIF_LARGE_BYTES`] (at [`GIF_BYTES_PER_PIXEL`]); the frame count is known
/// from `--frame-times` or `--end`.
pub fn gif_size_warning(output: &Path, frames: u64, pixels: u64) -> Option<String> {
    let bytes = frames as f64 * pixels as f64 * GIF_BYTES_PER_PIXEL;
    (bytes > GIF_LARGE_BYTES as f64).then(|| {
        format!(
            "{} will be about {:.0} MB ({frames} frames of {pixels} pixels); a shorter window (--start/--end), \
             a larger --bin-ms, --scale 1 or an .mp4 is smaller",
            output.display(),
            bytes / 1e6
        )
    })
}

/// A note when a GIF came out larger than [`GIF_LARGE_BYTES`] (`bytes` is what its writer wrote:
/// the file itself is still under its temporary name until the run's outputs are committed).
fn size_note(output: &Path, bytes: Option<u64>) -> Option<String> {
    let len = bytes?;
    (len > GIF_LARGE_BYTES).then(|| {
        format!(
            "{} is {:.0} MB; a shorter window (--start/--end), --scale 1 or an .mp4 is smaller",
            output.display(),
            len as f64 / 1e6
        )
    })
}

/// Step 2: the nominal thresholds, or with `--auto-thresholds` those balanced by a first pass
/// over the window, then `--balance`. The same pass counts events per pixel for hot-pixel removal
/// (`--denoise hot`). After a first pass `source` is opened again.
fn first_pass(
    source: &mut Box<dyn EventSource>,
    open: &mut dyn FnMut() -> Result<Box<dyn EventSource>>,
    model: &ReconSensor,
    opts: &ReconstructOptions,
    checked: &Checked,
) -> Result<(Thresholds, Option<BalanceReport>, Option<PixelCounts>)> {
    let mut thresholds = Thresholds::nominal(model);
    let mut balance = None;
    let mut counts = None;
    if opts.auto_thresholds || opts.denoise.needs_counts() {
        let mut c = PixelCounts::new(model.width, model.height);
        let mut b = EventBatch::with_capacity(BATCH_EVENTS);
        let (after, until) = (checked.start_us.unwrap_or(i64::MIN), checked.end_us.unwrap_or(i64::MAX));
        loop {
            b.clear();
            if source.read_batch(&mut b, BATCH_EVENTS)? == 0 {
                break;
            }
            c.add(&b, after, until);
        }
        if opts.auto_thresholds {
            let (t, r) = Thresholds::balanced(model, &c);
            thresholds = t;
            balance = Some(r);
        }
        counts = Some(c);
        *source = open()?;
    }
    Ok((thresholds.with_balance(opts.balance)?, balance, counts))
}

/// The initial log frame and the time grid. The grid: `--frame-times`; else with `--init aps` at
/// the middle of the first APS exposure unless `--start`; else at `--start` or aligned to the first
/// event. The frame: the first APS frame (`--init aps`, taken as the state at the grid's first
/// time), or `--init`.
fn initial_frame(
    lead: &Lead,
    opts: &ReconstructOptions,
    model: &ReconSensor,
    checked: &Checked,
) -> Result<(Vec<f32>, TimeGrid)> {
    let bin_us = checked.bin_us;
    let aps = match opts.init {
        InitSpec::Aps => Some(
            lead.aps_first
                .as_ref()
                .ok_or_else(|| Error::param("--init aps", "the event file holds no APS frames"))?,
        ),
        _ => None,
    };
    let grid = match (&checked.frame_times_us, aps, checked.start_us, lead.pending.t.first()) {
        (Some(times), ..) => TimeGrid::from_times(times.clone(), "--frame-times")?,
        (None, _, Some(s), _) => TimeGrid::new(s, bin_us)?,
        (None, Some(f), None, _) => TimeGrid::new((f.t_start_us + f.t_end_us) / 2, bin_us)?,
        (None, None, None, Some(&t0)) => TimeGrid::aligned(t0, bin_us)?,
        (None, None, None, None) => return Err(Error::param("input", "the event file holds no events to reconstruct")),
    };
    check_end(checked.end_us, grid.origin_us())?;
    let init = match aps {
        Some(f) => log_from_aps(f, model)?,
        None => initial_log(&opts.init, model)?,
    };
    Ok((init, grid))
}

/// Refuses an `--end` at or before the grid's origin: nothing would be reconstructed.
fn check_end(end_us: Option<i64>, origin_us: i64) -> Result<()> {
    match end_us {
        Some(end) if end <= origin_us => Err(Error::param(
            "--end",
            format!(
                "{} s is not after the first frame at {} s (the bin of the first event, or --start): nothing \
                 would be reconstructed",
                end as f64 * 1e-6,
                origin_us as f64 * 1e-6
            ),
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod playback_tests {
    use super::*;

    /// The estimate is frames × pixels × 0.5 bytes, and only one over 20 MB is warned about.
    #[test]
    fn gif_size_warning_above_20_mb() {
        let p = Path::new("x.gif");
        assert!(gif_size_warning(p, 40, 1_000_000).is_none()); // 20 MB exactly
        let w = gif_size_warning(p, 41, 1_000_000).unwrap();
        assert!(
            w.starts_with("x.gif will be about 20 MB (41 frames of 1000000 pixels)"),
            "{w}"
        );
        assert!(gif_size_warning(p, 1987, 89_960).unwrap().contains("about 89 MB"));
    }

    /// 2 ms bins are 500 per second: a GIF gets every 10th, playing in real time at 50 frames/s;
    /// with --playback-fps every bin is written; a folder or video keeps every bin.
    #[test]
    fn gifs_play_in_real_time_by_default() {
        let mut notes = Vec::new();
        let opts = ReconstructOptions {
            bin_ms: 2.0,
            ..Default::default()
        };
        assert_eq!(playback(&opts, 2000.0, OutputKind::Gif, &mut notes), (50.0, 10));
        assert!(notes[0].contains("every 10th bin"), "{notes:?}");
        let slow = ReconstructOptions {
            playback_fps: Some(25.0),
            ..opts.clone()
        };
        assert_eq!(playback(&slow, 2000.0, OutputKind::Gif, &mut notes), (25.0, 1));
        assert_eq!(playback(&opts, 2000.0, OutputKind::Folder, &mut notes), (50.0, 1));
        let coarse = ReconstructOptions { bin_ms: 40.0, ..opts };
        assert_eq!(playback(&coarse, 40_000.0, OutputKind::Gif, &mut notes), (25.0, 1));
    }
}
