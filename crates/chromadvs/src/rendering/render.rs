//! `chromadvs render`: an event file to a sequence of event frames (PNG folder, GIF or video), streaming.
//!
//! A folder output also gets `counts/NNNNNN.npy`: float32 2×H×W, the ON then the OFF event count of every
//! pixel in that frame's window, so the pictures can be checked against the file event by event.

use super::event_frames::{EventFrame, RenderMode};
use crate::error::{Error, Result, ResultExt};
use crate::event::EventBatch;
use crate::formats::{open_source, SourceOptions};
use crate::io::frames_out::{open_writer, FrameWriter, OutFrame, WriterOptions};
use crate::io::npy::write_npy_f32;
use crate::io::output::Outputs;
use std::path::Path;

/// How events are grouped into frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Window {
    /// Consecutive windows of this many µs, from the first event's time.
    Time {
        /// Window length, µs.
        bin_us: i64,
    },
    /// Consecutive runs of this many events.
    Events {
        /// Events per frame.
        count: usize,
    },
}

/// What to render.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    /// Picture style.
    pub mode: RenderMode,
    /// Grouping of events into frames.
    pub window: Window,
    /// Time-surface decay constant, µs (default: the window length, or 10 ms for event-count windows).
    pub tau_us: Option<f64>,
    /// Nearest-neighbour magnification for GIF and video.
    pub scale: usize,
    /// Playback rate of GIF and video, frames/s.
    pub playback_fps: f64,
    /// How to open the event file (with the run's memory budget).
    pub source: SourceOptions,
    /// How the output is written (`--overwrite`).
    pub outputs: Outputs,
}

/// What a render did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RenderReport {
    /// Frames written.
    pub frames: u64,
    /// Events read.
    pub events: u64,
    /// Sensor width, pixels.
    pub width: usize,
    /// Sensor height, pixels.
    pub height: usize,
}

/// Memory a render needs per sensor pixel, bytes: the window's ON and OFF counts (4 + 4), each pixel's
/// last event time and polarity (8 + 1), the picture (3), its `.npy` counts (8) and PNG (about 3), rounded
/// up; plus [`RENDER_BYTES_PER_OUTPUT_PIXEL`] per pixel of the magnified GIF or video picture.
pub const RENDER_BYTES_PER_PIXEL: u64 = 40;
/// Memory per pixel of the magnified picture (`--scale`): the RGB copy (3) and the GIF encoder's RGBA and
/// index buffers (5).
pub const RENDER_BYTES_PER_OUTPUT_PIXEL: u64 = 8;

/// Windows with no events are still frames (time runs on); a gap longer than this many windows is refused
/// rather than writing millions of grey frames.
pub const MAX_EMPTY_RUN: u64 = 100_000;

struct Output {
    writer: Box<dyn FrameWriter>,
    counts_dir: Option<std::path::PathBuf>,
    mode: RenderMode,
    tau_us: f64,
}

impl Output {
    fn emit(&mut self, frame: &EventFrame, t_end_us: i64, w: usize, h: usize) -> Result<()> {
        if let Some(dir) = &self.counts_dir {
            let n = self.writer.frames();
            let mut counts: Vec<f32> = frame.on.iter().map(|&c| c as f32).collect();
            counts.extend(frame.off.iter().map(|&c| c as f32));
            write_npy_f32(&dir.join(format!("{n:06}.npy")), &[2, h, w], &counts)?;
        }
        let rgb = frame.rgb(self.mode, t_end_us, self.tau_us);
        self.writer.write(&OutFrame {
            t_s: t_end_us as f64 * 1e-6,
            rgb: &rgb,
            log: None,
        })
    }
}

/// Renders `events` into `out`; `progress` gets the number of events read after each batch.
pub fn render(events: &Path, out: &Path, opts: &RenderOptions, progress: &mut dyn FnMut(u64)) -> Result<RenderReport> {
    match opts.window {
        Window::Time { bin_us } if bin_us <= 0 => {
            return Err(Error::param(
                "--bin-ms",
                "must be at least 0.001 ms (1 µs, the time resolution of events)",
            ));
        }
        Window::Events { count: 0 } => {
            return Err(Error::param("--events-per-frame", "must be at least 1"));
        }
        _ => {}
    }
    let mut src = open_source(events, &opts.source)?;
    let info = src.info().clone();
    let (w, h) = (info.width, info.height);
    let scale = opts.scale.clamp(1, 64) as u64;
    opts.source
        .limits
        .reserve(
            (w * h) as u64 * (RENDER_BYTES_PER_PIXEL + RENDER_BYTES_PER_OUTPUT_PIXEL * scale * scale),
            format!("{}: rendering its {w}x{h} sensor", events.display()),
        )
        .map_err(|e| {
            e.with_hint(
                "if the file's header gives the wrong size, pass the real one with --sensor-size WxH, or convert \
                 a crop of the events first",
            )
        })?;
    let tau_us = opts.tau_us.unwrap_or(match opts.window {
        Window::Time { bin_us } => bin_us as f64,
        Window::Events { .. } => 10_000.0,
    });
    if !(tau_us > 0.0 && tau_us.is_finite()) {
        return Err(Error::param("--tau-ms", "must be > 0"));
    }
    let writer = open_writer(
        out,
        &WriterOptions {
            width: w,
            height: h,
            playback_fps: opts.playback_fps,
            scale: opts.scale,
            outputs: opts.outputs.clone().protect(events),
            gif_stride: 1,
        },
    )?;
    let counts_dir = match writer.folder() {
        Some(f) => {
            let d = f.join("counts");
            std::fs::create_dir(&d).at(&d)?;
            Some(d)
        }
        None => None,
    };
    let mut output = Output {
        writer,
        counts_dir,
        mode: opts.mode,
        tau_us,
    };
    let mut frame = EventFrame::new(w, h, info.cfa.clone());
    let mut batch = EventBatch::with_capacity(1 << 16);
    let mut events_read = 0u64;
    // Time windows: [start, start + bin). Event windows: `in_frame` events so far.
    let mut window_start: Option<i64> = None;
    let mut in_frame = 0usize;
    let mut last_t = i64::MIN;
    loop {
        crate::io::interrupt::check()?;
        batch.clear();
        let n = src.read_batch(&mut batch, 1 << 16)?;
        if n == 0 {
            break;
        }
        for i in 0..n {
            let t = batch.t[i];
            match opts.window {
                Window::Time { bin_us } => {
                    let start = *window_start.get_or_insert(t);
                    // A late event (time stepping back, as in real EVT 3 streams) joins the current window.
                    let mut end = start + bin_us;
                    if t >= end {
                        let skip = ((t - end) / bin_us) as u64;
                        if skip > MAX_EMPTY_RUN {
                            return Err(Error::format(
                                events,
                                format!("event {}", events_read + i as u64),
                                format!(
                                    "a gap of {} µs would give {skip} empty frames of {bin_us} µs; use --start-us \
                                     or a longer --bin-ms",
                                    t - end
                                ),
                            ));
                        }
                        output.emit(&frame, end, w, h)?;
                        frame.clear_counts();
                        for _ in 0..skip {
                            end += bin_us;
                            output.emit(&frame, end, w, h)?;
                        }
                        window_start = Some(end);
                    }
                }
                Window::Events { count } => {
                    if in_frame == count {
                        output.emit(&frame, last_t, w, h)?;
                        frame.clear_counts();
                        in_frame = 0;
                    }
                    in_frame += 1;
                }
            }
            frame.add(t, batch.x[i], batch.y[i], batch.p[i]);
            last_t = last_t.max(t);
        }
        events_read += n as u64;
        progress(events_read);
    }
    if events_read > 0 {
        let end = match opts.window {
            Window::Time { bin_us } => window_start.unwrap_or(0) + bin_us,
            Window::Events { .. } => last_t,
        };
        output.emit(&frame, end, w, h)?;
    }
    let frames = output.writer.frames();
    output.writer.finish()?;
    Ok(RenderReport {
        frames,
        events: events_read,
        width: w,
        height: h,
    })
}
