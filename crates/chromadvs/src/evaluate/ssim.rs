//! Structural similarity (SSIM, Wang et al. 2004) of two grey planes, computed as EVREAL does:
//! `skimage.metrics.structural_similarity(ref, img, gaussian_weights=True, sigma=1.5,
//! use_sample_covariance=False, data_range=1.0)`.
//!
//! That call means, and this file implements:
//! - local means, variances and covariance weighted by a Gaussian window of σ = 1.5 pixels,
//!   truncated at 3.5 σ (radius 5, an 11 × 11 window, `scipy.ndimage.gaussian_filter`'s kernel
//!   `exp(−x²/2σ²)` normalised to sum 1), applied separably (rows, then columns);
//! - population (not sample) covariances;
//! - C1 = (0.01 · 1.0)², C2 = (0.03 · 1.0)²;
//! - the mean of the SSIM map over the pixels at least 5 pixels (the window radius) from every
//!   edge. Those pixels' windows lie wholly inside the image, so skimage's edge padding never
//!   enters the result and is not needed here.
//!
//! Arithmetic is in `f64` (EVREAL's float32 frames make skimage compute in float32; the two
//! differ by about 1e-7).

use crate::error::{Error, Result};

/// Gaussian window σ, pixels.
pub const SIGMA: f64 = 1.5;
/// Truncation of the window, in units of σ (scipy's default 4.0 is overridden to 3.5 by skimage).
pub const TRUNCATE: f64 = 3.5;
/// Window radius, pixels: `int(TRUNCATE · SIGMA + 0.5)` as in scipy.
pub const RADIUS: usize = 5;
/// Window side, pixels.
pub const WINDOW: usize = 2 * RADIUS + 1;
/// Data range of the planes (full scale).
pub const DATA_RANGE: f64 = 1.0;
/// The K1 and K2 constants of SSIM.
pub const K1: f64 = 0.01;
/// See [`K1`].
pub const K2: f64 = 0.03;

/// The normalised 1-D Gaussian window.
fn kernel() -> [f64; WINDOW] {
    let mut k: [f64; WINDOW] = std::array::from_fn(|i| {
        let x = i as f64 - RADIUS as f64;
        (-0.5 * x * x / (SIGMA * SIGMA)).exp()
    });
    let s: f64 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// Mean SSIM of `x` (the reference) and `y`, row-major `width` × `height` planes with values in
/// 0..=1. Errors when the planes are smaller than the 11 × 11 window or their lengths disagree.
pub fn ssim(x: &[f64], y: &[f64], width: usize, height: usize) -> Result<f64> {
    let n = width.saturating_mul(height);
    if x.len() != n || y.len() != n {
        return Err(Error::param(
            "ssim",
            format!(
                "planes of {} and {} values for a {width}x{height} image",
                x.len(),
                y.len()
            ),
        ));
    }
    if width < WINDOW || height < WINDOW {
        return Err(Error::param(
            "frame size",
            format!(
                "SSIM needs frames of at least {WINDOW}x{WINDOW} pixels (Gaussian window σ = {SIGMA}, radius {RADIUS}); got {width}x{height}"
            ),
        ));
    }
    let k = kernel();
    let c1 = (K1 * DATA_RANGE).powi(2);
    let c2 = (K2 * DATA_RANGE).powi(2);
    let (ow, oh) = (width - 2 * RADIUS, height - 2 * RADIUS);

    // Column (vertical) sums over the window for one output row, all columns, for the five
    // quantities x, y, x², y², xy; then row (horizontal) sums over the window.
    let mut col: [Vec<f64>; 5] = std::array::from_fn(|_| vec![0.0; width]);
    let mut row: [Vec<f64>; 5] = std::array::from_fn(|_| vec![0.0; ow]);
    let mut total = 0.0;
    for oy in 0..oh {
        col.iter_mut().for_each(|c| c.fill(0.0));
        for (t, &wt) in k.iter().enumerate() {
            let r = (oy + t) * width;
            let (xr, yr) = (&x[r..r + width], &y[r..r + width]);
            let [cx, cy, cxx, cyy, cxy] = &mut col;
            for i in 0..width {
                let (a, b) = (xr[i], yr[i]);
                cx[i] += wt * a;
                cy[i] += wt * b;
                cxx[i] += wt * a * a;
                cyy[i] += wt * b * b;
                cxy[i] += wt * a * b;
            }
        }
        for (dst, src) in row.iter_mut().zip(&col) {
            dst.fill(0.0);
            for (t, &wt) in k.iter().enumerate() {
                for (d, s) in dst.iter_mut().zip(&src[t..t + ow]) {
                    *d += wt * s;
                }
            }
        }
        let [ux, uy, uxx, uyy, uxy] = &row;
        let mut row_sum = 0.0;
        for i in 0..ow {
            let (mx, my) = (ux[i], uy[i]);
            let vx = uxx[i] - mx * mx;
            let vy = uyy[i] - my * my;
            let vxy = uxy[i] - mx * my;
            let num = (2.0 * mx * my + c1) * (2.0 * vxy + c2);
            let den = (mx * mx + my * my + c1) * (vx + vy + c2);
            row_sum += num / den;
        }
        total += row_sum;
    }
    Ok(total / (ow * oh) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The smooth test pattern of the skimage reference values below, 40 × 30.
    fn pattern() -> (Vec<f64>, usize, usize) {
        let (w, h) = (40, 30);
        let v = (0..h)
            .flat_map(|i| (0..w).map(move |j| 0.5 + 0.4 * (0.3 * i as f64).sin() * (0.2 * j as f64).cos()))
            .collect();
        (v, w, h)
    }

    fn map(v: &[f64], w: usize, f: impl Fn(usize, usize, f64) -> f64) -> Vec<f64> {
        v.iter().enumerate().map(|(k, &x)| f(k / w, k % w, x)).collect()
    }

    #[test]
    fn kernel_matches_scipy() {
        let k = kernel();
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        // scipy 1.17.1: scipy.ndimage._filters._gaussian_kernel1d(1.5, 0, 5)[5] = 0.26601172486179436,
        // which is 1 / Σ exp(−x²/4.5) over x = −5..5.
        let s: f64 = (-5..=5).map(|x: i32| (-(x * x) as f64 / 4.5).exp()).sum();
        assert!((k[5] - 1.0 / s).abs() < 1e-15 && (k[5] - 0.26601172486179436).abs() < 1e-15);
    }

    #[test]
    fn identical_planes_give_one() {
        let (x, w, h) = pattern();
        assert!((ssim(&x, &x, w, h).unwrap() - 1.0).abs() < 1e-12);
    }

    /// Two flat planes c and c + d: variances vanish, so SSIM is the luminance term alone,
    /// (2c(c+d) + C1) / (c² + (c+d)² + C1).
    #[test]
    fn flat_planes_follow_the_formula() {
        let (w, h) = (20, 20);
        for (c, d) in [(0.3, 0.1), (0.0, 0.5), (0.9, -0.4)] {
            let a = vec![c; w * h];
            let b = vec![c + d; w * h];
            let c1 = 1e-4;
            let want = (2.0 * c * (c + d) + c1) / (c * c + (c + d) * (c + d) + c1);
            assert!((ssim(&a, &b, w, h).unwrap() - want).abs() < 1e-12, "{c} {d}");
        }
    }

    /// Values from scikit-image 0.26.0 (`structural_similarity(x, y, gaussian_weights=True,
    /// sigma=1.5, use_sample_covariance=False, data_range=1.0)` on float64 arrays, computed for
    /// this test with numpy 2.4.6 / scipy 1.17.1), for x = 0.5 + 0.4 sin(0.3 i) cos(0.2 j) on a
    /// 30 × 40 grid (i = row, j = column).
    #[test]
    fn matches_scikit_image() {
        let (x, w, h) = pattern();
        let cases: [(&str, Vec<f64>, f64); 4] = [
            ("offset +0.1", map(&x, w, |_, _, v| v + 0.1), 0.9764600682760625),
            ("scale 0.8", map(&x, w, |_, _, v| 0.8 * v), 0.9533561667829145),
            (
                "ripple",
                map(&x, w, |i, j, v| v + 0.05 * (1.7 * i as f64 + 0.9 * j as f64).sin()),
                0.931931409469087,
            ),
            (
                "mirrored",
                map(&x, w, |i, j, _| x[i * w + (w - 1 - j)]),
                0.06237868409939274,
            ),
        ];
        for (name, y, want) in cases {
            let got = ssim(&x, &y, w, h).unwrap();
            assert!((got - want).abs() < 1e-9, "{name}: {got} vs skimage {want}");
        }
    }

    /// A constant offset leaves the structure and contrast terms at 1 and lowers the luminance
    /// term, more for darker content; SSIM is symmetric.
    #[test]
    fn offset_relations() {
        let (x, w, h) = pattern();
        let y1 = map(&x, w, |_, _, v| v + 0.05);
        let y2 = map(&x, w, |_, _, v| v + 0.1);
        let s1 = ssim(&x, &y1, w, h).unwrap();
        let s2 = ssim(&x, &y2, w, h).unwrap();
        assert!(1.0 > s1 && s1 > s2);
        assert!((ssim(&y2, &x, w, h).unwrap() - s2).abs() < 1e-12);
    }

    #[test]
    fn too_small_is_an_error() {
        let v = vec![0.5; 10 * 20];
        let e = ssim(&v, &v, 10, 20).unwrap_err().to_string();
        assert!(e.contains("11x11") && e.contains("10x20"), "{e}");
    }
}
