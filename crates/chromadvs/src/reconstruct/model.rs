//! What the reconstruction knows about the sensor: size, CFA, nominal thresholds per channel, the
//! spectral weights of each channel at the assumed primaries and ε of L = ln(I + ε), resolved from an
//! event file's [`StreamInfo`] and the command-line fallbacks.
//!
//! Precedence, per value: explicit `--theta-on`/`--theta-off` flags, then the file's metadata, then
//! the `--sensor` preset or TOML, then (for the spectral model only) the built-in SDAVIS192 curves at
//! 650/510/470 nm, the paper's model. Every fallback taken is recorded in [`ReconSensor::notes`].

use crate::error::{Error, Result};
use crate::formats::StreamInfo;
use crate::sensor::{Cfa, Channel, InputGamma, QeCurves, Sensor, DEFAULT_PRIMARIES_NM};
use crate::simulate::DEFAULT_LOG_EPS;

/// The sensor model used by every reconstruction stage.
#[derive(Clone, Debug, PartialEq)]
pub struct ReconSensor {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Colour filter array.
    pub cfa: Cfa,
    /// Nominal ON threshold of each channel (index [`Channel::index`]), log units.
    pub theta_on: [f64; 4],
    /// Nominal OFF threshold of each channel, log units (positive).
    pub theta_off: [f64; 4],
    /// Photocurrent weights (w_R, w_G, w_B) of each channel: channel c sees I = Σ_k w_k v_k for
    /// linear input values v (1 = full scale), normalised so full-scale white on the most sensitive
    /// channel gives 1 ([`Sensor::channel_weights`]).
    pub weights: [[f64; 3]; 4],
    /// ε of L = ln(I + ε).
    pub log_eps: f64,
    /// How input images (`--init FILE` with an image) encode light.
    pub input_gamma: InputGamma,
    /// Where each value came from, for the run summary.
    pub notes: Vec<String>,
}

/// Command-line fallbacks for [`ReconSensor::resolve`].
#[derive(Clone, Debug, Default)]
pub struct SensorFallback {
    /// `--sensor`: preset or TOML, used for what the file does not record.
    pub sensor: Option<Sensor>,
    /// `--theta-on`: overrides the file's value.
    pub theta_on: Option<f64>,
    /// `--theta-off`: overrides the file's value.
    pub theta_off: Option<f64>,
}

fn param<'a>(info: &'a StreamInfo, key: &str) -> Option<&'a str> {
    info.params.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
}

fn positive(v: f64, name: &str) -> Result<f64> {
    if v > 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(Error::param(name, format!("{v} (must be > 0)")))
    }
}

impl ReconSensor {
    /// Resolves the model from a stream's metadata and the fallbacks (see the module docs).
    pub fn resolve(info: &StreamInfo, fb: &SensorFallback) -> Result<ReconSensor> {
        let mut notes = Vec::new();
        let sensor = fb.sensor.as_ref();
        // Thresholds: flag, then file, then --sensor.
        let pick = |flag: Option<f64>, file: f64, preset: Option<f64>, name: &str, notes: &mut Vec<String>| {
            if let Some(v) = flag {
                return positive(v, name).map(Some);
            }
            if file > 0.0 && file.is_finite() {
                return Ok(Some(file));
            }
            if let Some(v) = preset {
                notes.push(format!("{} from --sensor ({v})", &name[2..]));
                return Ok(Some(v));
            }
            Ok(None)
        };
        let on = pick(
            fb.theta_on,
            info.theta_on,
            sensor.map(|s| s.pixel.theta_on),
            "--theta-on",
            &mut notes,
        )?;
        let off = pick(
            fb.theta_off,
            info.theta_off,
            sensor.map(|s| s.pixel.theta_off),
            "--theta-off",
            &mut notes,
        )?;
        let (Some(on), Some(off)) = (on, off) else {
            return Err(Error::param(
                "thresholds",
                "the event file records no thresholds; pass --theta-on and --theta-off (log units), or --sensor",
            ));
        };
        let mut theta_on = [on; 4];
        let mut theta_off = [off; 4];
        // Per-channel thresholds the simulator records as channel.R.theta_on etc., unless a flag
        // sets every channel.
        for ch in Channel::ALL {
            let from = |key: &str| -> Result<Option<f64>> {
                match param(info, &format!("channel.{ch}.{key}")) {
                    Some(v) => v
                        .trim()
                        .parse::<f64>()
                        .ok()
                        .filter(|x| *x > 0.0 && x.is_finite())
                        .map(Some)
                        .ok_or_else(|| {
                            Error::param(format!("channel.{ch}.{key}"), format!("'{v}' in the file header"))
                        }),
                    None => Ok(None),
                }
            };
            if fb.theta_on.is_none() {
                if let Some(v) = from("theta_on")? {
                    theta_on[ch.index()] = v;
                }
            }
            if fb.theta_off.is_none() {
                if let Some(v) = from("theta_off")? {
                    theta_off[ch.index()] = v;
                }
            }
        }

        // Spectral model: the file's QE source and primaries, else --sensor's, else SDAVIS192.
        let primaries = match param(info, "primaries_nm") {
            Some(p) => crate::config::parse_primaries(p)
                .map_err(|e| Error::param("primaries_nm", format!("in the file header: {e}")))?,
            None => match sensor {
                Some(s) => s.primaries_nm,
                None => DEFAULT_PRIMARIES_NM,
            },
        };
        let qe = match param(info, "qe_source").map(|s| (s, Sensor::load_qe(s, None))) {
            Some((_, Ok(q))) => q,
            Some((src, Err(e))) => {
                let q = sensor.map(|s| s.qe.clone()).unwrap_or_else(QeCurves::sdavis192);
                notes.push(format!(
                    "the file's QE source '{src}' cannot be loaded ({e}); using {}",
                    sensor.map_or("builtin:sdavis192".to_string(), |s| s.qe_source.clone())
                ));
                q
            }
            None => match sensor {
                Some(s) => s.qe.clone(),
                None => {
                    if info.cfa.is_mono() {
                        QeCurves::mono_luma()
                    } else {
                        notes.push("no QE curves recorded or given (--sensor); using builtin:sdavis192".into());
                        QeCurves::sdavis192()
                    }
                }
            },
        };
        for ch in info.cfa.channels() {
            if !qe.has(ch) {
                return Err(Error::param(
                    "qe",
                    format!(
                        "the CFA {} uses channel {ch} but the QE curves have no {ch} column",
                        info.cfa
                    ),
                ));
            }
        }
        // The same normalisation as the simulator: full-scale white on the most sensitive channel of
        // the CFA gives I = 1.
        let norm = info
            .cfa
            .channels()
            .into_iter()
            .map(|c| primaries.iter().map(|&nm| qe.value(c, nm)).sum::<f64>())
            .fold(0.0, f64::max);
        if norm <= 0.0 {
            return Err(Error::param("qe", "every channel has zero QE at the primaries"));
        }
        let mut weights = [[0.0; 3]; 4];
        for ch in Channel::ALL {
            for (k, &nm) in primaries.iter().enumerate() {
                weights[ch.index()][k] = qe.value(ch, nm) / norm;
            }
        }
        let log_eps = match param(info, "log_eps") {
            Some(v) => v
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|x| *x > 0.0 && x.is_finite())
                .ok_or_else(|| Error::param("log_eps", format!("'{v}' in the file header")))?,
            None => {
                notes.push(format!("no log_eps recorded; using {DEFAULT_LOG_EPS}"));
                DEFAULT_LOG_EPS
            }
        };
        let input_gamma = match param(info, "input_gamma") {
            Some(g) => InputGamma::parse(g).unwrap_or_default(),
            None => InputGamma::Srgb,
        };
        if info.width == 0 || info.height == 0 {
            return Err(Error::param("sensor size", "the event stream has a zero-sized sensor"));
        }
        Ok(ReconSensor {
            width: info.width,
            height: info.height,
            cfa: info.cfa.clone(),
            theta_on,
            theta_off,
            weights,
            log_eps,
            input_gamma,
            notes,
        })
    }

    /// The model of a [`Sensor`] directly (tests, benchmarks, in-memory simulation).
    pub fn from_sensor(s: &Sensor, log_eps: f64) -> ReconSensor {
        let mut theta_on = [0.0; 4];
        let mut theta_off = [0.0; 4];
        let mut weights = [[0.0; 3]; 4];
        for ch in Channel::ALL {
            let p = s.channel_params(ch);
            theta_on[ch.index()] = p.theta_on;
            theta_off[ch.index()] = p.theta_off;
            weights[ch.index()] = s.channel_weights(ch);
        }
        ReconSensor {
            width: s.width,
            height: s.height,
            cfa: s.cfa.clone(),
            theta_on,
            theta_off,
            weights,
            log_eps,
            input_gamma: InputGamma::Srgb,
            notes: Vec::new(),
        }
    }

    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// The channel index ([`Channel::index`]) of every pixel, row-major.
    pub fn channel_map(&self) -> Vec<u8> {
        let mut m = Vec::with_capacity(self.pixels());
        for y in 0..self.height {
            for x in 0..self.width {
                m.push(self.cfa.channel_at(x, y).index() as u8);
            }
        }
        m
    }

    /// The overall attenuation of channel `ch` under the paper's monochromatic assumption (Sec. III.A
    /// steps 3 and 5): R, G and B each see only their own primary, at the filter's peak wavelength
    /// (the sensor's primaries, 650/510/470 nm by default), so a linear input value v gives
    /// I = w_c · v with w_c the channel's weight at that primary; W sees all three primaries, so its
    /// attenuation is the sum of its weights (white input v = 1 on every primary gives I = Σ w).
    /// Dividing I by this gives the input-referred linear value.
    pub fn attenuation(&self, ch: Channel) -> f64 {
        let w = &self.weights[ch.index()];
        match ch {
            Channel::R => w[0],
            Channel::G => w[1],
            Channel::B => w[2],
            Channel::W => w.iter().sum(),
        }
    }

    /// Log brightness L = ln(I + ε) that channel `ch` sees for a uniform linear input `v` on all
    /// three primaries (v = 1: full-scale white).
    pub fn uniform_log(&self, ch: Channel, v: f64) -> f64 {
        let i: f64 = self.weights[ch.index()].iter().map(|w| w * v).sum();
        (i + self.log_eps).ln()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::presets::preset;

    fn info_of(s: &Sensor) -> StreamInfo {
        let mut i = StreamInfo::new(s.width, s.height, s.cfa.clone());
        i.theta_on = s.pixel.theta_on;
        i.theta_off = s.pixel.theta_off;
        i.params = vec![
            ("qe_source".into(), s.qe_source.clone()),
            ("primaries_nm".into(), "650,510,470".into()),
            ("log_eps".into(), "0.001".into()),
        ];
        i
    }

    #[test]
    fn matches_the_simulators_weights() {
        let s = preset("sdavis192").unwrap();
        let r = ReconSensor::resolve(&info_of(&s), &SensorFallback::default()).unwrap();
        for ch in Channel::ALL {
            let w = s.channel_weights(ch);
            for (got, want) in r.weights[ch.index()].iter().zip(w) {
                assert!((got - want).abs() < 1e-12);
            }
        }
        assert_eq!(r.theta_on, [0.25; 4]);
        assert_eq!(r.theta_off, [0.2; 4]);
        assert!(r.notes.is_empty(), "{:?}", r.notes);
        // Paper Sec. III.A: R is attenuated by its QE at 650 nm only.
        let n = r.weights[0].iter().sum::<f64>().max(r.weights[3].iter().sum::<f64>());
        assert!(n > 0.0);
        assert_eq!(r.attenuation(Channel::R), r.weights[0][0]);
    }

    #[test]
    fn flags_override_and_missing_thresholds_fail() {
        let s = preset("davis346-color").unwrap();
        let mut info = info_of(&s);
        info.params.push(("channel.R.theta_on".into(), "0.3".into()));
        let fb = SensorFallback {
            theta_off: Some(0.15),
            ..Default::default()
        };
        let r = ReconSensor::resolve(&info, &fb).unwrap();
        assert_eq!(r.theta_on[Channel::R.index()], 0.3);
        assert_eq!(r.theta_on[Channel::G.index()], 0.2);
        assert_eq!(r.theta_off, [0.15; 4]);
        info.theta_on = 0.0;
        let e = ReconSensor::resolve(&info, &SensorFallback::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--theta-on"), "{e}");
        let bad = SensorFallback {
            theta_on: Some(-1.0),
            ..Default::default()
        };
        assert!(ReconSensor::resolve(&info, &bad).is_err());
    }

    #[test]
    fn bare_files_use_the_sensor_flag() {
        let s = preset("sdavis192").unwrap();
        let info = StreamInfo::new(8, 4, s.cfa.clone());
        let fb = SensorFallback {
            sensor: Some(s.clone()),
            ..Default::default()
        };
        let r = ReconSensor::resolve(&info, &fb).unwrap();
        assert_eq!((r.width, r.height), (8, 4));
        assert_eq!(r.theta_on[0], 0.25);
        assert!(r.notes.iter().any(|n| n.contains("log_eps")));
    }
}
