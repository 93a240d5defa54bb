//! The ideal row kernel: the paper's Eq. (1) with no non-ideality, written for speed in passes
//! over a row, so that the per-pixel work vectorises and the per-event work has almost no
//! unpredictable branches:
//!
//! 1. the photocurrent plus ε, v = I + ε, of every pixel (vectorised);
//! 2. a pre-test in the linear domain, v ≥ e^r·e^θ_ON or v ≤ e^r·e^−θ_OFF with a small safety
//!    margin, so the logarithm is taken only where a pixel may fire (the scene's pixels mostly do
//!    not); the flags are packed 64 to a word, whose set bits give the candidates' columns;
//! 3. L = ln v at both frames for the candidates only (vectorised over the candidates);
//! 4. for each candidate, the number of crossings n and the new reference, moved by exactly n
//!    thresholds (branch-free, so the divisions of neighbouring pixels overlap): a candidate that
//!    does not reach a threshold gets n = 0 and is left as it was;
//! 5. each crossing timed at its interpolated fraction of the interval and written as a sort key.
//!
//! The margin makes the pre-test a superset of the exact test, so the events are exactly those of
//! the log-domain model (the tests compare the two kernels and the model).

use super::{BandBuffers, IntervalCtx};
use crate::simulate::fastmath;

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
    /// Memorised reference brightness, log units.
    pub reference: &'a mut [f32],
    /// e^reference (see [`exp_for_pretest`]).
    pub exp_reference: &'a mut [f32],
    /// I + ε at the previous frame.
    pub linear: &'a mut [f32],
}

/// One candidate pixel's crossings in this interval, found before its events are written.
#[derive(Clone, Copy, Debug, Default)]
pub(in crate::simulate) struct Crossing {
    /// Brightness at the start of the interval, log units.
    l0: f64,
    /// 1 / (L1 − L0); not finite when the brightness did not change.
    inv: f64,
    /// Reference before the interval, log units.
    r: f64,
    /// Signed threshold: +θ_ON or −θ_OFF, log units.
    theta: f64,
    /// Number of crossings.
    n: u64,
    /// Column.
    x: u32,
    on: bool,
}

/// Processes row `y` (its state in `st`), filing its events into `out`.
#[inline(always)]
pub(super) fn row(ctx: &IntervalCtx<'_>, y: usize, st: RowState<'_>, out: &mut BandBuffers) {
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
    let (kon, koff) = (&th.pretest_on(y)[..w], &th.pretest_off(y)[..w]);
    let masks = &mut scratch.masks;
    masks.clear();
    for x0 in (0..w).step_by(64) {
        let x1 = (x0 + 64).min(w);
        let (v, e, kon, koff) = (&current[x0..x1], &exp_reference[x0..x1], &kon[x0..x1], &koff[x0..x1]);
        let mut mask = 0u64;
        for j in 0..v.len() {
            let fire = (v[j] >= e[j] * kon[j]) | (v[j] <= e[j] * koff[j]);
            mask |= (fire as u64) << j;
        }
        masks.push(mask);
    }
    let n_cand = set_bits(masks, &mut scratch.cand);
    let cand = &scratch.cand[..n_cand];

    // 3. Brightness of the candidates at the previous and the current frame.
    let (l0s, l1s) = (&mut scratch.cand_l0[..n_cand], &mut scratch.cand_l1[..n_cand]);
    for ((l0, l1), &x) in l0s.iter_mut().zip(l1s.iter_mut()).zip(cand) {
        *l0 = linear[x as usize];
        *l1 = current[x as usize];
    }
    for l in l0s.iter_mut() {
        *l = fastmath::ln(*l);
    }
    for l in l1s.iter_mut() {
        *l = fastmath::ln(*l);
    }

    // 4. Number of crossings and new reference of each candidate.
    let (ton, toff) = (&th.on(y)[..w], &th.off(y)[..w]);
    let chans = ctx.photo.channels(y);
    let cross = &mut scratch.cross;
    cross.clear();
    // Each candidate's new reference, then (below) its e^reference.
    let new_exp = &mut scratch.cand_exp_reference[..n_cand];
    let mut tally = [0u64; 8]; // events per (channel, polarity), index 2·channel + on
    for (i, &x) in cand.iter().enumerate() {
        let x = x as usize;
        let (l0, l1, r) = (l0s[i] as f64, l1s[i] as f64, reference[x] as f64);
        let on = l1 > r;
        // Selected by bit mask: a branch here would be mispredicted for about half the pixels.
        let on_mask = (on as u64).wrapping_neg();
        let theta = f64::from_bits(((ton[x] as f64).to_bits() & on_mask) | ((-(toff[x] as f64)).to_bits() & !on_mask));
        // (l1 − r)/θ ≥ 0 for a pixel that fires, so the cast truncates like floor (and avoids a
        // libm call); for a candidate that does not fire it is in (−1, 1), giving n = 0.
        let n = ((l1 - r) / theta).max(0.0) as u64;
        let r1 = (r + n as f64 * theta) as f32;
        reference[x] = r1;
        new_exp[i] = r1;
        tally[2 * chans[x] as usize + on as usize] += n;
        cross.push(Crossing {
            l0,
            inv: 1.0 / (l1 - l0),
            r,
            theta,
            n,
            x: x as u32,
            on,
        });
    }
    for c in 0..4 {
        counts.off[c] += tally[2 * c];
        counts.on[c] += tally[2 * c + 1];
    }
    for r in new_exp.iter_mut() {
        *r = exp_for_pretest(*r);
    }
    for (&e, &x) in new_exp.iter().zip(cand) {
        exp_reference[x as usize] = e;
    }

    // 5. Every crossing at its own interpolated time: the k-th is where L reaches r + k·θ.
    let (iv, base, key) = (ctx.iv, ctx.base_us, ctx.key);
    let shift = ctx.slice_shift;
    for c in cross.iter() {
        for k in 1..=c.n {
            let level = c.r + k as f64 * c.theta;
            let s = if c.inv.is_finite() {
                ((level - c.l0) * c.inv).clamp(0.0, 1.0)
            } else {
                1.0
            };
            let rel = (iv.time_us(s) - base).max(0) as u64;
            slices[(rel >> shift) as usize].push(key.encode(rel, c.x as usize, y, c.on));
        }
    }
    linear.copy_from_slice(current);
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
