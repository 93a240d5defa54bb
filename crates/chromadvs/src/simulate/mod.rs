//! The colour DVS simulator: photocurrents from the sensor model in, time-ordered events out.
//!
//! For every pair of consecutive frames the pixel array is processed in horizontal bands on the rayon
//! pool. Each pixel's brightness is L = ln(I_c + ε); crossings of its thresholds are timed per pixel
//! and per crossing (see [`pixel`]). Every random draw is keyed by (seed, purpose, pixel, frame), so the
//! output is identical for any thread count. The events of one interval are sorted by
//! (t, y, x, polarity) before they leave, so the stream is globally time-ordered.
//!
//! Times: frame times are f64 seconds; event times are rounded once to the nearest microsecond.

pub mod aps;
pub(crate) mod fastmath;
pub(crate) mod photocurrent;
pub(crate) mod pixel;
pub mod rng;
pub mod run;

use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::frames::{Frame, Pixels};
use crate::sensor::{Channel, InputGamma, PixelParams, Sensor};
use photocurrent::Photocurrent;
use pixel::{Interval, NoiseReset, PixelModel, PixelState};
use rayon::prelude::*;
use rng::Purpose;
use serde::{Deserialize, Serialize};

pub use aps::{ApsConfig, ApsFrame};

/// Default ε of L = ln(I + ε).
pub const DEFAULT_LOG_EPS: f64 = 1e-3;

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

/// Per-channel constants of the pixel model.
#[derive(Clone, Copy, Debug, Default)]
struct ChannelModel {
    theta_on: f32,
    theta_off: f32,
    refractory_s: f64,
    cutoff_hz: f64,
    shot_hz: f64,
    hot_hz: f64,
}

/// Everything one band needs about the current interval.
struct IntervalCtx<'a> {
    iv: Interval,
    dt_s: f64,
    base_us: i64,
    pixels: &'a Pixels,
    /// exp(−λ_max)·2⁶⁴ per channel: a shot-noise candidate exists when the pixel's draw is ≥ this.
    shot_threshold: [u64; 4],
    shot_lambda: [f64; 4],
    shot_stream: u64,
    shot_detail: u64,
    hot_stream: u64,
    /// 1 − exp(−2π f_c(I) dt) needs the per-channel 2π·cutoff·dt factor.
    theta_rows: &'a ThetaRows,
    /// 2π · cutoff_hz per column (a huge value where a channel has no low-pass, so a = 1).
    cutoff_rows: &'a ChannelTable,
    /// Some channel has a photoreceptor low-pass.
    lowpass: bool,
}

/// The simulator: the sensor model plus every pixel's state.
pub struct Simulator {
    sensor: Sensor,
    config: SimulationConfig,
    photo: Photocurrent,
    channels: [ChannelModel; 4],
    general: bool,
    // Pixel state, row-major.
    reference: Vec<f32>,
    signal: Vec<f32>,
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
    /// Per-band event buffers, reused between frames.
    band_keys: Vec<Vec<u64>>,
    /// Events at the last frame time, held back to merge with the next interval's.
    pending: Vec<(i64, u64)>,
    /// Rounded time of the last frame, µs.
    prev_end_us: i64,
}

/// Packs an event of one interval into a u64 whose order is (t, y, x, polarity):
/// time since the interval's base in the high bits, then y, x and the polarity bit.
#[derive(Clone, Copy, Debug)]
struct KeyCodec {
    xbits: u32,
    ybits: u32,
    shift: u32,
}

impl KeyCodec {
    fn new(width: usize, height: usize) -> KeyCodec {
        let bits = |n: usize| 64 - (n.saturating_sub(1) as u64).leading_zeros();
        let (xbits, ybits) = (bits(width), bits(height));
        KeyCodec {
            xbits,
            ybits,
            shift: xbits + ybits + 1,
        }
    }

    #[inline(always)]
    fn encode(&self, rel_us: u64, x: usize, y: usize, on: bool) -> u64 {
        (rel_us << self.shift) | ((y as u64) << (self.xbits + 1)) | ((x as u64) << 1) | on as u64
    }

    #[inline(always)]
    fn time(&self, k: u64) -> u64 {
        k >> self.shift
    }

    /// The (y, x, polarity) part of a key, still in sort order.
    #[inline(always)]
    fn place(&self, k: u64) -> u64 {
        k & ((1u64 << self.shift) - 1)
    }

    #[inline(always)]
    fn unplace(&self, place: u64) -> (usize, usize, bool) {
        let on = place & 1 == 1;
        let x = ((place >> 1) & ((1u64 << self.xbits) - 1)) as usize;
        let y = ((place >> (self.xbits + 1)) & ((1u64 << self.ybits) - 1)) as usize;
        (x, y, on)
    }
}

/// Rows per band: small enough to balance two or more threads, large enough to amortise overhead.
fn band_rows(width: usize, height: usize) -> usize {
    let target_pixels = 16 * 1024;
    (target_pixels / width.max(1)).clamp(1, height.max(1))
}

impl Simulator {
    /// A simulator for `sensor` with `config`. Validates both.
    pub fn new(sensor: Sensor, config: SimulationConfig) -> Result<Simulator> {
        sensor.validate()?;
        if !(config.log_eps > 0.0 && config.log_eps.is_finite()) {
            return Err(Error::param("--log-eps", format!("{} (must be > 0)", config.log_eps)));
        }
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
        let general = used.iter().any(|c| !params[c.index()].is_ideal());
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
            pending: Vec::new(),
            band_keys: Vec::new(),
            prev_end_us: i64::MIN,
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
    pub fn brightness(&self) -> &[f32] {
        &self.signal
    }

    /// Memorised reference brightness of every pixel, log units.
    pub fn reference(&self) -> &[f32] {
        &self.reference
    }

    /// Consumes one frame and appends the events of the interval since the previous frame to `out`
    /// (nothing for the first frame, which sets every pixel's reference). APS frames completed by
    /// this frame are appended to `aps_out`.
    pub fn process_frame(&mut self, frame: &Frame, out: &mut EventBatch, aps_out: &mut Vec<ApsFrame>) -> Result<()> {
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
        if let Pixels::RgbF32(v) = &frame.pixels {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(Error::param(
                    "frame",
                    format!(
                        "frame {} has a non-finite value at pixel ({}, {})",
                        self.frame_index,
                        (i / 3) % w,
                        i / 3 / w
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
        self.photo.prepare(&frame.pixels);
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
            let current = self.photocurrent(frame);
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
        let w = self.sensor.width;
        self.photo.prepare(&frame.pixels);
        let mut out = vec![0.0f32; w * self.sensor.height];
        let photo = &self.photo;
        out.par_chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| photo.row(&frame.pixels, y, row));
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
    fn initialise(&mut self, frame: &Frame) {
        let w = self.sensor.width;
        let eps = self.config.log_eps as f32;
        let photo = &self.photo;
        self.signal.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            photo.row(&frame.pixels, y, row);
            for v in row.iter_mut() {
                *v = fastmath::ln(*v + eps);
            }
        });
        self.reference.copy_from_slice(&self.signal);
    }

    fn interval(&mut self, t_prev: f64, frame: &Frame, out: &mut EventBatch) -> Result<()> {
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
        let mut ctx = IntervalCtx {
            iv: Interval { t0_us, dt_us },
            dt_s,
            base_us,
            pixels: &frame.pixels,
            shot_threshold: [u64::MAX; 4],
            shot_lambda: [0.0; 4],
            shot_stream: rng::stream(seed, Purpose::ShotCandidates, f),
            shot_detail: rng::stream(seed, Purpose::ShotDetail, f),
            hot_stream: rng::stream(seed, Purpose::HotEvents, f),
            theta_rows: &self.theta_rows,
            cutoff_rows: &self.cutoff_rows,
            lowpass: self.channels.iter().any(|m| m.cutoff_hz > 0.0),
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
        let bands = split(&mut self.reference, chunk, n_bands)
            .into_iter()
            .zip(split(&mut self.signal, chunk, n_bands))
            .zip(split_ref(&self.theta_on, chunk, n_bands))
            .zip(split_ref(&self.theta_off, chunk, n_bands))
            .zip(split_ref(&self.leak, chunk, n_bands))
            .zip(split(&mut self.blind_until, chunk, n_bands))
            .enumerate()
            .map(
                |(b, (((((reference, signal), theta_on), theta_off), leak), blind_until))| Band {
                    y0: b * rows,
                    reference,
                    signal,
                    theta_on,
                    theta_off,
                    leak,
                    blind_until,
                },
            )
            .collect::<Vec<_>>();

        let photo = &self.photo;
        let channels = &self.channels;
        let hot = &self.hot;
        let eps = self.config.log_eps as f32;
        let key = self.key;
        let general = self.general;
        // Each band appends its events to its own buffer, kept between frames to avoid regrowing.
        let mut band_keys = std::mem::take(&mut self.band_keys);
        band_keys.resize_with(n_bands, Vec::new);
        bands
            .into_par_iter()
            .zip(band_keys.par_iter_mut())
            .for_each(|(band, keys)| {
                keys.clear();
                band.run(&ctx, photo, channels, hot, eps, key, general, w, keys);
            });

        // Order the interval's events by time in parallel: each task takes one slice of the time
        // range, gathers its events from every band in band order (bands are in row order and emit
        // in (y, x) order), sorts them stably by time and decodes them. Concatenating the slices
        // gives the (t, y, x) order, identical for any number of tasks.
        let span = (dt_us + 2.0) as usize;
        let tasks = if span < 64 {
            1
        } else {
            rayon::current_num_threads().clamp(1, 16)
        };
        let step = span.div_ceil(tasks);
        let photo = &self.photo;
        // Phase 1: each task gathers its slice of the time range and counts events per µs.
        let gathered: Vec<(Vec<u64>, Vec<u32>)> = (0..tasks)
            .into_par_iter()
            .map(|j| {
                let (lo, hi) = ((j * step) as u64, ((j + 1) * step) as u64);
                let mut local: Vec<u64> = Vec::new();
                for b in &band_keys {
                    local.extend(b.iter().filter(|&&k| (lo..hi).contains(&key.time(k))));
                }
                let mut hist = vec![0u32; (hi - lo) as usize];
                for &k in &local {
                    hist[(key.time(k) - lo) as usize] += 1;
                }
                (local, hist)
            })
            .collect();
        // Phase 2: every task scatters its events, decoded, into its own disjoint part of `out`, after
        // room for the events held back at the previous boundary.
        let held = self.pending.len();
        let start = out.len();
        let n: usize = gathered.iter().map(|g| g.0.len()).sum();
        out.t.resize(start + held + n, 0);
        out.x.resize(start + held + n, 0);
        out.y.resize(start + held + n, 0);
        out.p.resize(start + held + n, false);
        let mut parts = Vec::with_capacity(tasks);
        {
            let (mut t, mut x, mut y, mut p) = (
                &mut out.t[start + held..],
                &mut out.x[start + held..],
                &mut out.y[start + held..],
                &mut out.p[start + held..],
            );
            for (g, _) in &gathered {
                let m = g.len();
                let (t0, t1) = std::mem::take(&mut t).split_at_mut(m);
                let (x0, x1) = std::mem::take(&mut x).split_at_mut(m);
                let (y0, y1) = std::mem::take(&mut y).split_at_mut(m);
                let (p0, p1) = std::mem::take(&mut p).split_at_mut(m);
                parts.push((t0, x0, y0, p0));
                (t, x, y, p) = (t1, x1, y1, p1);
            }
        }
        let counts: Vec<EventCounts> = parts
            .into_par_iter()
            .zip(gathered.into_par_iter())
            .enumerate()
            .map(|(j, ((t, x, y, p), (local, mut hist)))| {
                let lo = (j * step) as u64;
                let mut sum = 0u32;
                for c in hist.iter_mut() {
                    let n = *c;
                    *c = sum;
                    sum += n;
                }
                let mut counts = EventCounts::default();
                for &k in &local {
                    let slot = &mut hist[(key.time(k) - lo) as usize];
                    let i = *slot as usize;
                    *slot += 1;
                    let (ex, ey, on) = key.unplace(key.place(k));
                    t[i] = base_us + key.time(k) as i64;
                    x[i] = ex as u16;
                    y[i] = ey as u16;
                    p[i] = on;
                    let c = photo.channels(ey)[ex] as usize;
                    if on {
                        counts.on[c] += 1;
                    } else {
                        counts.off[c] += 1;
                    }
                }
                counts
            })
            .collect();
        self.band_keys = band_keys;
        for c in &counts {
            for i in 0..4 {
                self.counts.on[i] += c.on[i];
                self.counts.off[i] += c.off[i];
            }
        }

        // Events exactly at the interval's last microsecond may tie with the next interval's first
        // ones: they were held back; merge them with this interval's first events, so equal times
        // are ordered by (y, x, polarity), and hold back this interval's last ones.
        let end_us = pixel::round_us(t0_us + dt_us);
        let place = |b: &EventBatch, i: usize| key.place(key.encode(0, b.x[i] as usize, b.y[i] as usize, b.p[i]));
        let new = start + held;
        let front = new + out.t[new..].partition_point(|&t| t <= self.prev_end_us);
        // Both runs are in (y, x) order with each pixel's events in time order: merge them, the
        // held-back (earlier) events first where a pixel has events in both.
        let held_back = std::mem::take(&mut self.pending);
        let fresh: Vec<(i64, u64)> = (new..front).map(|i| (out.t[i], place(out, i))).collect();
        let head = merge_by_pixel(&held_back, &fresh);
        write_places(out, start, &head, key);
        let cut = if end_us <= self.prev_end_us {
            start // an interval shorter than a microsecond: everything is still at the boundary
        } else {
            front + out.t[front..].partition_point(|&t| t < end_us)
        };
        self.pending = (cut..out.len()).map(|i| (out.t[i], place(out, i))).collect();
        out.t.truncate(cut);
        out.x.truncate(cut);
        out.y.truncate(cut);
        out.p.truncate(cut);
        self.prev_end_us = end_us;
        Ok(())
    }

    /// Flushes events held back at the last frame boundary (already counted); call once after the
    /// last frame.
    pub fn finish(&mut self, out: &mut EventBatch) {
        let pending = std::mem::take(&mut self.pending);
        push_places(out, &pending, self.key);
    }
}

/// Stable merge of two runs of (t, place) events sorted by (t, y, x): `a` first on ties.
fn merge_by_pixel(a: &[(i64, u64)], b: &[(i64, u64)]) -> Vec<(i64, u64)> {
    let order = |e: &(i64, u64)| (e.0, e.1 >> 1);
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if order(&b[j]) < order(&a[i]) {
            out.push(b[j]);
            j += 1;
        } else {
            out.push(a[i]);
            i += 1;
        }
    }
    out.extend_from_slice(&a[i..]);
    out.extend_from_slice(&b[j..]);
    out
}

/// Overwrites `out` from index `at` with (t, place) events.
fn write_places(out: &mut EventBatch, at: usize, events: &[(i64, u64)], key: KeyCodec) {
    for (i, &(t, place)) in events.iter().enumerate() {
        let (x, y, on) = key.unplace(place);
        out.t[at + i] = t;
        out.x[at + i] = x as u16;
        out.y[at + i] = y as u16;
        out.p[at + i] = on;
    }
}

/// Appends (t, place) events to `out`.
fn push_places(out: &mut EventBatch, events: &[(i64, u64)], key: KeyCodec) {
    for &(t, place) in events {
        let (x, y, on) = key.unplace(place);
        out.t.push(t);
        out.x.push(x as u16);
        out.y.push(y as u16);
        out.p.push(on);
    }
}

/// Splits `v` into `n` consecutive chunks of `chunk` elements (the last may be shorter); an empty
/// `v` gives `n` empty slices.
fn split<T>(v: &mut [T], chunk: usize, n: usize) -> Vec<&mut [T]> {
    if v.is_empty() {
        return (0..n).map(|_| <&mut [T]>::default()).collect();
    }
    v.chunks_mut(chunk).collect()
}

fn split_ref<T>(v: &[T], chunk: usize, n: usize) -> Vec<&[T]> {
    if v.is_empty() {
        return vec![&[]; n];
    }
    v.chunks(chunk).collect()
}

/// The slow path of the ideal model for one pixel whose brightness went from `l0` to `l1` and
/// passed at least one threshold: emits each crossing at its interpolated fraction of the interval
/// and returns the new reference, moved by exactly n thresholds. This is [`pixel::step`] without
/// refractory, leak or noise, written out for speed (one division per pixel, not per event).
#[inline(never)]
fn ideal_crossings(l0: f32, l1: f32, reference: f32, ton: f32, toff: f32, mut emit: impl FnMut(f64, bool)) -> f32 {
    let (l0, l1, r) = (l0 as f64, l1 as f64, reference as f64);
    let inv = 1.0 / (l1 - l0);
    let (theta, on) = if l1 > r {
        (ton as f64, true)
    } else {
        (-(toff as f64), false)
    };
    // (l1 − r)/θ ≥ 0 here, so the cast truncates like floor (and avoids a libm call).
    let n = ((l1 - r) / theta).max(0.0) as u64;
    for k in 1..=n {
        let level = r + k as f64 * theta;
        let s = if inv.is_finite() {
            ((level - l0) * inv).clamp(0.0, 1.0)
        } else {
            1.0
        };
        emit(s, on);
    }
    (r + n as f64 * theta) as f32
}

/// A per-channel constant laid out per column, for each row of the CFA tile, so row loops read it
/// as a plain slice (and vectorise).
struct ChannelTable {
    rows: Vec<Vec<f32>>,
}

impl ChannelTable {
    fn new(sensor: &Sensor, value: impl Fn(Channel) -> f32) -> ChannelTable {
        ChannelTable {
            rows: (0..sensor.cfa.tile_height())
                .map(|y| (0..sensor.width).map(|x| value(sensor.channel_at(x, y))).collect())
                .collect(),
        }
    }

    #[inline]
    fn row(&self, y: usize) -> &[f32] {
        &self.rows[y % self.rows.len()]
    }
}

/// Nominal thresholds of every column (the ideal model has no per-pixel mismatch).
struct ThetaRows {
    on: ChannelTable,
    off: ChannelTable,
}

impl ThetaRows {
    fn new(sensor: &Sensor, channels: &[ChannelModel; 4]) -> ThetaRows {
        ThetaRows {
            on: ChannelTable::new(sensor, |c| channels[c.index()].theta_on),
            off: ChannelTable::new(sensor, |c| channels[c.index()].theta_off),
        }
    }

    #[inline]
    fn on(&self, y: usize) -> &[f32] {
        self.on.row(y)
    }

    #[inline]
    fn off(&self, y: usize) -> &[f32] {
        self.off.row(y)
    }
}

/// A horizontal band of the pixel array: rows y0.. with their state.
struct Band<'a> {
    y0: usize,
    reference: &'a mut [f32],
    signal: &'a mut [f32],
    theta_on: &'a [f32],
    theta_off: &'a [f32],
    leak: &'a [f32],
    blind_until: &'a mut [f64],
}

impl Band<'_> {
    /// Processes the band's rows; uses AVX2 when the CPU has it (identical results).
    #[allow(clippy::too_many_arguments)]
    fn run(
        self,
        ctx: &IntervalCtx<'_>,
        photo: &Photocurrent,
        channels: &[ChannelModel; 4],
        hot: &[u32],
        eps: f32,
        key: KeyCodec,
        general: bool,
        width: usize,
        keys: &mut Vec<u64>,
    ) {
        // The ideal and general kernels are separate instances, so each hot loop is compiled alone.
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2, checked just above.
                unsafe {
                    if general {
                        self.run_avx2::<true>(ctx, photo, channels, hot, eps, key, width, keys)
                    } else {
                        self.run_avx2::<false>(ctx, photo, channels, hot, eps, key, width, keys)
                    }
                };
                return;
            }
        }
        if general {
            self.run_portable::<true>(ctx, photo, channels, hot, eps, key, width, keys);
        } else {
            self.run_portable::<false>(ctx, photo, channels, hot, eps, key, width, keys);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn run_avx2<const GENERAL: bool>(
        self,
        ctx: &IntervalCtx<'_>,
        photo: &Photocurrent,
        channels: &[ChannelModel; 4],
        hot: &[u32],
        eps: f32,
        key: KeyCodec,
        width: usize,
        keys: &mut Vec<u64>,
    ) {
        self.run_portable::<GENERAL>(ctx, photo, channels, hot, eps, key, width, keys);
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn run_portable<const GENERAL: bool>(
        self,
        ctx: &IntervalCtx<'_>,
        photo: &Photocurrent,
        channels: &[ChannelModel; 4],
        hot: &[u32],
        eps: f32,
        key: KeyCodec,
        width: usize,
        keys: &mut Vec<u64>,
    ) {
        let n_rows = self.reference.len() / width;
        let mut current = vec![0.0f32; width];
        let mut bright = vec![0.0f32; width];
        let mut noise: Vec<NoiseReset> = Vec::new();
        let mut sig_row = vec![0.0f32; width];
        let mut drop_row = vec![0.0f32; width];
        let mut flag_row = vec![0u8; width];
        let any_shot = channels.iter().any(|m| m.shot_hz > 0.0);
        let iv = ctx.iv;
        let base = ctx.base_us;
        let emit = |keys: &mut Vec<u64>, x: usize, y: usize, s: f64, on: bool| {
            let rel = (iv.time_us(s) - base).max(0) as u64;
            keys.push(key.encode(rel, x, y, on));
        };
        for r in 0..n_rows {
            let y = self.y0 + r;
            photo.row(ctx.pixels, y, &mut current);
            for (b, &i) in bright.iter_mut().zip(&current) {
                *b = fastmath::ln(i + eps);
            }
            let chans = photo.channels(y);
            let keys_at_row_start = keys.len();
            let off = r * width;
            let reference = &mut self.reference[off..off + width];
            let signal = &mut self.signal[off..off + width];
            if !GENERAL {
                // Ideal model: a vectorised test of 16 pixels at a time; only pixels that cross a
                // threshold take the slow path.
                let th = ctx.theta_rows;
                let (ton, toff) = (th.on(y), th.off(y));
                const CHUNK: usize = 16;
                let mut c0 = 0;
                while c0 < width {
                    let c1 = (c0 + CHUNK).min(width);
                    let any = if c1 - c0 == CHUNK {
                        let b: &[f32; CHUNK] = bright[c0..c1].try_into().unwrap();
                        let r: &[f32; CHUNK] = reference[c0..c1].try_into().unwrap();
                        let on: &[f32; CHUNK] = ton[c0..c1].try_into().unwrap();
                        let off: &[f32; CHUNK] = toff[c0..c1].try_into().unwrap();
                        let mut acc = 0u32;
                        for j in 0..CHUNK {
                            let d = b[j] - r[j];
                            acc |= ((d >= on[j]) as u32) | ((d <= -off[j]) as u32);
                        }
                        acc != 0
                    } else {
                        true
                    };
                    if any {
                        for x in c0..c1 {
                            let d = bright[x] - reference[x];
                            if d >= ton[x] || d <= -toff[x] {
                                reference[x] =
                                    ideal_crossings(signal[x], bright[x], reference[x], ton[x], toff[x], |s, on| {
                                        emit(keys, x, y, s, on)
                                    });
                            }
                        }
                    }
                    c0 = c1;
                }
                signal.copy_from_slice(&bright);
                continue;
            }
            // General model, in passes over the row: the vectorisable arithmetic first, then the
            // slow path for the pixels that fire, are blind or have a shot-noise candidate.
            let sig = &mut sig_row[..width];
            if ctx.lowpass {
                // First-order photoreceptor low-pass whose cutoff scales with photocurrent:
                // a = 1 − exp(−2π f_c (I + 0.07)/1.07 · dt).
                let k = ctx.cutoff_rows.row(y);
                let dt = ctx.dt_s as f32;
                for x in 0..width {
                    let a = 1.0 - fastmath::exp(-k[x] * dt * (current[x] + 0.07) * (1.0 / 1.07));
                    sig[x] = signal[x] + a * (bright[x] - signal[x]);
                }
            } else {
                sig.copy_from_slice(&bright);
            }
            let th_on = &self.theta_on[off..off + width];
            let th_off = &self.theta_off[off..off + width];
            let drop = &mut drop_row[..width];
            if self.leak.is_empty() {
                drop.fill(0.0);
            } else {
                let dt = ctx.dt_s as f32;
                for (d, &l) in drop.iter_mut().zip(&self.leak[off..off + width]) {
                    *d = l * dt;
                }
            }
            let flag = &mut flag_row[..width];
            for x in 0..width {
                let d1 = sig[x] - (reference[x] - drop[x]);
                flag[x] = ((d1 >= th_on[x]) | (d1 <= -th_off[x])) as u8;
            }
            if !self.blind_until.is_empty() {
                for (f, &b) in flag.iter_mut().zip(&self.blind_until[off..off + width]) {
                    *f |= (b > iv.t0_us) as u8;
                }
            }
            if any_shot {
                for x in 0..width {
                    let ci = chans[x] as usize;
                    let h = rng::draw(ctx.shot_stream, (y * width + x) as u64, 0);
                    flag[x] |= ((h >= ctx.shot_threshold[ci]) as u8) << 1;
                }
            }
            for x in 0..width {
                if flag[x] == 0 {
                    reference[x] -= drop[x];
                    continue;
                }
                let ci = chans[x] as usize;
                let m = &channels[ci];
                let pix = y * width + x;
                let i = off + x;
                noise.clear();
                if flag[x] & 2 != 0 {
                    let u = rng::unit(rng::draw(ctx.shot_stream, pix as u64, 0));
                    let k = rng::poisson_inverse(ctx.shot_lambda[ci], u);
                    // Thinning: the dark rate falls linearly to a quarter at full scale.
                    let keep = 1.0 - 0.75 * (current[x] as f64).clamp(0.0, 1.0);
                    for j in 0..k as u64 {
                        let s = rng::unit(rng::draw(ctx.shot_detail, pix as u64, 2 * j));
                        let h2 = rng::draw(ctx.shot_detail, pix as u64, 2 * j + 1);
                        if rng::unit(h2) < keep {
                            noise.push(NoiseReset { s, on: h2 & 1 == 1 });
                        }
                    }
                    noise.sort_by(|a, b| a.s.total_cmp(&b.s));
                }
                let model = PixelModel {
                    theta_on: th_on[x] as f64,
                    theta_off: th_off[x] as f64,
                    leak_drop: drop[x] as f64,
                    refractory_frac: m.refractory_s / ctx.dt_s,
                };
                let mut st = PixelState {
                    reference: reference[x] as f64,
                    blind_until_us: if self.blind_until.is_empty() {
                        f64::NEG_INFINITY
                    } else {
                        self.blind_until[i]
                    },
                };
                pixel::step(
                    signal[x] as f64,
                    sig[x] as f64,
                    &model,
                    &iv,
                    &noise,
                    &mut st,
                    |s, on| emit(keys, x, y, s, on),
                );
                reference[x] = st.reference as f32;
                if !self.blind_until.is_empty() {
                    self.blind_until[i] = st.blind_until_us;
                }
            }
            signal.copy_from_slice(sig);
            // Hot pixels of this row: extra ON events, Poisson in time, independent of the signal.
            let row_lo = (y * width) as u32;
            let first = hot.partition_point(|&p| p < row_lo);
            let row_start = keys_at_row_start;
            let mut any_hot = false;
            for &p in hot[first..].iter().take_while(|&&p| p < row_lo + width as u32) {
                let pix = p as usize;
                let lambda = channels[chans[pix % width] as usize].hot_hz * ctx.dt_s;
                let k = rng::poisson_inverse(lambda, rng::unit(rng::draw(ctx.hot_stream, p as u64, 0)));
                for j in 0..k as u64 {
                    let s = rng::unit(rng::draw(ctx.hot_stream, p as u64, j + 1));
                    emit(keys, pix % width, y, s, true);
                    any_hot = true;
                }
            }
            if any_hot {
                // Restore the row's x order; the stable sort keeps each pixel's events in time order.
                keys[row_start..].sort_by_key(|&k| key.place(k));
            }
        }
    }
}

#[cfg(test)]
mod tests;
