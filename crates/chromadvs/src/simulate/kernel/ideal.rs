//! The ideal row kernel: the paper's Eq. (1) with no non-ideality, written for speed in passes
//! over a row, so that the per-pixel work vectorises and the per-event work has almost no
//! unpredictable branches:
//!
//! 1. the photocurrent plus ε, v = I + ε, of every pixel (vectorised);
//! 2. a pre-test in the linear domain, v ≥ e^r·e^θ_ON or v ≤ e^r·e^−θ_OFF with a small safety
//!    margin, so the logarithm is taken only where a pixel may fire (the scene's pixels mostly do
//!    not); the flags are packed 64 to a word, whose set bits give the candidates' columns;
//! 3. the candidates' state gathered into short arrays, and L = ln v at both frames;
//! 4. for each candidate, vectorised over them: the number of crossings n, exactly
//!    floor(|L − ref|/θ) (see [`pixel::whole_thresholds`]), the new reference, moved by exactly n
//!    thresholds in f64, and the time of the first crossing (a candidate that does not reach a
//!    threshold gets n = 0 and is left as it was);
//! 5. each crossing written as a sort key; almost every candidate crosses once, and the further
//!    crossings of the others are timed here.
//!
//! The candidates of a row sit at scattered columns of the pixel state, which the hardware
//! prefetcher cannot foresee and which is too large to stay in cache from frame to frame, so the
//! next row's state is prefetched while a row is processed.
//!
//! The margin makes the pre-test a superset of the exact test, so the events are exactly those of
//! the log-domain model (the tests compare the two kernels and the model).

use super::{BandBuffers, IntervalCtx};
use crate::simulate::fastmath;
use crate::simulate::pixel::{self, Interval};

/// Relative safety margin of the pre-test, 10⁻⁴ (log units): far above the few-ulp errors of
/// `ln`, `exp` and the f32 products (about 10⁻⁶ for |L| < 20), so no firing pixel is missed, and
/// small enough that almost no pixel is a false candidate.
pub(in crate::simulate) const PRETEST_MARGIN: f64 = 1e-4;

/// e^r for the pre-test, or 0 (every test passes, so the pixel always takes the exact path) where
/// e^r would leave f32's comfortable range.
#[inline(always)]
pub(in crate::simulate) fn exp_for_pretest(r: f32) -> f32 {
    let e = fastmath::exp(r);
    if (-80.0..=80.0).contains(&r) {
        e
    } else {
        0.0
    }
}

/// One row of the ideal kernel's pixel state.
pub(super) struct RowState<'a> {
    /// Memorised reference brightness, log units (f64: see [`pixel`]).
    pub reference: &'a mut [f64],
    /// e^reference (see [`exp_for_pretest`]).
    pub exp_reference: &'a mut [f32],
    /// I + ε at the previous frame.
    pub linear: &'a mut [f32],
}

/// The next row's state, which a row's candidates read at scattered columns, to prefetch.
pub(super) struct NextRow<'a> {
    pub reference: &'a [f64],
    pub linear: &'a [f32],
    pub exp_reference: &'a [f32],
}

/// The ideal kernel's per-candidate working arrays (structure of arrays, so the per-candidate
/// arithmetic vectorises), each as long as the sensor width.
#[derive(Default)]
pub(super) struct Candidates {
    /// Bit j of word i set where pixel 64·i + j may fire.
    masks: Vec<u64>,
    /// Columns of the candidates.
    x: Vec<u32>,
    /// Brightness at the previous and the current frame, log units.
    l0: Vec<f32>,
    l1: Vec<f32>,
    /// Reference before and after the interval, log units.
    reference: Vec<f64>,
    new_reference: Vec<f64>,
    /// Nominal ON and OFF thresholds of the candidate's channel, log units.
    theta_on: Vec<f32>,
    theta_off: Vec<f32>,
    /// e^(new reference) (see [`exp_for_pretest`]).
    exp_reference: Vec<f32>,
    /// Signed threshold: +θ_ON or −θ_OFF, log units.
    theta: Vec<f64>,
    /// 1 / (L1 − L0); not finite when the brightness did not change.
    inv: Vec<f64>,
    /// Number of crossings.
    n: Vec<u64>,
    /// Time of the first crossing relative to the interval's base, µs.
    first_us: Vec<u64>,
}

impl Candidates {
    pub fn fit(&mut self, width: usize) {
        for v in [
            &mut self.l0,
            &mut self.l1,
            &mut self.theta_on,
            &mut self.theta_off,
            &mut self.exp_reference,
        ] {
            v.resize(width, 0.0);
        }
        self.x.resize(width, 0);
        self.reference.resize(width, 0.0);
        self.new_reference.resize(width, 0.0);
        self.theta.resize(width, 0.0);
        self.inv.resize(width, 0.0);
        self.n.resize(width, 0);
        self.first_us.resize(width, 0);
    }
}

/// Time of the crossing of `level` by a brightness going linearly from `l0` to `l1` over the
/// interval (`inv` = 1/(l1 − l0)), relative to `base_us`, µs: the interval's
/// [`Interval::time_us`], written without casts so that it vectorises. A level reached exactly at
/// the frame is timed at the frame (x · (1/x) need not be exactly 1). Frame times are within
/// ±[`crate::simulate::MAX_FRAME_TIME_S`], so every value here is below 2⁵² µs in magnitude, where
/// each step is exact.
#[inline(always)]
fn crossing_us(level: f64, l0: f64, l1: f64, inv: f64, iv: Interval, base_us: f64) -> u64 {
    let s = if level == l1 || !inv.is_finite() {
        1.0
    } else {
        ((level - l0) * inv).clamp(0.0, 1.0)
    };
    let t = fastmath::round_half_away(iv.t0_us + s * iv.dt_us);
    fastmath::integral_to_u64((t - base_us).max(0.0))
}

/// Processes row `y` (its state in `st`), filing its events into `out`. `next` is the next row's
/// reference, I + ε and e^reference, prefetched meanwhile (its candidates read them at scattered
/// columns, which the hardware prefetcher does not foresee).
#[inline(always)]
pub(super) fn row(ctx: &IntervalCtx<'_>, y: usize, st: RowState<'_>, next: Option<NextRow<'_>>, out: &mut BandBuffers) {
    let w = ctx.width;
    let BandBuffers {
        slices,
        counts,
        scratch,
    } = out;
    let (reference, exp_reference, linear) = (&mut st.reference[..w], &mut st.exp_reference[..w], &mut st.linear[..w]);

    // 1. v = I + ε.
    let current = &mut scratch.current[..w];
    ctx.photo.row_plus(ctx.pixels, y, current, ctx.eps);

    // 2. Pre-test, 64 pixels to a mask word, then the candidates' columns.
    let th = ctx.theta_rows;
    let (kon, koff) = (&th.pretest_on.row(y)[..w], &th.pretest_off.row(y)[..w]);
    let c = &mut scratch.candidates;
    c.masks.clear();
    for x0 in (0..w).step_by(64) {
        let x1 = (x0 + 64).min(w);
        let (v, e, kon, koff) = (&current[x0..x1], &exp_reference[x0..x1], &kon[x0..x1], &koff[x0..x1]);
        if let Some(next) = &next {
            prefetch(&next.reference[x0..x1]);
            prefetch(&next.linear[x0..x1]);
            prefetch(&next.exp_reference[x0..x1]);
        }
        let mask = match (v.try_into(), e.try_into(), kon.try_into(), koff.try_into()) {
            // SAFETY: `Isa::detect` chose AVX-512 only where the CPU has it.
            #[cfg(target_arch = "x86_64")]
            (Ok(v), Ok(e), Ok(kon), Ok(koff)) if ctx.isa == super::Isa::Avx512 => unsafe {
                pretest_word_avx512(v, e, kon, koff)
            },
            _ => pretest_word(v, e, kon, koff),
        };
        c.masks.push(mask);
    }
    let n_cand = set_bits(&c.masks, &mut c.x);
    let cand = &c.x[..n_cand];

    // 3. Gather the candidates' state; their brightness at the previous and the current frame.
    let (ton, toff) = (&th.on.row(y)[..w], &th.off.row(y)[..w]);
    let (l0s, l1s) = (&mut c.l0[..n_cand], &mut c.l1[..n_cand]);
    let refs = &mut c.reference[..n_cand];
    let (cton, ctoff) = (&mut c.theta_on[..n_cand], &mut c.theta_off[..n_cand]);
    for (i, &x) in cand.iter().enumerate() {
        let x = x as usize;
        l0s[i] = linear[x];
        l1s[i] = current[x];
        refs[i] = reference[x];
        cton[i] = ton[x];
        ctoff[i] = toff[x];
    }
    for l in l0s.iter_mut() {
        *l = fastmath::ln(*l);
    }
    for l in l1s.iter_mut() {
        *l = fastmath::ln(*l);
    }

    // 4. Each candidate's number of crossings n = floor((l1 − r)/θ), exactly, its new reference
    // (moved by exactly n thresholds) and first crossing time, without branches or casts (so this
    // vectorises). (l1 − r)/θ ≥ 0 for a pixel that fires; for a candidate that does not fire it
    // is in (−1, 1), and n = 0.
    let (iv, base) = (ctx.iv, ctx.base_us as f64);
    let (thetas, invs) = (&mut c.theta[..n_cand], &mut c.inv[..n_cand]);
    let (ns, firsts) = (&mut c.n[..n_cand], &mut c.first_us[..n_cand]);
    let (new_refs, new_exp) = (&mut c.new_reference[..n_cand], &mut c.exp_reference[..n_cand]);
    for i in 0..n_cand {
        let (l0, l1, r) = (l0s[i] as f64, l1s[i] as f64, refs[i]);
        let theta = if l1 > r { cton[i] as f64 } else { -(ctoff[i] as f64) };
        let n = pixel::whole_thresholds(l1 - r, theta);
        let r1 = r + n * theta;
        let inv = 1.0 / (l1 - l0);
        new_refs[i] = r1;
        new_exp[i] = exp_for_pretest(r1 as f32);
        thetas[i] = theta;
        invs[i] = inv;
        ns[i] = fastmath::integral_to_u64(n);
        firsts[i] = crossing_us(r + theta, l0, l1, inv, iv, base);
    }
    for i in 0..n_cand {
        let x = cand[i] as usize;
        reference[x] = new_refs[i];
        exp_reference[x] = new_exp[i];
    }

    // 5. Every crossing at its own interpolated time: the k-th is where L reaches r + k·θ. Most
    // candidates cross once; the further crossings of the others are timed here.
    let (key, shift) = (ctx.key, ctx.slice_shift);
    let chans = ctx.photo.channels(y);
    let mut tally = [0u64; 8]; // events per (channel, polarity), index 2·channel + on
    for i in 0..n_cand {
        let n = ns[i];
        if n == 0 {
            continue; // a false candidate of the pre-test, or one just short of a threshold
        }
        let x = cand[i] as usize;
        let on = thetas[i] > 0.0;
        tally[2 * chans[x] as usize + on as usize] += n;
        let first = firsts[i];
        slices[(first >> shift) as usize].push(key.encode(first, x, y, on));
        if n > 1 {
            let (l0, l1, r, theta) = (l0s[i] as f64, l1s[i] as f64, refs[i], thetas[i]);
            for k in 2..=n {
                let rel = crossing_us(r + k as f64 * theta, l0, l1, invs[i], iv, base);
                slices[(rel >> shift) as usize].push(key.encode(rel, x, y, on));
            }
        }
    }
    for c in 0..4 {
        counts.off[c] += tally[2 * c];
        counts.on[c] += tally[2 * c + 1];
    }
    linear.copy_from_slice(current);
}

/// The pre-test of up to 64 pixels: bit j set where v_j ≥ e_j·kon_j or v_j ≤ e_j·koff_j.
#[inline(always)]
fn pretest_word(v: &[f32], e: &[f32], kon: &[f32], koff: &[f32]) -> u64 {
    let mut mask = 0u64;
    for j in 0..v.len() {
        let fire = (v[j] >= e[j] * kon[j]) | (v[j] <= e[j] * koff[j]);
        mask |= (fire as u64) << j;
    }
    mask
}

/// [`pretest_word`] of 64 pixels with AVX-512 comparisons, which give the mask bits directly (the
/// compiler builds the portable loop's mask with shifts instead). The same products and ordered
/// comparisons, so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn pretest_word_avx512(v: &[f32; 64], e: &[f32; 64], kon: &[f32; 64], koff: &[f32; 64]) -> u64 {
    use std::arch::x86_64::*;
    let mut mask = 0u64;
    for q in 0..4 {
        let o = 16 * q;
        // SAFETY: o + 16 ≤ 64, inside every array.
        let (v, e, kon, koff) = unsafe {
            (
                _mm512_loadu_ps(v.as_ptr().add(o)),
                _mm512_loadu_ps(e.as_ptr().add(o)),
                _mm512_loadu_ps(kon.as_ptr().add(o)),
                _mm512_loadu_ps(koff.as_ptr().add(o)),
            )
        };
        let on = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(v, _mm512_mul_ps(e, kon));
        let off = _mm512_cmp_ps_mask::<_CMP_LE_OQ>(v, _mm512_mul_ps(e, koff));
        mask |= ((on | off) as u64) << o;
    }
    mask
}

/// Asks for the cache lines of `v` to be loaded into L1 (a hint: no effect on results).
#[inline(always)]
fn prefetch<T>(v: &[T]) {
    #[cfg(target_arch = "x86_64")]
    for chunk in v.chunks(64 / std::mem::size_of::<T>().max(1)) {
        // SAFETY: a prefetch never faults and the address is inside `v`.
        unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(chunk.as_ptr().cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = v; // other targets rely on their hardware prefetchers
}

/// Writes the positions of the set bits of `masks` (bit j of word i is position 64·i + j) into
/// `positions`, in increasing order, and returns how many there are: a branch per word and per set
/// bit, not per pixel.
#[inline(always)]
fn set_bits(masks: &[u64], positions: &mut [u32]) -> usize {
    let mut n = 0;
    for (i, &word) in masks.iter().enumerate() {
        let mut mask = word;
        while mask != 0 {
            positions[n] = (i * 64) as u32 + mask.trailing_zeros();
            n += 1;
            mask &= mask - 1;
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::set_bits;

    #[test]
    fn set_bits_lists_every_set_bit_in_order() {
        let set = [0usize, 1, 7, 8, 63, 64, 100, 127, 128, 190, 191];
        let mut masks = vec![0u64; 3];
        for &i in &set {
            masks[i / 64] |= 1 << (i % 64);
        }
        let mut positions = vec![0u32; 192];
        let n = set_bits(&masks, &mut positions);
        assert_eq!(&positions[..n], &set.map(|i| i as u32));
        let n = set_bits(&[u64::MAX, u64::MAX], &mut positions);
        assert_eq!(n, 128);
        assert!(positions[..n].iter().enumerate().all(|(i, &c)| c == i as u32));
    }
}
