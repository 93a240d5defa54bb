//! One pixel's event generation over one frame interval: the paper's Eq. (1) with per-crossing
//! timing, plus refractory period, leak and shot-noise resets.
//!
//! Within an interval [t0, t1] the brightness L is linear in time between its values at the two
//! frames (after the optional photoreceptor low-pass), and leak lowers the memorised reference at a
//! constant rate, so the difference d(s) = L(s) − ref(s) is linear in the interval fraction s. Each
//! crossing of +θ_ON or −θ_OFF is therefore timed exactly by solving a linear equation, separately for
//! every crossing of every pixel (no shared sub-frame grid). After an event the reference moves by
//! exactly one threshold, so a change of n thresholds gives n events and the remainder is kept.
//!
//! **Exact threshold arithmetic.** Whether a crossing happens is decided by comparing brightness
//! levels, never times, and those comparisons are exact: the reference is an f64 that holds
//! exactly r₀ + a·θ_ON − b·θ_OFF (r₀ the f32 brightness it started from, a and b the events since),
//! because every term is a multiple of 2⁻⁴⁸ (L is an f32 of magnitude ≥ 2⁻²⁵ or 0, see
//! `fastmath::tests::ln_near_one_is_zero_or_at_least_2_pow_minus_25`; θ is an f32 ≥ 0.01 > 2⁻⁷)
//! and the reference stays within one threshold of L, below 2⁵ in magnitude (for ε > 10⁻¹³ and
//! I < 10¹³), so the sum needs at most 53 bits. L − ref is then exact too, and
//! [`whole_thresholds`] gives exactly
//! floor(|L − ref|/θ). So a pixel that returns to the brightness it started from gives back exactly
//! the events it emitted (with θ_ON = θ_OFF), and a crossing that falls exactly on a frame is
//! emitted at the frame's time. Leak and the resets of the refractory period and shot noise move
//! the reference off this grid (they are not threshold steps); the arithmetic is then ordinary
//! f64.
//!
//! Refractory period: after an event at t_e the pixel is blind until t_e + refractory; crossings in
//! that time are lost, and at its end the reference is reset to the brightness at that moment (the
//! reset switch of the differencing amplifier is held during the refractory period, as in IEBCS and
//! the improved ESIM). Shot-noise events also reset the reference to the current brightness.

use super::fastmath;

/// Rounds to the nearest integer, halves away from zero, like `f64::round` but without a libm call
/// (which the baseline x86-64 target makes for `round`). Valid for |t| < 2⁶².
#[inline(always)]
pub(crate) fn round_us(t: f64) -> i64 {
    if t >= 0.0 {
        (t + 0.5) as i64
    } else {
        -((-t + 0.5) as i64)
    }
}

/// Constants of one interval shared by all pixels.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Interval {
    /// Start time, µs (unrounded).
    pub t0_us: f64,
    /// Length, µs.
    pub dt_us: f64,
}

impl Interval {
    /// Time of fraction `s` of the interval, rounded to the nearest µs.
    #[inline]
    pub fn time_us(&self, s: f64) -> i64 {
        round_us(self.t0_us + s.clamp(0.0, 1.0) * self.dt_us)
    }
}

/// The model parameters of one pixel for one interval, in interval units.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PixelModel {
    pub theta_on: f64,
    pub theta_off: f64,
    /// Reference drop over the whole interval from leak, log units.
    pub leak_drop: f64,
    /// Refractory period as a fraction of the interval (0 = none).
    pub refractory_frac: f64,
}

/// A noise event that resets the pixel (shot noise) at fraction `s`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct NoiseReset {
    pub s: f64,
    pub on: bool,
}

/// What the pixel holds between intervals.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PixelState {
    /// Memorised log brightness at the end of the interval.
    pub reference: f64,
    /// End of the current refractory period, absolute µs; `f64::NEG_INFINITY` when not blind.
    pub blind_until_us: f64,
}

/// The number of whole thresholds in a brightness difference: floor(d/θ) for `d` and `theta` of
/// the same sign (θ ≠ 0; 0 when d/θ < 1 or d/θ is negative), exactly. The division alone can round
/// a quotient just below an integer up to it; the product n·|θ|, exact for n < 2²⁹ and an f32 θ,
/// then decides. Branch- and cast-free, so the ideal kernel's candidate pass vectorises.
#[inline(always)]
pub(crate) fn whole_thresholds(d: f64, theta: f64) -> f64 {
    // The bound only keeps absurd inputs inside `floor_nonneg`'s range.
    let n = fastmath::floor_nonneg((d / theta).clamp(0.0, 1e15));
    if n * theta.abs() > d.abs() {
        n - 1.0
    } else {
        n
    }
}

/// What made an event ([`crate::io::labels::EventLabel`] values): a crossing of the scene's
/// brightness change.
pub(crate) const SIGNAL: u8 = 0;
/// A shot-noise event.
pub(crate) const SHOT: u8 = 1;
/// A crossing that the brightness change alone would not have made within the interval (from the
/// reference as last set, without this interval's leak): the reference's leak made it.
pub(crate) const LEAK: u8 = 2;
/// An extra event of a hot pixel.
pub(crate) const HOT: u8 = 3;

/// Runs one pixel through one interval. `l0`, `l1` are the brightness at the interval ends; `state`
/// is updated in place; each event is passed to `emit(s, on, label)` in time order, `label` one of
/// [`SIGNAL`], [`SHOT`], [`LEAK`].
///
/// Each crossing is decided by the brightness at the end of the current segment (the interval's
/// end, or the next noise event), so that one that falls exactly on the frame is not lost to the
/// rounding of its time, and timed by interpolation within the segment.
#[inline]
pub(crate) fn step(
    l0: f64,
    l1: f64,
    model: &PixelModel,
    iv: &Interval,
    noise: &[NoiseReset],
    state: &mut PixelState,
    mut emit: impl FnMut(f64, bool, u8),
) {
    let slope_l = l1 - l0;
    let g = slope_l + model.leak_drop; // slope of d(s)
    let inv_g = 1.0 / g;
    // L(s), exactly l1 at the frame.
    let brightness = |s: f64| if s >= 1.0 { l1 } else { l0 + slope_l * s };
    // rbase: the reference extrapolated back to s = 0, so ref(s) = rbase − leak_drop · s.
    let mut rbase = state.reference;
    let mut s_cur = 0.0f64;

    if state.blind_until_us > iv.t0_us {
        let s_rel = (state.blind_until_us - iv.t0_us) / iv.dt_us;
        if s_rel >= 1.0 {
            // Blind for the whole interval: the reset switch keeps the reference at the brightness.
            state.reference = l1;
            return;
        }
        s_cur = s_rel;
        rbase = brightness(s_rel) + model.leak_drop * s_rel;
        state.blind_until_us = f64::NEG_INFINITY;
    }

    let mut next_noise = 0;
    loop {
        // Skip noise that falls before the current time (inside a blind period).
        while next_noise < noise.len() && noise[next_noise].s < s_cur {
            next_noise += 1;
        }
        let seg_end = noise.get(next_noise).map_or(1.0, |n| n.s);
        let l_end = brightness(seg_end);
        // Leak lowers the reference, so it adds ON crossings: of a segment's ON crossings, the
        // first `budget` are the ones the brightness alone would have made by `seg_end` from the
        // reference as set at the segment's start; the rest are the leak's.
        let budget_from = |s: f64, rbase: f64| {
            let rise = brightness(s).max(l_end) - (rbase - model.leak_drop * s);
            (rise / model.theta_on).floor() as i64
        };
        let mut budget = budget_from(s_cur, rbase);
        // Signal crossings up to seg_end.
        loop {
            let d = l0 - rbase + g * s_cur;
            // d at the segment's end, as the general kernel's pre-test computes it at the frame.
            let d_end = l_end - (rbase - model.leak_drop * seg_end);
            // A level already passed at s_cur (only after rounding off the exact grid) fires at once.
            let (level, on) = if d >= model.theta_on {
                (None, true)
            } else if d <= -model.theta_off {
                (None, false)
            } else if d_end >= model.theta_on {
                (Some(model.theta_on), true)
            } else if d_end <= -model.theta_off {
                (Some(-model.theta_off), false)
            } else {
                break;
            };
            // d(s) = level where s = (level + rbase − l0)/g; exactly seg_end when the level is
            // reached there (x · (1/x) need not be exactly 1).
            let s_x = match level {
                None => s_cur,
                Some(level) if level == d_end => seg_end,
                Some(level) => ((level + rbase - l0) * inv_g).clamp(s_cur, seg_end),
            };
            let label = if on && model.leak_drop > 0.0 {
                budget -= 1;
                if budget >= 0 {
                    SIGNAL
                } else {
                    LEAK
                }
            } else {
                SIGNAL
            };
            emit(s_x, on, label);
            if on {
                rbase += model.theta_on;
            } else {
                rbase -= model.theta_off;
            }
            s_cur = s_x;
            if model.refractory_frac > 0.0 {
                let s_rel = s_x + model.refractory_frac;
                if s_rel >= 1.0 {
                    state.blind_until_us = iv.t0_us + s_rel * iv.dt_us;
                    state.reference = l1;
                    return;
                }
                s_cur = s_rel;
                rbase = brightness(s_rel) + model.leak_drop * s_rel;
                if s_cur > seg_end {
                    break; // the noise event at seg_end is inside the blind period
                }
                budget = budget_from(s_cur, rbase);
            }
        }
        let Some(n) = noise.get(next_noise) else {
            break;
        };
        next_noise += 1;
        if n.s < s_cur {
            continue;
        }
        emit(n.s, n.on, SHOT);
        s_cur = n.s;
        rbase = brightness(n.s) + model.leak_drop * n.s;
        if model.refractory_frac > 0.0 {
            let s_rel = n.s + model.refractory_frac;
            if s_rel >= 1.0 {
                state.blind_until_us = iv.t0_us + s_rel * iv.dt_us;
                state.reference = l1;
                return;
            }
            s_cur = s_rel;
            rbase = brightness(s_rel) + model.leak_drop * s_rel;
        }
    }
    state.reference = rbase - model.leak_drop;
}

#[cfg(test)]
mod tests {
    use super::*;

    const IV: Interval = Interval {
        t0_us: 1000.0,
        dt_us: 1000.0,
    };

    fn ideal(theta: f64) -> PixelModel {
        PixelModel {
            theta_on: theta,
            theta_off: theta,
            leak_drop: 0.0,
            refractory_frac: 0.0,
        }
    }

    fn run(l0: f64, l1: f64, m: &PixelModel, noise: &[NoiseReset], st: &mut PixelState) -> Vec<(i64, bool)> {
        let mut ev = Vec::new();
        step(l0, l1, m, &IV, noise, st, |s, on, _| ev.push((IV.time_us(s), on)));
        ev
    }

    fn fresh(r: f64) -> PixelState {
        PixelState {
            reference: r,
            blind_until_us: f64::NEG_INFINITY,
        }
    }

    #[test]
    fn whole_thresholds_is_the_exact_floor() {
        // Quotients that the division rounds up to an integer: d just below n·θ.
        for theta in [0.2f32, 0.1, 0.25, 0.3, 0.0173, 1.7] {
            let t = theta as f64;
            for n in 0..2000u32 {
                let d = n as f64 * t; // exact: n < 2²⁹ and θ is an f32
                assert_eq!(whole_thresholds(d, t), n as f64, "θ {theta}, n {n}");
                assert_eq!(whole_thresholds(-d, -t), n as f64, "θ {theta}, n {n}");
                if n > 0 {
                    assert_eq!(whole_thresholds(d.next_down(), t), (n - 1) as f64, "θ {theta}, n {n}");
                    assert_eq!(whole_thresholds(-d.next_down(), -t), (n - 1) as f64, "θ {theta}, n {n}");
                }
                assert_eq!(whole_thresholds(d.next_up(), t), n as f64, "θ {theta}, n {n}");
            }
        }
        // A difference of the other sign is no crossing.
        assert_eq!(whole_thresholds(-0.5, 0.2), 0.0);
    }

    #[test]
    fn a_change_of_exactly_n_thresholds_gives_n_events_the_last_at_the_frame() {
        for theta in [0.2f32, 0.1, 0.3, 0.15] {
            let t = theta as f64;
            for n in 1..12 {
                let r0 = -1.234_567_f32 as f64;
                for on in [true, false] {
                    let l1 = if on { r0 + n as f64 * t } else { r0 - n as f64 * t };
                    let mut st = fresh(r0);
                    let mut ev = Vec::new();
                    step(r0, l1, &ideal(theta as f64), &IV, &[], &mut st, |s, p, _| {
                        ev.push((s, p))
                    });
                    assert_eq!(ev.len(), n, "θ {theta}, n {n}, on {on}");
                    assert!(ev.iter().all(|e| e.1 == on));
                    assert_eq!(
                        ev.last().unwrap().0,
                        1.0,
                        "θ {theta}, n {n}: the last crossing is at the frame"
                    );
                    assert_eq!(st.reference, l1, "θ {theta}, n {n}: the reference is exactly at L");
                }
            }
        }
    }

    #[test]
    fn step_of_n_thresholds_gives_n_events_at_interpolated_times() {
        let mut st = fresh(0.0);
        // L rises linearly from 0 to 0.7 over 1000 µs with θ = 0.2: crossings at 0.2, 0.4, 0.6.
        let ev = run(0.0, 0.7, &ideal(0.2), &[], &mut st);
        let want: Vec<(i64, bool)> = [0.2, 0.4, 0.6]
            .iter()
            .map(|l| ((1000.0 + l / 0.7 * 1000.0_f64).round() as i64, true))
            .collect();
        assert_eq!(ev, want);
        // Reference moved by exactly 3θ; the remainder 0.1 is kept.
        assert!((st.reference - 0.6).abs() < 1e-12);
        // Falling to 0.15 from there: OFF crossings at 0.4 and 0.2 (not at 0.0).
        let ev = run(0.7, 0.15, &ideal(0.2), &[], &mut st);
        assert_eq!(ev.len(), 2);
        assert!(ev.iter().all(|e| !e.1));
        assert!((st.reference - 0.2).abs() < 1e-12);
    }

    #[test]
    fn refractory_drops_crossings_and_resets_at_release() {
        let mut st = fresh(0.0);
        let m = PixelModel {
            refractory_frac: 0.5,
            ..ideal(0.2)
        };
        // Steep rise 0 → 1: first crossing at s = 0.2; blind until s = 0.7, then reference = L(0.7)
        // = 0.7 and the next crossing (0.9) comes at s = 0.9.
        let ev = run(0.0, 1.0, &m, &[], &mut st);
        assert_eq!(ev, vec![(1200, true), (1900, true)]);
        // Blind again until 1900 + 500 = 2400 µs, into the next interval.
        assert!((st.blind_until_us - 2400.0).abs() < 1e-9);
    }

    #[test]
    fn labels_say_what_made_each_event() {
        let labelled = |l0: f64, l1: f64, m: &PixelModel, noise: &[NoiseReset]| {
            let mut st = fresh(0.0);
            let mut ev = Vec::new();
            step(l0, l1, m, &IV, noise, &mut st, |_, _, l| ev.push(l));
            ev
        };
        let leaky = PixelModel {
            leak_drop: 0.5,
            ..ideal(0.2)
        };
        // A static pixel: both crossings are the leak's.
        assert_eq!(labelled(0.0, 0.0, &leaky, &[]), [LEAK, LEAK]);
        // A rise of 0.7 alone makes 3 crossings of 0.2; with a leak of 0.45 the difference grows by
        // 1.15, 5 crossings: the first 3 are the scene's, the other 2 the leak's.
        let leakier = PixelModel {
            leak_drop: 0.45,
            ..ideal(0.2)
        };
        assert_eq!(labelled(0.0, 0.7, &leakier, &[]), [SIGNAL, SIGNAL, SIGNAL, LEAK, LEAK]);
        // A shot-noise reset is labelled shot noise; a fall makes OFF events, never leak's.
        assert_eq!(
            labelled(0.0, 0.0, &ideal(0.2), &[NoiseReset { s: 0.5, on: true }]),
            [SHOT]
        );
        assert_eq!(labelled(0.0, -1.0, &leaky, &[]), [SIGNAL, SIGNAL]);
    }

    #[test]
    fn leak_makes_a_static_pixel_fire_on_events() {
        let mut st = fresh(0.0);
        let m = PixelModel {
            leak_drop: 0.5,
            ..ideal(0.2)
        };
        let ev = run(0.0, 0.0, &m, &[], &mut st);
        assert_eq!(ev, vec![(1400, true), (1800, true)]);
        assert!((st.reference - (-0.5 + 0.4)).abs() < 1e-12);
    }

    #[test]
    fn noise_event_resets_reference() {
        let mut st = fresh(0.0);
        let noise = [NoiseReset { s: 0.5, on: false }];
        // L rises 0 → 0.3: crossing at 0.2 (s = 2/3)? No: noise at s = 0.5 resets ref to 0.15 first,
        // so the next ON needs 0.35 > 0.3: only the noise event fires.
        let ev = run(0.0, 0.3, &ideal(0.2), &noise, &mut st);
        assert_eq!(ev, vec![(1500, false)]);
        assert!((st.reference - 0.15).abs() < 1e-12);
    }
}
