//! Per-row loops compiled for the widest vector instructions the CPU has (AVX-512, AVX2, else the
//! portable baseline), chosen at run time.
//!
//! The default x86-64 target only has SSE2; the row loops of the reconstruction (exponentials,
//! demosaicking filters, sRGB encoding) are plain arithmetic over slices that the compiler vectorises
//! far better with wider registers. [`multiversion!`] compiles one body three times and dispatches on
//! [`std::arch::is_x86_feature_detected`] (which caches its answer). Results are identical across
//! versions: Rust never contracts `a * b + c` into a fused multiply-add on its own.

/// Defines `fn NAME(args)` whose body is compiled for AVX-512, AVX2 and the baseline, dispatched at
/// run time. Arguments are passed through unchanged; the function returns `()`.
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident : $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl")]
                unsafe fn wide512($($arg: $ty),*) {
                    body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn wide256($($arg: $ty),*) {
                    body($($arg),*)
                }
                use std::arch::is_x86_feature_detected as has;
                if has!("avx512f") && has!("avx512bw") && has!("avx512dq") && has!("avx512vl") {
                    // SAFETY: the CPU has every feature the function was compiled for.
                    return unsafe { wide512($($arg),*) };
                }
                if has!("avx2") && has!("fma") {
                    // SAFETY: as above.
                    return unsafe { wide256($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

pub(crate) use multiversion;

/// e^x for x in about [−87, 88], saturating outside: the polynomial of
/// [`crate::simulate::fastmath::exp`] (same result to the bit), but the integer part is read from the
/// rounding constant's mantissa instead of a float-to-int cast. Rust's casts saturate, which the
/// compiler cannot vectorise, so the cast made whole loops of exponentials scalar; this form
/// vectorises.
#[inline(always)]
#[allow(clippy::excessive_precision)] // coefficients as published
pub(crate) fn exp(x: f32) -> f32 {
    let x = x.clamp(-87.0, 88.0);
    // Round to nearest by the 1.5·2²³ trick: t's low mantissa bits hold round(x·log2 e).
    const MAGIC: f32 = 12_582_912.0;
    let t = x * std::f32::consts::LOG2_E + MAGIC;
    let n = t - MAGIC;
    let ni = t.to_bits() as i32 - MAGIC.to_bits() as i32;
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
    y * f32::from_bits(((ni + 127) as u32) << 23)
}

#[cfg(test)]
mod tests {
    multiversion! {
        fn scale(v: &mut [f32], k: f32) {
            for x in v.iter_mut() {
                *x *= k;
            }
        }
    }

    #[test]
    fn exp_matches_the_simulators_to_the_bit() {
        let mut x = -90.0f32;
        while x < 90.0 {
            assert_eq!(
                super::exp(x).to_bits(),
                crate::simulate::fastmath::exp(x).to_bits(),
                "{x}"
            );
            x += 0.0137;
        }
    }

    #[test]
    fn dispatched_body_runs() {
        let mut v = vec![1.0f32, 2.0, 3.0];
        scale(&mut v, 2.0);
        assert_eq!(v, [2.0, 4.0, 6.0]);
    }
}
