//! RGB frames as the metrics see them: sRGB-encoded `f32` values in 0..=1, read from PNG (8- or
//! 16-bit, RGB, RGBA or grey; alpha is ignored, grey is replicated to R = G = B), plus their BT.601
//! luma plane.

use std::path::Path;

use super::colour::luma_bt601;
use crate::error::{Error, Result, ResultExt};

/// An sRGB-encoded RGB image, interleaved, row-major, origin top-left.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `width · height · 3` values in 0..=1 (8-bit values v are v / 255, 16-bit v / 65535).
    pub data: Vec<f32>,
}

impl RgbImage {
    /// Reads an image file (PNG, or any format the `image` crate knows by content). Errors name the
    /// file.
    pub fn read(path: &Path) -> Result<RgbImage> {
        let reader = image::ImageReader::open(path)
            .at(path)?
            .with_guessed_format()
            .at(path)?;
        let img = reader.decode().map_err(|e| match e {
            image::ImageError::IoError(io) => Error::io(path, io),
            other => Error::format(path, "image", other.to_string()),
        })?;
        let rgb = img.into_rgb32f();
        Ok(RgbImage {
            width: rgb.width() as usize,
            height: rgb.height() as usize,
            data: rgb.into_raw(),
        })
    }

    /// The luma plane Y' = 0.299 R' + 0.587 G' + 0.114 B' of the encoded values (the grey frame
    /// EVREAL scores; see [`super::colour::LUMA_BT601`]), clipped to 0..=1 as EVREAL clips its
    /// frames.
    pub fn luma(&self) -> Vec<f64> {
        self.data
            .chunks_exact(3)
            .map(|p| luma_bt601([p[0] as f64, p[1] as f64, p[2] as f64]).clamp(0.0, 1.0))
            .collect()
    }

    /// Pixel (x, y) as `f64` sRGB-encoded values.
    #[inline]
    pub fn rgb(&self, x: usize, y: usize) -> [f64; 3] {
        let i = 3 * (y * self.width + x);
        [self.data[i] as f64, self.data[i + 1] as f64, self.data[i + 2] as f64]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_8_and_16_bit_png_at_full_scale() {
        let dir = tempfile::tempdir().unwrap();
        let p8 = dir.path().join("a.png");
        image::RgbImage::from_raw(2, 1, vec![0, 128, 255, 10, 20, 30])
            .unwrap()
            .save(&p8)
            .unwrap();
        let a = RgbImage::read(&p8).unwrap();
        assert_eq!((a.width, a.height), (2, 1));
        assert_eq!(a.data[1], 128.0 / 255.0);
        assert_eq!(a.data[2], 1.0);
        let p16 = dir.path().join("b.png");
        let buf: image::ImageBuffer<image::Rgb<u16>, Vec<u16>> =
            image::ImageBuffer::from_raw(1, 1, vec![0, 32768, 65535]).unwrap();
        buf.save(&p16).unwrap();
        let b = RgbImage::read(&p16).unwrap();
        assert_eq!(b.data, vec![0.0, 32768.0 / 65535.0, 1.0]);
        let l = b.luma();
        assert!((l[0] - (0.587 * (32768.0f32 / 65535.0) as f64 + 0.114)).abs() < 1e-12);
    }

    #[test]
    fn errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("none.png");
        assert!(RgbImage::read(&missing).unwrap_err().to_string().contains("none.png"));
        let bad = dir.path().join("bad.png");
        std::fs::write(&bad, b"\x89PNG\r\n\x1a\nnot really").unwrap();
        assert!(RgbImage::read(&bad).unwrap_err().to_string().contains("bad.png"));
    }
}
