//! Robust frame statistics: a few wild pixels must not decide a whole frame's colour.
//!
//! Under `--realism typical` naive integration lets a hot pixel reach L = +20 (e^20 ≈ 5·10⁸ times
//! full scale), so in a plain mean of linear values a handful of pixels outweigh the rest of the
//! frame and grey world's gains become arbitrary. Two defences, both in log space:
//!
//! * **Winsorised channel means** ([`LogBounds`]): each channel's L is clamped to its
//!   [`TRIM`] and 1 − [`TRIM`] quantiles before it is exponentiated and averaged, so at most a
//!   fraction [`TRIM`] of the pixels at either end can move the mean, and then only as far as the
//!   quantile. The quantiles come from a fixed regular subsample of the mosaic ([`SAMPLES`] per
//!   channel at most), so the statistic costs a small, constant amount per frame and is the same
//!   whatever the thread count. On a frame whose values all lie inside the bounds the means are the
//!   plain means.
//! * **Hot-pixel masking** ([`PixelMask`]): pixels known to be hot (from the hot-pixel detector of
//!   [`crate::denoise`]) are replaced by the median of their same-channel neighbours (one CFA tile
//!   apart) before anything else sees the frame, so they neither skew a statistic nor spread
//!   through demosaicking.

use crate::sensor::Cfa;

/// Fraction of each channel's samples clamped at either end for the channel means.
pub const TRIM: f64 = 0.01;
/// Most samples per channel the quantiles are taken from.
pub const SAMPLES: usize = 4096;

/// Per-channel bounds on L (R, G, B, W), from quantiles of a subsample.
#[derive(Clone, Debug)]
pub struct LogBounds {
    width: usize,
    /// Tile rows and columns between samples.
    step: (usize, usize),
    tile: (usize, usize),
    /// Channel index of each tile position, row-major.
    channels: Vec<u8>,
    scratch: [Vec<f32>; 4],
}

impl LogBounds {
    /// The sampler for a `width × height` mosaic with `cfa`.
    pub fn new(cfa: &Cfa, width: usize, height: usize) -> LogBounds {
        let (tw, th) = (cfa.tile_width(), cfa.tile_height());
        let tiles_x = width.div_ceil(tw).max(1);
        let tiles_y = height.div_ceil(th).max(1);
        // Each tile gives every channel at least one sample: sample about SAMPLES tiles.
        let ratio = ((tiles_x * tiles_y) as f64 / SAMPLES as f64).sqrt().max(1.0);
        let step = (ratio.ceil() as usize, ratio.ceil() as usize);
        let channels = (0..th)
            .flat_map(|y| (0..tw).map(move |x| (x, y)))
            .map(|(x, y)| cfa.channel_at(x, y).index() as u8)
            .collect();
        LogBounds {
            width,
            step,
            tile: (tw, th),
            channels,
            scratch: Default::default(),
        }
    }

    /// The [`TRIM`] and 1 − [`TRIM`] quantiles of each channel's L in `log` (`None` for a channel
    /// the CFA lacks). Non-finite values are left out.
    pub fn bounds(&mut self, log: &[f32]) -> [Option<(f32, f32)>; 4] {
        let (tw, th) = self.tile;
        let w = self.width.max(1);
        let h = log.len() / w;
        for s in &mut self.scratch {
            s.clear();
        }
        let mut ty = 0;
        while ty * th < h {
            let mut tx = 0;
            while tx * tw < w {
                for (k, &c) in self.channels.iter().enumerate() {
                    let (x, y) = (tx * tw + k % tw, ty * th + k / tw);
                    if x < w && y < h {
                        let v = log[y * w + x];
                        if v.is_finite() {
                            self.scratch[c as usize & 3].push(v);
                        }
                    }
                }
                tx += self.step.0;
            }
            ty += self.step.1;
        }
        std::array::from_fn(|c| quantiles(&mut self.scratch[c], TRIM))
    }
}

/// The `q` and 1 − `q` quantiles of `v` (reordered in place), nearest rank; `None` when empty.
pub fn quantiles(v: &mut [f32], q: f64) -> Option<(f32, f32)> {
    if v.is_empty() {
        return None;
    }
    let n = v.len();
    let lo_k = ((q * n as f64).floor() as usize).min(n - 1);
    let hi_k = (((1.0 - q) * n as f64).ceil() as usize).clamp(1, n) - 1;
    let (_, &mut lo, _) = v.select_nth_unstable_by(lo_k, f32::total_cmp);
    let (_, &mut hi, _) = v.select_nth_unstable_by(hi_k, f32::total_cmp);
    Some((lo, hi.max(lo)))
}

/// Pixels to replace by the median of their same-channel neighbours.
#[derive(Clone, Debug, Default)]
pub struct PixelMask {
    width: usize,
    height: usize,
    tile: (usize, usize),
    /// Masked pixel indices (y · width + x), increasing.
    pixels: Vec<u32>,
    masked: Vec<bool>,
}

impl PixelMask {
    /// A mask of `pixels` (indices y · width + x) on a `width × height` mosaic with `cfa`.
    pub fn new(cfa: &Cfa, width: usize, height: usize, mut pixels: Vec<u32>) -> PixelMask {
        pixels.retain(|&p| (p as usize) < width * height);
        pixels.sort_unstable();
        pixels.dedup();
        let mut masked = vec![false; width * height];
        for &p in &pixels {
            masked[p as usize] = true;
        }
        PixelMask {
            width,
            height,
            tile: (cfa.tile_width(), cfa.tile_height()),
            pixels,
            masked,
        }
    }

    /// True when no pixel is masked.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// Number of masked pixels.
    pub fn len(&self) -> usize {
        self.pixels.len()
    }

    /// Replaces every masked pixel of `log` by the median of its unmasked same-channel neighbours
    /// (the 8 pixels one CFA tile away, inside the frame); a pixel with none keeps its value.
    pub fn apply(&self, log: &mut [f32]) {
        let (w, h) = (self.width as isize, self.height as isize);
        let (tw, th) = (self.tile.0 as isize, self.tile.1 as isize);
        let mut near = Vec::with_capacity(8);
        for &p in &self.pixels {
            let (x, y) = ((p as usize % self.width) as isize, (p as usize / self.width) as isize);
            near.clear();
            for dy in [-th, 0, th] {
                for dx in [-tw, 0, tw] {
                    let (nx, ny) = (x + dx, y + dy);
                    if (dx, dy) == (0, 0) || nx < 0 || ny < 0 || nx >= w || ny >= h {
                        continue;
                    }
                    let q = (ny * w + nx) as usize;
                    if !self.masked[q] {
                        near.push(log[q]);
                    }
                }
            }
            if !near.is_empty() {
                near.sort_unstable_by(f32::total_cmp);
                let m = near.len();
                log[p as usize] = if m % 2 == 1 {
                    near[m / 2]
                } else {
                    0.5 * (near[m / 2 - 1] + near[m / 2])
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_by_nearest_rank() {
        let mut v: Vec<f32> = (0..100).rev().map(|i| i as f32).collect();
        assert_eq!(quantiles(&mut v, 0.01), Some((1.0, 98.0)));
        assert_eq!(quantiles(&mut [3.0], 0.01), Some((3.0, 3.0)));
        assert_eq!(quantiles(&mut [], 0.01), None);
    }

    #[test]
    fn bounds_ignore_a_few_wild_pixels_and_sample_every_channel() {
        let cfa = Cfa::parse("RG/GB").unwrap();
        let (w, h) = (64, 48);
        // Each channel at its own level, with 0.1 % of the pixels at +20.
        let level = [-1.0f32, -0.5, -2.0, 0.0];
        let mut log: Vec<f32> = (0..w * h)
            .map(|k| level[cfa.channel_at(k % w, k / w).index()])
            .collect();
        for k in [5 * w + 9, 20 * w + 31, 40 * w + 2] {
            log[k] = 20.0;
        }
        let mut b = LogBounds::new(&cfa, w, h);
        let got = b.bounds(&log);
        for c in 0..3 {
            assert_eq!(got[c], Some((level[c], level[c])), "channel {c}");
        }
        assert_eq!(got[3], None);
    }

    #[test]
    fn masked_pixels_take_their_same_channel_neighbours_median() {
        let cfa = Cfa::parse("RG/GB").unwrap();
        let (w, h) = (8, 8);
        // R pixels (even x, even y) at 1, everything else at 5; a hot R pixel at (4, 4).
        let mut log: Vec<f32> = (0..64)
            .map(|k| if (k % w) % 2 == 0 && (k / w) % 2 == 0 { 1.0 } else { 5.0 })
            .collect();
        log[4 * w + 4] = 20.0;
        // Its neighbour two pixels right is hot too: masked, so not used.
        log[4 * w + 6] = 18.0;
        let m = PixelMask::new(&cfa, w, h, vec![4 * 8 + 6, 4 * 8 + 4, 999]);
        assert_eq!(m.len(), 2);
        m.apply(&mut log);
        assert_eq!(log[4 * w + 4], 1.0);
        assert_eq!(log[4 * w + 6], 1.0);
        assert_eq!(log[4 * w + 5], 5.0);
    }
}
