//! Bilinear demosaicking for any CFA, as normalised convolution: each channel's samples, weighted by
//! a separable tent kernel k(dx, dy) = (1 − |dx|/T_w)(1 − |dy|/T_h) over the CFA tile size
//! T_w × T_h, divided by the sum of the weights of the samples present. On a 2 × 2 tile the kernel is
//! [½ 1 ½] ⊗ [½ 1 ½], i.e. textbook bilinear interpolation; at the borders the division renormalises
//! over the samples inside the frame; a measured sample keeps its own value.

use crate::sensor::{Cfa, Channel};
use rayon::prelude::*;

/// Bilinear interpolation prepared for one CFA and size.
#[derive(Clone, Debug)]
pub struct Bilinear {
    width: usize,
    height: usize,
    cfa: Cfa,
    kx: Vec<f32>,
    ky: Vec<f32>,
    /// Per channel and tile row: 1 where the column holds the channel, else 0.
    masks: [Vec<Vec<f32>>; 4],
    /// Per channel: 1 / (sum of kernel weights of that channel's samples) at every pixel, or 0 where
    /// no sample is in reach.
    inv_den: [Vec<f32>; 4],
    /// Horizontal-pass buffer.
    hrows: Vec<f32>,
}

fn tent(t: usize) -> Vec<f32> {
    // Taps for d = −(t−1) ..= t−1.
    (0..2 * t - 1)
        .map(|i| {
            let d = i as f32 - (t as f32 - 1.0);
            1.0 - d.abs() / t as f32
        })
        .collect()
}

impl Bilinear {
    /// Prepares the kernel normalisation for `cfa` on a `width × height` sensor.
    pub fn new(cfa: &Cfa, width: usize, height: usize) -> Bilinear {
        let masks = std::array::from_fn(|c| {
            (0..cfa.tile_height())
                .map(|r| {
                    (0..width)
                        .map(|x| (cfa.channel_at(x, r) == Channel::ALL[c]) as u8 as f32)
                        .collect()
                })
                .collect()
        });
        let mut b = Bilinear {
            width,
            height,
            cfa: cfa.clone(),
            kx: tent(cfa.tile_width()),
            ky: tent(cfa.tile_height()),
            masks,
            inv_den: Default::default(),
            hrows: vec![0.0; width * height],
        };
        let ones = vec![1.0f32; width * height];
        for ch in cfa.channels() {
            let mut den = vec![0.0f32; width * height];
            b.convolve(&ones, ch, &mut den);
            b.inv_den[ch.index()] = den.iter().map(|&d| if d > 0.0 { 1.0 / d } else { 0.0 }).collect();
        }
        b
    }

    /// Σ k · value over the samples of `ch` (unnormalised), into `out`.
    fn convolve(&mut self, values: &[f32], ch: Channel, out: &mut [f32]) {
        let (w, h) = (self.width, self.height);
        let (tw, th) = (self.cfa.tile_width(), self.cfa.tile_height());
        let (rx, ry) = (tw - 1, th - 1);
        let masks = &self.masks[ch.index()];
        let row_has: Vec<bool> = masks.iter().map(|m| m.iter().any(|&v| v > 0.0)).collect();
        let kx = &self.kx;
        // Horizontal pass over the rows that hold samples of `ch` (other rows contribute nothing).
        self.hrows.par_chunks_mut(w).enumerate().for_each(|(y, hr)| {
            if !row_has[y % th] {
                return;
            }
            let src = &values[y * w..(y + 1) * w];
            let mask = &masks[y % th];
            hr.iter_mut().for_each(|v| *v = 0.0);
            for (t, &k) in kx.iter().enumerate() {
                // Tap offset d = t − rx: hr[x] += k · mask[x + d] · src[x + d].
                let d = t as isize - rx as isize;
                let (lo, hi) = ((-d).max(0) as usize, (w as isize - d.max(0)).max(0) as usize);
                if hi <= lo {
                    continue;
                }
                let (so, eo) = ((lo as isize + d) as usize, (hi as isize + d) as usize);
                for ((h, &m), &v) in hr[lo..hi].iter_mut().zip(&mask[so..eo]).zip(&src[so..eo]) {
                    *h += k * m * v;
                }
            }
        });
        // Vertical pass.
        let (hrows, ky) = (&self.hrows, &self.ky);
        out.par_chunks_mut(w).enumerate().for_each(|(y, o)| {
            o.iter_mut().for_each(|v| *v = 0.0);
            let lo = y.saturating_sub(ry);
            let hi = (y + ry).min(h - 1);
            for yy in lo..=hi {
                if !row_has[yy % th] {
                    continue;
                }
                let k = ky[yy + ry - y];
                let src = &hrows[yy * w..(yy + 1) * w];
                for (v, s) in o.iter_mut().zip(src) {
                    *v += k * s;
                }
            }
        });
    }

    /// Interpolates channel `ch` of the linear `mosaic` into `out` (one value per pixel).
    pub fn channel(&mut self, mosaic: &[f32], ch: Channel, out: &mut [f32]) {
        if self.inv_den[ch.index()].is_empty() {
            out.iter_mut().for_each(|v| *v = 0.0);
            return;
        }
        self.convolve(mosaic, ch, out);
        let inv = &self.inv_den[ch.index()];
        out.par_iter_mut().zip(inv.par_iter()).for_each(|(v, i)| *v *= i);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bayer_taps_are_the_textbook_averages() {
        let cfa = Cfa::parse("RG/GB").unwrap();
        let (w, h) = (6, 6);
        // An arbitrary mosaic; check a few pixels against hand-written neighbour averages.
        let m: Vec<f32> = (0..w * h).map(|k| ((k * 37) % 11) as f32).collect();
        let mut b = Bilinear::new(&cfa, w, h);
        let mut g = vec![0.0; w * h];
        let mut r = vec![0.0; w * h];
        b.channel(&m, Channel::G, &mut g);
        b.channel(&m, Channel::R, &mut r);
        let at = |x: usize, y: usize| m[y * w + x];
        // G at the R pixel (2, 2): mean of its four G neighbours.
        let want = (at(1, 2) + at(3, 2) + at(2, 1) + at(2, 3)) / 4.0;
        assert!((g[2 * w + 2] - want).abs() < 1e-5);
        // R at the B pixel (3, 3): mean of its four diagonal R neighbours.
        let want = (at(2, 2) + at(4, 2) + at(2, 4) + at(4, 4)) / 4.0;
        assert!((r[3 * w + 3] - want).abs() < 1e-5);
        // R at the G pixel (3, 2): mean of left and right.
        let want = (at(2, 2) + at(4, 2)) / 2.0;
        assert!((r[2 * w + 3] - want).abs() < 1e-5);
        // Measured samples keep their value; the top-left corner G uses the samples inside.
        assert_eq!(r[2 * w + 2], at(2, 2));
        let want = (at(1, 0) + at(0, 1)) / 2.0;
        assert!((g[0] - want).abs() < 1e-5);
    }
}
