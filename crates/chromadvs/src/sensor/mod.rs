//! The sensor model: size, colour filter array, spectral QE and pixel parameters, and the mapping from
//! an input pixel's RGB values to the photocurrent each channel sees.
//!
//! Each input pixel is taken as three monochromatic primaries (650, 510 and 470 nm by default, as in
//! the paper), so channel c sees I_c = Σ_k v_k · QE_c(λ_k) / N, where N makes full-scale white on the
//! most sensitive channel of the CFA give exactly 1.
//!
//! The plain data an event file records of its sensor (the [`Cfa`], [`MAX_SENSOR_SIDE`], the preset names)
//! is defined in `chromadvs-io` (`chromadvs_io::sensor`), so the event formats need no sensor model;
//! it is re-exported here at its old paths, and [`Sensor`] implements its [`SensorMeta`] for readers.

pub use chromadvs_io::sensor::{cfa, SensorMeta, MAX_SENSOR_SIDE};
pub mod params;
pub mod presets;
pub mod qe;
#[cfg(test)]
mod qe_facts;
pub mod qe_sweep;

pub use cfa::{Cfa, Channel};
pub use params::{ChannelOverrides, PixelOverrides, PixelParams};
pub use qe::QeCurves;

use crate::error::{Error, Result, ResultExt};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Default wavelengths of the input's red, green and blue primaries, nm (the paper's values).
pub const DEFAULT_PRIMARIES_NM: [f64; 3] = [650.0, 510.0, 470.0];

/// How input pixel values relate to light.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum InputGamma {
    /// Values are sRGB-encoded (ordinary images and video): decode the sRGB curve first.
    #[default]
    Srgb,
    /// Values are already linear in light (the paper's model, HDR/EXR data).
    Linear,
}

impl InputGamma {
    /// Parses `srgb` or `linear`.
    pub fn parse(s: &str) -> Result<InputGamma> {
        match s.to_ascii_lowercase().as_str() {
            "srgb" => Ok(InputGamma::Srgb),
            "linear" => Ok(InputGamma::Linear),
            _ => Err(Error::param("--input-gamma", format!("'{s}' (use srgb or linear)"))),
        }
    }

    /// Maps a stored value (1.0 = full scale) to linear light.
    #[inline]
    pub fn decode(self, v: f32) -> f32 {
        match self {
            InputGamma::Linear => {
                if v > 0.0 {
                    v
                } else {
                    0.0
                }
            }
            InputGamma::Srgb => srgb_to_linear(v),
        }
    }
}

/// The sRGB electro-optical transfer function (IEC 61966-2-1), for values 0..1 (extended by mirror
/// symmetry below 0 clamped to 0, and by the power law above 1 for HDR values).
#[inline]
pub fn srgb_to_linear(v: f32) -> f32 {
    if v.is_nan() || v <= 0.0 {
        0.0
    } else if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Inverse of [`srgb_to_linear`]: linear light to sRGB-encoded value.
#[inline]
pub fn linear_to_srgb(v: f32) -> f32 {
    if v <= 0.0 {
        0.0
    } else if v <= 0.0031308 {
        v * 12.92
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// A complete sensor description, as read from and written to sensor TOML files.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensor {
    /// Short name (a preset name, or the user's).
    pub name: String,
    /// Free text describing the sensor.
    pub description: String,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Colour filter array.
    pub cfa: Cfa,
    /// Pixel fill factor (fraction). Informational: the external QE already includes it.
    pub fill_factor: f64,
    /// Wavelengths of the input's R, G, B primaries, nm.
    pub primaries_nm: [f64; 3],
    /// Where the QE curves came from (`builtin:NAME` or a CSV path).
    pub qe_source: String,
    /// The QE curves.
    pub qe: QeCurves,
    /// Pixel parameters shared by every channel.
    pub pixel: PixelParams,
    /// Per-channel overrides of `pixel`.
    pub channel: ChannelOverrides,
}

/// The TOML form of a [`Sensor`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SensorToml {
    name: String,
    #[serde(default)]
    description: String,
    width: usize,
    height: usize,
    cfa: String,
    #[serde(default = "one")]
    fill_factor: f64,
    #[serde(default = "default_primaries")]
    primaries_nm: [f64; 3],
    qe: String,
    #[serde(default)]
    pixel: PixelParams,
    #[serde(default, skip_serializing_if = "ChannelOverrides::is_empty")]
    channel: ChannelOverrides,
}

fn one() -> f64 {
    1.0
}

fn default_primaries() -> [f64; 3] {
    DEFAULT_PRIMARIES_NM
}

impl SensorMeta for Sensor {
    fn cfa(&self) -> &Cfa {
        &self.cfa
    }

    fn thresholds(&self) -> (f64, f64) {
        (self.pixel.theta_on, self.pixel.theta_off)
    }
}

impl Sensor {
    /// Resolves a `qe` field: `builtin:sdavis192`, `builtin:mono` or a CSV path (relative paths are
    /// taken relative to `base_dir`).
    pub fn load_qe(source: &str, base_dir: Option<&Path>) -> Result<QeCurves> {
        match source {
            "builtin:sdavis192" => Ok(QeCurves::sdavis192()),
            "builtin:mono" => Ok(QeCurves::mono_luma()),
            s if s.starts_with("builtin:") => Err(Error::param(
                "qe",
                format!("unknown built-in QE '{s}' (builtin:sdavis192, builtin:mono)"),
            )),
            path => {
                let p = Path::new(path);
                let full = match base_dir {
                    Some(d) if p.is_relative() => d.join(p),
                    _ => p.to_path_buf(),
                };
                QeCurves::load(&full)
            }
        }
    }

    /// Parses a sensor TOML; `origin` names the file in errors and anchors relative QE paths.
    pub fn from_toml(text: &str, origin: &Path) -> Result<Sensor> {
        let t: SensorToml = toml::from_str(text).map_err(|e| {
            let place = e
                .span()
                .map(|s| {
                    let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
                    format!("line {line}")
                })
                .unwrap_or_else(|| "toml".into());
            Error::format(origin, place, e.message().to_string())
        })?;
        let qe = Sensor::load_qe(&t.qe, origin.parent())?;
        let cfa = Cfa::parse(&t.cfa).map_err(|e| Error::format(origin, "cfa", e.to_string()))?;
        let s = Sensor {
            name: t.name,
            description: t.description,
            width: t.width,
            height: t.height,
            cfa,
            fill_factor: t.fill_factor,
            primaries_nm: t.primaries_nm,
            qe_source: t.qe,
            qe,
            pixel: t.pixel,
            channel: t.channel,
        };
        s.validate()
            .map_err(|e| Error::format(origin, "sensor", e.to_string()))?;
        Ok(s)
    }

    /// Loads a sensor TOML file.
    pub fn load(path: &Path) -> Result<Sensor> {
        let text = std::fs::read_to_string(path).at(path)?;
        Sensor::from_toml(&text, path)
    }

    /// The sensor as TOML that [`Sensor::from_toml`] reads back.
    pub fn to_toml(&self) -> String {
        let t = SensorToml {
            name: self.name.clone(),
            description: self.description.clone(),
            width: self.width,
            height: self.height,
            cfa: self.cfa.to_string(),
            fill_factor: self.fill_factor,
            primaries_nm: self.primaries_nm,
            qe: self.qe_source.clone(),
            pixel: self.pixel.clone(),
            channel: self.channel.clone(),
        };
        toml::to_string(&t).expect("sensor serialises")
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 || self.width > MAX_SENSOR_SIDE || self.height > MAX_SENSOR_SIDE {
            return Err(Error::param(
                "sensor size",
                format!("{}x{} (each side 1..={MAX_SENSOR_SIDE})", self.width, self.height),
            ));
        }
        if !(self.fill_factor > 0.0 && self.fill_factor <= 1.0) {
            return Err(Error::param(
                "fill_factor",
                format!("{} (must be in (0, 1])", self.fill_factor),
            ));
        }
        for &nm in &self.primaries_nm {
            if !(qe::QE_MIN_NM..=qe::QE_MAX_NM).contains(&nm) {
                return Err(Error::param(
                    "primaries_nm",
                    format!("{nm} nm outside {}–{} nm", qe::QE_MIN_NM, qe::QE_MAX_NM),
                ));
            }
        }
        for ch in self.cfa.channels() {
            if !self.qe.has(ch) {
                return Err(Error::param(
                    "qe",
                    format!(
                        "the CFA uses channel {ch} but the QE table '{}' has no {ch} column",
                        self.qe_source
                    ),
                ));
            }
            self.channel_params(ch).validate(&format!("channel {ch}"))?;
        }
        self.pixel.validate("pixel")?;
        if self.photocurrent_norm() <= 0.0 {
            return Err(Error::param("qe", "every channel has zero QE at the primaries"));
        }
        Ok(())
    }

    /// The pixel parameters in force for `ch` (shared values with that channel's overrides).
    pub fn channel_params(&self, ch: Channel) -> PixelParams {
        self.channel.get(ch).apply(&self.pixel)
    }

    /// Σ_k QE_c(λ_k) of the most sensitive channel in the CFA: the photocurrent normaliser N.
    fn photocurrent_norm(&self) -> f64 {
        self.cfa
            .channels()
            .into_iter()
            .map(|c| self.primaries_nm.iter().map(|&nm| self.qe.value(c, nm)).sum::<f64>())
            .fold(0.0, f64::max)
    }

    /// Weights (w_R, w_G, w_B) such that channel `ch` sees I = w_R·r + w_G·g + w_B·b for linear input
    /// values r, g, b (1.0 = full scale). Full-scale white on the most sensitive channel gives 1.
    pub fn channel_weights(&self, ch: Channel) -> [f64; 3] {
        let n = self.photocurrent_norm();
        let mut w = [0.0; 3];
        for (k, &nm) in self.primaries_nm.iter().enumerate() {
            w[k] = self.qe.value(ch, nm) / n;
        }
        w
    }

    /// The channel of pixel (x, y).
    #[inline]
    pub fn channel_at(&self, x: usize, y: usize) -> Channel {
        self.cfa.channel_at(x, y)
    }

    /// A copy with another size (for inputs whose size differs from the preset's, when asked).
    pub fn with_size(&self, width: usize, height: usize) -> Sensor {
        Sensor {
            width,
            height,
            ..self.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_curve_round_trips_and_hits_reference_points() {
        assert!((srgb_to_linear(0.5) - 0.214_041).abs() < 1e-5);
        assert_eq!(srgb_to_linear(1.0), 1.0);
        for i in 0..=100 {
            let v = i as f32 / 100.0;
            assert!((linear_to_srgb(srgb_to_linear(v)) - v).abs() < 1e-5);
        }
    }

    #[test]
    fn white_on_most_sensitive_channel_is_one() {
        for name in presets::PRESET_NAMES {
            let s = presets::preset(name).unwrap();
            let max = s
                .cfa
                .channels()
                .into_iter()
                .map(|c| s.channel_weights(c).iter().sum::<f64>())
                .fold(0.0, f64::max);
            assert!((max - 1.0).abs() < 1e-12, "{name}: {max}");
        }
    }

    #[test]
    fn weights_follow_qe_ratios() {
        let s = presets::preset("sdavis192").unwrap();
        let q = &s.qe;
        let wr = s.channel_weights(Channel::R);
        let wg = s.channel_weights(Channel::G);
        // Pure red input: R pixel over G pixel equals QE_R(650)/QE_G(650).
        let expect = q.value(Channel::R, 650.0) / q.value(Channel::G, 650.0);
        assert!((wr[0] / wg[0] - expect).abs() < 1e-12);
    }

    #[test]
    fn toml_round_trips_every_preset() {
        for name in presets::PRESET_NAMES {
            let s = presets::preset(name).unwrap();
            let back = Sensor::from_toml(&s.to_toml(), Path::new("x.toml")).unwrap();
            assert_eq!(s, back, "{name}");
        }
    }

    #[test]
    fn channel_overrides_from_toml() {
        let mut text = presets::preset("sdavis192").unwrap().to_toml();
        text.push_str("\n[channel.W]\ntheta_on = 0.35\n");
        let s = Sensor::from_toml(&text, Path::new("x.toml")).unwrap();
        assert_eq!(s.channel_params(Channel::W).theta_on, 0.35);
        assert_eq!(s.channel_params(Channel::R).theta_on, s.pixel.theta_on);
    }

    #[test]
    fn bad_toml_names_file_and_line() {
        let e = Sensor::from_toml("name = \"a\"\nwidth = -3\n", Path::new("bad.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("bad.toml: line"), "{e}");
        let mut text = presets::preset("mono").unwrap().to_toml();
        text = text.replace("cfa = \"W\"", "cfa = \"RQ\"");
        let e = Sensor::from_toml(&text, Path::new("c.toml")).unwrap_err().to_string();
        assert!(e.contains("c.toml") && e.contains("'Q'"), "{e}");
    }
}
