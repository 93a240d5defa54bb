//! Illuminants on the 300–1100 nm grid (relative spectral power; only ratios matter):
//!
//! * **D65** (CIE daylight): the CIE table from 300 to 780 nm (5 nm, from colour-science 0.4.7,
//!   `data/illuminants_d65_a.csv`); beyond 780 nm, where the table stops, Planck's law at 6504 K
//!   scaled to meet the table at 780 nm (an assumption: daylight's near infrared falls off like a
//!   blackbody's, and D65 is defined from a 6504 K correlated colour temperature);
//! * **A** (CIE incandescent): Planck's law by its CIE definition,
//!   S(λ) = 100 · (560/λ)⁵ · (e^(c₂/(2848·560)) − 1) / (e^(c₂/(2848·λ)) − 1), c₂ = 1.435·10⁷ nm·K, at
//!   every wavelength (a tungsten lamp is rich in near infrared);
//! * **LED**: a model of a phosphor-converted white LED, not a CIE table: a blue InGaN line at
//!   450 nm (FWHM 21 nm) plus a YAG:Ce phosphor band at 565 nm (FWHM 130 nm, peak 0.55 of the
//!   blue), about 5,600 K; no emission in the near infrared;
//! * **E**: equal energy, 1 at every wavelength (the cube input's "radiance as given").

use super::{Spectrum, Table};
use crate::error::{Error, Result};
use std::path::Path;

const D65_A_CSV: &str = include_str!("data/illuminants_d65_a.csv");

/// Second radiation constant, nm·K (CODATA).
const C2_NM_K: f64 = 1.438_777e7;

/// A light source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Illuminant {
    /// CIE D65 daylight.
    D65,
    /// CIE A incandescent.
    A,
    /// Phosphor-converted white LED (a model).
    Led,
    /// Equal energy.
    E,
}

impl Illuminant {
    /// Every illuminant, in the order the report lists them.
    pub const ALL: [Illuminant; 4] = [Illuminant::D65, Illuminant::A, Illuminant::Led, Illuminant::E];

    /// Parses `d65`, `a`, `led` or `e` (any case).
    pub fn parse(s: &str) -> Result<Illuminant> {
        match s.trim().to_ascii_lowercase().as_str() {
            "d65" => Ok(Illuminant::D65),
            "a" => Ok(Illuminant::A),
            "led" => Ok(Illuminant::Led),
            "e" => Ok(Illuminant::E),
            _ => Err(Error::param("--illuminant", format!("'{s}' (use d65, a, led or e)"))),
        }
    }

    /// The name as written on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Illuminant::D65 => "D65",
            Illuminant::A => "A",
            Illuminant::Led => "LED",
            Illuminant::E => "E",
        }
    }

    /// The relative spectral power on the grid.
    pub fn spectrum(self) -> Spectrum {
        match self {
            Illuminant::D65 => d65(),
            Illuminant::A => Spectrum::from_fn(cie_a),
            Illuminant::Led => Spectrum::from_fn(led),
            Illuminant::E => Spectrum::flat(1.0),
        }
    }
}

/// Planck's law at `t_k`, relative: λ⁻⁵ / (e^(c₂/λT) − 1), λ in nm.
pub fn planck(nm: f64, t_k: f64) -> f64 {
    nm.powi(-5) / ((C2_NM_K / (nm * t_k)).exp() - 1.0)
}

/// CIE A by its definition (ISO 10526/CIE S 014-2).
pub fn cie_a(nm: f64) -> f64 {
    let c2: f64 = 1.435e7;
    100.0 * (560.0 / nm).powi(5) * ((c2 / (2848.0 * 560.0)).exp() - 1.0) / ((c2 / (2848.0 * nm)).exp() - 1.0)
}

fn d65() -> Spectrum {
    let table = Table::parse(D65_A_CSV, Path::new("builtin:illuminants_d65_a.csv")).expect("built-in table");
    let (wl, v) = table.column("D65");
    let (last_nm, last) = (wl[wl.len() - 1], v[v.len() - 1]);
    let scale = last / planck(last_nm, 6504.0);
    Spectrum::from_fn(|nm| {
        if nm <= last_nm {
            super::interpolate_held(&wl, &v, nm)
        } else {
            scale * planck(nm, 6504.0)
        }
    })
}

fn gaussian(nm: f64, centre: f64, fwhm: f64) -> f64 {
    let sigma = fwhm / (8.0 * 2f64.ln()).sqrt(); // FWHM = 2√(2 ln 2) σ
    (-0.5 * ((nm - centre) / sigma).powi(2)).exp()
}

fn led(nm: f64) -> f64 {
    gaussian(nm, 450.0, 21.0) + 0.55 * gaussian(nm, 565.0, 130.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spectral::colorimetry::xyz;

    #[test]
    fn cie_a_formula_matches_the_table() {
        let table = Table::parse(D65_A_CSV, Path::new("t")).unwrap();
        let (wl, v) = table.column("A");
        assert!(wl.len() > 90);
        for (nm, a) in wl.iter().zip(&v) {
            assert!((cie_a(*nm) - a).abs() < 2e-3 * a, "{nm}: {} vs {a}", cie_a(*nm));
        }
        assert!((cie_a(560.0) - 100.0).abs() < 1e-9);
    }

    #[test]
    fn d65_follows_its_table_and_continues_smoothly() {
        let d = Illuminant::D65.spectrum();
        assert!((d.at(560.0) - 100.0).abs() < 1e-9);
        assert!((d.at(300.0) - 0.0341).abs() < 1e-9);
        // Continuous at 780 nm, falling through the near infrared.
        assert!((d.at(781.0) / d.at(780.0) - 1.0).abs() < 0.01);
        assert!(d.at(1100.0) < d.at(850.0) && d.at(850.0) < d.at(780.0));
    }

    /// McCamy's approximation of the correlated colour temperature from chromaticity.
    fn cct(s: &Spectrum) -> f64 {
        let [x, y, z] = xyz(s);
        let (cx, cy) = (x / (x + y + z), y / (x + y + z));
        let n = (cx - 0.3320) / (0.1858 - cy);
        449.0 * n.powi(3) + 3525.0 * n.powi(2) + 6823.3 * n + 5520.33
    }

    #[test]
    fn colour_temperatures_are_the_named_ones() {
        assert!((cct(&Illuminant::D65.spectrum()) - 6504.0).abs() < 60.0);
        assert!((cct(&Illuminant::A.spectrum()) - 2856.0).abs() < 30.0);
        let led = cct(&Illuminant::Led.spectrum());
        assert!((5000.0..6500.0).contains(&led), "LED {led} K");
        // The LED model has no near infrared; A has far more than D65.
        let nir = |i: Illuminant| {
            let s = i.spectrum();
            (750..=1100).map(|nm| s.at(nm as f64)).sum::<f64>() / (400..700).map(|nm| s.at(nm as f64)).sum::<f64>()
        };
        assert!(nir(Illuminant::Led) < 1e-3);
        assert!(
            nir(Illuminant::A) > 2.0 * nir(Illuminant::D65),
            "{} vs {}",
            nir(Illuminant::A),
            nir(Illuminant::D65)
        );
    }

    #[test]
    fn names_parse() {
        for i in Illuminant::ALL {
            assert_eq!(Illuminant::parse(i.name()).unwrap(), i);
        }
        assert!(Illuminant::parse("f11").unwrap_err().to_string().contains("d65"));
    }
}
