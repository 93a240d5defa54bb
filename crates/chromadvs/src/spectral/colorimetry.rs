//! Spectra to colour: CIE 1931 2° tristimulus values (colour matching functions 360–830 nm at
//! 5 nm, colour-science 0.4.7, `data/cie1931_2deg_cmf.csv`; zero outside), and the display
//! transform of a spectral scene: XYZ under the scene's illuminant, adapted to D65 by Bradford's
//! transform (as a white-balanced camera or an eye adapted to the light would see it), then linear
//! sRGB, scaled so that the scene's reference white is exactly (1, 1, 1). That is the colour the
//! truth frames of a spectral scene record.

use super::{Spectrum, Table};
use crate::evaluate::colour::{bradford_matrix, mat_vec, D65, XYZ_TO_SRGB};
use std::path::Path;
use std::sync::OnceLock;

const CMF_CSV: &str = include_str!("data/cie1931_2deg_cmf.csv");

/// x̄, ȳ, z̄ on the grid.
pub fn cmfs() -> &'static [Spectrum; 3] {
    static CMFS: OnceLock<[Spectrum; 3]> = OnceLock::new();
    CMFS.get_or_init(|| {
        let t = Table::parse(CMF_CSV, Path::new("builtin:cie1931_2deg_cmf.csv")).expect("built-in table");
        ["xbar", "ybar", "zbar"].map(|c| {
            let (wl, v) = t.column(c);
            let (lo, hi) = (wl[0], wl[wl.len() - 1]);
            Spectrum::from_fn(|nm| {
                if nm < lo || nm > hi {
                    0.0
                } else {
                    super::interpolate_held(&wl, &v, nm)
                }
            })
        })
    })
}

/// Tristimulus values X, Y, Z of a radiance spectrum (unnormalised).
pub fn xyz(radiance: &Spectrum) -> [f64; 3] {
    let c = cmfs();
    [radiance.dot(&c[0]), radiance.dot(&c[1]), radiance.dot(&c[2])]
}

/// Radiance spectra to linear sRGB for a scene whose reference white is `white`.
#[derive(Clone, Debug, PartialEq)]
pub struct DisplayTransform {
    m: [[f64; 3]; 3],
}

impl DisplayTransform {
    /// The transform that adapts `white` to D65 and maps it to linear sRGB (1, 1, 1).
    pub fn new(white: &Spectrum) -> DisplayTransform {
        let w = xyz(white);
        let w_norm = w.map(|v| v / w[1]);
        let adapt = bradford_matrix(w_norm, D65);
        let mut m = [[0.0; 3]; 3];
        for (r, row) in m.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| XYZ_TO_SRGB[r][k] * adapt[k][c]).sum::<f64>() / w[1];
            }
        }
        // Remove the last rounding of the published matrices: the white is exactly (1, 1, 1).
        let got = mat_vec(&m, w);
        for (row, g) in m.iter_mut().zip(got) {
            for v in row.iter_mut() {
                *v /= g;
            }
        }
        DisplayTransform { m }
    }

    /// Linear sRGB of `radiance` (may be out of gamut: negative or above 1).
    pub fn linear_srgb(&self, radiance: &Spectrum) -> [f64; 3] {
        mat_vec(&self.m, xyz(radiance))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::ciede2000::delta_e00;
    use crate::evaluate::colour::{linear_srgb_to_lab, srgb_to_lab};
    use crate::frames::stimulus::checker::SRGB8;
    use crate::spectral::{reflectance, Illuminant};

    #[test]
    fn the_chart_under_d65_renders_as_its_published_srgb_colours() {
        // Two independent sources: reflectance spectra (BabelColor average) through the CIE
        // observer, and the published 8-bit sRGB values (X-Rite 2014, Bradford from D50). They
        // agree to within the spread of real charts.
        let d65 = Illuminant::D65.spectrum();
        let t = DisplayTransform::new(&d65);
        let white = t.linear_srgb(&d65);
        assert!(white.iter().all(|&v| (v - 1.0).abs() < 1e-12), "{white:?}");
        let mut sum = 0.0;
        for (i, r) in reflectance::colorchecker().iter().enumerate() {
            let lab = linear_srgb_to_lab(t.linear_srgb(&d65.times(r)));
            let want = srgb_to_lab(SRGB8[i].map(|v| v as f64 / 255.0));
            let de = delta_e00(lab, want);
            assert!(de < 6.0, "patch {}: ΔE00 {de}", i + 1);
            sum += de;
        }
        assert!(sum / 24.0 < 2.5, "mean ΔE00 {}", sum / 24.0);
    }

    #[test]
    fn adaptation_keeps_neutrals_neutral_under_every_illuminant() {
        for ill in Illuminant::ALL {
            let e = ill.spectrum();
            let t = DisplayTransform::new(&e);
            let grey = t.linear_srgb(&e.times(&Spectrum::flat(0.2)));
            assert!(grey.iter().all(|&v| (v - 0.2).abs() < 1e-9), "{}: {grey:?}", ill.name());
        }
    }
}
