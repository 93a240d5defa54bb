//! The general row kernel: every non-ideality (threshold mismatch, photoreceptor low-pass, leak,
//! refractory period, shot noise, hot pixels). The vectorisable arithmetic runs in passes over the
//! row; the pixels that fire, are blind or have a shot-noise candidate then take
//! [`pixel::step`].

use super::{BandBuffers, IntervalCtx, PixelRows};
use crate::simulate::fastmath;
use crate::simulate::order::KeyCodec;
use crate::simulate::pixel::{self, NoiseReset, PixelModel, PixelState};
use crate::simulate::rng;
use crate::simulate::EventCounts;

/// Processes row `y` (its state in `st`), filing its events into `out`.
#[inline(always)]
pub(super) fn row(ctx: &IntervalCtx<'_>, y: usize, st: &mut PixelRows<'_>, out: &mut BandBuffers) {
    let (photo, channels, key, width) = (ctx.photo, ctx.channels, ctx.key, ctx.width);
    let BandBuffers {
        slices,
        counts,
        scratch,
    } = out;
    let keys = &mut scratch.row_keys;
    keys.clear();
    let current = &mut scratch.current[..width];
    let bright = &mut scratch.bright[..width];
    photo.row(ctx.pixels, y, current);
    for (b, &i) in bright.iter_mut().zip(current.iter()) {
        *b = fastmath::ln(i + ctx.eps);
    }
    let chans = photo.channels(y);
    let (iv, base) = (ctx.iv, ctx.base_us);
    let emit = |keys: &mut Vec<u64>, x: usize, s: f64, on: bool, label: u8| {
        let rel = (iv.time_us(s) - base).max(0) as u64;
        keys.push(key.encode_labelled(rel, x, y, on, label));
    };
    let reference = &mut *st.reference;
    let signal = &mut *st.signal;
    let sig = &mut scratch.sig[..width];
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
        sig.copy_from_slice(bright);
    }
    let (th_on, th_off) = (st.theta_on, st.theta_off);
    let drop = &mut scratch.drop[..width];
    if st.leak.is_empty() {
        drop.fill(0.0);
    } else {
        let dt = ctx.dt_s as f32;
        for (d, &l) in drop.iter_mut().zip(st.leak) {
            *d = l * dt;
        }
    }
    // The exact test of `pixel::step` at the frame, in f64 like the reference (see `pixel`).
    let flag = &mut scratch.flag[..width];
    for x in 0..width {
        let d1 = sig[x] as f64 - (reference[x] - drop[x] as f64);
        flag[x] = ((d1 >= th_on[x] as f64) | (d1 <= -(th_off[x] as f64))) as u8;
    }
    if !st.blind_until.is_empty() {
        for (f, &b) in flag.iter_mut().zip(st.blind_until.iter()) {
            *f |= (b > iv.t0_us) as u8;
        }
    }
    if channels.iter().any(|m| m.shot_hz > 0.0) {
        for x in 0..width {
            let ci = chans[x] as usize;
            let h = rng::draw(ctx.shot_stream, (y * width + x) as u64, 0);
            flag[x] |= ((h >= ctx.shot_threshold[ci]) as u8) << 1;
        }
    }
    let noise = &mut scratch.noise;
    for x in 0..width {
        if flag[x] == 0 {
            reference[x] -= drop[x] as f64;
            continue;
        }
        let ci = chans[x] as usize;
        let m = &channels[ci];
        let pix = y * width + x;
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
        let mut state = PixelState {
            reference: reference[x],
            blind_until_us: if st.blind_until.is_empty() {
                f64::NEG_INFINITY
            } else {
                st.blind_until[x]
            },
        };
        pixel::step(
            signal[x] as f64,
            sig[x] as f64,
            &model,
            &iv,
            noise,
            &mut state,
            |s, on, label| {
                emit(keys, x, s, on, label);
                count(counts, ci, on);
            },
        );
        reference[x] = state.reference;
        if !st.blind_until.is_empty() {
            st.blind_until[x] = state.blind_until_us;
        }
    }
    signal.copy_from_slice(sig);
    // Hot pixels of this row: extra ON events, Poisson in time, independent of the signal.
    let row_lo = (y * width) as u32;
    let first = ctx.hot.partition_point(|&p| p < row_lo);
    let mut any_hot = false;
    for &p in ctx.hot[first..].iter().take_while(|&&p| p < row_lo + width as u32) {
        let x = p as usize % width;
        let ci = chans[x] as usize;
        let lambda = channels[ci].hot_hz * ctx.dt_s;
        let k = rng::poisson_inverse(lambda, rng::unit(rng::draw(ctx.hot_stream, p as u64, 0)));
        for j in 0..k as u64 {
            let s = rng::unit(rng::draw(ctx.hot_stream, p as u64, j + 1));
            emit(keys, x, s, true, pixel::HOT);
            count(counts, ci, true);
            any_hot = true;
        }
    }
    if any_hot {
        // Restore the row's x order; the stable sort keeps each pixel's events in time order.
        // Labels do not take part: the order is the one without them.
        keys.sort_by_key(|&k| key.unlabelled(key.place(k)));
    }
    file_row(slices, keys, key, ctx.slice_shift);
}

/// Files a row's keys (in x order) into the band's time slices, keeping their order in each.
#[inline(always)]
fn file_row(slices: &mut [Vec<u64>], row_keys: &[u64], key: KeyCodec, shift: u32) {
    for &k in row_keys {
        slices[(key.time(k) >> shift) as usize].push(k);
    }
}

/// Adds one event of polarity `on` in channel `ci` to a count.
#[inline(always)]
fn count(counts: &mut EventCounts, ci: usize, on: bool) {
    if on {
        counts.on[ci] += 1;
    } else {
        counts.off[ci] += 1;
    }
}
