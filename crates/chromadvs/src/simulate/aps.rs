//! APS frames (the "A" of DAVIS): raw mosaic intensity frames integrated over an exposure window,
//! quantised to 10 bits with Gaussian read noise, so a reconstruction can start from a realistic
//! frame.
//!
//! The photocurrent of each pixel is taken as piecewise linear between input frames and integrated
//! exactly over the exposure window [t_k, t_k + exposure], t_k = t_first + k / fps. The mean
//! photocurrent maps to digital numbers with full-scale white (I = 1) at 2^bits − 1; the exposure only
//! sets the motion blur (an ideal auto-exposure).

use super::rng::{self, Purpose};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// APS frame settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ApsConfig {
    /// Frames per second.
    pub fps: f64,
    /// Exposure time, µs (at most one frame period).
    pub exposure_us: f64,
    /// Standard deviation of the read noise, digital numbers.
    pub read_noise_dn: f64,
    /// ADC resolution, bits (1..=16).
    pub bits: u32,
}

impl Default for ApsConfig {
    fn default() -> Self {
        ApsConfig {
            fps: 25.0,
            exposure_us: 10_000.0,
            read_noise_dn: 2.0,
            bits: 10,
        }
    }
}

impl ApsConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        if !(self.fps > 0.0 && self.fps.is_finite()) {
            return Err(Error::param("--aps-fps", format!("{} (must be > 0)", self.fps)));
        }
        if !(self.exposure_us > 0.0 && self.exposure_us <= 1e6 / self.fps) {
            return Err(Error::param(
                "--aps-exposure-us",
                format!(
                    "{} (must be > 0 and at most one frame period, {} µs)",
                    self.exposure_us,
                    1e6 / self.fps
                ),
            ));
        }
        if !(self.read_noise_dn >= 0.0 && self.read_noise_dn.is_finite()) {
            return Err(Error::param(
                "--aps-read-noise",
                format!("{} (must be >= 0)", self.read_noise_dn),
            ));
        }
        if !(1..=16).contains(&self.bits) {
            return Err(Error::param("aps bits", format!("{} (must be 1..=16)", self.bits)));
        }
        Ok(())
    }
}

/// One APS frame (the data type lives in `chromadvs-io`, whose formats store it).
pub use chromadvs_io::event::ApsFrame;

/// Integration state.
pub(crate) struct ApsState {
    cfg: ApsConfig,
    width: usize,
    prev: Vec<f32>,
    acc: Vec<f64>,
    t_prev: Option<f64>,
    t_first: f64,
    next: u64,
}

impl ApsState {
    pub fn new(cfg: ApsConfig, width: usize, height: usize) -> ApsState {
        let n = width * height;
        ApsState {
            cfg,
            width,
            prev: vec![0.0; n],
            acc: vec![0.0; n],
            t_prev: None,
            t_first: 0.0,
            next: 0,
        }
    }

    fn window(&self, k: u64) -> (f64, f64) {
        let t0 = self.t_first + k as f64 / self.cfg.fps;
        (t0, t0 + self.cfg.exposure_us * 1e-6)
    }

    /// Adds the input frame at `t_s` with photocurrents `current`; completed frames go to `out`.
    pub fn add_frame(&mut self, t_s: f64, current: &[f32], seed: u64, out: &mut Vec<ApsFrame>) {
        let Some(ta) = self.t_prev else {
            self.t_first = t_s;
            self.t_prev = Some(t_s);
            self.prev.copy_from_slice(current);
            return;
        };
        let tb = t_s;
        loop {
            let (w0, w1) = self.window(self.next);
            let (lo, hi) = (w0.max(ta), w1.min(tb));
            if hi > lo {
                // ∫ of the linear interpolation over [lo, hi] = (hi − lo) · I((lo + hi) / 2).
                let f = ((lo + hi) / 2.0 - ta) / (tb - ta);
                let len = hi - lo;
                for ((a, &p), &c) in self.acc.iter_mut().zip(&self.prev).zip(current) {
                    *a += len * (p as f64 + f * (c as f64 - p as f64));
                }
            }
            if w1 <= tb {
                out.push(self.finish(w0, w1, seed));
                continue;
            }
            break;
        }
        self.prev.copy_from_slice(current);
        self.t_prev = Some(tb);
    }

    fn finish(&mut self, w0: f64, w1: f64, seed: u64) -> ApsFrame {
        let full = ((1u32 << self.cfg.bits) - 1) as f64;
        let exposure = w1 - w0;
        let s = rng::stream(seed, Purpose::ApsNoise, self.next);
        let sigma = self.cfg.read_noise_dn;
        let values = self
            .acc
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                let mut dn = a / exposure * full;
                if sigma > 0.0 {
                    dn += sigma * rng::normal(rng::draw(s, i as u64, 0), rng::draw(s, i as u64, 1));
                }
                dn.round().clamp(0.0, full) as u16
            })
            .collect();
        self.acc.iter_mut().for_each(|a| *a = 0.0);
        let frame = ApsFrame {
            t_start_us: (w0 * 1e6).round() as i64,
            t_end_us: (w1 * 1e6).round() as i64,
            index: self.next,
            bits: self.cfg.bits,
            width: self.width,
            height: self.acc.len() / self.width.max(1),
            values,
        };
        self.next += 1;
        frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_light_integrates_to_its_level_without_noise() {
        let cfg = ApsConfig {
            fps: 10.0,
            exposure_us: 50_000.0,
            read_noise_dn: 0.0,
            bits: 10,
        };
        let mut a = ApsState::new(cfg, 2, 1);
        let mut out = Vec::new();
        for k in 0..=30 {
            a.add_frame(k as f64 * 0.01, &[0.5, 1.0], 1, &mut out);
        }
        assert_eq!(out.len(), 3);
        assert_eq!(out[0].values, vec![512, 1023]); // 0.5 * 1023 = 511.5 rounds to 512
        assert_eq!((out[1].t_start_us, out[1].t_end_us), (100_000, 150_000));
    }

    #[test]
    fn a_ramp_averages_over_the_window() {
        let cfg = ApsConfig {
            fps: 1.0,
            exposure_us: 500_000.0,
            read_noise_dn: 0.0,
            bits: 10,
        };
        let mut a = ApsState::new(cfg, 1, 1);
        let mut out = Vec::new();
        // I(t) = t for t in [0, 1]: mean over [0, 0.5] is 0.25.
        for k in 0..=4 {
            let t = k as f64 * 0.25;
            a.add_frame(t, &[t as f32], 1, &mut out);
        }
        assert_eq!(out[0].values, vec![(0.25f64 * 1023.0).round() as u16]);
    }

    #[test]
    fn read_noise_has_the_asked_spread() {
        let cfg = ApsConfig {
            fps: 10.0,
            exposure_us: 1000.0,
            read_noise_dn: 3.0,
            bits: 10,
        };
        let n = 20_000;
        let mut a = ApsState::new(cfg, n, 1);
        let mut out = Vec::new();
        a.add_frame(0.0, &vec![0.5; n], 9, &mut out);
        a.add_frame(0.01, &vec![0.5; n], 9, &mut out);
        let v = &out[0].values;
        let m = v.iter().map(|&x| x as f64).sum::<f64>() / n as f64;
        let sd = (v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!((sd - 3.0).abs() < 0.15, "{sd}");
    }
}
