//! `--checker`: the colour error of each of the 24 ColorChecker patches of `stimulus:checker` or
//! `stimulus:checker-wave`.
//!
//! For a truth frame at time t, the patches' pixel rectangles come from
//! [`patch_rects`] (pixels wholly inside each patch at t), shrunk on every side by a margin
//! so that the reconstruction's edge blur (demosaicing, the chart's motion during the matching
//! tolerance) stays out. The margin is [`MARGIN_FRACTION`] of the rectangle's shorter side, rounded
//! down, unless given; a rectangle that the margin would empty is used unshrunk. Inside the
//! rectangle, the mean colour of each frame is taken in **linear light** (the average radiance a
//! colorimeter aimed at the patch would see; averaging encoded values would bias noisy patches
//! dark), converted to CIELAB (D65), and the patch's ΔE00 is that of the truth mean and the
//! reconstruction mean. A patch is scored only in frames where it lies wholly inside the frame
//! (while `stimulus:checker-wave` enters, the patches still partly outside are not measured).

use super::ciede2000::delta_e00;
use super::colour::{linear_srgb_to_lab, srgb_to_linear_lut};
use super::image::RgbImage;
use super::report::PatchReport;
use crate::frames::stimulus::checker::{patch_rects, Layout, Motion, NAMES};

/// Default margin, as a fraction of a patch rectangle's shorter side.
pub const MARGIN_FRACTION: f64 = 0.15;

/// A pixel rectangle (x0, y0, x1, y1), end-exclusive.
pub type Rect = (usize, usize, usize, usize);

/// `r` shrunk by `margin` pixels on every side, or `r` itself when that would leave nothing.
pub fn shrink(r: Rect, margin: usize) -> Rect {
    let (x0, y0, x1, y1) = r;
    if x1 > x0 + 2 * margin && y1 > y0 + 2 * margin {
        (x0 + margin, y0 + margin, x1 - margin, y1 - margin)
    } else {
        r
    }
}

/// The 24 measurement rectangles of a `width` × `height` frame at `t_s` seconds for the chart moving
/// as `motion`: the patch interiors of [`patch_rects`] shrunk by `margin` pixels, or by the default
/// margin; empty for a patch not wholly inside the frame.
pub fn measurement_rects(width: usize, height: usize, motion: Motion, t_s: f64, margin: Option<usize>) -> [Rect; 24] {
    let layout = Layout::moving(width, height, motion, t_s);
    let rects = patch_rects(width, height, motion, t_s);
    std::array::from_fn(|i| {
        let r = rects[i];
        if !layout.in_view(i, width, height) {
            return (r.0, r.1, r.0, r.1);
        }
        let side = (r.2 - r.0).min(r.3 - r.1);
        let m = margin.unwrap_or((side as f64 * MARGIN_FRACTION) as usize);
        shrink(r, m)
    })
}

/// Mean linear-light RGB of `img` over `r`, None when `r` is empty.
pub fn mean_linear(img: &RgbImage, r: Rect) -> Option<[f64; 3]> {
    let (x0, y0, x1, y1) = r;
    let n = (x1.saturating_sub(x0)) * (y1.saturating_sub(y0));
    if n == 0 {
        return None;
    }
    let mut acc = [0.0; 3];
    for y in y0..y1 {
        for x in x0..x1 {
            let i = 3 * (y * img.width + x);
            for (a, &v) in acc.iter_mut().zip(&img.data[i..i + 3]) {
                *a += srgb_to_linear_lut(v);
            }
        }
    }
    Some(acc.map(|v| v / n as f64))
}

/// The 24 patch measurements of a truth and a reconstruction frame (same size) with the truth
/// frame's time `t_s`, for the chart moving as `motion`. A patch without pixels (charts smaller than
/// a few pixels per patch, or a patch not wholly in view) has no ΔE00.
pub fn measure_patches(
    truth: &RgbImage,
    recon: &RgbImage,
    motion: Motion,
    t_s: f64,
    margin: Option<usize>,
) -> Vec<PatchReport> {
    let rects = measurement_rects(truth.width, truth.height, motion, t_s, margin);
    rects
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            let labs = mean_linear(truth, r)
                .zip(mean_linear(recon, r))
                .map(|(t, c)| (linear_srgb_to_lab(t), linear_srgb_to_lab(c)));
            PatchReport {
                index: i + 1,
                name: NAMES[i].to_string(),
                delta_e00: labs.map(|(t, c)| delta_e00(t, c)),
                truth_lab: labs.map(|(t, _)| t),
                recon_lab: labs.map(|(_, c)| c),
                pixels: (r.2 - r.0) * (r.3 - r.1),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::colour::srgb_to_lab;
    use crate::frames::stimulus::checker::{pixel, SRGB8};

    fn render(w: usize, h: usize, t: f64, f: impl Fn([f32; 3]) -> [f32; 3]) -> RgbImage {
        let data = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .flat_map(|(x, y)| f(pixel(x, y, w, h, Motion::Oscillate, t)))
            .collect();
        RgbImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn shrink_keeps_small_rects() {
        assert_eq!(shrink((0, 0, 10, 10), 2), (2, 2, 8, 8));
        assert_eq!(shrink((0, 0, 4, 10), 2), (0, 0, 4, 10));
        assert_eq!(shrink((0, 0, 5, 5), 2), (2, 2, 3, 3));
    }

    /// Every pixel of a measurement rectangle of the rendered chart has exactly the patch's
    /// published colour, so the truth patch Lab is the Lab of the published 8-bit sRGB value.
    #[test]
    fn truth_patch_means_are_the_published_colours() {
        let (w, h, t) = (346, 260, 0.13);
        let img = render(w, h, t, |c| c);
        let m = measure_patches(&img, &img, Motion::Oscillate, t, None);
        for (i, p) in m.iter().enumerate() {
            let want = srgb_to_lab(SRGB8[i].map(|c| c as f32 as f64 / 255.0));
            let got = p.truth_lab.unwrap();
            for k in 0..3 {
                assert!((got[k] - want[k]).abs() < 1e-4, "patch {}: {got:?} vs {want:?}", i + 1);
            }
            assert_eq!(p.delta_e00, Some(0.0));
            assert!(p.pixels >= 15 * 15, "patch {} has {} pixels", i + 1, p.pixels);
        }
    }

    /// A reconstruction whose colours are all off by a known sRGB amount gives each patch the ΔE00
    /// of its published colour and the shifted colour.
    #[test]
    fn shifted_reconstruction_gives_the_expected_patch_errors() {
        let (w, h, t) = (128, 96, 0.4);
        let truth = render(w, h, t, |c| c);
        let recon = render(w, h, t, |c| c.map(|v| (v * 0.9).min(1.0)));
        let m = measure_patches(&truth, &recon, Motion::Oscillate, t, None);
        for (i, p) in m.iter().enumerate() {
            let c = SRGB8[i].map(|v| v as f32 / 255.0);
            let want = delta_e00(
                srgb_to_lab(c.map(|v| v as f64)),
                srgb_to_lab(c.map(|v| (v * 0.9) as f64)),
            );
            let got = p.delta_e00.unwrap();
            assert!((got - want).abs() < 1e-3, "patch {}: {got} vs {want}", i + 1);
            assert!(got > 0.5);
        }
    }

    #[test]
    fn tiny_charts_have_no_measurement_where_patches_have_no_pixels() {
        let img = render(12, 12, 0.0, |c| c);
        let m = measure_patches(&img, &img, Motion::Oscillate, 0.0, None);
        assert_eq!(m.len(), 24);
        for p in &m {
            assert_eq!(p.pixels == 0, p.delta_e00.is_none());
        }
    }

    /// `checker-wave`: nothing is scored on the white first frame; while the chart enters, exactly
    /// the patches wholly inside the frame (by the layout's own geometry) are scored; once it has
    /// entered, all 24.
    #[test]
    fn wave_scores_only_patches_wholly_in_view() {
        let (w, h) = (120, 80);
        let wave = |t: f64| -> RgbImage {
            let data = (0..h)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .flat_map(|(x, y)| pixel(x, y, w, h, Motion::Wave, t))
                .collect();
            RgbImage {
                width: w,
                height: h,
                data,
            }
        };
        let first = wave(0.0);
        assert!(first.data.iter().all(|&v| v == 1.0), "frame 0 is pure white");
        assert!(measure_patches(&first, &first, Motion::Wave, 0.0, None)
            .iter()
            .all(|p| p.delta_e00.is_none()));
        let mut partial = false;
        for k in 1..60 {
            let t = k as f64 * 0.01;
            let img = wave(t);
            let m = measure_patches(&img, &img, Motion::Wave, t, None);
            for (i, p) in m.iter().enumerate() {
                // The patch's left edge in continuous pixels, straight from the layout formula.
                let l = crate::frames::stimulus::checker::Layout::moving(w, h, Motion::Wave, t);
                let left = l.x0 + l.gap + (i % 6) as f64 * l.pitch;
                assert_eq!(p.delta_e00.is_some(), left >= 0.0, "patch {} at t={t}", i + 1);
            }
            let n = m.iter().filter(|p| p.delta_e00.is_some()).count();
            partial |= n > 0 && n < 24;
            if t >= crate::frames::stimulus::checker::ENTER_S {
                assert_eq!(n, 24, "t={t}");
            }
        }
        assert!(partial, "some frames see the chart partly in view");
    }
}
