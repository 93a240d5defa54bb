//! Step 3 of the paper's naive method (Sec. III.A): log intensity integrated from an initial frame,
//! then exponentiated and divided by each channel's attenuation.
//!
//! * Initial frame (`--init`): `white` (full-scale white on every primary, the paper's best start for
//!   objects in front of a white background), `gray` (sRGB mid-grey 0.5, linear 0.214, on every
//!   primary), `FILE` (a float32 H×W `.npy` of mosaic log brightness L, e.g. a simulation's
//!   `log/000000.npy`, or an image through the sensor model, e.g. `frames/000000.png`), or `aps` (the
//!   event file's first APS frame, digital numbers / full scale = normalised photocurrent I).
//! * Integration: L ← L + θ_ON per ON event, L ← L − θ_OFF per OFF event, per pixel
//!   ([`Integrator`]); the state is the pixel's memorised brightness, which the ideal model keeps
//!   within one threshold of the true L.
//! * Back to light: I = e^L − ε (the inverse of the sensor's L = ln(I + ε)), divided by the channel's
//!   attenuation ([`ReconSensor::attenuation`]) to give an input-referred linear value
//!   ([`linear_mosaic`]).

use super::model::ReconSensor;
use super::simd::multiversion;
use super::thresholds::Thresholds;
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::frames::folder::decode_image;
use crate::io::npy::read_npy_f32;
use crate::sensor::{srgb_to_linear, Channel};
use crate::simulate::fastmath;
use crate::simulate::ApsFrame;
use rayon::prelude::*;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// sRGB value of the `gray` initial frame (display mid-grey).
pub const GRAY_SRGB: f32 = 0.5;

/// Where the initial log frame comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum InitSpec {
    /// Full-scale white.
    White,
    /// sRGB mid-grey ([`GRAY_SRGB`]).
    Gray,
    /// A `.npy` log mosaic or an image file.
    File(PathBuf),
    /// The event file's first APS frame.
    Aps,
}

impl InitSpec {
    /// Parses `white`, `gray` (or `grey`), `aps`, or a file path.
    pub fn parse(s: &str) -> Result<InitSpec> {
        match s.trim().to_ascii_lowercase().as_str() {
            "" => Err(Error::param("--init", "empty (use white, gray, aps or a file)")),
            "white" => Ok(InitSpec::White),
            "gray" | "grey" => Ok(InitSpec::Gray),
            "aps" => Ok(InitSpec::Aps),
            _ => Ok(InitSpec::File(PathBuf::from(s))),
        }
    }

    /// The start used when none is named: with nothing known, mid-grey (the least wrong guess for
    /// a natural scene; white puts every pixel at full scale, so the first frames are pink or white).
    pub fn blind_default() -> InitSpec {
        InitSpec::Gray
    }

    /// The name as given on the command line.
    pub fn describe(&self) -> String {
        match self {
            InitSpec::White => "white".into(),
            InitSpec::Gray => "gray".into(),
            InitSpec::File(p) => p.display().to_string(),
            InitSpec::Aps => "aps".into(),
        }
    }
}

/// A uniform initial frame: every pixel sees linear value `v` on all three primaries.
pub fn uniform_log(model: &ReconSensor, v: f64) -> Vec<f32> {
    let per: [f32; 4] = Channel::ALL.map(|c| model.uniform_log(c, v) as f32);
    model.channel_map().iter().map(|&c| per[c as usize]).collect()
}

/// The initial log frame of `spec` (not [`InitSpec::Aps`], which comes from the event stream: see
/// [`log_from_aps`]).
pub fn initial_log(spec: &InitSpec, model: &ReconSensor) -> Result<Vec<f32>> {
    match spec {
        InitSpec::White => Ok(uniform_log(model, 1.0)),
        InitSpec::Gray => Ok(uniform_log(model, srgb_to_linear(GRAY_SRGB) as f64)),
        InitSpec::File(p) => log_from_file(p, model),
        InitSpec::Aps => Err(Error::param(
            "--init",
            "aps: the initial frame comes from the event file",
        )),
    }
}

fn size_error(path: &Path, what: &str, w: usize, h: usize, model: &ReconSensor) -> Error {
    Error::format(
        path,
        what,
        format!("{w}x{h}, but the sensor is {}x{}", model.width, model.height),
    )
}

/// A log mosaic from a `.npy` (float32/float64, shape H×W, values L) or an image file (RGB through
/// the sensor model: each pixel's channel weights, the input's transfer curve and ε).
pub fn log_from_file(path: &Path, model: &ReconSensor) -> Result<Vec<f32>> {
    let is_npy = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    if is_npy {
        let (shape, v) = read_npy_f32(path)?;
        if shape.len() != 2 {
            return Err(Error::format(
                path,
                "shape",
                format!("{shape:?}: a log mosaic must be 2-D (H, W)"),
            ));
        }
        if (shape[1], shape[0]) != (model.width, model.height) {
            return Err(size_error(path, "shape", shape[1], shape[0], model));
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::format(
                path,
                format!("pixel ({}, {})", i % model.width, i / model.width),
                "value is not finite",
            ));
        }
        return Ok(v);
    }
    let (w, h, pixels) = decode_image(path)?;
    if (w, h) != (model.width, model.height) {
        return Err(size_error(path, "image", w, h, model));
    }
    let map = model.channel_map();
    let eps = model.log_eps;
    let gamma = model.input_gamma;
    let mut out = Vec::with_capacity(w * h);
    for (k, &c) in map.iter().enumerate() {
        let wts = &model.weights[c as usize];
        let mut i = 0.0f64;
        for (j, wt) in wts.iter().enumerate() {
            // The decoder keeps the file's depth; value() scales it to 0..1.
            let v = pixels.value(k * 3 + j);
            i += wt * gamma.decode(v) as f64;
        }
        out.push((i + eps).ln() as f32);
    }
    Ok(out)
}

/// A log mosaic from an APS frame: digital number / full scale is the normalised photocurrent I of
/// the pixel's own channel (the simulator's APS model), so L = ln(I + ε).
pub fn log_from_aps(frame: &ApsFrame, model: &ReconSensor) -> Result<Vec<f32>> {
    if (frame.width, frame.height) != (model.width, model.height) {
        return Err(Error::param(
            "--init aps",
            format!(
                "APS frame {} is {}x{} but the sensor is {}x{}",
                frame.index, frame.width, frame.height, model.width, model.height
            ),
        ));
    }
    if frame.values.len() != frame.width * frame.height || !(1..=16).contains(&frame.bits) {
        return Err(Error::param(
            "--init aps",
            format!("APS frame {} is malformed", frame.index),
        ));
    }
    let full = ((1u32 << frame.bits) - 1) as f64;
    let eps = model.log_eps;
    Ok(frame
        .values
        .iter()
        .map(|&v| ((v as f64 / full) + eps).ln() as f32)
        .collect())
}

/// Per-pixel log integration (the paper's Eq. 1 inverted).
#[derive(Clone, Debug)]
pub struct Integrator {
    /// Current log brightness of every pixel, row-major.
    pub log: Vec<f32>,
    thresholds: Thresholds,
    width: usize,
}

impl Integrator {
    /// Starts from `init` (one L per pixel) with the per-pixel `thresholds`.
    pub fn new(init: Vec<f32>, thresholds: Thresholds, width: usize) -> Integrator {
        debug_assert_eq!(init.len(), thresholds.on.len());
        Integrator {
            log: init,
            thresholds,
            width,
        }
    }

    /// Adds events `range` of `batch`.
    #[inline]
    pub fn add(&mut self, batch: &EventBatch, range: Range<usize>) {
        let w = self.width;
        let (on, off) = (&self.thresholds.on, &self.thresholds.off);
        let log = &mut self.log;
        let (xs, ys, ps) = (&batch.x[range.clone()], &batch.y[range.clone()], &batch.p[range]);
        for ((&x, &y), &p) in xs.iter().zip(ys).zip(ps) {
            let k = y as usize * w + x as usize;
            // Sources guarantee events lie on the sensor; `get` keeps a bad one from panicking.
            if let Some(l) = log.get_mut(k) {
                *l += if p { on[k] } else { -off[k] };
            }
        }
    }

    /// The per-pixel thresholds.
    pub fn thresholds(&self) -> &Thresholds {
        &self.thresholds
    }
}

/// Exponentiation and attenuation (step 3's end): the input-referred linear value of every pixel,
/// (e^L − ε) / attenuation of its channel, at least 0, with each channel's sum over its samples (the
/// means the white balance needs) from the same pass.
#[derive(Clone, Debug)]
pub struct LinearMosaic {
    width: usize,
    eps: f32,
    /// Per CFA tile row: 1 / attenuation of every column's channel.
    inv_rows: Vec<Vec<f32>>,
    /// Per CFA tile row: the channel index of each column phase 0..tile width.
    phase_channels: Vec<Vec<u8>>,
    tile_width: usize,
}

impl LinearMosaic {
    /// Prepares the per-row tables of `model`.
    pub fn new(model: &ReconSensor) -> LinearMosaic {
        let inv: [f32; 4] = Channel::ALL.map(|c| {
            let a = model.attenuation(c);
            if a > 0.0 {
                (1.0 / a) as f32
            } else {
                0.0
            }
        });
        let (tw, th) = (model.cfa.tile_width(), model.cfa.tile_height());
        LinearMosaic {
            width: model.width,
            eps: model.log_eps as f32,
            inv_rows: (0..th)
                .map(|r| {
                    (0..model.width)
                        .map(|x| inv[model.cfa.channel_at(x, r).index()])
                        .collect()
                })
                .collect(),
            phase_channels: (0..th)
                .map(|r| (0..tw).map(|x| model.cfa.channel_at(x, r).index() as u8).collect())
                .collect(),
            tile_width: tw,
        }
    }

    /// Converts `log` into `out`; returns the sum of each channel's values (R, G, B, W), each value
    /// first clamped to its channel's `clamp` bounds on L when given (a winsorised sum: see
    /// [`super::robust`]).
    pub fn run(&self, log: &[f32], out: &mut [f32], clamp: Option<&[Option<(f32, f32)>; 4]>) -> [f64; 4] {
        let (w, tw, eps) = (self.width.max(1), self.tile_width, self.eps);
        let th = self.inv_rows.len();
        // Bounds on the linear value of each tile row's column phase (exp is monotone, so clamping
        // L and clamping (e^L − ε) · inv are the same).
        let bounds: Vec<Vec<(f32, f32)>> = (0..th)
            .map(|r| {
                (0..tw)
                    .map(|cx| {
                        let c = self.phase_channels[r][cx] as usize & 3;
                        let inv = self.inv_rows[r][cx];
                        let lin = |l: f32| ((l as f64).exp() as f32 - eps) * inv;
                        match clamp.and_then(|b| b[c]) {
                            Some((lo, hi)) => (lin(lo).max(0.0), lin(hi).max(0.0)),
                            None => (0.0, f32::INFINITY),
                        }
                    })
                    .collect()
            })
            .collect();
        out.par_chunks_mut(w)
            .zip(log.par_chunks(w))
            .enumerate()
            .map(|(y, (o, l))| {
                exp_row(l, &self.inv_rows[y % th], eps, o);
                let mut sums = [0.0f64; 4];
                let phases = &self.phase_channels[y % th];
                let bounds = &bounds[y % th];
                if 8 % tw == 0 {
                    // Eight independent lanes (lane k holds column phase k mod tw) vectorise.
                    let lo: [f32; 8] = std::array::from_fn(|k| bounds[k % tw].0);
                    let hi: [f32; 8] = std::array::from_fn(|k| bounds[k % tw].1);
                    let mut lanes = [0.0f32; 8];
                    let chunks = o.chunks_exact(8);
                    let rest = chunks.remainder();
                    for c in chunks {
                        for k in 0..8 {
                            lanes[k] += c[k].max(lo[k]).min(hi[k]);
                        }
                    }
                    for (k, &v) in lanes.iter().enumerate() {
                        sums[phases[k % tw] as usize & 3] += v as f64;
                    }
                    let base = o.len() - rest.len();
                    for (k, &v) in rest.iter().enumerate() {
                        let (lo, hi) = bounds[(base + k) % tw];
                        sums[phases[(base + k) % tw] as usize & 3] += v.max(lo).min(hi) as f64;
                    }
                } else {
                    for (cx, &c) in phases.iter().enumerate() {
                        let (lo, hi) = bounds[cx];
                        let s: f32 = o.iter().skip(cx).step_by(tw).map(|v| v.max(lo).min(hi)).sum();
                        sums[c as usize & 3] += s as f64;
                    }
                }
                sums
            })
            .collect::<Vec<[f64; 4]>>()
            // Summed in row order on one thread: a parallel reduce would add in an order that depends
            // on how the work was split, and the white-balance gains, so the output, must not.
            .iter()
            .fold([0.0; 4], |a, b| std::array::from_fn(|k| a[k] + b[k]))
    }
}

multiversion! {
    /// o = max(0, (e^l − ε) · inv), elementwise.
    fn exp_row(l: &[f32], inv: &[f32], eps: f32, o: &mut [f32]) {
        for ((o, &l), &i) in o.iter_mut().zip(l).zip(inv) {
            *o = ((fastmath::exp(l) - eps) * i).max(0.0);
        }
    }
}

/// Input-referred linear value of every pixel: (e^L − ε) / attenuation of its channel, at least 0
/// (a one-off use of [`LinearMosaic`]).
pub fn linear_mosaic(log: &[f32], model: &ReconSensor, out: &mut [f32]) {
    LinearMosaic::new(model).run(log, out, None);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, Polarity};
    use crate::sensor::presets::preset;

    fn model() -> ReconSensor {
        ReconSensor::from_sensor(&preset("sdavis192").unwrap().with_size(4, 4), 1e-3)
    }

    #[test]
    fn white_init_inverts_to_full_scale_in_w_and_primaries_in_rgb() {
        let m = model();
        let l = initial_log(&InitSpec::White, &m).unwrap();
        let mut lin = vec![0.0; 16];
        linear_mosaic(&l, &m, &mut lin);
        // W sees white through all three primaries: its attenuation is exactly that sum.
        assert!((lin[5] - 1.0).abs() < 1e-4, "W {}", lin[5]);
        // R sees white = its own primary plus crosstalk from G and B, divided by its own weight.
        let w = m.weights[0];
        let want = (w[0] + w[1] + w[2]) / w[0];
        assert!((lin[0] as f64 - want).abs() < 1e-3 * want, "R {} vs {want}", lin[0]);
    }

    #[test]
    fn gray_is_mid_grey_in_linear_light() {
        let m = model();
        let l = initial_log(&InitSpec::Gray, &m).unwrap();
        let want = (0.214_041 * m.weights[3].iter().sum::<f64>() + 1e-3).ln();
        assert!((l[5] as f64 - want).abs() < 1e-4);
    }

    #[test]
    fn integration_adds_one_threshold_per_event() {
        let m = model();
        let th = Thresholds::nominal(&m);
        let mut it = Integrator::new(vec![0.0; 16], th, 4);
        let b: EventBatch = [(1, 1, true), (1, 1, true), (1, 1, false), (0, 0, false)]
            .iter()
            .map(|&(x, y, p)| Event {
                t: 0,
                x,
                y,
                p: Polarity::from_bit(p),
            })
            .collect();
        it.add(&b, 0..4);
        assert!((it.log[5] - (0.25 + 0.25 - 0.2)).abs() < 1e-6);
        assert!((it.log[0] + 0.2).abs() < 1e-6);
    }

    #[test]
    fn npy_and_image_inits_check_their_size() {
        let m = model();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("l.npy");
        crate::io::npy::write_npy_f32(&p, &[4, 4], &[0.5; 16]).unwrap();
        assert_eq!(log_from_file(&p, &m).unwrap(), vec![0.5; 16]);
        std::fs::remove_file(&p).unwrap();
        crate::io::npy::write_npy_f32(&p, &[2, 8], &[0.5; 16]).unwrap();
        let e = log_from_file(&p, &m).unwrap_err().to_string();
        assert!(e.contains("8x2") && e.contains("4x4"), "{e}");
        // A white PNG gives the white frame.
        let png = dir.path().join("w.png");
        image::RgbImage::from_pixel(4, 4, image::Rgb([255, 255, 255]))
            .save(&png)
            .unwrap();
        let from_png = log_from_file(&png, &m).unwrap();
        let white = initial_log(&InitSpec::White, &m).unwrap();
        for (a, b) in from_png.iter().zip(&white) {
            assert!((a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn aps_digital_numbers_are_photocurrent() {
        let m = model();
        let f = ApsFrame {
            t_start_us: 0,
            t_end_us: 10,
            index: 0,
            bits: 10,
            width: 4,
            height: 4,
            values: vec![1023; 16],
        };
        let l = log_from_aps(&f, &m).unwrap();
        assert!((l[0] as f64 - (1.0f64 + 1e-3).ln()).abs() < 1e-6);
    }
}
