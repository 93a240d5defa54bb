//! Steps 5–7 of the paper's naive method (Sec. III.A) and the output encoding: from a mosaic of log
//! brightness to 8-bit sRGB.
//!
//! 1. Exponentiate and divide by each channel's attenuation (`linear_mosaic`): under the paper's
//!    monochromatic assumption each of R, G, B then is the linear value of its own primary (step 5).
//! 2. Demosaic ([`super::demosaic`]).
//! 3. Undo the sensor's channel crosstalk (`--crosstalk undo`, the default, where the CFA has R, G
//!    and B): the sensor model says what each channel sees of each primary (its QE there), so the
//!    values of step 1 are D⁻¹ W v for the true linear input v (W the channels' weights, D its
//!    diagonal); [`Ccm::from_sensor`], M = W⁻¹ D, gives v back. The monochromatic assumption of
//!    step 1 leaves W's off-diagonal part in (an SDAVIS192 B pixel sees 0.27 times as much of the green
//!    primary as of its own, and G as much of blue), which turns yellow 17 ΔE00 away from itself in the paper's Fig. 4
//!    protocol; the white balance then corrects what the model does not know (the illuminant and the
//!    scene), on the input-referred values. `--crosstalk keep` is the paper's pipeline as written.
//! 4. White balance (`--white-balance`):
//!    * `paper`: grey world, Eq. (2), then the white-channel scaling of Eq. (3) where the CFA has W
//!      pixels (without W, Eq. (3) has nothing to scale by and only Eq. (2) applies);
//!    * `grey-world`: Eq. (2) only;
//!    * `none`: the input-referred values as they are.
//!
//!    Channel means R_m, G_m, B_m, W_m are the means of each channel's own samples in the frame
//!    (per frame, as the paper writes "of a reconstructed frame"), winsorised in log space at each
//!    channel's 1 % and 99 % quantiles ([`super::robust`]), so that a few hot pixels cannot set
//!    the gains; pixels of a hot-pixel mask are first replaced by their same-channel neighbours'
//!    median ([`Renderer::set_mask`]).
//! 5. An optional 3 × 3 colour-correction matrix ([`Ccm`], `--ccm`) on linear RGB.
//! 6. sRGB encoding (IEC 61966-2-1) to 8 bits, clipped to [0, 1].
//!
//! A mono sensor (W only) renders grey: R = G = B = W.

use super::demosaic::{Demosaicker, Planes};
use super::integrate::LinearMosaic;
use super::model::ReconSensor;
use super::robust::{LogBounds, PixelMask};
use super::simd::multiversion;
use crate::error::{Error, Result};
use crate::sensor::{linear_to_srgb, Channel};
use rayon::prelude::*;

/// The white-balance steps applied (`--white-balance`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WhiteBalance {
    /// Eq. (2) then Eq. (3) (Eq. (3) only with W pixels).
    Paper,
    /// Eq. (2) only.
    GreyWorld,
    /// Neither.
    None,
}

impl WhiteBalance {
    /// Parses `paper`, `grey-world` (or `gray-world`) or `none`.
    pub fn parse(s: &str) -> Result<WhiteBalance> {
        match s.trim().to_ascii_lowercase().as_str() {
            "paper" => Ok(WhiteBalance::Paper),
            "grey-world" | "gray-world" | "greyworld" | "grayworld" => Ok(WhiteBalance::GreyWorld),
            "none" => Ok(WhiteBalance::None),
            _ => Err(Error::param(
                "--white-balance",
                format!("'{s}' (use paper, grey-world or none)"),
            )),
        }
    }

    /// The name as written on the command line.
    pub fn name(self) -> &'static str {
        match self {
            WhiteBalance::Paper => "paper",
            WhiteBalance::GreyWorld => "grey-world",
            WhiteBalance::None => "none",
        }
    }
}

/// Gains (g_R, g_G, g_B) of the white balance for channel means `m` (R, G, B, W; `None` where the
/// CFA lacks the channel).
///
/// Eq. (2): g_c = max(R_m, G_m, B_m) / c_m. Eq. (3): every gain times W_m / mean(R_m, G_m, B_m),
/// with the means taken before Eq. (2) as the paper writes them. A channel with a zero mean keeps
/// gain 1 (there is nothing to balance).
pub fn balance_gains(wb: WhiteBalance, m: [Option<f64>; 4]) -> [f64; 3] {
    if wb == WhiteBalance::None {
        return [1.0; 3];
    }
    let rgb: Vec<f64> = m[..3].iter().flatten().copied().collect();
    if rgb.is_empty() {
        return [1.0; 3];
    }
    let max = rgb.iter().copied().fold(0.0, f64::max);
    let mut g = [1.0; 3];
    for c in 0..3 {
        if let Some(v) = m[c] {
            if v > 0.0 && max > 0.0 {
                g[c] = max / v;
            }
        }
    }
    if wb == WhiteBalance::Paper {
        if let Some(wm) = m[3] {
            let mean = rgb.iter().sum::<f64>() / rgb.len() as f64;
            if mean > 0.0 && wm > 0.0 {
                for v in &mut g {
                    *v *= wm / mean;
                }
            }
        }
    }
    g
}

/// A 3 × 3 colour-correction matrix on linear RGB: out = M · in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ccm(pub [[f64; 3]; 3]);

impl Ccm {
    /// The identity.
    pub const IDENTITY: Ccm = Ccm([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);

    /// The inverse of the sensor model's channel mixing: with the monochromatic assumption each of R,
    /// G, B is its photocurrent divided by its own primary's weight, x_c = (Σ_k w_ck v_k) / w_cc, i.e.
    /// x = D⁻¹ W v with W the 3 × 3 weight matrix of the R, G, B channels and D its diagonal; so
    /// M = W⁻¹ D recovers the linear input v exactly: step 3 of the pipeline (module doc), which
    /// [`Renderer::undo_crosstalk`] applies before the white balance. An error when the CFA lacks
    /// one of R, G, B or the weights are singular.
    pub fn from_sensor(model: &ReconSensor) -> Result<Ccm> {
        let chans = model.cfa.channels();
        if ![Channel::R, Channel::G, Channel::B].iter().all(|c| chans.contains(c)) {
            return Err(Error::param(
                "--ccm sensor",
                format!("needs R, G and B pixels; the CFA is {}", model.cfa),
            ));
        }
        let w: [[f64; 3]; 3] = std::array::from_fn(|r| model.weights[r]);
        let inv = super::calibrate::invert3(&w).ok_or_else(|| {
            Error::param(
                "--ccm sensor",
                "the channels' QE at the primaries are linearly dependent",
            )
        })?;
        Ok(Ccm(std::array::from_fn(|r| {
            std::array::from_fn(|c| inv[r][c] * w[c][c])
        })))
    }

    /// M · v.
    #[inline]
    pub fn apply(&self, v: [f32; 3]) -> [f32; 3] {
        let m = &self.0;
        std::array::from_fn(|r| (m[r][0] * v[0] as f64 + m[r][1] * v[1] as f64 + m[r][2] * v[2] as f64) as f32)
    }
}

/// Bits of the smallest linear value the sRGB table resolves, 2⁻¹⁴ (its code is 0.2: below it every
/// value encodes to 0).
const MIN_BITS: i32 = 0x3880_0000;
/// Bits of 1.0.
const ONE_BITS: i32 = 0x3f80_0000;
/// Float bits dropped to index the table: 11 mantissa bits remain, buckets 2⁻¹¹ wide in relative
/// terms.
const SHIFT: u32 = 12;
/// Table entries: every bucket from 2⁻¹⁴ up to and including 1.0.
const LUT_SIZE: usize = (((ONE_BITS - MIN_BITS) >> SHIFT) + 1) as usize;

/// Linear [0, 1] → 8-bit sRGB, tabulated over the float's exponent and top 11 mantissa bits: buckets
/// of constant relative width, which the sRGB curve (a power law above its linear toe) needs, so the
/// table is within 0.03 of a code of the exact curve; 28 KiB, in L1 cache. Branch-free.
#[derive(Clone, Debug)]
pub struct SrgbEncoder {
    lut: Vec<u8>,
}

impl Default for SrgbEncoder {
    fn default() -> Self {
        SrgbEncoder {
            lut: (0..LUT_SIZE)
                .map(|i| {
                    if i == LUT_SIZE - 1 {
                        return 255;
                    }
                    let centre = MIN_BITS + ((i as i32) << SHIFT) + (1 << (SHIFT - 1));
                    (linear_to_srgb(f32::from_bits(centre as u32)) * 255.0).round() as u8
                })
                .collect(),
        }
    }
}

/// Table index of linear value `v` (negative and NaN values give bucket 0, values above 1 the last).
#[inline(always)]
fn lut_index(v: f32) -> usize {
    // max(NaN, 0) is 0; the bit patterns of non-negative floats order like the values.
    let b = (v.max(0.0).to_bits() as i32).clamp(MIN_BITS, ONE_BITS);
    ((b - MIN_BITS) >> SHIFT) as usize
}

impl SrgbEncoder {
    /// The 8-bit code of linear value `v` (clipped to [0, 1]; NaN gives 0).
    #[inline(always)]
    pub fn encode(&self, v: f32) -> u8 {
        self.lut[lut_index(v).min(LUT_SIZE - 1)]
    }
}

multiversion! {
    /// Interleaved sRGB codes of one row of planes `r`, `g`, `b` with gains `k`.
    fn encode_row(lut: &[u8], r: &[f32], g: &[f32], b: &[f32], k: [f32; 3], out: &mut [u8]) {
        let lut = &lut[..LUT_SIZE];
        for (((px, &r), &g), &b) in out.chunks_exact_mut(3).zip(r).zip(g).zip(b) {
            px[0] = lut[lut_index(r * k[0])];
            px[1] = lut[lut_index(g * k[1])];
            px[2] = lut[lut_index(b * k[2])];
        }
    }
}

/// What the colour stage did to one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameColour {
    /// Mean of each channel's samples after exponentiation and attenuation (R, G, B, W; 0 where
    /// absent).
    pub means: [f64; 4],
    /// White-balance gains applied to R, G, B.
    pub gains: [f64; 3],
}

/// The colour stage for one sensor: linear mosaic, demosaic, balance, CCM, sRGB.
pub struct Renderer {
    model: ReconSensor,
    linear_pass: LinearMosaic,
    counts: [usize; 4],
    demosaic: Demosaicker,
    white_balance: WhiteBalance,
    /// Step 3: the sensor's crosstalk inverse, applied before the white balance.
    unmix: Option<Ccm>,
    ccm: Option<Ccm>,
    encoder: SrgbEncoder,
    linear: Vec<f32>,
    planes: Planes,
    zeros: Vec<f32>,
    bounds: LogBounds,
    mask: PixelMask,
    /// The log mosaic with the masked pixels replaced.
    masked_log: Vec<f32>,
}

/// `log`, or with a non-empty `mask` a copy in `scratch` with the masked pixels replaced.
fn masked<'a>(mask: &PixelMask, scratch: &'a mut Vec<f32>, log: &'a [f32]) -> &'a [f32] {
    if mask.is_empty() {
        return log;
    }
    scratch.clear();
    scratch.extend_from_slice(log);
    mask.apply(scratch);
    scratch
}

impl Renderer {
    /// A renderer for `model` with the given demosaicker, white balance and optional CCM.
    pub fn new(model: &ReconSensor, demosaic: Demosaicker, white_balance: WhiteBalance, ccm: Option<Ccm>) -> Renderer {
        let mut counts = [0usize; 4];
        for c in model.channel_map() {
            counts[c as usize & 3] += 1;
        }
        Renderer {
            linear_pass: LinearMosaic::new(model),
            counts,
            model: model.clone(),
            demosaic,
            white_balance,
            unmix: None,
            ccm,
            encoder: SrgbEncoder::default(),
            linear: vec![0.0; model.pixels()],
            planes: Planes::default(),
            zeros: vec![0.0; model.width],
            bounds: LogBounds::new(&model.cfa, model.width, model.height),
            mask: PixelMask::default(),
            masked_log: Vec::new(),
        }
    }

    /// Applies `m` (the sensor's crosstalk inverse, [`Ccm::from_sensor`]) to linear RGB before the
    /// white balance, whose channel means are then those of the corrected values (the means of M·x
    /// are M times the means of x).
    pub fn undo_crosstalk(&mut self, m: Ccm) {
        self.unmix = Some(m);
    }

    /// The per-frame matrix from demosaicked linear RGB x to the output's linear RGB, where one is
    /// needed: `ccm · diag(gains) · unmix`, or None when the output is just `gains ⊙ x`.
    fn matrix(&self, gains: [f64; 3]) -> Option<[[f32; 3]; 3]> {
        if self.unmix.is_none() && self.ccm.is_none() {
            return None;
        }
        let u = self.unmix.unwrap_or(Ccm::IDENTITY).0;
        let c = self.ccm.unwrap_or(Ccm::IDENTITY).0;
        Some(std::array::from_fn(|r| {
            std::array::from_fn(|k| (0..3).map(|j| c[r][j] * gains[j] * u[j][k]).sum::<f64>() as f32)
        }))
    }

    /// Pixels to replace by the median of their same-channel neighbours in every frame (known hot
    /// pixels), as indices y · width + x.
    pub fn set_mask(&mut self, pixels: Vec<u32>) {
        self.mask = PixelMask::new(&self.model.cfa, self.model.width, self.model.height, pixels);
    }

    /// Step 1 for `log` (masked): the linear mosaic and each channel's winsorised sum.
    fn linearise(&mut self, log: &[f32]) -> [f64; 4] {
        let log = masked(&self.mask, &mut self.masked_log, log);
        let clamp = (self.white_balance != WhiteBalance::None).then(|| self.bounds.bounds(log));
        self.linear_pass.run(log, &mut self.linear, clamp.as_ref())
    }

    /// Steps 1–3 for `log`: the demosaicked planes and the balance gains.
    fn prepare(&mut self, log: &[f32]) -> FrameColour {
        let sums = self.linearise(log);
        self.demosaic.run(&self.linear, &mut self.planes);
        self.colour_of(sums)
    }

    /// The channel means and balance gains from the linear mosaic's per-channel sums.
    fn colour_of(&self, sums: [f64; 4]) -> FrameColour {
        let mut means: [Option<f64>; 4] =
            std::array::from_fn(|k| (self.counts[k] > 0).then(|| sums[k] / self.counts[k] as f64));
        if let (Some(u), [Some(r), Some(g), Some(b), _]) = (&self.unmix, means) {
            let m = u.0;
            for (c, row) in m.iter().enumerate() {
                means[c] = Some(row[0] * r + row[1] * g + row[2] * b);
            }
        }
        FrameColour {
            means: means.map(|m| m.unwrap_or(0.0)),
            gains: balance_gains(self.white_balance, means),
        }
    }

    /// Runs `emit(y, r, g, b, gains)` over the planes' rows in parallel (W standing in for R, G, B on
    /// a mono sensor, zeros for a channel the CFA lacks).
    fn rows<T: Send>(
        &self,
        out: &mut [T],
        gains: [f64; 3],
        emit: impl Fn(&mut [T], [&[f32]; 3], [f32; 3]) + Sync + Send,
    ) {
        let w = self.model.width;
        let p = &self.planes.planes;
        let mono = p[0].is_empty() && p[1].is_empty() && p[2].is_empty();
        let g = if mono { [1.0f32; 3] } else { gains.map(|v| v as f32) };
        let zeros = &self.zeros;
        out.par_chunks_mut(3 * w).enumerate().for_each(|(y, row)| {
            let plane = |c: usize| {
                let c = if mono { 3 } else { c };
                if p[c].is_empty() {
                    &zeros[..]
                } else {
                    &p[c][y * w..(y + 1) * w]
                }
            };
            emit(row, [plane(0), plane(1), plane(2)], g);
        });
    }

    /// Linear RGB (balanced and colour-corrected, not clipped) of the mosaic `log`, interleaved, into
    /// `out`; returns what was done.
    pub fn linear_rgb(&mut self, log: &[f32], out: &mut Vec<f32>) -> FrameColour {
        let info = self.prepare(log);
        out.resize(self.model.pixels() * 3, 0.0);
        let matrix = self.matrix(info.gains);
        self.rows(out, info.gains, |row, [r, g, b], k| {
            for (x, px) in row.chunks_exact_mut(3).enumerate() {
                let v = match &matrix {
                    None => [r[x] * k[0], g[x] * k[1], b[x] * k[2]],
                    Some(m) => std::array::from_fn(|c| m[c][0] * r[x] + m[c][1] * g[x] + m[c][2] * b[x]),
                };
                px.copy_from_slice(&v);
            }
        });
        info
    }

    /// 8-bit sRGB of the mosaic `log`, interleaved, into `out`.
    pub fn srgb(&mut self, log: &[f32], out: &mut Vec<u8>) -> FrameColour {
        out.resize(self.model.pixels() * 3, 0);
        let sums = self.linearise(log);
        let info = self.colour_of(sums);
        let matrix = self.matrix(info.gains);
        let enc = &self.encoder;
        let encode = |row: &mut [u8], [r, g, b]: [&[f32]; 3], k: [f32; 3]| match &matrix {
            None => encode_row(&enc.lut, r, g, b, k, row),
            Some(m) => {
                for (x, px) in row.chunks_exact_mut(3).enumerate() {
                    for (c, o) in px.iter_mut().enumerate() {
                        *o = enc.encode(m[c][0] * r[x] + m[c][1] * g[x] + m[c][2] * b[x]);
                    }
                }
            }
        };
        // Malvar on Bayer: each row is encoded as soon as it is demosaicked, in the same pass (the gains
        // come from the linear mosaic, so they are known before). Same values as the two-pass path.
        let k = info.gains.map(|v| v as f32);
        let row_len = 3 * self.model.width;
        if self
            .demosaic
            .run_and_emit(&self.linear, &mut self.planes, out, row_len, |row, rgb| {
                encode(row, rgb, k)
            })
        {
            return info;
        }
        self.demosaic.run(&self.linear, &mut self.planes);
        self.rows(out, info.gains, encode);
        info
    }

    /// The sensor model.
    pub fn model(&self) -> &ReconSensor {
        &self.model
    }
}

#[cfg(test)]
mod tests {
    use super::super::demosaic::DemosaicMethod;
    use super::*;
    use crate::sensor::presets::preset;
    use crate::sensor::srgb_to_linear;

    #[test]
    fn grey_world_equalises_means_to_the_largest_eq2() {
        let g = balance_gains(WhiteBalance::GreyWorld, [Some(0.2), Some(0.4), Some(0.1), None]);
        assert_eq!(g, [2.0, 1.0, 4.0]);
        // Eq. (3): scaled by W_m / mean(R_m, G_m, B_m) = 0.35 / (0.7 / 3).
        let g3 = balance_gains(WhiteBalance::Paper, [Some(0.2), Some(0.4), Some(0.1), Some(0.35)]);
        let s = 0.35 / (0.7 / 3.0);
        for (a, b) in g3.iter().zip([2.0 * s, s, 4.0 * s]) {
            assert!((a - b).abs() < 1e-12);
        }
        // Without W the paper's method is Eq. (2) alone.
        assert_eq!(
            balance_gains(WhiteBalance::Paper, [Some(0.2), Some(0.4), Some(0.1), None]),
            g
        );
        assert_eq!(
            balance_gains(WhiteBalance::None, [Some(0.2), Some(0.4), Some(0.1), None]),
            [1.0; 3]
        );
        assert_eq!(
            balance_gains(WhiteBalance::GreyWorld, [Some(0.0), Some(0.4), Some(0.1), None])[0],
            1.0
        );
    }

    #[test]
    fn srgb_table_matches_the_curve() {
        let e = SrgbEncoder::default();
        for i in 0..=1000 {
            let code = i as f32 / 1000.0 * 255.0;
            let lin = srgb_to_linear(code / 255.0);
            let got = e.encode(lin) as f32;
            assert!((got - code).abs() <= 0.6, "{code}: {got}");
        }
        assert_eq!(e.encode(-1.0), 0);
        assert_eq!(e.encode(7.0), 255);
        assert_eq!(e.encode(f32::NAN), 0);
    }

    /// A uniform grey scene through the sensor model comes back grey with grey world (whatever the
    /// channel QEs), and white with white-channel scaling (Eq. 3 brings the level to W's).
    #[test]
    fn uniform_grey_scene_renders_neutral() {
        let s = preset("sdavis192").unwrap().with_size(8, 8);
        let m = ReconSensor::from_sensor(&s, 1e-3);
        let v = 0.5f64;
        let log = super::super::integrate::uniform_log(&m, v);
        for wb in [WhiteBalance::GreyWorld, WhiteBalance::Paper] {
            let d = Demosaicker::new(DemosaicMethod::Rgbw, &m.cfa, 8, 8).unwrap();
            let mut r = Renderer::new(&m, d, wb, None);
            let mut lin = Vec::new();
            r.linear_rgb(&log, &mut lin);
            let px = &lin[3 * 27..3 * 27 + 3];
            assert!(
                (px[0] - px[1]).abs() < 1e-3 * px[1] && (px[2] - px[1]).abs() < 1e-3 * px[1],
                "{px:?}"
            );
            if wb == WhiteBalance::Paper {
                // All gains scale to W_m / mean(R_m, G_m, B_m); the level is max/mean · W_m, close to v.
                assert!(px[1] > 0.4 && px[1] < 0.7, "{px:?}");
            }
        }
    }

    /// Hot pixels at L = +20 (what naive integration of a hot pixel's events reaches under
    /// `--realism typical`) on a uniform grey scene: with plain channel means they alone would set
    /// the grey-world gains; the winsorised means keep the scene neutral, and a mask of them makes
    /// them render like their neighbours.
    #[test]
    fn hot_pixels_do_not_decide_the_white_balance() {
        let (w, h) = (40, 30);
        let s = preset("davis346-color").unwrap().with_size(w, h);
        let m = ReconSensor::from_sensor(&s, 1e-3);
        let mut log = super::super::integrate::uniform_log(&m, 0.2);
        // 0.25 % of the pixels, in R and G: 1 R (x, y even) and 2 G.
        let hot = [4 * w + 6, 7 * w + 10, 20 * w + 12];
        for &k in &hot {
            log[k] = 20.0;
        }
        let neutral = |lin: &[f32], k: usize| {
            let px = &lin[3 * k..3 * k + 3];
            (px[0] - px[1]).abs() < 0.01 * px[1] && (px[2] - px[1]).abs() < 0.01 * px[1]
        };
        for wb in [WhiteBalance::GreyWorld, WhiteBalance::Paper] {
            let d = Demosaicker::new(DemosaicMethod::Bilinear, &m.cfa, w, h).unwrap();
            let mut r = Renderer::new(&m, d, wb, None);
            let mut lin = Vec::new();
            r.linear_rgb(&log, &mut lin);
            let far = 25 * w + 30;
            assert!(neutral(&lin, far), "{wb:?}: {:?}", &lin[3 * far..3 * far + 3]);
            r.set_mask(hot.iter().map(|&k| k as u32).collect());
            let mut masked = Vec::new();
            r.linear_rgb(&log, &mut masked);
            for &k in &hot {
                assert!(
                    neutral(&masked, k),
                    "{wb:?} masked {k}: {:?}",
                    &masked[3 * k..3 * k + 3]
                );
                assert!((masked[3 * k + 1] - masked[3 * far + 1]).abs() < 1e-3 * masked[3 * far + 1]);
            }
        }
    }

    /// The one-pass Malvar path of `srgb` gives exactly the codes of the two-pass path (`linear_rgb`,
    /// demosaicking the whole frame first, then encoding each value).
    #[test]
    fn fused_malvar_encoding_matches_the_two_pass_path() {
        let (w, h) = (37, 22);
        let s = preset("davis346-color").unwrap().with_size(w, h);
        let m = ReconSensor::from_sensor(&s, 1e-3);
        // A textured log mosaic.
        let log: Vec<f32> = (0..w * h)
            .map(|k| -3.0 + 2.5 * (((k * 7919) % 101) as f32 / 101.0) + (k % w) as f32 * 0.01)
            .collect();
        for wb in [WhiteBalance::None, WhiteBalance::GreyWorld] {
            let d = Demosaicker::new(DemosaicMethod::Malvar, &m.cfa, w, h).unwrap();
            let mut r = Renderer::new(&m, d, wb, None);
            let mut fused = Vec::new();
            let a = r.srgb(&log, &mut fused);
            let mut lin = Vec::new();
            let b = r.linear_rgb(&log, &mut lin);
            assert_eq!(a, b);
            let e = SrgbEncoder::default();
            let two_pass: Vec<u8> = lin.iter().map(|&v| e.encode(v)).collect();
            assert_eq!(fused, two_pass, "{wb:?}");
        }
    }

    /// The sensor CCM undoes the model's crosstalk: a saturated input colour comes back exactly.
    #[test]
    fn sensor_ccm_inverts_the_mixing() {
        let s = preset("davis346-color").unwrap().with_size(2, 2);
        let m = ReconSensor::from_sensor(&s, 1e-3);
        let ccm = Ccm::from_sensor(&m).unwrap();
        let v = [0.7f64, 0.2, 0.05];
        // What each channel reports after dividing by its own primary's weight.
        let x: [f32; 3] = std::array::from_fn(|c| {
            let i: f64 = (0..3).map(|k| m.weights[c][k] * v[k]).sum();
            (i / m.weights[c][c]) as f32
        });
        let back = ccm.apply(x);
        for k in 0..3 {
            assert!((back[k] as f64 - v[k]).abs() < 1e-5, "{back:?}");
        }
        assert!(Ccm::from_sensor(&ReconSensor::from_sensor(&preset("mono").unwrap(), 1e-3)).is_err());
    }

    /// A uniform frame as the sensor model sees it: channel c of each pixel at ln(Σ_k w_ck v_k + ε).
    fn mosaic_of(m: &ReconSensor, v: [f64; 3]) -> Vec<f32> {
        m.channel_map()
            .iter()
            .map(|&c| {
                let i: f64 = (0..3).map(|k| m.weights[c as usize][k] * v[k]).sum();
                (i + m.log_eps).ln() as f32
            })
            .collect()
    }

    /// With the crosstalk undone first, a saturated colour comes back as itself without white
    /// balance, and a uniform grey as itself with the paper's (grey world and W scaling then see
    /// equal channel means and W_m equal to their mean); with the crosstalk kept (the
    /// monochromatic assumption) the same grey comes out neutral but at the wrong level, Eq. (3)
    /// scaling by W_m over means that the crosstalk inflated.
    #[test]
    fn undoing_the_crosstalk_first_renders_colours_and_greys_as_they_are() {
        let s = preset("sdavis192").unwrap().with_size(8, 8);
        let m = ReconSensor::from_sensor(&s, 1e-3);
        let render = |wb: WhiteBalance, undo: bool, v: [f64; 3]| {
            let d = Demosaicker::new(DemosaicMethod::default_for(&m.cfa), &m.cfa, 8, 8).unwrap();
            let mut r = Renderer::new(&m, d, wb, None);
            if undo {
                r.undo_crosstalk(Ccm::from_sensor(&m).unwrap());
            }
            let mut lin = Vec::new();
            r.linear_rgb(&mosaic_of(&m, v), &mut lin);
            let p = (4 * 8 + 4) * 3;
            [lin[p] as f64, lin[p + 1] as f64, lin[p + 2] as f64]
        };
        let v = [0.7, 0.2, 0.05];
        let out = render(WhiteBalance::None, true, v);
        for k in 0..3 {
            assert!((out[k] - v[k]).abs() < 1e-4, "{out:?}");
        }
        let kept = render(WhiteBalance::None, false, v);
        assert!((kept[2] - v[2]).abs() > 0.02, "crosstalk shows when kept: {kept:?}");
        let grey = render(WhiteBalance::Paper, true, [0.5; 3]);
        for k in 0..3 {
            assert!((grey[k] - 0.5).abs() < 1e-4, "{grey:?}");
        }
        let kept = render(WhiteBalance::Paper, false, [0.5; 3]);
        assert!(
            (kept[0] - kept[1]).abs() < 1e-4 && (kept[1] - kept[2]).abs() < 1e-4,
            "{kept:?}"
        );
        assert!((kept[0] - 0.5).abs() > 0.01, "{kept:?}");
    }

    #[test]
    fn mono_renders_grey_and_ccm_applies_after_balance() {
        let s = preset("mono").unwrap().with_size(4, 4);
        let m = ReconSensor::from_sensor(&s, 1e-3);
        let log = super::super::integrate::uniform_log(&m, 0.25);
        let d = Demosaicker::new(DemosaicMethod::Bilinear, &m.cfa, 4, 4).unwrap();
        let ccm = Ccm([[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.5]]);
        let mut r = Renderer::new(&m, d, WhiteBalance::None, Some(ccm));
        let mut lin = Vec::new();
        r.linear_rgb(&log, &mut lin);
        assert!((lin[0] - 0.5).abs() < 1e-4 && (lin[1] - 0.25).abs() < 1e-4 && (lin[2] - 0.125).abs() < 1e-4);
    }
}
