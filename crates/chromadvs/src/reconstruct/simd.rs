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
    fn dispatched_body_runs() {
        let mut v = vec![1.0f32, 2.0, 3.0];
        scale(&mut v, 2.0);
        assert_eq!(v, [2.0, 4.0, 6.0]);
    }
}
