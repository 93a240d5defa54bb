//! Step 2 of the paper's naive method (Sec. III.A): the log-intensity step of each event, θ_ON or
//! θ_OFF, per pixel.
//!
//! * Given: the nominal thresholds of each pixel's channel ([`Thresholds::nominal`]).
//! * `--auto-thresholds` ([`Thresholds::balanced`]): the paper adjusts one threshold so that ON and
//!   OFF events balance, since an object passing a pixel makes a leading edge that a trailing edge
//!   undoes. We keep θ_ON at its nominal value and set θ_OFF so that each pixel's net change over the
//!   recording, N_ON·θ_ON − N_OFF·θ_OFF, is zero: θ_OFF = θ_ON · N_ON / N_OFF. This is exact for a
//!   scene that returns to its start and it also removes the per-pixel ON/OFF mismatch that makes
//!   naive integration drift. Pixels with fewer than [`MIN_PIXEL_EVENTS`] events of either polarity
//!   (silent pixels, hot pixels that fire only ON) take their channel's pooled ratio
//!   ΣN_ON / ΣN_OFF instead, and every pixel ratio is kept within a factor [`MAX_RATIO_SPREAD`] of
//!   its channel's, so a few stray counts cannot make an absurd step.
//! * `--balance F`: the paper's manual correction factor, multiplying θ_OFF (after the estimate, if
//!   any). F > 1 makes OFF events count more.

use super::model::ReconSensor;
use crate::denoise::PixelCounts;
use crate::error::{Error, Result};
use crate::sensor::Channel;

/// Fewest ON and fewest OFF events a pixel needs for its own balance estimate.
pub const MIN_PIXEL_EVENTS: u32 = 8;
/// Largest factor between a pixel's estimated OFF/ON ratio and its channel's.
pub const MAX_RATIO_SPREAD: f64 = 4.0;

/// The ON and OFF step of every pixel, log units, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Thresholds {
    /// θ_ON per pixel.
    pub on: Vec<f32>,
    /// θ_OFF per pixel (positive).
    pub off: Vec<f32>,
}

/// What the balance estimate found, per channel (index [`Channel::index`]).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct BalanceReport {
    /// Pooled θ_OFF/θ_ON = ΣN_ON/ΣN_OFF of each channel (0 where the channel has no events).
    pub channel_ratio: [f64; 4],
    /// Pixels of each channel balanced with their own counts.
    pub own_estimate: [u64; 4],
    /// Pixels of each channel that took the channel's pooled ratio.
    pub pooled: [u64; 4],
}

impl Thresholds {
    /// Every pixel takes its channel's nominal thresholds.
    pub fn nominal(model: &ReconSensor) -> Thresholds {
        let map = model.channel_map();
        Thresholds {
            on: map.iter().map(|&c| model.theta_on[c as usize] as f32).collect(),
            off: map.iter().map(|&c| model.theta_off[c as usize] as f32).collect(),
        }
    }

    /// Thresholds balanced per pixel from `counts` (see the module docs).
    pub fn balanced(model: &ReconSensor, counts: &PixelCounts) -> (Thresholds, BalanceReport) {
        let map = model.channel_map();
        let mut sums = [[0u64; 2]; 4];
        for (k, &c) in map.iter().enumerate() {
            sums[c as usize][0] += counts.on[k] as u64;
            sums[c as usize][1] += counts.off[k] as u64;
        }
        let mut report = BalanceReport::default();
        let mut ratio = [0.0f64; 4];
        for ch in Channel::ALL {
            let c = ch.index();
            let nominal = model.theta_off[c] / model.theta_on[c];
            report.channel_ratio[c] = if sums[c][0] > 0 && sums[c][1] > 0 {
                sums[c][0] as f64 / sums[c][1] as f64
            } else {
                0.0
            };
            ratio[c] = if report.channel_ratio[c] > 0.0 {
                report.channel_ratio[c]
            } else {
                nominal
            };
        }
        let mut t = Thresholds::nominal(model);
        for (k, &c) in map.iter().enumerate() {
            let c = c as usize;
            let (n_on, n_off) = (counts.on[k], counts.off[k]);
            let r = if n_on >= MIN_PIXEL_EVENTS && n_off >= MIN_PIXEL_EVENTS {
                report.own_estimate[c] += 1;
                (n_on as f64 / n_off as f64).clamp(ratio[c] / MAX_RATIO_SPREAD, ratio[c] * MAX_RATIO_SPREAD)
            } else {
                report.pooled[c] += 1;
                ratio[c]
            };
            t.off[k] = (t.on[k] as f64 * r) as f32;
        }
        (t, report)
    }

    /// Multiplies every θ_OFF by `factor` (`--balance`).
    pub fn with_balance(mut self, factor: f64) -> Result<Thresholds> {
        if !(factor > 0.0 && factor.is_finite()) {
            return Err(Error::param("--balance", format!("{factor} (must be > 0)")));
        }
        for v in &mut self.off {
            *v = (*v as f64 * factor) as f32;
        }
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, EventBatch, Polarity};
    use crate::sensor::presets::preset;

    fn model() -> ReconSensor {
        let mut s = preset("davis346-color").unwrap().with_size(4, 2);
        s.pixel.theta_on = 0.2;
        s.pixel.theta_off = 0.25;
        ReconSensor::from_sensor(&s, 1e-3)
    }

    fn ev(x: u16, y: u16, on: bool, n: usize, b: &mut EventBatch) {
        for _ in 0..n {
            b.push(Event {
                t: 0,
                x,
                y,
                p: Polarity::from_bit(on),
            });
        }
    }

    #[test]
    fn balance_makes_each_pixels_net_change_zero() {
        let m = model();
        let mut b = EventBatch::default();
        // Pixel (0,0) R: 30 ON, 24 OFF; (2,0) R: 10 ON, 20 OFF; (1,0) G: 3 ON only (too few).
        ev(0, 0, true, 30, &mut b);
        ev(0, 0, false, 24, &mut b);
        ev(2, 0, true, 10, &mut b);
        ev(2, 0, false, 20, &mut b);
        ev(1, 0, true, 3, &mut b);
        let mut c = PixelCounts::new(4, 2);
        c.add(&b, i64::MIN, i64::MAX);
        let (t, r) = Thresholds::balanced(&m, &c);
        for k in [0usize, 2] {
            let net = c.on[k] as f64 * t.on[k] as f64 - c.off[k] as f64 * t.off[k] as f64;
            assert!(net.abs() < 1e-5, "pixel {k}: net {net}");
        }
        assert!((r.channel_ratio[0] - 40.0 / 44.0).abs() < 1e-12);
        // G has no OFF events: the nominal ratio stays.
        assert!((t.off[1] - 0.25).abs() < 1e-7);
        assert_eq!(r.own_estimate[0], 2);
    }

    #[test]
    fn manual_factor_scales_off() {
        let m = model();
        let t = Thresholds::nominal(&m).with_balance(1.2).unwrap();
        assert!((t.off[0] - 0.3).abs() < 1e-6);
        assert!((t.on[0] - 0.2).abs() < 1e-7);
        assert!(Thresholds::nominal(&m).with_balance(0.0).is_err());
    }
}
