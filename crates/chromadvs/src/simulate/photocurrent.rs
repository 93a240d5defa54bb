//! Input pixels to photocurrent: decode the input's transfer curve, then weight the three primaries
//! by the QE of the pixel's CFA channel (see [`crate::sensor`]).

use crate::frames::PixelsView;
use crate::sensor::{Channel, InputGamma, Sensor};
use crate::spectral::{SpectralBasis, SpectralPlane};
use std::sync::Arc;

/// Per-row-phase tables that turn one row of RGB values into per-pixel photocurrents.
pub(crate) struct Photocurrent {
    width: usize,
    gamma: InputGamma,
    /// For each row of the CFA tile: the channel index of every column.
    channel_rows: Vec<Vec<u8>>,
    /// For each row of the CFA tile: the weights of the three primaries as planes (w_R of every
    /// column, then w_G, then w_B), which the 8-bit path loads as plain vectors.
    weight_planes: Vec<[Vec<f32>; 3]>,
    /// 8-bit value → linear light.
    lut8: Vec<f32>,
    /// 16-bit value → linear light, built on first use.
    lut16: Vec<f32>,
    /// For spectral frames: the basis they were built for and, per channel, what each basis
    /// spectrum at weight 1 gives ([`crate::spectral::SpectralBasis::channel_weights`]).
    spectral: Option<(Arc<SpectralBasis>, [Vec<f32>; 4])>,
    /// The sensor, for the spectral weights of a new basis.
    sensor: Sensor,
}

impl Photocurrent {
    pub fn new(sensor: &Sensor, gamma: InputGamma) -> Photocurrent {
        let th = sensor.cfa.tile_height();
        let weights: Vec<[f32; 3]> = Channel::ALL
            .iter()
            .map(|&c| {
                let w = sensor.channel_weights(c);
                [w[0] as f32, w[1] as f32, w[2] as f32]
            })
            .collect();
        let channel_rows: Vec<Vec<u8>> = (0..th)
            .map(|y| {
                (0..sensor.width)
                    .map(|x| sensor.channel_at(x, y).index() as u8)
                    .collect()
            })
            .collect();
        let weight_planes = channel_rows
            .iter()
            .map(|row| [0, 1, 2].map(|k| row.iter().map(|&c| weights[c as usize][k]).collect()))
            .collect();
        let lut8 = (0..256).map(|v| gamma.decode(v as f32 / 255.0)).collect();
        Photocurrent {
            width: sensor.width,
            gamma,
            channel_rows,
            weight_planes,
            lut8,
            lut16: Vec::new(),
            spectral: None,
            sensor: sensor.clone(),
        }
    }

    /// Makes sure the tables needed for `pixels` exist (the 16-bit table is 256 KiB, built lazily).
    /// A spectral frame's basis weights are integrated once per basis.
    pub fn prepare(&mut self, pixels: PixelsView<'_>) {
        if matches!(pixels, PixelsView::Rgb16(_)) && self.lut16.is_empty() {
            self.lut16 = (0..65536).map(|v| self.gamma.decode(v as f32 / 65535.0)).collect();
        }
        if let PixelsView::Spectral(p) = pixels {
            let same = self
                .spectral
                .as_ref()
                .is_some_and(|(b, _)| Arc::ptr_eq(b, &p.basis) || **b == *p.basis);
            if !same {
                let w = p
                    .basis
                    .channel_weights(&self.sensor)
                    .map(|v| v.iter().map(|&x| x as f32).collect());
                self.spectral = Some((p.basis.clone(), w));
            }
        }
    }

    /// Channel indices (R=0, G=1, B=2, W=3) of row `y`.
    #[inline]
    pub fn channels(&self, y: usize) -> &[u8] {
        &self.channel_rows[y % self.channel_rows.len()]
    }

    /// Photocurrent of every pixel of row `y` into `out` (length = width).
    #[inline(always)]
    pub fn row(&self, pixels: PixelsView<'_>, y: usize, out: &mut [f32]) {
        self.row_plus(pixels, y, out, 0.0);
    }

    /// Photocurrent plus `offset`, I + offset, of every pixel of row `y` into `out` (adding 0 changes
    /// nothing, so [`Photocurrent::row`] is this with 0).
    #[inline(always)]
    pub fn row_plus(&self, pixels: PixelsView<'_>, y: usize, out: &mut [f32], offset: f32) {
        let w = self.width;
        let [wr, wg, wb] = &self.weight_planes[y % self.weight_planes.len()];
        let (wr, wg, wb) = (&wr[..w], &wg[..w], &wb[..w]);
        let out = &mut out[..w];
        if let PixelsView::Spectral(p) = pixels {
            self.spectral_row(p, y, out, offset);
            return;
        }
        let start = y * w * 3;
        match pixels {
            PixelsView::Rgb8(v) => {
                let row = &v[start..start + 3 * w];
                let lut: &[f32; 256] = self.lut8[..256].try_into().unwrap();
                // Blocks of 16 into a local array, so the compiler sees that the output cannot
                // alias the tables and vectorises the lookups (u8 indices need no bounds checks).
                const B: usize = 16;
                let blocks = w / B;
                for i in 0..blocks {
                    let o = i * B;
                    let px: &[u8; 3 * B] = row[3 * o..3 * (o + B)].try_into().unwrap();
                    let wr: &[f32; B] = wr[o..o + B].try_into().unwrap();
                    let wg: &[f32; B] = wg[o..o + B].try_into().unwrap();
                    let wb: &[f32; B] = wb[o..o + B].try_into().unwrap();
                    let mut block = [0.0f32; B];
                    for j in 0..B {
                        let (r, g, b) = (px[3 * j], px[3 * j + 1], px[3 * j + 2]);
                        block[j] = wr[j] * lut[r as usize] + wg[j] * lut[g as usize] + wb[j] * lut[b as usize] + offset;
                    }
                    out[o..o + B].copy_from_slice(&block);
                }
                weighted(out, [wr, wg, wb], blocks * B, offset, |i| lut[row[i] as usize]);
            }
            PixelsView::Grey8(v) => {
                // R = G = B: one lookup per pixel, weighted exactly as the RGB path weights three
                // equal values (same products, same order of the sums), so the photocurrent is
                // bit-for-bit that of the same frame as Rgb8.
                let row = &v[y * w..(y + 1) * w];
                let lut: &[f32; 256] = self.lut8[..256].try_into().unwrap();
                const B: usize = 16;
                let blocks = w / B;
                for i in 0..blocks {
                    let o = i * B;
                    let px: &[u8; B] = row[o..o + B].try_into().unwrap();
                    let wr: &[f32; B] = wr[o..o + B].try_into().unwrap();
                    let wg: &[f32; B] = wg[o..o + B].try_into().unwrap();
                    let wb: &[f32; B] = wb[o..o + B].try_into().unwrap();
                    let mut block = [0.0f32; B];
                    for j in 0..B {
                        let l = lut[px[j] as usize];
                        block[j] = wr[j] * l + wg[j] * l + wb[j] * l + offset;
                    }
                    out[o..o + B].copy_from_slice(&block);
                }
                weighted(out, [wr, wg, wb], blocks * B, offset, |i| lut[row[i / 3] as usize]);
            }
            PixelsView::Rgb16(v) => {
                let row = &v[start..start + 3 * w];
                let lut = &self.lut16[..65536];
                weighted(out, [wr, wg, wb], 0, offset, |i| lut[row[i] as usize]);
            }
            PixelsView::RgbF32(v) => {
                let row = &v[start..start + 3 * w];
                match self.gamma {
                    InputGamma::Srgb => {
                        // Blocks of 16 pixels decoded into a local array first, so the branch-free
                        // decode vectorises (it was three quarters of a stimulus's simulation time);
                        // the values and their weighting are those of the scalar loop.
                        const B: usize = 16;
                        let blocks = w / B;
                        for i in 0..blocks {
                            let o = i * B;
                            let px: &[f32; 3 * B] = row[3 * o..3 * (o + B)].try_into().unwrap();
                            let mut lin = [0.0f32; 3 * B];
                            for (l, &v) in lin.iter_mut().zip(px) {
                                *l = super::fastmath::srgb_to_linear(v);
                            }
                            weighted(
                                &mut out[o..o + B],
                                [&wr[o..o + B], &wg[o..o + B], &wb[o..o + B]],
                                0,
                                offset,
                                |k| lin[k],
                            );
                        }
                        weighted(out, [wr, wg, wb], blocks * B, offset, |i| {
                            super::fastmath::srgb_to_linear(row[i])
                        })
                    }
                    InputGamma::Linear => weighted(out, [wr, wg, wb], 0, offset, |i| self.gamma.decode(row[i])),
                }
            }
            PixelsView::Spectral(_) => unreachable!("handled above"),
        }
    }

    /// Row `y` of a spectral frame: I = Σ_m a_m · w_c[m] for the pixel's channel c, plus `offset`
    /// (the input gamma does not apply: the weights are radiance).
    fn spectral_row(&self, p: &SpectralPlane, y: usize, out: &mut [f32], offset: f32) {
        let (_, weights) = self.spectral.as_ref().expect("prepare() saw this basis");
        let m = p.basis.len();
        let channels = self.channels(y);
        let row = &p.weights[y * self.width * m..(y + 1) * self.width * m];
        for ((o, a), &c) in out[..self.width].iter_mut().zip(row.chunks_exact(m)).zip(channels) {
            let wc = &weights[c as usize];
            *o = a.iter().zip(wc).map(|(a, w)| a * w).sum::<f32>() + offset;
        }
    }
}

/// `out[x] = w_R·decode(3x) + w_G·decode(3x + 1) + w_B·decode(3x + 2) + offset` for the columns from
/// `x0` on, `decode(i)` being the linear value of the row's i-th sample.
#[inline(always)]
fn weighted(out: &mut [f32], [wr, wg, wb]: [&[f32]; 3], x0: usize, offset: f32, decode: impl Fn(usize) -> f32) {
    for x in x0..out.len() {
        out[x] = wr[x] * decode(3 * x) + wg[x] * decode(3 * x + 1) + wb[x] * decode(3 * x + 2) + offset;
    }
}

#[cfg(test)]
mod spectral_tests {
    use super::*;
    use crate::frames::Pixels;
    use crate::sensor::presets::preset;
    use crate::spectral::basis::tents;
    use crate::spectral::{SpectralBasis, Spectrum};

    /// A narrow line (a 2 nm tent at 650 nm in a cube with bands at 649, 650 and 651 nm) gives each
    /// channel a photocurrent in the ratio of its QE at 650 nm, and a flat white (1 in every band)
    /// gives the most sensitive channel exactly 1.
    #[test]
    fn spectral_pixels_integrate_against_the_qe() {
        let sensor = preset("sdavis192").unwrap().with_size(2, 2);
        let bands = [300.0, 649.0, 650.0, 651.0, 1100.0];
        let basis = Arc::new(SpectralBasis::new("test", tents(&bands), Spectrum::flat(1.0)));
        let line: Vec<f32> = [0.0, 0.0, 1.0, 0.0, 0.0].repeat(4);
        let white: Vec<f32> = vec![1.0; 20];
        let mut p = Photocurrent::new(&sensor, InputGamma::Linear);
        let plane = |weights| {
            Pixels::Spectral(SpectralPlane {
                basis: basis.clone(),
                weights,
            })
        };
        let (l, w) = (plane(line), plane(white));
        p.prepare(l.view());
        let mut row0 = [0f32; 2];
        let mut row1 = [0f32; 2];
        p.row(l.view(), 0, &mut row0);
        p.row(l.view(), 1, &mut row1);
        // RG/BW: (0,0) R, (1,0) G, (0,1) B, (1,1) W.
        let qe = |c| sensor.qe.value(c, 650.0);
        let ratio = |a: f32, b: f32| a as f64 / b as f64;
        assert!((ratio(row0[1], row0[0]) - qe(Channel::G) / qe(Channel::R)).abs() < 1e-3);
        assert!((ratio(row1[0], row0[0]) - qe(Channel::B) / qe(Channel::R)).abs() < 1e-3);
        assert!((ratio(row1[1], row0[0]) - qe(Channel::W) / qe(Channel::R)).abs() < 1e-3);
        p.prepare(w.view());
        p.row(w.view(), 1, &mut row1);
        assert!((row1[1] - 1.0).abs() < 1e-6, "W sees white as 1: {row1:?}");
    }
}

#[cfg(test)]
mod grey_tests {
    use super::*;
    use crate::frames::Pixels;
    use crate::sensor::presets::preset;

    /// A grey frame is the RGB frame with R = G = B: every pixel's photocurrent is the same to the
    /// bit, on a mono and a Bayer sensor, for both input curves, with and without an offset, at a
    /// width that leaves a partial block of 16.
    #[test]
    fn grey_is_rgb_with_equal_channels() {
        for name in ["mono", "davis346-color"] {
            let (w, h) = (53, 4);
            let sensor = preset(name).unwrap().with_size(w, h);
            let grey: Vec<u8> = (0..w * h).map(|i| (i * 37 % 256) as u8).collect();
            let rgb = crate::frames::grey_to_rgb(&grey);
            assert_eq!(rgb[3 * 5..3 * 6], [grey[5]; 3]);
            for gamma in [InputGamma::Srgb, InputGamma::Linear] {
                let p = Photocurrent::new(&sensor, gamma);
                let (g, c) = (Pixels::Grey8(grey.clone()), Pixels::Rgb8(rgb.clone()));
                for offset in [0.0, 1e-3] {
                    for y in 0..h {
                        let (mut a, mut b) = (vec![0f32; w], vec![0f32; w]);
                        p.row_plus(g.view(), y, &mut a, offset);
                        p.row_plus(c.view(), y, &mut b, offset);
                        let (a, b): (Vec<u32>, Vec<u32>) = (
                            a.iter().map(|v| v.to_bits()).collect(),
                            b.iter().map(|v| v.to_bits()).collect(),
                        );
                        assert_eq!(a, b, "{name} {gamma:?} offset {offset} row {y}");
                    }
                }
            }
        }
    }
}
