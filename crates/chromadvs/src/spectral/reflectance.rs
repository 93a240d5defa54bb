//! Reflectance spectra (fractions of the light reflected, 0..=1) of the ColorChecker's 24 patches:
//! the BabelColor average measurements, 380–730 nm at 10 nm (colour-science 0.4.7,
//! `data/colorchecker24_reflectance.csv`), linearly interpolated on the grid.
//!
//! **Assumption beyond the measured range**: below 380 nm and above 730 nm a patch keeps its end
//! value (flat extrapolation). Nothing is measured there, and the near infrared matters: every
//! channel of the SDAVIS192 responds up to 1100 nm. Flat extrapolation neither invents nor removes
//! near-infrared reflectance; real pigments often reflect more in the NIR than at 730 nm, which
//! would only strengthen the IR-cut filter's effect shown by [`super::selectivity`].
//!
//! The chart's gaps and border and its white background, which the RGB chart renders at sRGB 0.1
//! and 1.0, are flat reflectances of the same linear values (0.010 and 1.0).

use super::{Spectrum, Table};
use std::path::Path;

const CSV: &str = include_str!("data/colorchecker24_reflectance.csv");

/// Reflectance of the chart's gaps and border: the linear value of the RGB chart's sRGB 0.1.
pub const GAP_REFLECTANCE: f64 = 0.010_022;

/// The 24 patch reflectances in chart order ("dark skin" to "black 2"), extrapolated flat.
pub fn colorchecker() -> Vec<Spectrum> {
    let t = Table::parse(CSV, Path::new("builtin:colorchecker24_reflectance.csv")).expect("built-in table");
    (1..=24)
        .map(|i| {
            let (wl, v) = t.column(&i.to_string());
            Spectrum::from_samples_held(&wl, &v)
        })
        .collect()
}

/// The measured range of the patch reflectances, nm.
pub const MEASURED_NM: (f64, f64) = (380.0, 730.0);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patches_are_reflectances_held_flat_outside_the_measurements() {
        let p = colorchecker();
        assert_eq!(p.len(), 24);
        for s in &p {
            assert!(s.0.iter().all(|&v| (0.0..=1.0).contains(&v)));
            assert_eq!(s.at(300.0), s.at(380.0));
            assert_eq!(s.at(1100.0), s.at(730.0));
        }
        // Patch 15 "red" reflects long wavelengths, 13 "blue" short ones; 19 "white" is bright
        // and 24 "black" dark throughout.
        assert!(p[14].at(650.0) > 3.0 * p[14].at(450.0));
        assert!(p[12].at(450.0) > 3.0 * p[12].at(650.0));
        assert!(p[18].at(550.0) > 0.85 && p[23].at(550.0) < 0.05);
        assert!((crate::sensor::srgb_to_linear(0.1) as f64 - GAP_REFLECTANCE).abs() < 1e-5);
    }
}
