//! Spectral scenes: light as a spectrum instead of three monochromatic primaries, so that a
//! scene's colours reach the sensor the way real ones do (the paper's Fig. 4B remark that "its
//! spectrum is much wider than a single monochromatic color").
//!
//! | file | what it owns |
//! |---|---|
//! | this file | [`Spectrum`]: values on one wavelength grid, 300–1100 nm at 1 nm (the QE curves' range), interpolation, integration |
//! | [`illuminant`] | CIE D65, CIE A, a white LED model, equal energy |
//! | [`reflectance`] | the 24 ColorChecker reflectance spectra |
//! | [`colorimetry`] | CIE 1931 colour matching, Bradford adaptation, spectra to sRGB for display and truth frames |
//! | [`basis`] | spectral frames: each pixel a mix of basis spectra ([`SpectralPlane`]), and their photocurrent weights per channel |
//! | [`selectivity`] | how well a sensor's channels separate the chart's colours (condition number, chromaticity spread) |
//! | [`chart`] | the spectral `stimulus:checker` / `checker-wave` (`--illuminant`) |
//! | [`cube`] | hyperspectral input: a folder of `.npy` cubes with `wavelengths.txt` |
//!
//! **Beyond the measured range.** Every tabulated spectrum is linearly interpolated between its
//! samples. Outside its range a reflectance is held at its first and last measured values (the
//! ColorChecker's 380 nm value down to 300 nm, its 730 nm value up to 1100 nm): an assumption, as
//! pigments' near-infrared reflectance is not measured here, and the one that matters most for the
//! NIR response of the channels (see [`reflectance`]). D65 is extended beyond its 780 nm table by
//! Planck's law at 6504 K scaled to meet the table, A is Planck's law at all wavelengths (its
//! definition), and the LED model has no NIR emission (see [`illuminant`]).
//!
//! Units: wavelengths in nm; spectra in relative units (only ratios reach the sensor, whose
//! photocurrent is normalised to a reference white, see [`basis`]).

pub mod basis;
pub mod chart;
pub mod colorimetry;
pub mod cube;
pub mod illuminant;
pub mod reflectance;
pub mod selectivity;

pub use basis::{SpectralBasis, SpectralPlane};
pub use illuminant::Illuminant;

use crate::error::{Error, Result};
use std::path::Path;

/// First wavelength of the grid, nm.
pub const GRID_MIN_NM: f64 = 300.0;
/// Last wavelength of the grid, nm.
pub const GRID_MAX_NM: f64 = 1100.0;
/// Samples on the grid (1 nm apart).
pub const GRID_LEN: usize = 801;

/// Wavelength of grid sample `i`, nm.
#[inline]
pub fn grid_nm(i: usize) -> f64 {
    GRID_MIN_NM + i as f64
}

/// A spectrum sampled on the 1 nm grid from [`GRID_MIN_NM`] to [`GRID_MAX_NM`].
#[derive(Clone, Debug, PartialEq)]
pub struct Spectrum(pub Vec<f64>);

impl Spectrum {
    /// `f(λ)` at every grid wavelength.
    pub fn from_fn(f: impl Fn(f64) -> f64) -> Spectrum {
        Spectrum((0..GRID_LEN).map(|i| f(grid_nm(i))).collect())
    }

    /// The same value everywhere.
    pub fn flat(v: f64) -> Spectrum {
        Spectrum(vec![v; GRID_LEN])
    }

    /// Samples `values` at `wavelengths_nm` (increasing), linearly interpolated, held at the end
    /// values outside their range.
    pub fn from_samples_held(wavelengths_nm: &[f64], values: &[f64]) -> Spectrum {
        Spectrum::from_fn(|nm| interpolate_held(wavelengths_nm, values, nm))
    }

    /// The product of two spectra, sample by sample.
    pub fn times(&self, other: &Spectrum) -> Spectrum {
        Spectrum(self.0.iter().zip(&other.0).map(|(a, b)| a * b).collect())
    }

    /// ∫ self(λ) · other(λ) dλ over the grid (trapezoid rule, nm).
    pub fn dot(&self, other: &Spectrum) -> f64 {
        let mut s = 0.0;
        for (i, (a, b)) in self.0.iter().zip(&other.0).enumerate() {
            let w = if i == 0 || i == GRID_LEN - 1 { 0.5 } else { 1.0 };
            s += w * a * b;
        }
        s
    }

    /// The value at `nm` (linear between grid samples; 0 outside the grid).
    pub fn at(&self, nm: f64) -> f64 {
        if !(GRID_MIN_NM..=GRID_MAX_NM).contains(&nm) {
            return 0.0;
        }
        let x = nm - GRID_MIN_NM;
        let i = (x.floor() as usize).min(GRID_LEN - 2);
        let f = x - i as f64;
        self.0[i] + f * (self.0[i + 1] - self.0[i])
    }
}

/// Linear interpolation of (`wl`, `v`) at `nm`, held at the end values outside `wl`'s range.
pub fn interpolate_held(wl: &[f64], v: &[f64], nm: f64) -> f64 {
    if nm <= wl[0] {
        return v[0];
    }
    if nm >= wl[wl.len() - 1] {
        return v[v.len() - 1];
    }
    let i = wl.partition_point(|&x| x <= nm).clamp(1, wl.len() - 1);
    let f = (nm - wl[i - 1]) / (wl[i] - wl[i - 1]);
    v[i - 1] + f * (v[i] - v[i - 1])
}

/// A numeric CSV table: a header `wavelength_nm,NAME,...`, then one row per wavelength (lines
/// starting with `#` and blank lines skipped; an empty cell is a missing value).
#[derive(Clone, Debug)]
pub(crate) struct Table {
    pub columns: Vec<String>,
    pub wavelengths_nm: Vec<f64>,
    /// `rows[k][c]`: column c (after the wavelength) of row k.
    pub rows: Vec<Vec<Option<f64>>>,
}

impl Table {
    /// Parses `text`; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Table> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let (_, header) = lines
            .next()
            .ok_or_else(|| Error::format(origin, "line 1", "empty table"))?;
        let columns: Vec<String> = header.split(',').skip(1).map(|c| c.trim().to_string()).collect();
        let (mut wavelengths_nm, mut rows) = (Vec::new(), Vec::new());
        for (i, line) in lines {
            let place = format!("line {}", i + 1);
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != columns.len() + 1 {
                return Err(Error::format(origin, place, "wrong number of fields"));
            }
            let num = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite());
            let nm = num(cells[0]).ok_or_else(|| Error::format(origin, &place, "bad wavelength"))?;
            wavelengths_nm.push(nm);
            rows.push(
                cells[1..]
                    .iter()
                    .map(|c| if c.is_empty() { None } else { num(c) })
                    .collect(),
            );
        }
        Ok(Table {
            columns,
            wavelengths_nm,
            rows,
        })
    }

    /// Column `name`'s present values with their wavelengths.
    pub fn column(&self, name: &str) -> (Vec<f64>, Vec<f64>) {
        let c = self.columns.iter().position(|n| n == name).expect("column exists");
        self.wavelengths_nm
            .iter()
            .zip(&self.rows)
            .filter_map(|(&nm, r)| r[c].map(|v| (nm, v)))
            .unzip()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_interpolation_and_integration() {
        let s = Spectrum::from_samples_held(&[400.0, 500.0], &[1.0, 3.0]);
        assert_eq!(s.at(300.0), 1.0);
        assert_eq!(s.at(450.0), 2.0);
        assert_eq!(s.at(1100.0), 3.0);
        assert_eq!(s.at(1200.0), 0.0);
        // ∫ 1 dλ over 300–1100 nm is 800 nm.
        assert!((Spectrum::flat(1.0).dot(&Spectrum::flat(1.0)) - 800.0).abs() < 1e-9);
        // ∫ λ dλ = (1100² − 300²)/2, exact for the trapezoid rule on a linear function.
        let l = Spectrum::from_fn(|nm| nm);
        assert!((l.dot(&Spectrum::flat(1.0)) - (1100f64.powi(2) - 300f64.powi(2)) / 2.0).abs() < 1e-6);
        // A Gaussian line (σ = 10 nm at 550 nm) integrates to σ√(2π), well inside the grid.
        let g = Spectrum::from_fn(|nm| (-0.5 * ((nm - 550.0) / 10.0f64).powi(2)).exp());
        let want = 10.0 * (2.0 * std::f64::consts::PI).sqrt();
        assert!((g.dot(&Spectrum::flat(1.0)) - want).abs() < 1e-9 * want);
        // Against a linear QE ramp q(λ) = (λ − 300)/800 the line gives q(550)·σ√(2π) (the ramp is
        // odd about the centre, so only its value there counts).
        let ramp = Spectrum::from_fn(|nm| (nm - 300.0) / 800.0);
        assert!((g.dot(&ramp) - want * 250.0 / 800.0).abs() < 1e-9 * want);
    }
}
