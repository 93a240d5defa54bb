//! Built-in sensor presets.
//!
//! * `sdavis192` — the paper's sensor: 188 × 192 pixels, RGBW 2×2 tile `RG/BW`, fill factor 21.2 %,
//!   the built-in SDAVIS192 QE curves. The paper does not publish the tile's orientation; we put R at
//!   even x, even y (top-left), as in the DAVIS346 colour Bayer convention, with G to its right, B
//!   below it and W on the diagonal, i.e. the RGGB Bayer tile with its second green replaced by the
//!   unfiltered W pixel. The paper reports weaker ON than OFF sensitivity for this sensor (Sec. IV.A),
//!   so θ_ON = 0.25 and θ_OFF = 0.20 (the ratio is our assumption: the paper gives no numbers).
//! * `davis346-color` — 346 × 260, Bayer RGGB with R at even x, even y in top-left image coordinates
//!   (jAER, libcaer and the CED dataset), θ = 0.2. **Its QE is borrowed**: it uses the SDAVIS192
//!   curves for R, G, B (its W curve is unused), because no QE of the DAVIS346 colour filters is
//!   published; its description and `chromadvs sensors` say so. Measure your own with `chromadvs qe`.
//! * `mono` — 346 × 260, no CFA; one W channel whose QE makes the default primaries mix as BT.601
//!   luma (0.299 R + 0.587 G + 0.114 B), the gray conversion ESIM, v2e and evlib apply, so with
//!   `--input-gamma linear` the model is exactly ESIM's ln(v/v_max + ε).

use super::{Cfa, ChannelOverrides, PixelParams, QeCurves, Sensor, DEFAULT_PRIMARIES_NM};
use crate::error::{Error, Result};

/// Names of the built-in presets (defined in `chromadvs-io`, whose messages name them; the tests of
/// [`super`] load each one).
pub use chromadvs_io::sensor::PRESET_NAMES;

/// The preset called `name`.
pub fn preset(name: &str) -> Result<Sensor> {
    let sensor = match name {
        "sdavis192" => Sensor {
            name: name.into(),
            description: "SDAVIS192 (paper's RGBW DAVIS, TowerJazz 180 nm CIS), 18.5 µm pixels".into(),
            width: 188,
            height: 192,
            cfa: Cfa::parse("RG/BW")?,
            fill_factor: 0.212,
            primaries_nm: DEFAULT_PRIMARIES_NM,
            qe_source: "builtin:sdavis192".into(),
            qe: QeCurves::sdavis192(),
            pixel: PixelParams {
                theta_on: 0.25,
                theta_off: 0.20,
                ..PixelParams::default()
            },
            channel: ChannelOverrides::default(),
        },
        "davis346-color" => Sensor {
            name: name.into(),
            description: "DAVIS346 colour (Bayer RGGB, R at even x and even y); QE borrowed from SDAVIS192 \
                (no published DAVIS346 colour QE)"
                .into(),
            width: 346,
            height: 260,
            cfa: Cfa::parse("RG/GB")?,
            fill_factor: 0.22,
            primaries_nm: DEFAULT_PRIMARIES_NM,
            qe_source: "builtin:sdavis192".into(),
            qe: QeCurves::sdavis192(),
            pixel: PixelParams::default(),
            channel: ChannelOverrides::default(),
        },
        "mono" => Sensor {
            name: name.into(),
            description: "monochrome DVS, luma-weighted (BT.601) spectral response".into(),
            width: 346,
            height: 260,
            cfa: Cfa::mono(),
            fill_factor: 1.0,
            primaries_nm: DEFAULT_PRIMARIES_NM,
            qe_source: "builtin:mono".into(),
            qe: QeCurves::mono_luma(),
            pixel: PixelParams::default(),
            channel: ChannelOverrides::default(),
        },
        _ => {
            return Err(Error::param(
                "sensor",
                format!("unknown preset '{name}' (presets: {})", PRESET_NAMES.join(", ")),
            ))
        }
    };
    Ok(sensor)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::Channel;

    #[test]
    fn davis346_color_has_r_at_even_even() {
        let s = preset("davis346-color").unwrap();
        assert_eq!((s.width, s.height), (346, 260));
        assert_eq!(s.channel_at(0, 0), Channel::R);
        assert_eq!(s.channel_at(2, 4), Channel::R);
        assert_eq!(s.channel_at(1, 0), Channel::G);
        assert_eq!(s.channel_at(0, 1), Channel::G);
        assert_eq!(s.channel_at(1, 1), Channel::B);
    }

    /// The DAVIS346 colour preset uses the SDAVIS192 curves, and says so wherever it is described.
    #[test]
    fn davis346_color_says_its_qe_is_borrowed() {
        let s = preset("davis346-color").unwrap();
        assert_eq!(s.qe, QeCurves::sdavis192());
        assert!(
            s.description.contains("QE borrowed from SDAVIS192"),
            "{}",
            s.description
        );
    }

    #[test]
    fn sdavis192_matches_paper() {
        let s = preset("sdavis192").unwrap();
        assert_eq!((s.width, s.height), (188, 192));
        assert_eq!(s.fill_factor, 0.212);
        assert_eq!(s.cfa.channels().len(), 4);
        assert!(s.pixel.theta_on > s.pixel.theta_off, "ON weaker than OFF");
    }

    #[test]
    fn mono_mixes_as_bt601_luma() {
        let s = preset("mono").unwrap();
        let w = s.channel_weights(Channel::W);
        for (got, want) in w.iter().zip([0.299, 0.587, 0.114]) {
            assert!((got - want).abs() < 1e-9, "{w:?}");
        }
    }

    #[test]
    fn unknown_preset_lists_names() {
        let e = preset("nope").unwrap_err().to_string();
        assert!(e.contains("sdavis192") && e.contains("mono"));
    }
}
