//! Spectral frames: every pixel's light is a non-negative mix of a few basis spectra
//! ([`SpectralPlane`]). For the spectral chart the basis is the 26 materials (24 patches, the gaps,
//! the background) under the illuminant, and a pixel's weights are the areas each covers; for a
//! hyperspectral cube the basis is one "tent" per band (the linear interpolation between the
//! samples, held flat beyond the first and last band) under the illuminant, and the weights are the
//! cube's values.
//!
//! The photocurrent of a pixel of channel c is then I_c = Σ_m a_m · ∫ S_m(λ) QE_c(λ) dλ / N over
//! 300–1100 nm, where N = max over the sensor's channels of ∫ W(λ) QE_c(λ) dλ for the basis's
//! reference white W (the illuminant itself, a perfect white reflector), so a full-scale white on
//! the most sensitive channel gives 1, as in the RGB path ([`crate::sensor::Sensor::channel_weights`]).
//! An IR-cut filter is part of the sensor's QE (`--ir-cut`, [`crate::sensor::QeCurves::with_ir_cut`]).

use super::colorimetry::DisplayTransform;
use super::{grid_nm, Spectrum, GRID_LEN};
use crate::sensor::{linear_to_srgb, Channel, Sensor};
use std::sync::Arc;

/// The basis spectra of a spectral scene.
#[derive(Clone, Debug, PartialEq)]
pub struct SpectralBasis {
    /// What the basis is, for headers and summaries (e.g. `ColorChecker reflectances under D65`).
    pub description: String,
    /// The basis radiance spectra.
    pub spectra: Vec<Spectrum>,
    /// The reference white (full scale).
    pub white: Spectrum,
    /// Linear sRGB of each basis spectrum, the white being (1, 1, 1) (see
    /// [`super::colorimetry`]).
    pub display: Vec<[f64; 3]>,
}

impl SpectralBasis {
    /// A basis of `spectra` with reference white `white`.
    pub fn new(description: impl Into<String>, spectra: Vec<Spectrum>, white: Spectrum) -> SpectralBasis {
        let t = DisplayTransform::new(&white);
        let display = spectra.iter().map(|s| t.linear_srgb(s)).collect();
        SpectralBasis {
            description: description.into(),
            spectra,
            white,
            display,
        }
    }

    /// Number of basis spectra.
    pub fn len(&self) -> usize {
        self.spectra.len()
    }

    /// True when there is no basis spectrum.
    pub fn is_empty(&self) -> bool {
        self.spectra.is_empty()
    }

    /// Photocurrent weights: `w[c][m]` is what basis spectrum m at weight 1 gives a pixel of
    /// channel c (see the module documentation), for every channel the sensor's QE table has.
    pub fn channel_weights(&self, sensor: &Sensor) -> [Vec<f64>; 4] {
        let qe: [Option<Spectrum>; 4] =
            Channel::ALL.map(|c| sensor.qe.has(c).then(|| Spectrum::from_fn(|nm| sensor.qe.value(c, nm))));
        let norm = sensor
            .cfa
            .channels()
            .into_iter()
            .filter_map(|c| qe[c.index()].as_ref().map(|q| q.dot(&self.white)))
            .fold(0.0, f64::max);
        Channel::ALL.map(|c| match &qe[c.index()] {
            Some(q) if norm > 0.0 => self.spectra.iter().map(|s| s.dot(q) / norm).collect(),
            _ => vec![0.0; self.len()],
        })
    }
}

/// One frame of a spectral scene: per pixel, the weights of the basis spectra.
#[derive(Clone, Debug, PartialEq)]
pub struct SpectralPlane {
    /// The basis (shared by every frame of a scene).
    pub basis: Arc<SpectralBasis>,
    /// `width · height · basis.len()` weights, pixel by pixel (row-major), the basis index fastest.
    pub weights: Vec<f32>,
}

impl SpectralPlane {
    /// Number of pixels.
    pub fn pixels(&self) -> usize {
        self.weights.len() / self.basis.len().max(1)
    }

    /// The frame's colours for display and truth frames: sRGB-encoded, 0..=1 (clipped to the sRGB
    /// gamut), 3 values per pixel.
    pub fn display_srgb(&self) -> Vec<f32> {
        (0..self.pixels()).flat_map(|i| self.display_srgb_pixel(i)).collect()
    }

    /// [`SpectralPlane::display_srgb`] of pixel `i` (row-major index).
    pub fn display_srgb_pixel(&self, i: usize) -> [f32; 3] {
        let m = self.basis.len();
        let mut lin = [0.0f64; 3];
        for (a, rgb) in self.weights[i * m..(i + 1) * m].iter().zip(&self.basis.display) {
            for k in 0..3 {
                lin[k] += *a as f64 * rgb[k];
            }
        }
        lin.map(|v| linear_to_srgb(v.clamp(0.0, 1.0) as f32))
    }
}

/// The tents of samples at `wavelengths_nm` (increasing): tent b is 1 at band b, falls linearly to
/// 0 at its neighbours, and the first and last are held at 1 beyond the range, so the tents sum to
/// 1 everywhere and a spectrum sampled at the bands is Σ_b v_b · tent_b.
pub fn tents(wavelengths_nm: &[f64]) -> Vec<Spectrum> {
    let n = wavelengths_nm.len();
    (0..n)
        .map(|b| {
            let mut v = vec![0.0; n];
            v[b] = 1.0;
            Spectrum(
                (0..GRID_LEN)
                    .map(|i| super::interpolate_held(wavelengths_nm, &v, grid_nm(i)))
                    .collect(),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::presets::preset;
    use crate::spectral::Illuminant;

    #[test]
    fn white_gives_one_on_the_most_sensitive_channel() {
        let s = preset("sdavis192").unwrap();
        let d65 = Illuminant::D65.spectrum();
        let basis = SpectralBasis::new("t", vec![d65.clone(), d65.times(&Spectrum::flat(0.5))], d65);
        let w = basis.channel_weights(&s);
        let top = Channel::ALL.iter().map(|c| w[c.index()][0]).fold(0.0, f64::max);
        assert!((top - 1.0).abs() < 1e-12);
        for c in Channel::ALL {
            assert!((w[c.index()][1] - 0.5 * w[c.index()][0]).abs() < 1e-12);
        }
        // W, the unfiltered channel, is the most sensitive.
        assert_eq!(w[Channel::W.index()][0], top);
    }

    #[test]
    fn tents_sum_to_one_and_interpolate() {
        let wl = [400.0, 450.0, 520.0, 700.0];
        let t = tents(&wl);
        for i in 0..GRID_LEN {
            let s: f64 = t.iter().map(|x| x.0[i]).sum();
            assert!((s - 1.0).abs() < 1e-12);
        }
        let v = [0.1, 0.5, 0.2, 0.9];
        let nm = 485.0;
        let mix: f64 = t.iter().zip(v).map(|(x, a)| a * x.at(nm)).sum();
        assert!((mix - 0.35).abs() < 1e-12);
        assert_eq!(t[3].at(1000.0), 1.0);
    }

    #[test]
    fn display_of_a_grey_mix_is_grey() {
        let e = Illuminant::A.spectrum();
        let basis = Arc::new(SpectralBasis::new("t", vec![e.clone(), Spectrum::flat(0.0)], e));
        let plane = SpectralPlane {
            basis,
            weights: vec![1.0, 0.0, 0.5, 0.5],
        };
        let rgb = plane.display_srgb();
        assert!(rgb[..3].iter().all(|&v| (v - 1.0).abs() < 1e-5), "{rgb:?}");
        let half = linear_to_srgb(0.5);
        assert!(rgb[3..].iter().all(|&v| (v - half).abs() < 1e-5), "{rgb:?}");
    }
}
