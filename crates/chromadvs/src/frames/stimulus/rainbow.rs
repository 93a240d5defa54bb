//! `stimulus:rainbow` (paper Fig. 2A, left): a horizontal hue rainbow at full saturation whose
//! intensity varies sinusoidally in time.

use std::f64::consts::PI;

/// Frequency of the intensity sinusoid, in Hz.
pub const FREQ_HZ: f64 = 2.0;
/// Mean intensity (fraction of full scale).
pub const MEAN: f64 = 0.55;
/// Amplitude of the intensity sinusoid (fraction of full scale); the intensity spans
/// `MEAN ± AMPLITUDE` = 0.1 ..= 1.0.
pub const AMPLITUDE: f64 = 0.45;
/// Hue at the right edge (u → 1) as a fraction of the colour wheel: hue runs linearly from red
/// (0°) at the left edge to violet (288°) at the right edge.
pub const HUE_SPAN: f64 = 0.8;

/// Intensity factor I(t) = MEAN + AMPLITUDE · sin(2π · FREQ_HZ · t), t in seconds.
pub fn intensity(t_s: f64) -> f64 {
    MEAN + AMPLITUDE * (2.0 * PI * FREQ_HZ * t_s).sin()
}

/// Fully saturated colour of `hue` (fraction of the colour wheel, 0 = red) at value 1 (HSV).
pub fn hue_rgb(hue: f64) -> [f64; 3] {
    let h = hue.rem_euclid(1.0) * 6.0;
    let sector = h.floor() as i32;
    let f = h - sector as f64;
    match sector {
        0 => [1.0, f, 0.0],
        1 => [1.0 - f, 1.0, 0.0],
        2 => [0.0, 1.0, f],
        3 => [0.0, 1.0 - f, 1.0],
        4 => [f, 0.0, 1.0],
        _ => [1.0, 0.0, 1.0 - f],
    }
}

/// RGB in 0..=1 at normalised horizontal position `u` (0 = left edge) and time `t_s` seconds:
/// `I(t) · hue_rgb(HUE_SPAN · u)`. Independent of the vertical position.
pub fn rgb(u: f64, t_s: f64) -> [f64; 3] {
    let i = intensity(t_s);
    hue_rgb(HUE_SPAN * u.clamp(0.0, 1.0)).map(|c| c * i)
}

/// The rendered value of a pixel in column `x` of a `width`-wide frame, at intensity
/// `intensity` ([`intensity`] of the frame time): the mean of [`rgb`] over the pixel's
/// [`SUPERSAMPLE`]² point samples, which is `intensity` times the mean of the hue over the pixel's
/// [`SUPERSAMPLE`] sample columns (the rainbow does not vary down the frame), accumulated in f64.
///
/// [`SUPERSAMPLE`]: super::SUPERSAMPLE
pub fn pixel(x: usize, width: usize, intensity: f64) -> [f32; 3] {
    let n = super::SUPERSAMPLE;
    let mut acc = [0f64; 3];
    for i in 0..n {
        let u = (x as f64 + (i as f64 + 0.5) / n as f64) / width as f64;
        let c = hue_rgb(HUE_SPAN * u.clamp(0.0, 1.0));
        for k in 0..3 {
            acc[k] += c[k];
        }
    }
    acc.map(|a| (intensity * a / n as f64) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hues_and_intensity() {
        assert_eq!(hue_rgb(0.0), [1.0, 0.0, 0.0]);
        assert_eq!(hue_rgb(1.0 / 3.0), [0.0, 1.0, 0.0]);
        assert_eq!(hue_rgb(2.0 / 3.0), [0.0, 0.0, 1.0]);
        assert!((intensity(0.125) - 1.0).abs() < 1e-12);
        assert!((intensity(0.375) - 0.1).abs() < 1e-12);
        assert!((intensity(0.0) - MEAN).abs() < 1e-12);
    }
}
