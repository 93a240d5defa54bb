//! Frame sources: everything that turns an input (image folder, video, GIF, built-in stimulus) into a
//! stream of timed RGB frames for the sensor model.
//!
//! Pixel values are kept at the input's full precision (8-bit, 16-bit or 32-bit float) and in the
//! input's own encoding; the sensor decides whether they are sRGB-encoded or linear.

mod ahead;
pub mod ffmpeg;
pub mod folder;
pub mod gif;
pub mod limit;
pub mod open;
pub mod resize;
pub mod stimulus;

use crate::error::Result;
use crate::spectral::SpectralPlane;

/// Interleaved RGB pixels, row-major, origin top-left; or spectral pixels.
#[derive(Clone, Debug, PartialEq)]
pub enum Pixels {
    /// 8 bits per channel, 0..=255 full scale.
    Rgb8(Vec<u8>),
    /// 8-bit grey, one value per pixel, 0..=255 full scale: the pixel reads as R = G = B = that
    /// value (so a grey image decoded to this or to the same values in [`Pixels::Rgb8`] is the same
    /// frame; this keeps a third of the bytes and of the conversion work).
    Grey8(Vec<u8>),
    /// 16 bits per channel, 0..=65535 full scale.
    Rgb16(Vec<u16>),
    /// 32-bit float per channel, 1.0 = full scale (HDR inputs may exceed 1).
    RgbF32(Vec<f32>),
    /// Spectral pixels: per pixel, the weights of a few basis spectra (see [`crate::spectral`]);
    /// the sensor integrates them against each channel's QE. As RGB (for [`Pixels::value`] and
    /// truth frames) they read as their display sRGB.
    Spectral(SpectralPlane),
}

/// A value in 0..=1 as a 16-bit code (0..=65535 full scale), as a 16-bit PNG holds it: clamped to
/// 0..=1 (NaN gives 0), scaled and rounded to nearest, ties to even.
///
/// Branch-free and without a float-to-integer cast (whose saturating form does not vectorise):
/// adding 2²³ to a value in 0..=65535 leaves its rounded integer in the low mantissa bits.
#[inline(always)]
#[allow(clippy::manual_clamp)] // max/min map NaN to 0; clamp would keep it
pub fn to_u16(v: f32) -> u16 {
    const TWO23: f32 = 8_388_608.0;
    ((v.max(0.0).min(1.0) * 65535.0 + TWO23).to_bits() & 0xffff) as u16
}

impl Pixels {
    /// Number of RGB values (3 per pixel).
    pub fn len(&self) -> usize {
        match self {
            Pixels::Rgb8(v) => v.len(),
            Pixels::Grey8(v) => v.len() * 3,
            Pixels::Rgb16(v) => v.len(),
            Pixels::RgbF32(v) => v.len(),
            Pixels::Spectral(p) => p.pixels() * 3,
        }
    }

    /// True when no value is stored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` scaled so 1.0 is full scale.
    #[inline]
    pub fn value(&self, i: usize) -> f32 {
        match self {
            Pixels::Rgb8(v) => v[i] as f32 / 255.0,
            Pixels::Grey8(v) => v[i / 3] as f32 / 255.0,
            Pixels::Rgb16(v) => v[i] as f32 / 65535.0,
            Pixels::RgbF32(v) => v[i],
            Pixels::Spectral(p) => p.display_srgb_pixel(i / 3)[i % 3],
        }
    }
}

/// Pixels borrowed from wherever they live (a [`Pixels`], or a caller's buffer such as a NumPy
/// array): what the sensor model reads, so a caller's frame needs no copy. Variants as [`Pixels`].
#[derive(Clone, Copy, Debug)]
pub enum PixelsView<'a> {
    /// 8 bits per channel, interleaved RGB.
    Rgb8(&'a [u8]),
    /// 8-bit grey, one value per pixel (R = G = B).
    Grey8(&'a [u8]),
    /// 16 bits per channel, interleaved RGB.
    Rgb16(&'a [u16]),
    /// 32-bit float per channel, interleaved RGB, 1.0 = full scale.
    RgbF32(&'a [f32]),
    /// Spectral pixels.
    Spectral(&'a SpectralPlane),
}

impl PixelsView<'_> {
    /// Number of RGB values (3 per pixel).
    pub fn len(&self) -> usize {
        match self {
            PixelsView::Rgb8(v) => v.len(),
            PixelsView::Grey8(v) => v.len() * 3,
            PixelsView::Rgb16(v) => v.len(),
            PixelsView::RgbF32(v) => v.len(),
            PixelsView::Spectral(p) => p.pixels() * 3,
        }
    }

    /// True when no value is stored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The pixels copied into a [`Pixels`] of their own.
    pub fn to_pixels(&self) -> Pixels {
        match *self {
            PixelsView::Rgb8(v) => Pixels::Rgb8(v.to_vec()),
            PixelsView::Grey8(v) => Pixels::Grey8(v.to_vec()),
            PixelsView::Rgb16(v) => Pixels::Rgb16(v.to_vec()),
            PixelsView::RgbF32(v) => Pixels::RgbF32(v.to_vec()),
            PixelsView::Spectral(p) => Pixels::Spectral(p.clone()),
        }
    }
}

impl Pixels {
    /// The pixels, borrowed.
    pub fn view(&self) -> PixelsView<'_> {
        match self {
            Pixels::Rgb8(v) => PixelsView::Rgb8(v),
            Pixels::Grey8(v) => PixelsView::Grey8(v),
            Pixels::Rgb16(v) => PixelsView::Rgb16(v),
            Pixels::RgbF32(v) => PixelsView::RgbF32(v),
            Pixels::Spectral(p) => PixelsView::Spectral(p),
        }
    }
}

/// Grey samples as RGB with R = G = B.
pub fn grey_to_rgb(grey: &[u8]) -> Vec<u8> {
    let mut rgb = vec![0u8; grey.len() * 3];
    for (o, &g) in rgb.chunks_exact_mut(3).zip(grey) {
        o.copy_from_slice(&[g, g, g]);
    }
    rgb
}

/// One input frame: a time and an RGB image.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Time of the frame in seconds from the start of the input.
    pub t_s: f64,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height * 3` values.
    pub pixels: Pixels,
}

/// A frame whose pixels are borrowed ([`PixelsView`]): what [`crate::simulate::Simulator`] reads.
#[derive(Clone, Copy, Debug)]
pub struct FrameView<'a> {
    /// Time of the frame in seconds from the start of the input.
    pub t_s: f64,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height * 3` values.
    pub pixels: PixelsView<'a>,
}

impl Frame {
    /// The frame with its pixels borrowed.
    pub fn view(&self) -> FrameView<'_> {
        FrameView {
            t_s: self.t_s,
            width: self.width,
            height: self.height,
            pixels: self.pixels.view(),
        }
    }

    /// The (r, g, b) of pixel (x, y), 1.0 = full scale.
    pub fn rgb(&self, x: usize, y: usize) -> [f32; 3] {
        let i = (y * self.width + x) * 3;
        [self.pixels.value(i), self.pixels.value(i + 1), self.pixels.value(i + 2)]
    }
}

/// A stream of frames in increasing time order.
///
/// Sources check their own input (sizes agree, times increase) and report problems as errors naming
/// the file and frame.
pub trait FrameSource: Send {
    /// Frame size (width, height) in pixels, known before the first frame is read.
    fn size(&self) -> (usize, usize);

    /// Number of frames if known in advance (for progress bars).
    fn len_hint(&self) -> Option<usize>;

    /// The next frame, or `None` at the end.
    fn next_frame(&mut self) -> Result<Option<Frame>>;

    /// A short description of the input for headers and summaries.
    fn describe(&self) -> String;

    /// The input's own frame size before any resampling (the same as [`FrameSource::size`] unless
    /// the source resizes).
    fn source_size(&self) -> (usize, usize) {
        self.size()
    }
}

#[cfg(test)]
mod tests {
    use super::to_u16;

    /// Against the definition: the nearest integer (ties to even) of the clamped value × 65535.
    #[test]
    fn to_u16_rounds_to_the_nearest_code() {
        let nearest = |v: f32| (v.clamp(0.0, 1.0) * 65535.0).round_ties_even() as u16;
        for i in 0..=1_000_000u32 {
            let v = i as f32 / 1_000_000.0;
            assert_eq!(to_u16(v), nearest(v), "{v}");
        }
        for k in 0..=65535u32 {
            for v in [
                k as f32 / 65535.0,
                (k as f32 + 0.5) / 65535.0,
                (k as f32 - 0.5) / 65535.0,
            ] {
                assert_eq!(to_u16(v), nearest(v), "{v}");
            }
        }
        for (v, code) in [
            (-1.0, 0),
            (-0.0, 0),
            (2.0, 65535),
            (f32::INFINITY, 65535),
            (f32::NAN, 0),
        ] {
            assert_eq!(to_u16(v), code, "{v}");
        }
    }
}
