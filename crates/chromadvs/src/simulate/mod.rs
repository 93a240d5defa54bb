//! The colour DVS simulator: photocurrents from the sensor model in, time-ordered events out.
//!
//! For every pair of consecutive frames the pixel array is processed in horizontal bands on the rayon
//! pool. Each pixel's brightness is L = ln(I_c + ε); crossings of its thresholds are timed per pixel
//! and per crossing (see the `pixel` module). Every random draw is keyed by (seed, purpose, pixel, frame), so the
//! output is identical for any thread count. The events of one interval are sorted by
//! (t, y, x, polarity) before they leave, so the stream is globally time-ordered; the sorting of one
//! interval runs beside the pixel work of the next, so events leave one frame late (see
//! [`Simulator::process_frame`] and [`Simulator::finish`]).
//!
//! Times: frame times are f64 seconds; event times are rounded once to the nearest microsecond.

pub mod aps;
pub(crate) mod fastmath;
mod kernel;
mod order;
pub(crate) mod photocurrent;
pub(crate) mod pixel;
pub mod rng;
pub mod run;

use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::frames::{Frame, FrameView, PixelsView};
use crate::sensor::{Channel, InputGamma, PixelParams, Sensor};
use kernel::{Band, BandBuffers, ChannelModel, ChannelTable, IntervalCtx, Isa, PixelRows, ThetaRows};
use order::{BoundaryHold, KeyCodec, LabelsFrom, Orderer};
use photocurrent::Photocurrent;
use pixel::Interval;
use rayon::prelude::*;
use rng::Purpose;
use serde::{Deserialize, Serialize};

pub use aps::{ApsConfig, ApsFrame};

/// Default ε of L = ln(I + ε).
pub const DEFAULT_LOG_EPS: f64 = 1e-3;

/// Smallest ε of L = ln(I + ε). The pixel arithmetic is 32-bit, where a smaller ε rounds away (10⁻³⁰⁰
/// becomes 0 and a black pixel's ln 0 = −∞); with [`crate::sensor::params::THETA_FLOOR`] it also bounds
/// the events of one pixel in one frame interval to (ln(1 + ε) − ln ε) / 0.01, at most 2,073.
pub const MIN_LOG_EPS: f64 = 1e-9;

/// Checks ε (`--log-eps`): finite, at least [`MIN_LOG_EPS`].
pub fn check_log_eps(log_eps: f64) -> Result<()> {
    if !(log_eps.is_finite() && log_eps >= MIN_LOG_EPS) {
        return Err(Error::param(
            "--log-eps",
            format!(
                "{log_eps:e} (must be at least {MIN_LOG_EPS:e}: the pixel arithmetic is 32-bit, and the floor bounds \
                 the events one pixel makes per frame)"
            ),
        ));
    }
    Ok(())
}

/// Largest frame time magnitude accepted, s: event times then stay below 2⁵² µs, where the
/// kernels' f64 time arithmetic is exact to the microsecond.
pub const MAX_FRAME_TIME_S: f64 = 1e9;

/// Simulation settings that are not properties of the sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulationConfig {
    /// ε in L = ln(I + ε), with I the normalised photocurrent (1 = full-scale white).
    pub log_eps: f64,
    /// Transfer curve of the input values.
    pub input_gamma: InputGamma,
    /// Seed of every random draw.
    pub seed: u64,
    /// APS frame output, if wanted.
    pub aps: Option<ApsConfig>,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        SimulationConfig {
            log_eps: DEFAULT_LOG_EPS,
            input_gamma: InputGamma::Srgb,
            seed: 0,
            aps: None,
        }
    }
}

/// Event counts per channel and polarity.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct EventCounts {
    /// ON events per channel, indexed by [`Channel::index`].
    pub on: [u64; 4],
    /// OFF events per channel.
    pub off: [u64; 4],
}

impl EventCounts {
    /// All events.
    pub fn total(&self) -> u64 {
        self.on.iter().sum::<u64>() + self.off.iter().sum::<u64>()
    }
}

/// The simulator: the sensor model plus every pixel's state.
pub struct Simulator {
    sensor: Sensor,
    config: SimulationConfig,
    photo: Photocurrent,
    channels: [ChannelModel; 4],
    general: bool,
    // Pixel state, row-major.
    /// Memorised reference brightness, log units: f64, which holds the f32 brightness it started
    /// from plus whole thresholds exactly (see [`pixel`]).
    reference: Vec<f64>,
    /// General kernel: the brightness L at the last frame, after the low-pass. Ideal kernel: the
    /// photocurrent plus ε at the last frame, I + ε (linear), whose log is taken only where a
    /// pixel fires.
    signal: Vec<f32>,
    /// Ideal kernel only: e^reference of every pixel, or 0 where that is out of range, for the
    /// linear-domain pre-test (see [`kernel`]); empty for the general kernel.
    exp_reference: Vec<f32>,
    theta_on: Vec<f32>,
    theta_off: Vec<f32>,
    /// Leak slope of the reference, log units per second (empty when there is no leak).
    leak: Vec<f32>,
    /// End of refractory period, µs (empty when there is no refractory period).
    blind_until: Vec<f64>,
    /// Indices of hot pixels, increasing.
    hot: Vec<u32>,
    key: KeyCodec,
    theta_rows: ThetaRows,
    cutoff_rows: ChannelTable,
    frame_index: u64,
    t_prev_s: Option<f64>,
    counts: EventCounts,
    aps: Option<aps::ApsState>,
    /// The last interval's events, made but not yet ordered into the output (see
    /// [`Simulator::process_frame`]).
    queued: Option<QueuedInterval>,
    /// Per-band event buffers and working memory of the interval before, reused.
    spare_bands: Vec<BandBuffers>,
    /// Events at the last frame time, held back to merge with the next interval's.
    boundary: BoundaryHold,
    /// Time-ordering of each interval's events.
    orderer: Orderer,
    /// Instruction set of the pixel kernel (the widest the CPU has).
    isa: Isa,
    /// With [`Simulator::record_labels`]: the labels of the events emitted and not yet taken.
    labels: Option<Vec<u8>>,
}

/// Number of distinct microsecond times, counted from floor(t0), that the rounded event times of
/// the interval [t0, t0 + dt] (µs) can take: from floor(t0) to round(t0 + dt) inclusive.
fn interval_span(t0_us: f64, dt_us: f64) -> usize {
    (pixel::round_us(t0_us + dt_us) - t0_us.floor() as i64 + 1) as usize
}

/// Rows per band: small enough to balance two or more threads, large enough to amortise overhead.
fn band_rows(width: usize, height: usize) -> usize {
    let target_pixels = 16 * 1024;
    (target_pixels / width.max(1)).clamp(1, height.max(1))
}

impl Simulator {
    /// A simulator for `sensor` with `config`. Validates both.
    pub fn new(sensor: Sensor, config: SimulationConfig) -> Result<Simulator> {
        Simulator::with_kernel(sensor, config, false)
    }

    /// [`Simulator::new`], with the general kernel even for an ideal pixel when `force_general`
    /// (the tests compare the two kernels).
    fn with_kernel(sensor: Sensor, config: SimulationConfig, force_general: bool) -> Result<Simulator> {
        sensor.validate()?;
        check_log_eps(config.log_eps)?;
        if let Some(a) = &config.aps {
            a.validate()?;
        }
        let n = sensor.width * sensor.height;
        let mut channels = [ChannelModel::default(); 4];
        let mut params: [PixelParams; 4] = Default::default();
        for ch in Channel::ALL {
            let p = sensor.channel_params(ch);
            channels[ch.index()] = ChannelModel {
                theta_on: p.theta_on as f32,
                theta_off: p.theta_off as f32,
                refractory_s: p.refractory_us * 1e-6,
                cutoff_hz: p.cutoff_hz,
                shot_hz: p.shot_hz,
                hot_hz: if p.hot_pixel_fraction > 0.0 {
                    p.hot_pixel_hz
                } else {
                    0.0
                },
            };
            params[ch.index()] = p;
        }
        let used = sensor.cfa.channels();
        let general = force_general || used.iter().any(|c| !params[c.index()].is_ideal());
        let seed = config.seed;
        let chan_of = |i: usize| sensor.channel_at(i % sensor.width, i / sensor.width).index();
        let mismatch = used
            .iter()
            .any(|c| params[c.index()].sigma_theta_on > 0.0 || params[c.index()].sigma_theta_off > 0.0);
        let (theta_on, theta_off) = if mismatch {
            let son = rng::stream(seed, Purpose::ThetaOn, 0);
            let soff = rng::stream(seed, Purpose::ThetaOff, 0);
            let draw = |s: u64, i: usize, mean: f64, sigma: f64| -> f32 {
                let z = rng::normal(rng::draw(s, i as u64, 0), rng::draw(s, i as u64, 1));
                (mean + sigma * z).max(crate::sensor::params::THETA_FLOOR) as f32
            };
            (0..n)
                .map(|i| {
                    let p = &params[chan_of(i)];
                    (
                        draw(son, i, p.theta_on, p.sigma_theta_on),
                        draw(soff, i, p.theta_off, p.sigma_theta_off),
                    )
                })
                .unzip()
        } else if general {
            (0..n)
                .map(|i| (channels[chan_of(i)].theta_on, channels[chan_of(i)].theta_off))
                .unzip()
        } else {
            (Vec::new(), Vec::new())
        };
        let leak = if used.iter().any(|c| params[c.index()].leak_hz > 0.0) {
            let s = rng::stream(seed, Purpose::LeakRate, 0);
            (0..n)
                .map(|i| {
                    let p = &params[chan_of(i)];
                    let z = rng::normal(rng::draw(s, i as u64, 0), rng::draw(s, i as u64, 1));
                    let rate = p.leak_hz * 10f64.powf(p.leak_spread_decades * z);
                    (rate * theta_on[i] as f64) as f32
                })
                .collect()
        } else {
            Vec::new()
        };
        let blind_until = if used.iter().any(|c| params[c.index()].refractory_us > 0.0) {
            vec![f64::NEG_INFINITY; n]
        } else {
            Vec::new()
        };
        let hot_stream = rng::stream(seed, Purpose::HotPixel, 0);
        let hot = (0..n)
            .filter(|&i| {
                let p = &params[chan_of(i)];
                p.hot_pixel_fraction > 0.0
                    && p.hot_pixel_hz > 0.0
                    && rng::unit(rng::draw(hot_stream, i as u64, 0)) < p.hot_pixel_fraction
            })
            .map(|i| i as u32)
            .collect();
        let key = KeyCodec::new(sensor.width, sensor.height);
        let aps = config
            .aps
            .clone()
            .map(|a| aps::ApsState::new(a, sensor.width, sensor.height));
        Ok(Simulator {
            photo: Photocurrent::new(&sensor, config.input_gamma),
            channels,
            general,
            reference: vec![0.0; n],
            signal: vec![0.0; n],
            exp_reference: if general { Vec::new() } else { vec![0.0; n] },
            theta_on,
            theta_off,
            leak,
            blind_until,
            hot,
            key,
            theta_rows: ThetaRows::new(&sensor, &channels),
            cutoff_rows: ChannelTable::new(&sensor, |c| {
                let f = channels[c.index()].cutoff_hz;
                if f > 0.0 {
                    (std::f64::consts::TAU * f) as f32
                } else {
                    1e30
                }
            }),
            frame_index: 0,
            t_prev_s: None,
            counts: EventCounts::default(),
            aps,
            boundary: BoundaryHold::new(),
            orderer: Orderer::default(),
            isa: Isa::detect(),
            labels: None,
            queued: None,
            spare_bands: Vec::new(),
            sensor,
            config,
        })
    }

    /// The sensor being simulated.
    pub fn sensor(&self) -> &Sensor {
        &self.sensor
    }

    /// The simulation settings.
    pub fn config(&self) -> &SimulationConfig {
        &self.config
    }

    /// Events made so far, per channel and polarity.
    pub fn counts(&self) -> &EventCounts {
        &self.counts
    }

    /// Number of frames consumed.
    pub fn frames(&self) -> u64 {
        self.frame_index
    }

    /// True when some non-ideality is on (the general pixel kernel runs).
    pub fn is_general(&self) -> bool {
        self.general
    }

    /// Indices (y·width + x) of the hot pixels.
    pub fn hot_pixels(&self) -> &[u32] {
        &self.hot
    }

    /// Current brightness L (after low-pass, if on) of every pixel, row-major: the log frame the
    /// sensor saw at the last frame.
    pub fn brightness(&self) -> Vec<f32> {
        if self.general {
            self.signal.clone()
        } else {
            self.signal.iter().map(|&v| fastmath::ln(v)).collect()
        }
    }

    /// Memorised reference brightness of every pixel, log units.
    pub fn reference(&self) -> &[f64] {
        &self.reference
    }

    /// Consumes one frame. The first frame sets every pixel's reference; each later one makes the
    /// events of the interval since the frame before. Events are appended to `out` one frame
    /// late, so that their time-ordering overlaps the next frame's pixel work: this call appends
    /// the events of the interval before the previous frame, and [`Simulator::finish`] the rest.
    /// APS frames completed by this frame are appended to `aps_out`.
    pub fn process_frame(&mut self, frame: &Frame, out: &mut EventBatch, aps_out: &mut Vec<ApsFrame>) -> Result<()> {
        self.process_view(frame.view(), out, aps_out)
    }

    /// [`Simulator::process_frame`] of a frame whose pixels are borrowed (a caller's buffer, read
    /// in place).
    pub fn process_view(
        &mut self,
        frame: FrameView<'_>,
        out: &mut EventBatch,
        aps_out: &mut Vec<ApsFrame>,
    ) -> Result<()> {
        let (w, h) = (self.sensor.width, self.sensor.height);
        if frame.width != w || frame.height != h {
            return Err(Error::param(
                "frame size",
                format!(
                    "frame {} is {}x{} but the sensor is {w}x{h} (use --resize {w}x{h} or a sensor of that size)",
                    self.frame_index, frame.width, frame.height
                ),
            ));
        }
        if frame.pixels.len() != w * h * 3 {
            return Err(Error::param(
                "frame",
                format!("frame {} has the wrong number of values", self.frame_index),
            ));
        }
        let floats = match frame.pixels {
            PixelsView::RgbF32(v) => Some((v, 3)),
            PixelsView::Spectral(p) => Some((&p.weights[..], p.basis.len())),
            _ => None,
        };
        if let Some((v, per_pixel)) = floats {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::param(
                    "frame",
                    format!(
                        "frame {} has a non-finite value at pixel ({}, {})",
                        self.frame_index,
                        (i / per_pixel) % w,
                        i / per_pixel / w
                    ),
                ));
            }
        }
        if !frame.t_s.is_finite() {
            return Err(Error::param(
                "frame time",
                format!("frame {} time is not finite", self.frame_index),
            ));
        }
        if frame.t_s.abs() > MAX_FRAME_TIME_S {
            return Err(Error::param(
                "frame time",
                format!(
                    "frame {} time {} s is beyond ±{MAX_FRAME_TIME_S:e} s (about 31 years)",
                    self.frame_index, frame.t_s
                ),
            ));
        }
        self.photo.prepare(frame.pixels);
        match self.t_prev_s {
            None => self.initialise(frame),
            Some(t_prev) => {
                if frame.t_s <= t_prev {
                    return Err(Error::param(
                        "frame time",
                        format!(
                            "frame {} at {} s does not come after the previous frame at {} s (times must increase)",
                            self.frame_index, frame.t_s, t_prev
                        ),
                    ));
                }
                self.interval(t_prev, frame, out)?;
            }
        }
        if self.aps.is_some() {
            let current = self.photocurrent_of(frame.pixels);
            if let Some(a) = &mut self.aps {
                a.add_frame(frame.t_s, &current, self.config.seed, aps_out);
            }
        }
        self.t_prev_s = Some(frame.t_s);
        self.frame_index += 1;
        Ok(())
    }

    /// Photocurrent I_c of every pixel for `frame` (normalised: 1 = full-scale white on the most
    /// sensitive channel), row-major.
    pub fn photocurrent(&mut self, frame: &Frame) -> Vec<f32> {
        self.photocurrent_of(frame.pixels.view())
    }

    /// [`Simulator::photocurrent`] of borrowed pixels.
    fn photocurrent_of(&mut self, pixels: PixelsView<'_>) -> Vec<f32> {
        let w = self.sensor.width;
        self.photo.prepare(pixels);
        let mut out = vec![0.0f32; w * self.sensor.height];
        let photo = &self.photo;
        out.par_chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| photo.row(pixels, y, row));
        out
    }

    /// The true brightness L = ln(I_c + ε) of every pixel for `frame` (before any low-pass),
    /// row-major: what `--save-frames` records.
    pub fn true_brightness(&mut self, frame: &Frame) -> Vec<f32> {
        let eps = self.config.log_eps as f32;
        let mut v = self.photocurrent(frame);
        v.par_iter_mut().for_each(|x| *x = fastmath::ln(*x + eps));
        v
    }

    /// Sets every pixel's brightness and reference from the first frame.
    fn initialise(&mut self, frame: FrameView<'_>) {
        let w = self.sensor.width;
        let eps = self.config.log_eps as f32;
        let photo = &self.photo;
        let general = self.general;
        self.signal.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            photo.row(frame.pixels, y, row);
            for v in row.iter_mut() {
                *v = if general { fastmath::ln(*v + eps) } else { *v + eps };
            }
        });
        if general {
            for (r, &l) in self.reference.iter_mut().zip(&self.signal) {
                *r = l as f64;
            }
        } else {
            for ((r, e), &v) in self.reference.iter_mut().zip(&mut self.exp_reference).zip(&self.signal) {
                let l = fastmath::ln(v);
                *r = l as f64;
                *e = kernel::exp_for_pretest(l);
            }
        }
    }

    fn interval(&mut self, t_prev: f64, frame: FrameView<'_>, out: &mut EventBatch) -> Result<()> {
        let w = self.sensor.width;
        let h = self.sensor.height;
        let t0_us = t_prev * 1e6;
        let dt_s = frame.t_s - t_prev;
        let dt_us = dt_s * 1e6;
        let base_us = t0_us.floor() as i64;
        let time_bits = 64 - self.key.shift;
        if dt_us + 2.0 >= 2f64.powi(time_bits as i32) {
            return Err(Error::param(
                "frame time",
                format!(
                    "interval of {dt_s} s before frame {} is too long for a {w}x{h} sensor",
                    self.frame_index
                ),
            ));
        }
        let seed = self.config.seed;
        let f = self.frame_index;
        // Coarse time slices for ordering: at most 32, so the ordering tasks can be balanced.
        let span = interval_span(t0_us, dt_us);
        let slice_shift = (usize::BITS - (span - 1).leading_zeros()).saturating_sub(5);
        let mut ctx = IntervalCtx {
            iv: Interval { t0_us, dt_us },
            dt_s,
            base_us,
            pixels: frame.pixels,
            shot_threshold: [u64::MAX; 4],
            shot_lambda: [0.0; 4],
            shot_stream: rng::stream(seed, Purpose::ShotCandidates, f),
            shot_detail: rng::stream(seed, Purpose::ShotDetail, f),
            hot_stream: rng::stream(seed, Purpose::HotEvents, f),
            theta_rows: &self.theta_rows,
            cutoff_rows: &self.cutoff_rows,
            lowpass: self.channels.iter().any(|m| m.cutoff_hz > 0.0),
            photo: &self.photo,
            channels: &self.channels,
            hot: &self.hot,
            eps: self.config.log_eps as f32,
            key: self.key,
            slice_shift,
            n_slices: ((span - 1) >> slice_shift) + 1,
            width: w,
            general: self.general,
            isa: self.isa,
        };
        for (c, m) in self.channels.iter().enumerate() {
            if m.shot_hz > 0.0 {
                let lambda = m.shot_hz * dt_s;
                ctx.shot_lambda[c] = lambda;
                ctx.shot_threshold[c] = ((-lambda).exp() * 18_446_744_073_709_551_616.0).min(u64::MAX as f64) as u64;
            }
        }

        let rows = band_rows(w, h);
        let n_bands = h.div_ceil(rows);
        let chunk = rows * w;
        // Band b's part of every per-pixel array; an array the model lacks is empty, and so is
        // each band's part of it.
        let mut reference = self.reference.chunks_mut(chunk);
        let mut signal = self.signal.chunks_mut(chunk);
        let mut exp_reference = self.exp_reference.chunks_mut(chunk);
        let mut blind_until = self.blind_until.chunks_mut(chunk);
        let mut theta_on = self.theta_on.chunks(chunk);
        let mut theta_off = self.theta_off.chunks(chunk);
        let mut leak = self.leak.chunks(chunk);
        let bands: Vec<Band> = (0..n_bands)
            .map(|b| Band {
                y0: b * rows,
                state: PixelRows {
                    reference: reference.next().unwrap_or_default(),
                    signal: signal.next().unwrap_or_default(),
                    exp_reference: exp_reference.next().unwrap_or_default(),
                    theta_on: theta_on.next().unwrap_or_default(),
                    theta_off: theta_off.next().unwrap_or_default(),
                    leak: leak.next().unwrap_or_default(),
                    blind_until: blind_until.next().unwrap_or_default(),
                },
            })
            .collect();

        // Each band writes its events into its own buffers, kept between frames to avoid regrowing.
        // Meanwhile the previous interval's events are ordered into `out`: the two share the
        // threads, so the ordering costs little wall time.
        let mut buffers = std::mem::take(&mut self.spare_bands);
        buffers.resize_with(n_bands, BandBuffers::default);
        let queued = self.queued.take();
        let (orderer, boundary, key) = (&mut self.orderer, &mut self.boundary, self.key);
        let labels = self.labels.as_mut();
        rayon::join(
            || {
                if let Some(q) = &queued {
                    q.emit(orderer, boundary, key, out, labels);
                }
            },
            || {
                bands
                    .into_par_iter()
                    .zip(buffers.par_iter_mut())
                    .for_each(|(band, buf)| band.run(&ctx, buf));
            },
        );
        for b in &buffers {
            for i in 0..4 {
                self.counts.on[i] += b.counts.on[i];
                self.counts.off[i] += b.counts.off[i];
            }
        }
        self.queued = Some(QueuedInterval {
            bands: buffers,
            base_us,
            slice_shift,
            end_us: pixel::round_us(t0_us + dt_us),
        });
        if let Some(q) = queued {
            self.spare_bands = q.bands;
        }
        Ok(())
    }

    /// Appends the events not yet emitted: the last interval's, and those held back at its end
    /// (already counted). Call once after the last frame.
    pub fn finish(&mut self, out: &mut EventBatch) {
        if let Some(q) = self.queued.take() {
            q.emit(
                &mut self.orderer,
                &mut self.boundary,
                self.key,
                out,
                self.labels.as_mut(),
            );
            self.spare_bands = q.bands;
        }
        self.boundary.flush(out, self.labels.as_mut(), self.key);
    }

    /// From now on, records the [`crate::io::labels::EventLabel`] of every event emitted (what
    /// made it: signal, shot noise, leak, hot pixel); [`Simulator::take_labels`] hands them out.
    /// Call before the first frame.
    pub fn record_labels(&mut self) {
        self.labels.get_or_insert_with(Vec::new);
    }

    /// Appends the labels of the events emitted since the last call to `out`, one per event in the
    /// order of the events (nothing without [`Simulator::record_labels`]).
    pub fn take_labels(&mut self, out: &mut Vec<u8>) {
        if let Some(l) = &mut self.labels {
            out.append(l);
        }
    }
}

/// An interval whose events are made but not yet ordered into the output.
struct QueuedInterval {
    /// The events, per band.
    bands: Vec<BandBuffers>,
    /// Event times are relative to this, µs.
    base_us: i64,
    /// Time-slice width of the band buffers, log2 µs.
    slice_shift: u32,
    /// Rounded time of the frame closing the interval, µs.
    end_us: i64,
}

impl QueuedInterval {
    /// Orders the events into `out` after the events held back at the last boundary, and holds
    /// back those at this interval's end.
    /// `labels`, when recorded, are appended in step with `out`.
    fn emit(
        &self,
        orderer: &mut Orderer,
        boundary: &mut BoundaryHold,
        key: KeyCodec,
        out: &mut EventBatch,
        labels: Option<&mut Vec<u8>>,
    ) {
        let start = out.len();
        let at = start + boundary.held();
        let mut new_labels = Vec::new();
        let rec = labels.is_some();
        let l = rec.then_some(LabelsFrom {
            v: &mut new_labels,
            start,
        });
        orderer.order_into(&self.bands, key, self.base_us, self.slice_shift, out, at, l);
        let l = rec.then_some(LabelsFrom {
            v: &mut new_labels,
            start,
        });
        boundary.settle(out, start, self.end_us, key, l);
        if let Some(l) = labels {
            l.append(&mut new_labels);
        }
    }
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod threshold_tests;
