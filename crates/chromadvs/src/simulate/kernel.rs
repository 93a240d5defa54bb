//! The per-row pixel kernels: for one band of rows and one frame interval, turn the new frame into
//! photocurrents and brightness, test every pixel against its thresholds, and run the slow path
//! ([`super::pixel::step`] or its ideal special case) for the pixels that fire. Two instances: the
//! ideal model (the paper's Eq. (1) only) and the general one with every non-ideality.

use super::fastmath;
use super::order::KeyCodec;
use super::photocurrent::Photocurrent;
use super::pixel::{self, Interval, NoiseReset, PixelModel, PixelState};
use super::rng;
use crate::frames::Pixels;
use crate::sensor::{Channel, Sensor};

/// The instruction set the kernel is compiled for. Every choice gives identical results: Rust never
/// fuses multiply-adds on its own, and the kernels have no floating-point reductions, so only the
/// vector width changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Isa {
    Portable,
    Avx2,
    Avx512,
}

impl Isa {
    /// The widest instruction set this CPU supports.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx512f") && has!("avx512bw") && has!("avx512dq") && has!("avx512vl") {
                return Isa::Avx512;
            }
            if has!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }

    /// The instruction sets this CPU supports, narrowest first.
    #[cfg(test)]
    pub fn supported() -> Vec<Isa> {
        [Isa::Portable, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|&i| i <= Isa::detect())
            .collect()
    }
}

/// Per-channel constants of the pixel model.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ChannelModel {
    /// Nominal ON threshold, log units.
    pub theta_on: f32,
    /// Nominal OFF threshold, log units.
    pub theta_off: f32,
    /// Refractory period, s.
    pub refractory_s: f64,
    /// Photoreceptor cutoff at full scale, Hz (0 = none).
    pub cutoff_hz: f64,
    /// Shot-noise rate in the dark, Hz.
    pub shot_hz: f64,
    /// Event rate of a hot pixel, Hz (0 when the channel has no hot pixels).
    pub hot_hz: f64,
}

/// Everything one band needs about the current interval.
pub(super) struct IntervalCtx<'a> {
    /// Start and length of the interval, µs.
    pub iv: Interval,
    /// Length of the interval, s.
    pub dt_s: f64,
    /// floor(start), µs: event times are packed relative to it.
    pub base_us: i64,
    /// The frame closing the interval.
    pub pixels: &'a Pixels,
    /// exp(−λ_max)·2⁶⁴ per channel: a shot-noise candidate exists when the pixel's draw is ≥ this.
    pub shot_threshold: [u64; 4],
    /// Expected shot-noise candidates per pixel in this interval, per channel (λ_max).
    pub shot_lambda: [f64; 4],
    /// Random streams of this frame: shot candidates, their times and polarities, hot-pixel events.
    pub shot_stream: u64,
    pub shot_detail: u64,
    pub hot_stream: u64,
    /// Nominal thresholds per column (ideal kernel).
    pub theta_rows: &'a ThetaRows,
    /// 2π · cutoff_hz per column (a huge value where a channel has no low-pass, so a = 1).
    pub cutoff_rows: &'a ChannelTable,
    /// Some channel has a photoreceptor low-pass.
    pub lowpass: bool,
    /// Input pixels to photocurrent, and the channel of every column.
    pub photo: &'a Photocurrent,
    /// Per-channel model constants, indexed by channel.
    pub channels: &'a [ChannelModel; 4],
    /// Indices of the hot pixels, increasing.
    pub hot: &'a [u32],
    /// ε of L = ln(I + ε).
    pub eps: f32,
    /// Event key packing.
    pub key: KeyCodec,
    /// Sensor width, pixels.
    pub width: usize,
    /// Run the general kernel (some non-ideality is on).
    pub general: bool,
    /// Instruction set of the kernel.
    pub isa: Isa,
}

/// The slow path of the ideal model for one pixel whose brightness went from `l0` to `l1` and
/// passed at least one threshold: emits each crossing at its interpolated fraction of the interval
/// and returns the new reference, moved by exactly n thresholds. This is [`pixel::step`] without
/// refractory, leak or noise, written out for speed (one division per pixel, not per event).
#[inline(never)]
pub(super) fn ideal_crossings(
    l0: f32,
    l1: f32,
    reference: f32,
    ton: f32,
    toff: f32,
    mut emit: impl FnMut(f64, bool),
) -> f32 {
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
pub(super) struct ChannelTable {
    rows: Vec<Vec<f32>>,
}

impl ChannelTable {
    pub fn new(sensor: &Sensor, value: impl Fn(Channel) -> f32) -> ChannelTable {
        ChannelTable {
            rows: (0..sensor.cfa.tile_height())
                .map(|y| (0..sensor.width).map(|x| value(sensor.channel_at(x, y))).collect())
                .collect(),
        }
    }

    #[inline]
    pub fn row(&self, y: usize) -> &[f32] {
        &self.rows[y % self.rows.len()]
    }
}

/// Nominal thresholds of every column (the ideal model has no per-pixel mismatch).
pub(super) struct ThetaRows {
    on: ChannelTable,
    off: ChannelTable,
}

impl ThetaRows {
    pub fn new(sensor: &Sensor, channels: &[ChannelModel; 4]) -> ThetaRows {
        ThetaRows {
            on: ChannelTable::new(sensor, |c| channels[c.index()].theta_on),
            off: ChannelTable::new(sensor, |c| channels[c.index()].theta_off),
        }
    }

    #[inline]
    pub fn on(&self, y: usize) -> &[f32] {
        self.on.row(y)
    }

    #[inline]
    pub fn off(&self, y: usize) -> &[f32] {
        self.off.row(y)
    }
}

/// A horizontal band of the pixel array: rows y0.. with their state.
pub(super) struct Band<'a> {
    pub y0: usize,
    pub reference: &'a mut [f32],
    pub signal: &'a mut [f32],
    pub theta_on: &'a [f32],
    pub theta_off: &'a [f32],
    pub leak: &'a [f32],
    pub blind_until: &'a mut [f64],
}

impl Band<'_> {
    /// Processes the band's rows, appending their events to `keys` in (y, x) order; uses AVX2 when
    /// the CPU has it (identical results: Rust never fuses multiply-adds on its own).
    pub fn run(self, ctx: &IntervalCtx<'_>, keys: &mut Vec<u64>) {
        // The ideal and general kernels are separate instances, so each hot loop is compiled alone.
        match (ctx.isa, ctx.general) {
            // SAFETY: `Isa::detect` chose these only where the CPU supports them.
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx512, true) => unsafe { self.run_avx512::<true>(ctx, keys) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx512, false) => unsafe { self.run_avx512::<false>(ctx, keys) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, true) => unsafe { self.run_avx2::<true>(ctx, keys) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, false) => unsafe { self.run_avx2::<false>(ctx, keys) },
            (_, true) => self.run_portable::<true>(ctx, keys),
            (_, false) => self.run_portable::<false>(ctx, keys),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl")]
    unsafe fn run_avx512<const GENERAL: bool>(self, ctx: &IntervalCtx<'_>, keys: &mut Vec<u64>) {
        self.run_portable::<GENERAL>(ctx, keys);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2<const GENERAL: bool>(self, ctx: &IntervalCtx<'_>, keys: &mut Vec<u64>) {
        self.run_portable::<GENERAL>(ctx, keys);
    }

    #[inline(always)]
    fn run_portable<const GENERAL: bool>(self, ctx: &IntervalCtx<'_>, keys: &mut Vec<u64>) {
        let (photo, channels, hot, eps, key, width) = (ctx.photo, ctx.channels, ctx.hot, ctx.eps, ctx.key, ctx.width);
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
