//! Step 4 of the paper's naive method (Sec. III.A): demosaicking, i.e. estimating every channel at
//! every pixel from the mosaic, where each pixel measured only its own CFA channel.
//!
//! Methods (`--demosaic`):
//! * [`bilinear`]: normalised convolution with a tent kernel as wide as the CFA tile, for any CFA;
//!   on a 2 × 2 tile it is ordinary bilinear interpolation.
//! * [`malvar`]: Malvar, He and Cutler (ICASSP 2004), the gradient-corrected linear filters for Bayer
//!   CFAs (any of the four phases).
//! * [`rgbw`]: gradient-corrected interpolation for 2 × 2 tiles of R, G, B and W (SDAVIS192's
//!   `RG/BW`): bilinear plus the Laplacian of the pixel's own sample, W included, with Malvar, He and
//!   Cutler's gains.
//!
//! Demosaicking works on the input-referred linear mosaic (after [`super::integrate::linear_mosaic`]),
//! where all channels share one scale, so cross-channel corrections are meaningful.

pub mod bilinear;
pub mod malvar;
pub mod rgbw;

use crate::error::{Error, Result};
use crate::sensor::{Cfa, Channel};

/// A demosaicking method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DemosaicMethod {
    /// Bilinear (any CFA).
    Bilinear,
    /// Malvar–He–Cutler (Bayer CFAs).
    Malvar,
    /// Gradient-corrected interpolation for 2 × 2 RGBW tiles.
    Rgbw,
}

impl DemosaicMethod {
    /// Parses `bilinear`, `malvar` (or `mhc`) or `rgbw`.
    pub fn parse(s: &str) -> Result<DemosaicMethod> {
        match s.trim().to_ascii_lowercase().as_str() {
            "bilinear" => Ok(DemosaicMethod::Bilinear),
            "malvar" | "mhc" | "malvar-he-cutler" => Ok(DemosaicMethod::Malvar),
            "rgbw" => Ok(DemosaicMethod::Rgbw),
            _ => Err(Error::param(
                "--demosaic",
                format!("'{s}' (use bilinear, malvar or rgbw)"),
            )),
        }
    }

    /// The name as written on the command line.
    pub fn name(self) -> &'static str {
        match self {
            DemosaicMethod::Bilinear => "bilinear",
            DemosaicMethod::Malvar => "malvar",
            DemosaicMethod::Rgbw => "rgbw",
        }
    }

    /// The best method for `cfa` when none is asked for: Malvar for Bayer, W-guided for RGBW, else
    /// bilinear.
    pub fn default_for(cfa: &Cfa) -> DemosaicMethod {
        if malvar::bayer_phase(cfa).is_some() {
            DemosaicMethod::Malvar
        } else if rgbw::suits(cfa) {
            DemosaicMethod::Rgbw
        } else {
            DemosaicMethod::Bilinear
        }
    }
}

/// Border added on each side by `pad2`.
pub const PAD: usize = 2;

/// Index `i` (which may lie up to [`PAD`] outside 0..n) mirrored about the edge pixel (−1 → 1,
/// −2 → 2), which keeps the CFA phase of a 2-periodic tile; clamped for sensors under 3 pixels.
#[inline(always)]
pub(crate) fn mirror(i: isize, n: usize) -> usize {
    let n = n as isize;
    let j = if i < 0 {
        -i
    } else if i >= n {
        2 * (n - 1) - i
    } else {
        i
    };
    j.clamp(0, n - 1) as usize
}

/// Copies the `w × h` `src` into `dst` with a [`PAD`]-pixel mirrored border on every side, so 5 × 5
/// filters run branch-free over every pixel: `dst` has rows of `w + 2·PAD` values.
pub(crate) fn pad2(src: &[f32], w: usize, h: usize, dst: &mut Vec<f32>) {
    let pw = w + 2 * PAD;
    dst.resize(pw * (h + 2 * PAD), 0.0);
    for py in 0..h + 2 * PAD {
        let sy = mirror(py as isize - PAD as isize, h);
        let s = &src[sy * w..(sy + 1) * w];
        let d = &mut dst[py * pw..(py + 1) * pw];
        d[PAD..PAD + w].copy_from_slice(s);
        for k in 0..PAD {
            d[k] = s[mirror(k as isize - PAD as isize, w)];
            d[PAD + w + k] = s[mirror((w + k) as isize, w)];
        }
    }
}

/// Full-resolution channel planes, row-major; `planes[c]` is empty for a channel the CFA lacks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Planes {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// R, G, B, W (index [`Channel::index`]).
    pub planes: [Vec<f32>; 4],
}

impl Planes {
    /// The plane of `ch`, if the CFA has that channel.
    pub fn get(&self, ch: Channel) -> Option<&[f32]> {
        let p = &self.planes[ch.index()];
        (!p.is_empty()).then_some(p.as_slice())
    }
}

/// A demosaicker prepared for one CFA and size (it caches the normalisation of the bilinear kernel).
#[derive(Clone, Debug)]
pub struct Demosaicker {
    method: DemosaicMethod,
    width: usize,
    height: usize,
    cfa: Cfa,
    /// Only for the bilinear method.
    bilinear: Option<bilinear::Bilinear>,
    bayer: Option<malvar::BayerPhase>,
    padded: Vec<f32>,
}

impl Demosaicker {
    /// Prepares `method` for `cfa` on a `width × height` sensor; an error when the method does not
    /// fit the CFA.
    pub fn new(method: DemosaicMethod, cfa: &Cfa, width: usize, height: usize) -> Result<Demosaicker> {
        let bayer = malvar::bayer_phase(cfa);
        match method {
            DemosaicMethod::Malvar if bayer.is_none() => {
                return Err(Error::param(
                    "--demosaic",
                    format!("malvar needs a Bayer CFA (RG/GB, GR/BG, BG/GR or GB/RG); this sensor's is {cfa}"),
                ))
            }
            DemosaicMethod::Rgbw if !rgbw::suits(cfa) => {
                return Err(Error::param(
                    "--demosaic",
                    format!("rgbw needs a 2x2 CFA of R, G, B and W pixels; this sensor's is {cfa}"),
                ))
            }
            _ => {}
        }
        Ok(Demosaicker {
            method,
            width,
            height,
            cfa: cfa.clone(),
            bilinear: (method == DemosaicMethod::Bilinear && !cfa.is_mono())
                .then(|| bilinear::Bilinear::new(cfa, width, height)),
            bayer,
            padded: Vec::new(),
        })
    }

    /// The method.
    pub fn method(&self) -> DemosaicMethod {
        self.method
    }

    /// For the Malvar method on a Bayer CFA: demosaics `mosaic` into `out` as [`Demosaicker::run`] does
    /// and calls `emit(row_out, [r, g, b])` on each row of the result as soon as it is made, in the same
    /// parallel pass ([`malvar::run_and_emit`]); returns false, doing nothing, for other methods.
    pub fn run_and_emit<T: Send>(
        &mut self,
        mosaic: &[f32],
        out: &mut Planes,
        emit_out: &mut [T],
        row_len: usize,
        emit: impl Fn(&mut [T], [&[f32]; 3]) + Sync + Send,
    ) -> bool {
        let (DemosaicMethod::Malvar, Some(phase)) = (self.method, self.bayer) else {
            return false;
        };
        self.size_planes(out);
        pad2(mosaic, self.width, self.height, &mut self.padded);
        malvar::run_and_emit(
            &self.padded,
            self.width,
            self.height,
            phase,
            out,
            emit_out,
            row_len,
            emit,
        );
        true
    }

    /// Sizes `out`'s planes: full for the CFA's channels, empty for the others.
    fn size_planes(&self, out: &mut Planes) {
        let n = self.width * self.height;
        out.width = self.width;
        out.height = self.height;
        let present = self.cfa.channels();
        for ch in Channel::ALL {
            let p = &mut out.planes[ch.index()];
            if present.contains(&ch) {
                p.resize(n, 0.0);
            } else {
                p.clear();
            }
        }
    }

    /// Demosaics the linear `mosaic` (one value per pixel) into `out`.
    pub fn run(&mut self, mosaic: &[f32], out: &mut Planes) {
        let n = self.width * self.height;
        debug_assert_eq!(mosaic.len(), n);
        self.size_planes(out);
        let present = self.cfa.channels();
        match (self.method, self.bayer) {
            (DemosaicMethod::Malvar, Some(phase)) => {
                pad2(mosaic, self.width, self.height, &mut self.padded);
                malvar::run(&self.padded, self.width, self.height, phase, out)
            }
            (DemosaicMethod::Rgbw, _) => {
                pad2(mosaic, self.width, self.height, &mut self.padded);
                rgbw::run(&self.cfa, &self.padded, self.width, self.height, out)
            }
            _ if self.cfa.is_mono() => out.planes[Channel::W.index()].copy_from_slice(mosaic),
            _ => {
                let b = self
                    .bilinear
                    .as_mut()
                    .expect("bilinear prepared for the bilinear method");
                for ch in present {
                    b.channel(mosaic, ch, &mut out.planes[ch.index()]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A mosaic of a smooth linear-in-space colour image: every channel c has value a_c + b_c·x + d_c·y.
    pub(crate) fn ramp(cfa: &Cfa, w: usize, h: usize) -> (Vec<f32>, [Vec<f32>; 4]) {
        let coef = [
            (0.2, 0.01, 0.02),
            (0.3, -0.005, 0.01),
            (0.4, 0.002, -0.003),
            (0.5, 0.004, 0.006),
        ];
        let truth: [Vec<f32>; 4] = std::array::from_fn(|c| {
            let (a, b, d) = coef[c];
            (0..w * h)
                .map(|k| (a + b * (k % w) as f64 + d * (k / w) as f64) as f32)
                .collect()
        });
        let mosaic = (0..w * h)
            .map(|k| truth[cfa.channel_at(k % w, k / w).index()][k])
            .collect();
        (mosaic, truth)
    }

    #[test]
    fn every_method_is_exact_on_linear_ramps_away_from_borders() {
        // Bilinear and the gradient-corrected filters reproduce planes that are linear in x and y
        // (their Laplacian corrections vanish on them).
        for (cfa, method) in [
            ("RG/GB", DemosaicMethod::Bilinear),
            ("RG/GB", DemosaicMethod::Malvar),
            ("GB/RG", DemosaicMethod::Malvar),
            ("RG/BW", DemosaicMethod::Bilinear),
            ("RG/BW", DemosaicMethod::Rgbw),
            ("WB/GR", DemosaicMethod::Rgbw),
        ] {
            let cfa = Cfa::parse(cfa).unwrap();
            let (w, h) = (12, 10);
            let (m, truth) = ramp(&cfa, w, h);
            let mut d = Demosaicker::new(method, &cfa, w, h).unwrap();
            let mut out = Planes::default();
            d.run(&m, &mut out);
            for ch in cfa.channels() {
                let p = out.get(ch).unwrap();
                for y in 2..h - 2 {
                    for x in 2..w - 2 {
                        let k = y * w + x;
                        assert!(
                            (p[k] - truth[ch.index()][k]).abs() < 1e-5,
                            "{cfa} {method:?} {ch} at ({x},{y}): {} vs {}",
                            p[k],
                            truth[ch.index()][k]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn methods_refuse_cfas_they_do_not_fit() {
        let rgbw = Cfa::parse("RG/BW").unwrap();
        let bayer = Cfa::parse("RG/GB").unwrap();
        assert!(Demosaicker::new(DemosaicMethod::Malvar, &rgbw, 4, 4).is_err());
        assert!(Demosaicker::new(DemosaicMethod::Rgbw, &bayer, 4, 4).is_err());
        assert_eq!(DemosaicMethod::default_for(&bayer), DemosaicMethod::Malvar);
        assert_eq!(DemosaicMethod::default_for(&rgbw), DemosaicMethod::Rgbw);
        assert_eq!(DemosaicMethod::default_for(&Cfa::mono()), DemosaicMethod::Bilinear);
        assert!(DemosaicMethod::parse("nearest").is_err());
    }

    #[test]
    fn constant_images_stay_constant_everywhere() {
        for (cfa, method) in [
            ("RG/GB", DemosaicMethod::Malvar),
            ("RG/BW", DemosaicMethod::Rgbw),
            ("RGBW/GBWR", DemosaicMethod::Bilinear),
        ] {
            let cfa = Cfa::parse(cfa).unwrap();
            let (w, h) = (9, 7);
            let level = [0.3f32, 0.5, 0.2, 0.9];
            let m: Vec<f32> = (0..w * h)
                .map(|k| level[cfa.channel_at(k % w, k / w).index()])
                .collect();
            let mut d = Demosaicker::new(method, &cfa, w, h).unwrap();
            let mut out = Planes::default();
            d.run(&m, &mut out);
            for ch in cfa.channels() {
                for v in out.get(ch).unwrap() {
                    assert!((v - level[ch.index()]).abs() < 1e-5, "{cfa} {method:?} {ch}: {v}");
                }
            }
        }
    }
}
