//! Counter-based random numbers: every draw is a pure function of (seed, purpose, pixel, frame,
//! index), so results do not depend on thread count, band split or processing order.

/// What a random draw is for; keeps streams of different purposes independent.
#[derive(Clone, Copy, Debug)]
#[repr(u64)]
pub enum Purpose {
    /// Each pixel's frozen ON threshold mismatch.
    ThetaOn = 1,
    /// Each pixel's frozen OFF threshold mismatch.
    ThetaOff = 2,
    /// Each pixel's frozen leak rate (its log-normal spread).
    LeakRate = 3,
    /// Which pixels are hot.
    HotPixel = 4,
    /// The times of a hot pixel's events.
    HotEvents = 5,
    /// Which pixels may fire a shot-noise event in a frame interval.
    ShotCandidates = 6,
    /// The time and polarity of each shot-noise event.
    ShotDetail = 7,
    /// The noise of APS frames.
    ApsNoise = 8,
}

/// SplitMix64's finaliser: a bijective avalanche mix of 64 bits.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A stream key for (seed, purpose, frame); combine with a pixel index by [`draw`].
#[inline]
pub fn stream(seed: u64, purpose: Purpose, frame: u64) -> u64 {
    mix64(
        mix64(seed ^ (purpose as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)) ^ frame.wrapping_mul(0xd1b5_4a32_d192_ed03),
    )
}

/// The 64-bit draw of `pixel` (and sub-index `k`) in a stream.
#[inline]
pub fn draw(stream: u64, pixel: u64, k: u64) -> u64 {
    mix64(stream ^ mix64(pixel.wrapping_add(k.wrapping_mul(0x2545_f491_4f6c_dd1d))))
}

/// Maps a 64-bit draw to a uniform f64 in [0, 1).
#[inline]
pub fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A standard normal variate from two draws (Box–Muller).
#[inline]
pub fn normal(h1: u64, h2: u64) -> f64 {
    let u1 = 1.0 - unit(h1); // (0, 1]
    let u2 = unit(h2);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Smallest k with P(K <= k) > u for K ~ Poisson(lambda), by inversion (bounded at 10 000).
pub fn poisson_inverse(lambda: f64, u: f64) -> u32 {
    let mut p = (-lambda).exp();
    let mut cdf = p;
    let mut k = 0u32;
    while u >= cdf && k < 10_000 {
        k += 1;
        p *= lambda / k as f64;
        cdf += p;
        if p == 0.0 && cdf <= u {
            // exp(−λ) underflowed (λ beyond ~745, far above any per-interval rate here): the
            // inversion cannot proceed, so return the mean.
            return lambda.round().max(0.0) as u32;
        }
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_is_uniform() {
        let s = stream(7, Purpose::ShotDetail, 3);
        let n = 100_000;
        let mean: f64 = (0..n).map(|i| unit(draw(s, i, 0))).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
    }

    #[test]
    fn normal_has_unit_variance() {
        let s = stream(1, Purpose::ThetaOn, 0);
        let n = 200_000u64;
        let xs: Vec<f64> = (0..n).map(|i| normal(draw(s, i, 0), draw(s, i, 1))).collect();
        let m = xs.iter().sum::<f64>() / n as f64;
        let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n as f64;
        assert!(m.abs() < 0.01 && (v - 1.0).abs() < 0.02, "{m} {v}");
    }

    #[test]
    fn poisson_inverse_has_right_mean() {
        let s = stream(2, Purpose::HotEvents, 0);
        for lambda in [0.01, 0.7, 5.0] {
            let n = 100_000u64;
            let mean = (0..n)
                .map(|i| poisson_inverse(lambda, unit(draw(s, i, 0))) as f64)
                .sum::<f64>()
                / n as f64;
            assert!(
                (mean - lambda).abs() < 4.0 * (lambda / n as f64).sqrt() + 1e-3,
                "{lambda} {mean}"
            );
        }
    }

    #[test]
    fn streams_differ_by_purpose_and_frame() {
        assert_ne!(stream(1, Purpose::ThetaOn, 0), stream(1, Purpose::ThetaOff, 0));
        assert_ne!(stream(1, Purpose::ThetaOn, 0), stream(1, Purpose::ThetaOn, 1));
        assert_ne!(stream(1, Purpose::ThetaOn, 0), stream(2, Purpose::ThetaOn, 0));
    }
}
