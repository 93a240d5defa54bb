//! Resampling of frames to a requested size (`--resize WxH`): area averaging (box filter) along an
//! axis that shrinks, bilinear interpolation along an axis that grows, computed in f32.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::frames::{Frame, FrameSource, Pixels};

/// Largest accepted side of a `WxH` size, in pixels.
pub const MAX_SIDE: usize = 1 << 16;

/// Parses a size written `WxH` (also `WXH`, e.g. `640x480`) into (width, height) in pixels. Both
/// must be whole numbers from 1 to [`MAX_SIDE`]. Bad values give [`Error::Parameter`] naming the
/// value.
pub fn parse_size(s: &str) -> Result<(usize, usize)> {
    let bad = || {
        Error::param(
            format!("size '{s}'"),
            format!("expected WIDTHxHEIGHT in pixels, each 1..={MAX_SIDE}, e.g. 640x480"),
        )
    };
    let (w, h) = s.trim().split_once(['x', 'X']).ok_or_else(bad)?;
    let parse = |v: &str| -> Result<usize> {
        let v = v.trim();
        if v.is_empty() || !v.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad());
        }
        match v.parse::<usize>() {
            Ok(n) if (1..=MAX_SIDE).contains(&n) => Ok(n),
            _ => Err(bad()),
        }
    };
    Ok((parse(w)?, parse(h)?))
}

/// Per-output-sample source taps along one axis: (first source index, weights summing to 1).
#[derive(Clone, Debug)]
struct Taps {
    start: Vec<usize>,
    weights: Vec<Vec<f32>>,
}

/// Resampling weights from `src` to `dst` samples, pixel centres aligned (the image's outer edges
/// map onto each other).
fn taps(src: usize, dst: usize) -> Taps {
    let mut start = Vec::with_capacity(dst);
    let mut weights = Vec::with_capacity(dst);
    let scale = src as f64 / dst as f64;
    for i in 0..dst {
        if dst < src {
            // Box filter: output pixel i covers source interval [i*scale, (i+1)*scale).
            let (a, b) = (i as f64 * scale, (i + 1) as f64 * scale);
            let s0 = a.floor() as usize;
            let s1 = (b.ceil() as usize).min(src);
            let w: Vec<f32> = (s0..s1)
                .map(|s| ((b.min(s as f64 + 1.0) - a.max(s as f64)) / scale) as f32)
                .collect();
            start.push(s0);
            weights.push(w);
        } else if dst > src {
            // Bilinear: the centre of output pixel i in source pixel coordinates.
            let x = ((i as f64 + 0.5) * scale - 0.5).clamp(0.0, (src - 1) as f64);
            let s0 = (x.floor() as usize).min(src - 1);
            let f = x - s0 as f64;
            if s0 + 1 < src && f > 0.0 {
                start.push(s0);
                weights.push(vec![(1.0 - f) as f32, f as f32]);
            } else {
                start.push(s0);
                weights.push(vec![1.0]);
            }
        } else {
            start.push(i);
            weights.push(vec![1.0]);
        }
    }
    Taps { start, weights }
}

/// Horizontal pass over `h0` rows of `w0` RGB pixels of any sample type, read through `get`.
fn horizontal<T: Copy + Sync>(src: &[T], get: impl Fn(T) -> f32 + Sync, w0: usize, tx: &Taps, out: &mut [f32]) {
    let w1 = tx.start.len();
    out.par_chunks_mut(w1 * 3).enumerate().for_each(|(y, row)| {
        let line = &src[y * w0 * 3..][..w0 * 3];
        for ((out, &s0), weights) in row.chunks_exact_mut(3).zip(&tx.start).zip(&tx.weights) {
            let mut acc = [0f32; 3];
            for (k, &wt) in weights.iter().enumerate() {
                let px = &line[(s0 + k) * 3..][..3];
                for (a, &v) in acc.iter_mut().zip(px) {
                    *a += wt * get(v);
                }
            }
            out.copy_from_slice(&acc);
        }
    });
}

/// Resamples a frame's pixels (`w0`×`h0`, interleaved RGB) to `w1`×`h1` f32 values with
/// 1.0 = full scale: horizontal pass, then vertical pass, rows in parallel.
pub fn resample(frame: &Frame, w1: usize, h1: usize) -> Vec<f32> {
    let (w0, h0) = (frame.width, frame.height);
    let tx = taps(w0, w1);
    let ty = taps(h0, h1);
    // Horizontal: h0 rows of w1 pixels.
    let mut mid = vec![0f32; h0 * w1 * 3];
    match &frame.pixels {
        Pixels::Rgb8(v) => horizontal(v, |x| x as f32 / 255.0, w0, &tx, &mut mid),
        Pixels::Grey8(v) => horizontal(&super::grey_to_rgb(v), |x| x as f32 / 255.0, w0, &tx, &mut mid),
        Pixels::Rgb16(v) => horizontal(v, |x| x as f32 / 65535.0, w0, &tx, &mut mid),
        Pixels::RgbF32(v) => horizontal(v, |x| x, w0, &tx, &mut mid),
        Pixels::Spectral(p) => horizontal(&p.display_srgb(), |x| x, w0, &tx, &mut mid),
    }
    // Vertical.
    let mut out = vec![0f32; h1 * w1 * 3];
    out.par_chunks_mut(w1 * 3).enumerate().for_each(|(y, row)| {
        for (k, &wt) in ty.weights[y].iter().enumerate() {
            let src = &mid[(ty.start[y] + k) * w1 * 3..][..w1 * 3];
            for (o, &s) in row.iter_mut().zip(src) {
                *o += wt * s;
            }
        }
    });
    out
}

/// How a frame of another aspect ratio is brought to the target size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Fit {
    /// Scale each axis on its own (the aspect ratio changes when the two differ).
    #[default]
    Stretch,
    /// Scale by the larger factor, keeping the aspect ratio, and cut the overflow equally from
    /// both sides.
    Crop,
    /// Scale by the smaller factor, keeping the aspect ratio, and fill the rest with black,
    /// equally on both sides.
    Pad,
}

impl Fit {
    /// Parses `stretch`, `crop` or `pad`.
    pub fn parse(s: &str) -> Result<Fit> {
        match s.trim().to_ascii_lowercase().as_str() {
            "stretch" => Ok(Fit::Stretch),
            "crop" => Ok(Fit::Crop),
            "pad" => Ok(Fit::Pad),
            _ => Err(Error::param(
                "--resize-fit",
                format!("'{s}' (use stretch, crop or pad)"),
            )),
        }
    }

    /// The size the frame is scaled to before cropping or padding to `to`: (w, h).
    pub fn scaled_size(self, from: (usize, usize), to: (usize, usize)) -> (usize, usize) {
        let (kx, ky) = (to.0 as f64 / from.0 as f64, to.1 as f64 / from.1 as f64);
        let k = match self {
            Fit::Stretch => return to,
            Fit::Crop => kx.max(ky),
            Fit::Pad => kx.min(ky),
        };
        let side = |n: usize, t: usize| {
            ((n as f64 * k).round() as usize)
                .clamp(1, MAX_SIDE)
                .max(if self == Fit::Crop { t } else { 1 })
        };
        let (w, h) = (side(from.0, to.0), side(from.1, to.1));
        match self {
            Fit::Pad => (w.min(to.0), h.min(to.1)),
            _ => (w, h),
        }
    }
}

/// Crops or pads interleaved RGB `src` (`sw` × `sh`) to `dw` × `dh`, centred, filling with 0.
fn crop_or_pad(src: &[f32], (sw, sh): (usize, usize), (dw, dh): (usize, usize)) -> Vec<f32> {
    let mut out = vec![0f32; dw * dh * 3];
    // Offsets of the source in the destination (positive: padding) or of the destination in the
    // source (cropping), per axis.
    let (ox, oy) = ((dw as isize - sw as isize) / 2, (dh as isize - sh as isize) / 2);
    for y in 0..dh {
        let sy = y as isize - oy;
        if sy < 0 || sy >= sh as isize {
            continue;
        }
        for x in 0..dw {
            let sx = x as isize - ox;
            if sx < 0 || sx >= sw as isize {
                continue;
            }
            let (d, s) = ((y * dw + x) * 3, (sy as usize * sw + sx as usize) * 3);
            out[d..d + 3].copy_from_slice(&src[s..s + 3]);
        }
    }
    out
}

/// A frame source whose frames are resized to (width, height) pixels.
///
/// Output pixels are [`Pixels::RgbF32`] (1.0 = full scale) whatever the input depth, so no
/// precision is lost to re-quantisation; when the input already has the target size, frames pass
/// through unchanged (their own pixel type). Shrinking averages the covered source area (box
/// filter, exact for integer factors), enlarging interpolates bilinearly; each axis is handled on
/// its own.
pub struct Resized<S> {
    inner: S,
    width: usize,
    height: usize,
    fit: Fit,
}

impl<S: FrameSource> Resized<S> {
    /// Wraps `inner` so its frames come out `width` × `height` pixels (both ≥ 1).
    pub fn new(inner: S, width: usize, height: usize) -> Result<Resized<S>> {
        if width == 0 || height == 0 {
            return Err(Error::param("--resize", format!("{width}x{height} has a zero side")));
        }
        Ok(Resized {
            inner,
            width,
            height,
            fit: Fit::Stretch,
        })
    }

    /// The same, bringing other aspect ratios to the size as `fit` says.
    pub fn with_fit(inner: S, width: usize, height: usize, fit: Fit) -> Result<Resized<S>> {
        let mut r = Resized::new(inner, width, height)?;
        r.fit = fit;
        Ok(r)
    }

    /// The wrapped source.
    pub fn inner(&self) -> &S {
        &self.inner
    }
}

impl<S: FrameSource> FrameSource for Resized<S> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn len_hint(&self) -> Option<usize> {
        self.inner.len_hint()
    }

    fn next_frame(&mut self) -> Result<Option<Frame>> {
        let Some(f) = self.inner.next_frame()? else {
            return Ok(None);
        };
        if (f.width, f.height) == (self.width, self.height) {
            return Ok(Some(f));
        }
        if matches!(f.pixels, Pixels::Spectral(_)) {
            return Err(Error::param(
                "--resize",
                format!(
                    "spectral frames are not resampled ({}x{} to {}x{}); give cubes at the size to simulate",
                    f.width, f.height, self.width, self.height
                ),
            ));
        }
        let to = (self.width, self.height);
        let scaled = self.fit.scaled_size((f.width, f.height), to);
        let mut data = resample(&f, scaled.0, scaled.1);
        if scaled != to {
            data = crop_or_pad(&data, scaled, to);
        }
        let pixels = Pixels::RgbF32(data);
        Ok(Some(Frame {
            t_s: f.t_s,
            width: self.width,
            height: self.height,
            pixels,
        }))
    }

    fn source_size(&self) -> (usize, usize) {
        self.inner.source_size()
    }

    fn describe(&self) -> String {
        let how = match self.fit {
            Fit::Stretch => "",
            Fit::Crop => " (aspect kept, cropped)",
            Fit::Pad => " (aspect kept, padded)",
        };
        format!(
            "{} resized to {}x{}{how}",
            self.inner.describe(),
            self.width,
            self.height
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 176 × 144 (CIF, 11:9) to the SDAVIS192's 188 × 192: crop scales by 192/144 to 235 × 192
    /// and cuts 47 columns; pad scales by 188/176 to 188 × 154 and adds 38 black rows.
    #[test]
    fn crop_and_pad_keep_the_aspect_ratio() {
        assert_eq!(Fit::Crop.scaled_size((176, 144), (188, 192)), (235, 192));
        assert_eq!(Fit::Pad.scaled_size((176, 144), (188, 192)), (188, 154));
        assert_eq!(Fit::Stretch.scaled_size((176, 144), (188, 192)), (188, 192));
        // A frame white on a centred 2 × 2 square of a 4 × 2 frame, padded into 4 × 4: rows 1 and
        // 2 hold the frame, rows 0 and 3 are black.
        let src: Vec<f32> = (0..8)
            .flat_map(|i| [if (1..3).contains(&(i % 4)) { 1.0 } else { 0.5 }; 3])
            .collect();
        let out = crop_or_pad(&src, (4, 2), (4, 4));
        assert!(out[..12].iter().all(|&v| v == 0.0) && out[36..].iter().all(|&v| v == 0.0));
        assert_eq!(&out[12..36], &src[..]);
        // Cropped to 2 × 2: the white centre.
        assert!(crop_or_pad(&src, (4, 2), (2, 2)).iter().all(|&v| v == 1.0));
        assert!(Fit::parse("squash").unwrap_err().to_string().contains("--resize-fit"));
    }

    struct One(Option<Frame>);
    impl FrameSource for One {
        fn size(&self) -> (usize, usize) {
            (4, 2)
        }
        fn len_hint(&self) -> Option<usize> {
            Some(1)
        }
        fn next_frame(&mut self) -> Result<Option<Frame>> {
            Ok(self.0.take())
        }
        fn describe(&self) -> String {
            "one".into()
        }
    }

    fn frame(w: usize, h: usize, f: impl Fn(usize, usize) -> [u16; 3]) -> Frame {
        let mut v = Vec::new();
        for y in 0..h {
            for x in 0..w {
                v.extend_from_slice(&f(x, y));
            }
        }
        Frame {
            t_s: 0.5,
            width: w,
            height: h,
            pixels: Pixels::Rgb16(v),
        }
    }

    #[test]
    fn parse_sizes() {
        assert_eq!(parse_size("640x480").unwrap(), (640, 480));
        assert_eq!(parse_size(" 32X16 ").unwrap(), (32, 16));
        for bad in [
            "640", "0x10", "10x", "x10", "-3x4", "3.5x4", "axb", "10x10x10", "70000x1", "",
        ] {
            let e = parse_size(bad).unwrap_err().to_string();
            assert!(e.contains(&format!("'{bad}'")), "{bad}: {e}");
        }
    }

    #[test]
    fn box_downscale_averages_exactly() {
        // 4x2 → 2x1: each output averages a 2x2 block.
        let f = frame(4, 2, |x, y| [(x * 1000 + y * 100) as u16, 65535, 0]);
        let v = resample(&f, 2, 1);
        let s = 65535.0;
        let expect0 = (0.0 + 1000.0 + 100.0 + 1100.0) / 4.0 / s;
        let expect1 = (2000.0 + 3000.0 + 2100.0 + 3100.0) / 4.0 / s;
        assert!((v[0] - expect0).abs() < 1e-7 && (v[3] - expect1).abs() < 1e-7, "{v:?}");
        assert!((v[1] - 1.0).abs() < 1e-6 && v[2] == 0.0);
    }

    #[test]
    fn non_integer_downscale_preserves_mean_and_constants() {
        let f = frame(7, 5, |x, y| [((x * 31 + y * 17) % 256 * 200) as u16, 30000, 0]);
        let v = resample(&f, 3, 2);
        let mean_in: f64 = (0..35).map(|i| f.pixels.value(i * 3) as f64).sum::<f64>() / 35.0;
        let mean_out: f64 = (0..6).map(|i| v[i * 3] as f64).sum::<f64>() / 6.0;
        assert!((mean_in - mean_out).abs() < 1e-5, "{mean_in} vs {mean_out}");
        assert!(v.chunks(3).all(|p| (p[1] - 30000.0 / 65535.0).abs() < 1e-6));
    }

    #[test]
    fn bilinear_upscale() {
        // 2x1 → 4x1: centres at source x = -0.25, 0.25, 0.75, 1.25 (clamped).
        let f = frame(2, 1, |x, _| [(x * 40000) as u16, 0, 0]);
        let v: Vec<f32> = resample(&f, 4, 1).chunks(3).map(|p| p[0] * 65535.0).collect();
        let expect = [0.0, 10000.0, 30000.0, 40000.0];
        for (a, b) in v.iter().zip(expect) {
            assert!((a - b).abs() < 0.05, "{v:?}");
        }
    }

    #[test]
    fn wrapper_outputs_f32_and_passes_same_size() {
        let f = frame(4, 2, |_, _| [1, 2, 3]);
        let mut r = Resized::new(One(Some(f.clone())), 2, 2).unwrap();
        assert_eq!(r.size(), (2, 2));
        let out = r.next_frame().unwrap().unwrap();
        assert_eq!((out.width, out.height, out.t_s), (2, 2, 0.5));
        assert!(matches!(out.pixels, Pixels::RgbF32(_)));
        assert!(r.next_frame().unwrap().is_none());
        let mut same = Resized::new(One(Some(f.clone())), 4, 2).unwrap();
        assert_eq!(same.next_frame().unwrap().unwrap(), f);
        assert!(Resized::new(One(None), 0, 2).is_err());
    }
}
