//! Pixel parameters: thresholds and non-idealities, with per-channel overrides.
//!
//! Every non-ideality is off (zero) by default, giving the paper's ideal model of Eq. (1).
//! [`PixelParams::with_typical_realism`] switches them all on with values taken from published simulators and
//! DAVIS-class sensors (see the README's "Realism" table for sources).

use super::cfa::Channel;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Parameters of one pixel's model. Units are in the field names: log units (natural log of
/// photocurrent), microseconds, hertz, decades.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PixelParams {
    /// ON threshold θ_ON, log units.
    pub theta_on: f64,
    /// OFF threshold θ_OFF, log units (positive number).
    pub theta_off: f64,
    /// Standard deviation of the per-pixel ON threshold (frozen fixed-pattern mismatch), log units.
    pub sigma_theta_on: f64,
    /// Standard deviation of the per-pixel OFF threshold, log units.
    pub sigma_theta_off: f64,
    /// Refractory period after each event, µs. Crossings inside it are lost; at its end the pixel's
    /// memorised brightness is reset to the brightness at that moment.
    pub refractory_us: f64,
    /// Photoreceptor low-pass cutoff at full-scale photocurrent, Hz (0 = infinitely fast). The cutoff
    /// scales with photocurrent: f(I) = cutoff_hz · (I + 0.07) / 1.07.
    pub cutoff_hz: f64,
    /// Mean leak-event rate, Hz per pixel (ON events from junction leakage; 0 = none).
    pub leak_hz: f64,
    /// Log-normal spread of the per-pixel leak rate, decades (standard deviation of log10 rate).
    pub leak_spread_decades: f64,
    /// Shot-noise event rate of a pixel in the dark, Hz (half ON, half OFF). It falls linearly with
    /// photocurrent to a quarter of this at full scale.
    pub shot_hz: f64,
    /// Fraction of pixels that are hot (0..1).
    pub hot_pixel_fraction: f64,
    /// Event rate of a hot pixel, Hz (ON events, Poisson).
    pub hot_pixel_hz: f64,
}

impl Default for PixelParams {
    fn default() -> Self {
        PixelParams {
            theta_on: 0.2,
            theta_off: 0.2,
            sigma_theta_on: 0.0,
            sigma_theta_off: 0.0,
            refractory_us: 0.0,
            cutoff_hz: 0.0,
            leak_hz: 0.0,
            leak_spread_decades: 0.0,
            shot_hz: 0.0,
            hot_pixel_fraction: 0.0,
            hot_pixel_hz: 0.0,
        }
    }
}

/// Smallest threshold a pixel can have, log units (1 % contrast): the nominal θ_ON and θ_OFF may not be
/// set below it, and a threshold drawn with mismatch is clamped to it, as v2e, ESIM and evlib clamp.
/// Real DVS pixels reach no lower (the most sensitive report about 1 %), and the floor bounds the events
/// one pixel can make in one frame interval: a full swing of ln(1 + ε) − ln ε (6.9 log units for the
/// default ε = 10⁻³) gives at most 691 of them, where a threshold of 10⁻⁹ asked for billions.
pub const THETA_FLOOR: f64 = 0.01;

impl PixelParams {
    /// These parameters with every non-ideality set to the `--realism typical` values, thresholds
    /// unchanged.
    pub fn with_typical_realism(&self) -> PixelParams {
        PixelParams {
            theta_on: self.theta_on,
            theta_off: self.theta_off,
            sigma_theta_on: 0.03,
            sigma_theta_off: 0.03,
            refractory_us: 100.0,
            cutoff_hz: 200.0,
            leak_hz: 0.1,
            leak_spread_decades: 0.1,
            shot_hz: 1.0,
            hot_pixel_fraction: 1e-4,
            hot_pixel_hz: 50.0,
        }
    }

    /// True when no non-ideality is on (the paper's ideal model).
    pub fn is_ideal(&self) -> bool {
        self.sigma_theta_on == 0.0
            && self.sigma_theta_off == 0.0
            && self.refractory_us == 0.0
            && self.cutoff_hz == 0.0
            && self.leak_hz == 0.0
            && self.shot_hz == 0.0
            && (self.hot_pixel_fraction == 0.0 || self.hot_pixel_hz == 0.0)
    }

    /// Checks ranges; `what` names the owner in messages (e.g. "sensor channel R").
    pub fn validate(&self, what: &str) -> Result<()> {
        let check = |name: &str, v: f64, ok: bool, rule: &str| -> Result<()> {
            // Display writes 1e-300 with 300 digits; scientific notation for such values.
            let shown = if v != 0.0 && v.is_finite() && !(1e-4..1e15).contains(&v.abs()) {
                format!("{v:e}")
            } else {
                format!("{v}")
            };
            if !v.is_finite() {
                Err(Error::param(
                    format!("{what} {name}"),
                    format!("{shown} (must be a finite number; {rule})"),
                ))
            } else if !ok {
                Err(Error::param(format!("{what} {name}"), format!("{shown} ({rule})")))
            } else {
                Ok(())
            }
        };
        let floor = format!(
            "must be at least {THETA_FLOOR} log units (1 % contrast): the floor of real pixels, which also bounds \
             the events one pixel makes per frame"
        );
        check("theta_on", self.theta_on, self.theta_on >= THETA_FLOOR, &floor)?;
        check("theta_off", self.theta_off, self.theta_off >= THETA_FLOOR, &floor)?;
        check(
            "sigma_theta_on",
            self.sigma_theta_on,
            self.sigma_theta_on >= 0.0,
            "must be >= 0",
        )?;
        check(
            "sigma_theta_off",
            self.sigma_theta_off,
            self.sigma_theta_off >= 0.0,
            "must be >= 0",
        )?;
        check(
            "refractory_us",
            self.refractory_us,
            self.refractory_us >= 0.0,
            "must be >= 0",
        )?;
        check("cutoff_hz", self.cutoff_hz, self.cutoff_hz >= 0.0, "must be >= 0")?;
        check("leak_hz", self.leak_hz, self.leak_hz >= 0.0, "must be >= 0")?;
        check(
            "leak_spread_decades",
            self.leak_spread_decades,
            (0.0..=3.0).contains(&self.leak_spread_decades),
            "must be in 0..3",
        )?;
        check("shot_hz", self.shot_hz, self.shot_hz >= 0.0, "must be >= 0")?;
        check(
            "hot_pixel_fraction",
            self.hot_pixel_fraction,
            (0.0..=1.0).contains(&self.hot_pixel_fraction),
            "must be in 0..1",
        )?;
        check(
            "hot_pixel_hz",
            self.hot_pixel_hz,
            self.hot_pixel_hz >= 0.0,
            "must be >= 0",
        )?;
        Ok(())
    }
}

/// Per-channel overrides: any field given replaces the sensor-wide value for that channel.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PixelOverrides {
    /// ON threshold θ_ON, log units.
    pub theta_on: Option<f64>,
    /// OFF threshold θ_OFF, log units (positive number).
    pub theta_off: Option<f64>,
    /// Standard deviation of the per-pixel ON threshold, log units.
    pub sigma_theta_on: Option<f64>,
    /// Standard deviation of the per-pixel OFF threshold, log units.
    pub sigma_theta_off: Option<f64>,
    /// Refractory period after each event, µs.
    pub refractory_us: Option<f64>,
    /// Photoreceptor low-pass cutoff at full-scale photocurrent, Hz (0 = infinitely fast).
    pub cutoff_hz: Option<f64>,
    /// Mean leak-event rate, Hz per pixel.
    pub leak_hz: Option<f64>,
    /// Log-normal spread of the per-pixel leak rate, decades.
    pub leak_spread_decades: Option<f64>,
    /// Shot-noise event rate of a pixel in the dark, Hz.
    pub shot_hz: Option<f64>,
    /// Fraction of pixels that are hot (0..1).
    pub hot_pixel_fraction: Option<f64>,
    /// Event rate of a hot pixel, Hz.
    pub hot_pixel_hz: Option<f64>,
}

impl PixelOverrides {
    /// True when nothing is overridden.
    pub fn is_empty(&self) -> bool {
        *self == PixelOverrides::default()
    }

    /// `base` with these overrides applied.
    pub fn apply(&self, base: &PixelParams) -> PixelParams {
        PixelParams {
            theta_on: self.theta_on.unwrap_or(base.theta_on),
            theta_off: self.theta_off.unwrap_or(base.theta_off),
            sigma_theta_on: self.sigma_theta_on.unwrap_or(base.sigma_theta_on),
            sigma_theta_off: self.sigma_theta_off.unwrap_or(base.sigma_theta_off),
            refractory_us: self.refractory_us.unwrap_or(base.refractory_us),
            cutoff_hz: self.cutoff_hz.unwrap_or(base.cutoff_hz),
            leak_hz: self.leak_hz.unwrap_or(base.leak_hz),
            leak_spread_decades: self.leak_spread_decades.unwrap_or(base.leak_spread_decades),
            shot_hz: self.shot_hz.unwrap_or(base.shot_hz),
            hot_pixel_fraction: self.hot_pixel_fraction.unwrap_or(base.hot_pixel_fraction),
            hot_pixel_hz: self.hot_pixel_hz.unwrap_or(base.hot_pixel_hz),
        }
    }
}

/// Overrides for each channel, as the `[channel.R]` ... tables of a sensor TOML.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelOverrides {
    /// Red pixels (`[channel.R]`).
    #[serde(rename = "R", skip_serializing_if = "PixelOverrides::is_empty")]
    pub r: PixelOverrides,
    /// Green pixels (`[channel.G]`).
    #[serde(rename = "G", skip_serializing_if = "PixelOverrides::is_empty")]
    pub g: PixelOverrides,
    /// Blue pixels (`[channel.B]`).
    #[serde(rename = "B", skip_serializing_if = "PixelOverrides::is_empty")]
    pub b: PixelOverrides,
    /// Unfiltered (white) pixels (`[channel.W]`).
    #[serde(rename = "W", skip_serializing_if = "PixelOverrides::is_empty")]
    pub w: PixelOverrides,
}

impl ChannelOverrides {
    /// The overrides of `ch`.
    pub fn get(&self, ch: Channel) -> &PixelOverrides {
        match ch {
            Channel::R => &self.r,
            Channel::G => &self.g,
            Channel::B => &self.b,
            Channel::W => &self.w,
        }
    }

    /// True when no channel overrides anything.
    pub fn is_empty(&self) -> bool {
        Channel::ALL.iter().all(|&c| self.get(c).is_empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_ideal_and_typical_is_not() {
        let p = PixelParams::default();
        assert!(p.is_ideal());
        assert_eq!((p.theta_on, p.theta_off), (0.2, 0.2));
        let t = p.with_typical_realism();
        assert!(!t.is_ideal());
        assert!(t.validate("x").is_ok());
    }

    #[test]
    fn validation_rejects_negative_threshold() {
        let p = PixelParams {
            theta_on: -0.1,
            ..Default::default()
        };
        let e = p.validate("sensor").unwrap_err().to_string();
        assert!(e.contains("theta_on") && e.contains("-0.1"), "{e}");
    }

    #[test]
    fn overrides_apply_per_field() {
        let o = PixelOverrides {
            theta_on: Some(0.3),
            ..Default::default()
        };
        let p = o.apply(&PixelParams::default());
        assert_eq!(p.theta_on, 0.3);
        assert_eq!(p.theta_off, 0.2);
    }
}
