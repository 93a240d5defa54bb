//! The spectral ColorChecker: `stimulus:checker` or `stimulus:checker-wave` with real spectra. The
//! geometry and motion are those of [`crate::frames::stimulus::checker`]; each pixel's light is the
//! area-weighted mix ([`crate::frames::stimulus::checker::coverage`]) of 26 radiance spectra: the 24 patch reflectances
//! ([`super::reflectance`]), the gaps' and the white background's flat reflectances, each times the
//! illuminant. Truth frames show the chart as an eye adapted to the illuminant would see it
//! ([`super::colorimetry`]).

use super::basis::{SpectralBasis, SpectralPlane};
use super::reflectance::{colorchecker, GAP_REFLECTANCE};
use super::{Illuminant, Spectrum};
use crate::error::{Error, Result};
use crate::frames::stimulus::checker::{coverage_in, Layout, Motion};
use crate::frames::{Frame, FrameSource, Pixels};
use rayon::prelude::*;
use std::sync::Arc;

/// Basis index of the chart's gaps and border (the patches are 0..24).
pub const GAP: usize = 24;
/// Basis index of the background.
pub const BACKGROUND: usize = 25;

/// The 26 radiance spectra of the chart under `illuminant`, with the illuminant as white.
pub fn chart_basis(illuminant: Illuminant) -> SpectralBasis {
    let light = illuminant.spectrum();
    let mut spectra: Vec<Spectrum> = colorchecker().iter().map(|r| light.times(r)).collect();
    spectra.push(light.times(&Spectrum::flat(GAP_REFLECTANCE)));
    spectra.push(light.clone());
    SpectralBasis::new(
        format!("ColorChecker reflectances under {}", illuminant.name()),
        spectra,
        light,
    )
}

/// A spectral chart as a frame source: frames at t = k / fps for k = 0..=floor(duration · fps).
pub struct SpectralChartSource {
    width: usize,
    height: usize,
    motion: Motion,
    name: &'static str,
    illuminant: Illuminant,
    fps: f64,
    duration_s: f64,
    frames: usize,
    next: usize,
    basis: Arc<SpectralBasis>,
}

impl SpectralChartSource {
    /// The chart stimulus `name` (`checker` or `checker-wave`) on `width` × `height` under
    /// `illuminant`, `duration_s` (≥ 0) seconds at `fps` (> 0).
    pub fn new(
        name: &str,
        width: usize,
        height: usize,
        illuminant: Illuminant,
        duration_s: f64,
        fps: f64,
    ) -> Result<SpectralChartSource> {
        let (motion, name) = match name {
            "checker" => (Motion::Oscillate, "checker"),
            "checker-wave" => (Motion::Wave, "checker-wave"),
            other => {
                return Err(Error::param(
                    "--illuminant",
                    format!("stimulus:{other} has no spectra; --illuminant applies to stimulus:checker and stimulus:checker-wave, or to a cube folder"),
                ))
            }
        };
        // The frame count and checks are those of the RGB stimulus.
        let rgb = crate::frames::stimulus::StimulusSource::new(name, width, height, duration_s, fps)?;
        Ok(SpectralChartSource {
            width,
            height,
            motion,
            name,
            illuminant,
            fps,
            duration_s,
            frames: rgb.len_hint().unwrap_or(1),
            next: 0,
            basis: Arc::new(chart_basis(illuminant)),
        })
    }

    /// The basis weights of the frame at `t_s`.
    pub fn render(&self, t_s: f64) -> SpectralPlane {
        let (w, h, m) = (self.width, self.height, self.basis.len());
        let mut weights = vec![0f32; w * h * m];
        let layout = Layout::moving(w, h, self.motion, t_s);
        weights.par_chunks_mut(w * m).enumerate().for_each(|(y, row)| {
            for (x, px) in row.chunks_exact_mut(m).enumerate() {
                let c = coverage_in(&layout, x, y);
                px[BACKGROUND] = c.background as f32;
                px[GAP] = c.gap as f32;
                for &(i, a) in &c.patches[..c.n] {
                    px[i] = a as f32;
                }
            }
        });
        SpectralPlane {
            basis: self.basis.clone(),
            weights,
        }
    }
}

impl FrameSource for SpectralChartSource {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn len_hint(&self) -> Option<usize> {
        Some(self.frames)
    }

    fn next_frame(&mut self) -> Result<Option<Frame>> {
        if self.next >= self.frames {
            return Ok(None);
        }
        let t_s = self.next as f64 / self.fps;
        self.next += 1;
        Ok(Some(Frame {
            t_s,
            width: self.width,
            height: self.height,
            pixels: Pixels::Spectral(self.render(t_s)),
        }))
    }

    fn describe(&self) -> String {
        format!(
            "stimulus:{} {}x{}, {} s at {} fps, spectral under {}",
            self.name,
            self.width,
            self.height,
            self.duration_s,
            self.fps,
            self.illuminant.name()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::stimulus::checker::patch_rects;

    #[test]
    fn frames_mix_the_materials_by_area() {
        let mut s = SpectralChartSource::new("checker-wave", 60, 40, Illuminant::D65, 1.0, 10.0).unwrap();
        assert_eq!(s.len_hint(), Some(11));
        let f0 = s.next_frame().unwrap().unwrap();
        let Pixels::Spectral(p) = &f0.pixels else {
            panic!("spectral")
        };
        // Frame 0 of checker-wave: background everywhere, the display white is 1.
        for px in p.weights.chunks_exact(26) {
            assert_eq!(px[BACKGROUND], 1.0);
        }
        assert!(p.display_srgb().iter().all(|&v| (v - 1.0).abs() < 1e-5));
        // Later, a pixel inside patch 15 (red) is that patch alone.
        let t = 0.5;
        let r = patch_rects(60, 40, Motion::Wave, t)[14];
        let plane = s.render(t);
        let i = (r.1 * 60 + r.0) * 26;
        assert_eq!(plane.weights[i + 14], 1.0);
        assert_eq!(plane.weights[i..i + 26].iter().sum::<f32>(), 1.0);
        let rgb = plane.display_srgb_pixel(r.1 * 60 + r.0);
        assert!(
            rgb[0] > 0.5 && rgb[1] < 0.35 && rgb[2] < 0.35,
            "red patch displays red: {rgb:?}"
        );
        assert!(SpectralChartSource::new("blobs", 8, 8, Illuminant::A, 1.0, 10.0).is_err());
    }
}
