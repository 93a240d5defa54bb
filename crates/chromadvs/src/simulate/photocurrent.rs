//! Input pixels to photocurrent: decode the input's transfer curve, then weight the three primaries
//! by the QE of the pixel's CFA channel (see [`crate::sensor`]).

use crate::frames::Pixels;
use crate::sensor::{Channel, InputGamma, Sensor};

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
        }
    }

    /// Makes sure the tables needed for `pixels` exist (the 16-bit table is 256 KiB, built lazily).
    pub fn prepare(&mut self, pixels: &Pixels) {
        if matches!(pixels, Pixels::Rgb16(_)) && self.lut16.is_empty() {
            self.lut16 = (0..65536).map(|v| self.gamma.decode(v as f32 / 65535.0)).collect();
        }
    }

    /// Channel indices (R=0, G=1, B=2, W=3) of row `y`.
    #[inline]
    pub fn channels(&self, y: usize) -> &[u8] {
        &self.channel_rows[y % self.channel_rows.len()]
    }

    /// Photocurrent of every pixel of row `y` into `out` (length = width).
    #[inline(always)]
    pub fn row(&self, pixels: &Pixels, y: usize, out: &mut [f32]) {
        self.row_plus(pixels, y, out, 0.0);
    }

    /// Photocurrent plus `offset`, I + offset, of every pixel of row `y` into `out` (adding 0 changes
    /// nothing, so [`Photocurrent::row`] is this with 0).
    #[inline(always)]
    pub fn row_plus(&self, pixels: &Pixels, y: usize, out: &mut [f32], offset: f32) {
        let w = self.width;
        let [wr, wg, wb] = &self.weight_planes[y % self.weight_planes.len()];
        let (wr, wg, wb) = (&wr[..w], &wg[..w], &wb[..w]);
        let out = &mut out[..w];
        let start = y * w * 3;
        match pixels {
            Pixels::Rgb8(v) => {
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
            Pixels::Rgb16(v) => {
                let row = &v[start..start + 3 * w];
                let lut = &self.lut16[..65536];
                weighted(out, [wr, wg, wb], 0, offset, |i| lut[row[i] as usize]);
            }
            Pixels::RgbF32(v) => {
                let row = &v[start..start + 3 * w];
                match self.gamma {
                    InputGamma::Srgb => weighted(out, [wr, wg, wb], 0, offset, |i| {
                        super::fastmath::srgb_to_linear(row[i])
                    }),
                    InputGamma::Linear => weighted(out, [wr, wg, wb], 0, offset, |i| self.gamma.decode(row[i])),
                }
            }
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
