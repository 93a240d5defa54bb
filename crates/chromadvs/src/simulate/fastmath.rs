//! Branch-free f32 logarithm and exponential that the compiler vectorises, accurate to a few ulp.
//! The per-pixel brightness ln(I + ε) is computed for every pixel of every frame, so libm's scalar
//! call would dominate the simulator's cost.

#![allow(clippy::excessive_precision)] // coefficients as published

const SQRT2: f32 = std::f32::consts::SQRT_2;

/// Natural logarithm for finite x > 0 (normal numbers), max error about 2 ulp.
#[inline(always)]
pub fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    let mut e = ((bits >> 23) & 0xff) as i32 - 127;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000); // [1, 2)
    let big = m > SQRT2;
    m = if big { m * 0.5 } else { m };
    e += big as i32;
    let f = m - 1.0; // [sqrt(1/2) - 1, sqrt(2) - 1]
    let z = f * f;
    // Minimax polynomial for log(1+f) = f - f²/2 + f³·P(f) (Cephes logf coefficients).
    let mut p = 7.037_683_6e-2f32;
    p = p * f - 1.151_461_1e-1;
    p = p * f + 1.167_699_9e-1;
    p = p * f - 1.242_014_1e-1;
    p = p * f + 1.424_932_3e-1;
    p = p * f - 1.666_805_8e-1;
    p = p * f + 2.000_071_5e-1;
    p = p * f - 2.499_999_4e-1;
    p = p * f + 3.333_333_1e-1;
    let ef = e as f32;
    let mut y = f * z * p;
    y += ef * -2.121_944_4e-4;
    y -= 0.5 * z;
    f + y + ef * 0.693_359_4
}

/// e^x for x in about [-87, 88], max error about 2 ulp; saturates outside.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    // Round to nearest by the 1.5·2²³ trick (no libm call, vectorises).
    const MAGIC: f32 = 12_582_912.0;
    let shifted = x * std::f32::consts::LOG2_E + MAGIC;
    let n = shifted - MAGIC;
    // Cody–Waite split of ln 2.
    let r = x - n * 0.693_359_4 + n * 2.121_944_4e-4;
    let r2 = r * r;
    let mut p = 1.987_569_1e-4f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 5.000_000_1e-1;
    let y = p * r2 + r + 1.0;
    // n as an integer, read off the bits of `shifted` (equal to `n as i32`, whose saturating
    // cast does not vectorise).
    let ni = shifted.to_bits().wrapping_sub(MAGIC.to_bits()) as i32;
    let scale = f32::from_bits(((ni + 127) as u32) << 23);
    y * scale
}

/// 2⁵²: the f64 magnitude from which the spacing of representable numbers is 1.
const TWO52: f64 = 4_503_599_627_370_496.0;

/// floor(x) for 0 ≤ x < 2⁵², branch-free: `f64::floor` is a libm call on baseline x86-64, and
/// neither it nor a float-to-integer cast vectorises there.
#[inline(always)]
pub fn floor_nonneg(x: f64) -> f64 {
    let nearest = (x + TWO52) - TWO52;
    if nearest > x {
        nearest - 1.0
    } else {
        nearest
    }
}

/// Rounds to the nearest integer, halves away from zero, as [`super::pixel::round_us`] does
/// (truncating |t| + 0.5, so it differs from `f64::round` only where that sum rounds up, as for
/// 0.49999999999999994), for |t| < 2⁵².
#[inline(always)]
pub fn round_half_away(t: f64) -> f64 {
    floor_nonneg(t.abs() + 0.5).copysign(t)
}

/// An integer-valued f64 in [0, 2⁵²) as u64, exactly (the saturating `as` cast does not vectorise).
#[inline(always)]
pub fn integral_to_u64(x: f64) -> u64 {
    (x + TWO52).to_bits() - TWO52.to_bits()
}

/// The sRGB transfer curve (IEC 61966-2-1) decoded with [`ln`] and [`exp`] instead of libm's
/// `powf`, branch-free so a row of float pixels vectorises; within a few ulp of
/// [`crate::sensor::srgb_to_linear`]. Non-positive and NaN values give 0.
#[inline(always)]
pub fn srgb_to_linear(v: f32) -> f32 {
    let linear = v * (1.0 / 12.92);
    let power = exp(2.4 * ln((v + 0.055) * (1.0 / 1.055)));
    if v.is_nan() || v <= 0.0 {
        0.0
    } else if v <= 0.04045 {
        linear
    } else {
        power
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_matches_std() {
        let mut x = 1e-4f32;
        while x < 1e5 {
            let (a, b) = (ln(x), x.ln());
            assert!(
                (a - b).abs() <= 3.0 * f32::EPSILON * b.abs().max(1.0),
                "{x}: {a} vs {b}"
            );
            x *= 1.001_3;
        }
        assert_eq!(ln(1.0), 0.0);
    }

    #[test]
    fn ln_near_one_is_zero_or_at_least_2_pow_minus_25() {
        // The smallest brightness magnitudes come from I + ε next to 1; they bound how fine the
        // grid of the exact threshold arithmetic is (see `pixel`).
        let mut x = 1.0f32;
        let mut y = 1.0f32;
        for _ in 0..100_000 {
            x = x.next_up();
            y = y.next_down();
            for v in [ln(x), ln(y)] {
                assert!(v != 0.0 && v.abs() >= 2f32.powi(-25), "{v}");
            }
        }
        assert_eq!(ln(1.0), 0.0);
    }

    #[test]
    fn srgb_decode_matches_the_reference_curve() {
        for i in 0..=20_000 {
            let v = i as f32 / 10_000.0; // 0..2 (HDR values above 1 included)
            let (a, b) = (srgb_to_linear(v), crate::sensor::srgb_to_linear(v));
            assert!((a - b).abs() <= 8.0 * f32::EPSILON * b.max(1e-6), "{v}: {a} vs {b}");
        }
        assert_eq!(srgb_to_linear(-0.5), 0.0);
        assert_eq!(srgb_to_linear(f32::NAN), 0.0);
    }

    #[test]
    fn integer_helpers_match_std() {
        let mut values = vec![0.0, 0.49999999999999994, 0.5, 1.0, 1.5, 2.5, 1e15 + 0.5, 4.5e15 - 1.0];
        let mut x = 1e-3f64;
        while x < 1e15 {
            values.extend([x, x.floor(), x.floor() + 0.5, x.next_down(), x.next_up()]);
            x *= 1.37;
        }
        for &v in &values {
            assert_eq!(floor_nonneg(v), v.floor(), "floor {v}");
            assert_eq!(integral_to_u64(v.floor()), v.floor() as u64, "to u64 {v}");
            for t in [v, -v] {
                if t.abs() < 4.0e15 {
                    assert_eq!(
                        round_half_away(t),
                        crate::simulate::pixel::round_us(t) as f64,
                        "round {t}"
                    );
                }
            }
        }
    }

    #[test]
    fn exp_matches_std() {
        let mut x = -30.0f32;
        while x < 30.0 {
            let (a, b) = (exp(x), x.exp());
            assert!((a - b).abs() <= 4.0 * f32::EPSILON * b, "{x}: {a} vs {b}");
            x += 0.0137;
        }
    }
}
