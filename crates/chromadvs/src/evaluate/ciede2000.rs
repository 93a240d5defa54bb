//! The CIEDE2000 colour difference ΔE00 (CIE 142-2001), implemented as in Sharma, Wu & Dalal,
//! "The CIEDE2000 color-difference formula: implementation notes, supplementary test data, and
//! mathematical observations", Color Res. Appl. 30(1), 21–30 (2005), with the parametric factors
//! kL = kC = kH = 1; and its mean over an image pair.
//!
//! Hue angles are handled in degrees exactly as in the paper's Eqs. (7)–(14), including the
//! special cases for a zero chroma product, so that the paper's 34 test pairs (Table 1) are met to
//! four decimals.

use super::colour::{linear_srgb_to_lab, srgb_to_linear_lut};

/// 25⁷, the constant of the G and R_C terms.
const POW25_7: f64 = 6_103_515_625.0;

/// `x⁷` by squaring (x⁷ = x⁴ · x² · x).
#[inline]
fn pow7(x: f64) -> f64 {
    let x2 = x * x;
    x2 * x2 * x2 * x
}

/// Hue angle in degrees in [0, 360); 0 for the achromatic case a = b = 0 (Sharma Eq. 4).
#[inline]
fn hue_deg(b: f64, a: f64) -> f64 {
    if a == 0.0 && b == 0.0 {
        return 0.0;
    }
    let h = b.atan2(a).to_degrees();
    if h < 0.0 {
        h + 360.0
    } else {
        h
    }
}

/// T of Eq. (15): 1 − 0.17 cos(h̄ − 30°) + 0.24 cos(2h̄) + 0.32 cos(3h̄ + 6°) − 0.20 cos(4h̄ − 63°),
/// from one sine and cosine of h̄ through the multiple-angle and angle-sum identities (one
/// `sin_cos` instead of four `cos`).
#[inline]
fn hue_weight_t(h_bar_deg: f64) -> f64 {
    let (s1, c1) = h_bar_deg.to_radians().sin_cos();
    let (c2, s2) = (c1 * c1 - s1 * s1, 2.0 * s1 * c1);
    let (c3, s3) = (c2 * c1 - s2 * s1, s2 * c1 + c2 * s1);
    let (c4, s4) = (c2 * c2 - s2 * s2, 2.0 * s2 * c2);
    let (sin30, cos30) = 30f64.to_radians().sin_cos();
    let (sin6, cos6) = 6f64.to_radians().sin_cos();
    let (sin63, cos63) = 63f64.to_radians().sin_cos();
    1.0 - 0.17 * (c1 * cos30 + s1 * sin30) + 0.24 * c2 + 0.32 * (c3 * cos6 - s3 * sin6)
        - 0.20 * (c4 * cos63 + s4 * sin63)
}

/// ΔE00 between two CIELAB colours (L*, a*, b*), kL = kC = kH = 1. Symmetric in its arguments
/// and exactly 0 for equal colours.
pub fn delta_e00(lab1: [f64; 3], lab2: [f64; 3]) -> f64 {
    let [l1, a1, b1] = lab1;
    let [l2, a2, b2] = lab2;
    // Step 1: a' from the mean chroma (Eqs. 2–6).
    // Plain square roots, not `hypot`: Lab values are far from overflow, and hypot is slow.
    let c1 = (a1 * a1 + b1 * b1).sqrt();
    let c2 = (a2 * a2 + b2 * b2).sqrt();
    let c_bar7 = pow7(0.5 * (c1 + c2));
    let g = 0.5 * (1.0 - (c_bar7 / (c_bar7 + POW25_7)).sqrt());
    let a1p = (1.0 + g) * a1;
    let a2p = (1.0 + g) * a2;
    let c1p = (a1p * a1p + b1 * b1).sqrt();
    let c2p = (a2p * a2p + b2 * b2).sqrt();
    let h1p = hue_deg(b1, a1p);
    let h2p = hue_deg(b2, a2p);

    // Step 2: differences (Eqs. 8–11).
    let dl = l2 - l1;
    let dc = c2p - c1p;
    let cc = c1p * c2p;
    let dh_deg = if cc == 0.0 {
        0.0
    } else {
        let d = h2p - h1p;
        if d > 180.0 {
            d - 360.0
        } else if d < -180.0 {
            d + 360.0
        } else {
            d
        }
    };
    let dh = 2.0 * cc.sqrt() * (0.5 * dh_deg).to_radians().sin();

    // Step 3: weights (Eqs. 12–22).
    let l_bar = 0.5 * (l1 + l2);
    let c_bar_p = 0.5 * (c1p + c2p);
    let h_bar = if cc == 0.0 {
        h1p + h2p
    } else if (h1p - h2p).abs() <= 180.0 {
        0.5 * (h1p + h2p)
    } else if h1p + h2p < 360.0 {
        0.5 * (h1p + h2p + 360.0)
    } else {
        0.5 * (h1p + h2p - 360.0)
    };
    let t = hue_weight_t(h_bar);
    let d_theta = 30.0 * (-((h_bar - 275.0) / 25.0).powi(2)).exp();
    let c_bar_p7 = pow7(c_bar_p);
    let rc = 2.0 * (c_bar_p7 / (c_bar_p7 + POW25_7)).sqrt();
    let l50 = (l_bar - 50.0) * (l_bar - 50.0);
    let sl = 1.0 + 0.015 * l50 / (20.0 + l50).sqrt();
    let sc = 1.0 + 0.045 * c_bar_p;
    let sh = 1.0 + 0.015 * c_bar_p * t;
    let rt = -(2.0 * d_theta).to_radians().sin() * rc;

    let (tl, tc, th) = (dl / sl, dc / sc, dh / sh);
    (tl * tl + tc * tc + th * th + rt * tc * th).max(0.0).sqrt()
}

/// Mean ΔE00 over all pixels of two sRGB-encoded RGB images (interleaved, 0..=1, equal length, a
/// multiple of 3), with CIELAB relative to D65. Pixels equal in both images contribute exactly 0
/// and are not converted (a common case: static background). 0 for empty images.
pub fn mean_delta_e00_srgb(truth: &[f32], recon: &[f32]) -> f64 {
    debug_assert_eq!(truth.len(), recon.len());
    let n = truth.len() / 3;
    if n == 0 {
        return 0.0;
    }
    let mut sum = 0.0;
    for (t, r) in truth.chunks_exact(3).zip(recon.chunks_exact(3)) {
        let (t, r) = ([t[0], t[1], t[2]], [r[0], r[1], r[2]]);
        if t != r {
            let lt = linear_srgb_to_lab(t.map(srgb_to_linear_lut));
            let lr = linear_srgb_to_lab(r.map(srgb_to_linear_lut));
            sum += delta_e00(lt, lr);
        }
    }
    sum / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::colour::srgb_to_lab;

    /// Table 1 of Sharma, Wu & Dalal (2005): all 34 pairs, (L*, a*, b*) of sample 1 and sample 2
    /// and the published ΔE00 (4 decimals). Pairs 1–24 exercise the formula's special cases
    /// (achromatic colours, hue differences near ±180°, the branches of the mean hue); pair 14 lies
    /// exactly on the |Δh'| = 180° boundary (published h̄' = 180.0345°, the "≤ 180" branch); pairs
    /// 25–34 are ordinary colour pairs.
    pub(crate) const SHARMA_2005: [([f64; 3], [f64; 3], f64); 34] = [
        ([50.0000, 2.6772, -79.7751], [50.0000, 0.0000, -82.7485], 2.0425),
        ([50.0000, 3.1571, -77.2803], [50.0000, 0.0000, -82.7485], 2.8615),
        ([50.0000, 2.8361, -74.0200], [50.0000, 0.0000, -82.7485], 3.4412),
        ([50.0000, -1.3802, -84.2814], [50.0000, 0.0000, -82.7485], 1.0000),
        ([50.0000, -1.1848, -84.8006], [50.0000, 0.0000, -82.7485], 1.0000),
        ([50.0000, -0.9009, -85.5211], [50.0000, 0.0000, -82.7485], 1.0000),
        ([50.0000, 0.0000, 0.0000], [50.0000, -1.0000, 2.0000], 2.3669),
        ([50.0000, -1.0000, 2.0000], [50.0000, 0.0000, 0.0000], 2.3669),
        ([50.0000, 2.4900, -0.0010], [50.0000, -2.4900, 0.0009], 7.1792),
        ([50.0000, 2.4900, -0.0010], [50.0000, -2.4900, 0.0010], 7.1792),
        ([50.0000, 2.4900, -0.0010], [50.0000, -2.4900, 0.0011], 7.2195),
        ([50.0000, 2.4900, -0.0010], [50.0000, -2.4900, 0.0012], 7.2195),
        ([50.0000, -0.0010, 2.4900], [50.0000, 0.0009, -2.4900], 4.8045),
        ([50.0000, -0.0010, 2.4900], [50.0000, 0.0010, -2.4900], 4.8045),
        ([50.0000, -0.0010, 2.4900], [50.0000, 0.0011, -2.4900], 4.7461),
        ([50.0000, 2.5000, 0.0000], [50.0000, 0.0000, -2.5000], 4.3065),
        ([50.0000, 2.5000, 0.0000], [73.0000, 25.0000, -18.0000], 27.1492),
        ([50.0000, 2.5000, 0.0000], [61.0000, -5.0000, 29.0000], 22.8977),
        ([50.0000, 2.5000, 0.0000], [56.0000, -27.0000, -3.0000], 31.9030),
        ([50.0000, 2.5000, 0.0000], [58.0000, 24.0000, 15.0000], 19.4535),
        ([50.0000, 2.5000, 0.0000], [50.0000, 3.1736, 0.5854], 1.0000),
        ([50.0000, 2.5000, 0.0000], [50.0000, 3.2972, 0.0000], 1.0000),
        ([50.0000, 2.5000, 0.0000], [50.0000, 1.8634, 0.5757], 1.0000),
        ([50.0000, 2.5000, 0.0000], [50.0000, 3.2592, 0.3350], 1.0000),
        ([60.2574, -34.0099, 36.2677], [60.4626, -34.1751, 39.4387], 1.2644),
        ([63.0109, -31.0961, -5.8663], [62.8187, -29.7946, -4.0864], 1.2630),
        ([61.2901, 3.7196, -5.3901], [61.4292, 2.2480, -4.9620], 1.8731),
        ([35.0831, -44.1164, 3.7933], [35.0232, -40.0716, 1.5901], 1.8645),
        ([22.7233, 20.0904, -46.6940], [23.0331, 14.9730, -42.5619], 2.0373),
        ([36.4612, 47.8580, 18.3852], [36.2715, 50.5065, 21.2231], 1.4146),
        ([90.8027, -2.0831, 1.4410], [91.1528, -1.6435, 0.0447], 1.4441),
        ([90.9257, -0.5406, -0.9208], [88.6381, -0.8985, -0.7239], 1.5381),
        ([6.7747, -0.2908, -2.4247], [5.8714, -0.0985, -2.2286], 0.6377),
        ([2.0776, 0.0795, -1.1350], [0.9033, -0.0636, -0.5514], 0.9082),
    ];

    #[test]
    fn sharma_2005_table_1_to_four_decimals() {
        for (i, (a, b, want)) in SHARMA_2005.iter().enumerate() {
            let got = delta_e00(*a, *b);
            // The table is rounded to 4 decimals, so a correct value is within 0.00005.
            assert!(
                (got - want).abs() <= 0.00005 + 1e-12,
                "pair {}: {got:.6} vs {want}",
                i + 1
            );
        }
    }

    /// The identities of `hue_weight_t` against Eq. (15) written out.
    #[test]
    fn hue_weight_matches_eq_15() {
        for i in 0..=3600 {
            let h = i as f64 * 0.1;
            let c = |deg: f64| deg.to_radians().cos();
            let want =
                1.0 - 0.17 * c(h - 30.0) + 0.24 * c(2.0 * h) + 0.32 * c(3.0 * h + 6.0) - 0.20 * c(4.0 * h - 63.0);
            assert!((hue_weight_t(h) - want).abs() < 1e-13, "{h}");
        }
    }

    #[test]
    fn symmetric_and_zero_on_equal() {
        for (a, b, _) in SHARMA_2005 {
            assert!((delta_e00(a, b) - delta_e00(b, a)).abs() < 1e-12);
            assert_eq!(delta_e00(a, a), 0.0);
        }
    }

    /// For two neutrals (a* = b* = 0) ΔE00 reduces to |ΔL*| / S_L (Eq. 13 and 18 with C' = 0);
    /// at L̄ = 50, S_L = 1 so ΔE00 = |ΔL*|.
    #[test]
    fn neutrals_reduce_to_lightness_term() {
        assert!((delta_e00([45.0, 0.0, 0.0], [55.0, 0.0, 0.0]) - 10.0).abs() < 1e-12);
        let (l1, l2) = (80.0, 90.0);
        let lbar: f64 = 85.0;
        let sl = 1.0 + 0.015 * (lbar - 50.0).powi(2) / (20.0 + (lbar - 50.0).powi(2)).sqrt();
        assert!((delta_e00([l1, 0.0, 0.0], [l2, 0.0, 0.0]) - 10.0 / sl).abs() < 1e-12);
    }

    #[test]
    fn image_mean_skips_nothing_it_should_count() {
        let t = [0.2f32, 0.3, 0.4, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1];
        let r = [0.2f32, 0.3, 0.4, 0.6, 0.5, 0.5, 0.6, 0.5, 0.5, 0.1, 0.2, 0.1];
        let d =
            |a: [f32; 3], b: [f32; 3]| delta_e00(srgb_to_lab(a.map(|v| v as f64)), srgb_to_lab(b.map(|v| v as f64)));
        let want = (0.0 + 2.0 * d([0.5, 0.5, 0.5], [0.6, 0.5, 0.5]) + d([0.1; 3], [0.1, 0.2, 0.1])) / 4.0;
        // The image mean decodes through the interpolated table (within 1e-8 of the curve).
        assert!((mean_delta_e00_srgb(&t, &r) - want).abs() < 1e-6);
        assert_eq!(mean_delta_e00_srgb(&t, &t), 0.0);
    }
}
