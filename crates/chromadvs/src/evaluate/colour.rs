//! Colour conversions for the quality metrics: the sRGB transfer curve, linear sRGB ↔ CIE XYZ,
//! XYZ ↔ CIELAB, Bradford chromatic adaptation, and BT.601 luma.
//!
//! White points (CIE 1931 2° observer, normalised to Y = 1):
//! - [`D65`] from xy = (0.3127, 0.3290), the white of sRGB (IEC 61966-2-1). **Every metric of
//!   `chromadvs eval` uses CIELAB relative to D65**: the frames are sRGB, so their own white is the
//!   natural reference and no chromatic adaptation is involved; sRGB white (1, 1, 1) maps to
//!   L* = 100, a* = b* = 0 and every grey to a* = b* = 0.
//! - [`D50`] from xy = (0.3457, 0.3585), the ICC profile connection space white in which charts such
//!   as the ColorChecker are usually published. [`bradford_adapt`] moves XYZ between whites (the ICC's
//!   linear Bradford transform) when comparing with such published values.
//!
//! The linear-sRGB → XYZ matrix is derived from the sRGB primaries (R 0.64, 0.33; G 0.30, 0.60;
//! B 0.15, 0.06) and the D65 white above; the matrix printed in IEC 61966-2-1 is this one rounded to
//! four decimals. Deriving it keeps the matrix's white exactly equal to the Lab reference white.
//!
//! All values are `f64`; sRGB-encoded and linear values are in 0..=1 (full scale 1), XYZ has Y = 1
//! for the white, L* is in 0..=100.

/// D65 white, XYZ with Y = 1, from chromaticity xy = (0.3127, 0.3290).
pub const D65: [f64; 3] = [0.3127 / 0.3290, 1.0, (1.0 - 0.3127 - 0.3290) / 0.3290];

/// D50 white, XYZ with Y = 1, from chromaticity xy = (0.3457, 0.3585).
pub const D50: [f64; 3] = [0.3457 / 0.3585, 1.0, (1.0 - 0.3457 - 0.3585) / 0.3585];

/// Linear sRGB → XYZ (D65 white, Y = 1 for RGB white), rows X, Y, Z. Derived from the primaries and
/// [`D65`] (a test re-derives it).
pub const SRGB_TO_XYZ: [[f64; 3]; 3] = [
    [0.412390799266, 0.357584339384, 0.180480788402],
    [0.212639005872, 0.715168678768, 0.072192315361],
    [0.019330818716, 0.119194779795, 0.950532152250],
];

/// XYZ (D65) → linear sRGB, the inverse of [`SRGB_TO_XYZ`].
pub const XYZ_TO_SRGB: [[f64; 3]; 3] = [
    [3.240969941905, -1.537383177570, -0.498610760293],
    [-0.969243636281, 1.875967501508, 0.041555057407],
    [0.055630079697, -0.203976958889, 1.056971514243],
];

/// ITU-R BT.601 luma weights of R', G', B' (sRGB-encoded values): what OpenCV's `RGB2GRAY`, and so
/// ROS `cv_bridge`'s `mono8` conversion, compute. EVREAL's grey frames were made this way.
pub const LUMA_BT601: [f64; 3] = [0.299, 0.587, 0.114];

/// The Bradford cone-response matrix (Lam 1985, as used by the ICC).
const BRADFORD: [[f64; 3]; 3] = [
    [0.8951, 0.2664, -0.1614],
    [-0.7502, 1.7135, 0.0367],
    [0.0389, -0.0685, 1.0296],
];

/// CIE ε = (6/29)³: below it the Lab function is linear.
const LAB_EPSILON: f64 = 216.0 / 24389.0;
/// CIE κ = (29/3)³.
const LAB_KAPPA: f64 = 24389.0 / 27.0;

/// Decodes one sRGB-encoded value (0..=1) to linear light (IEC 61966-2-1 piecewise curve).
#[inline]
pub fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Nodes of the [`srgb_to_linear_lut`] table: the 16-bit code values 0..=65535.
const LUT_STEPS: usize = 65535;

/// [`srgb_to_linear`] for an `f32` frame value, from a table of the curve at the 65 536 16-bit code
/// values with linear interpolation between them: exact (to rounding) at 8- and 16-bit values,
/// within 1e-8 of the curve elsewhere (the interval holding the curve's kink at 0.04045 is the
/// worst), and several times faster than `powf`. Values outside 0..=1
/// take the exact formula.
#[inline]
pub fn srgb_to_linear_lut(v: f32) -> f64 {
    static LUT: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    if !(0.0..=1.0).contains(&v) {
        return srgb_to_linear(v as f64);
    }
    let lut = LUT.get_or_init(|| {
        (0..=LUT_STEPS + 1)
            .map(|i| srgb_to_linear((i as f64 / LUT_STEPS as f64).min(1.0)))
            .collect()
    });
    let x = v as f64 * LUT_STEPS as f64;
    let i = x as usize;
    let f = x - i as f64;
    lut[i] + f * (lut[i + 1] - lut[i])
}

/// Encodes one linear value (0..=1) with the sRGB curve, the inverse of [`srgb_to_linear`].
#[inline]
pub fn linear_to_srgb(c: f64) -> f64 {
    if c <= 0.0031308 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// `m · v` for a 3 × 3 matrix.
#[inline]
pub fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

/// `a · b` for 3 × 3 matrices.
fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|r| std::array::from_fn(|c| (0..3).map(|k| a[r][k] * b[k][c]).sum()))
}

/// Inverse of a 3 × 3 matrix by cofactors (the matrices here are well conditioned).
pub fn mat_inverse(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let cof = |r: usize, c: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (c1, c2) = ((c + 1) % 3, (c + 2) % 3);
        m[r1][c1] * m[r2][c2] - m[r1][c2] * m[r2][c1]
    };
    let det = m[0][0] * cof(0, 0) + m[0][1] * cof(0, 1) + m[0][2] * cof(0, 2);
    // The adjugate is the transposed cofactor matrix.
    std::array::from_fn(|r| std::array::from_fn(|c| cof(c, r) / det))
}

/// Linear sRGB → XYZ relative to D65 (Y = 1 for white).
#[inline]
pub fn linear_srgb_to_xyz(rgb: [f64; 3]) -> [f64; 3] {
    mat_vec(&SRGB_TO_XYZ, rgb)
}

/// XYZ (D65) → linear sRGB; values outside 0..=1 are out of the sRGB gamut and are not clipped.
#[inline]
pub fn xyz_to_linear_srgb(xyz: [f64; 3]) -> [f64; 3] {
    mat_vec(&XYZ_TO_SRGB, xyz)
}

/// Cube root of a positive normal `x` to within 1 ulp: a bit-level first guess (within a few
/// percent) refined by three Halley steps (cubic convergence: 1e-2 → 1e-6 → 1e-18). About twice as
/// fast as `f64::cbrt`, which matters at six cube roots per pixel pair.
#[inline]
fn cbrt_positive(x: f64) -> f64 {
    let mut y = f64::from_bits(x.to_bits() / 3 + 0x2A9F_7893_782D_A1CE);
    for _ in 0..3 {
        let y3 = y * y * y;
        y *= (y3 + 2.0 * x) / (2.0 * y3 + x);
    }
    y
}

/// The CIE Lab companding function f(t).
#[inline]
fn lab_f(t: f64) -> f64 {
    if t > LAB_EPSILON {
        // t > ε > 0, and finite for any finite input.
        if t.is_finite() {
            cbrt_positive(t)
        } else {
            t.cbrt()
        }
    } else {
        (LAB_KAPPA * t + 16.0) / 116.0
    }
}

/// Inverse of [`lab_f`].
#[inline]
fn lab_f_inv(f: f64) -> f64 {
    let t = f * f * f;
    if t > LAB_EPSILON {
        t
    } else {
        (116.0 * f - 16.0) / LAB_KAPPA
    }
}

/// XYZ → CIELAB (L*, a*, b*) relative to reference white `white` (XYZ, Y = 1), CIE 15:2004 with
/// the exact rational constants ε = 216/24389, κ = 24389/27.
#[inline]
pub fn xyz_to_lab(xyz: [f64; 3], white: [f64; 3]) -> [f64; 3] {
    let fx = lab_f(xyz[0] / white[0]);
    let fy = lab_f(xyz[1] / white[1]);
    let fz = lab_f(xyz[2] / white[2]);
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// CIELAB → XYZ relative to `white`, the inverse of [`xyz_to_lab`].
pub fn lab_to_xyz(lab: [f64; 3], white: [f64; 3]) -> [f64; 3] {
    let fy = (lab[0] + 16.0) / 116.0;
    let fx = fy + lab[1] / 500.0;
    let fz = fy - lab[2] / 200.0;
    [
        white[0] * lab_f_inv(fx),
        white[1] * lab_f_inv(fy),
        white[2] * lab_f_inv(fz),
    ]
}

/// Linear sRGB → CIELAB relative to [`D65`].
#[inline]
pub fn linear_srgb_to_lab(rgb: [f64; 3]) -> [f64; 3] {
    xyz_to_lab(linear_srgb_to_xyz(rgb), D65)
}

/// sRGB-encoded values (0..=1) → CIELAB relative to [`D65`]: the conversion every colour metric of
/// `chromadvs eval` uses.
#[inline]
pub fn srgb_to_lab(rgb: [f64; 3]) -> [f64; 3] {
    linear_srgb_to_lab(rgb.map(srgb_to_linear))
}

/// CIELAB (D65) → sRGB-encoded values; out-of-gamut colours come back outside 0..=1, unclipped.
pub fn lab_to_srgb(lab: [f64; 3]) -> [f64; 3] {
    xyz_to_linear_srgb(lab_to_xyz(lab, D65)).map(|c| {
        // The curve is defined for 0..=1; mirror it for negative values so the inverse holds.
        c.signum() * linear_to_srgb(c.abs())
    })
}

/// The Bradford chromatic adaptation matrix taking XYZ seen under white `from` to the
/// corresponding XYZ under white `to` (von Kries scaling in the Bradford cone space).
pub fn bradford_matrix(from: [f64; 3], to: [f64; 3]) -> [[f64; 3]; 3] {
    let s = mat_vec(&BRADFORD, from);
    let d = mat_vec(&BRADFORD, to);
    let scale = [
        [d[0] / s[0], 0.0, 0.0],
        [0.0, d[1] / s[1], 0.0],
        [0.0, 0.0, d[2] / s[2]],
    ];
    mat_mul(&mat_inverse(&BRADFORD), &mat_mul(&scale, &BRADFORD))
}

/// Adapts `xyz` from white `from` to white `to` with the Bradford transform.
pub fn bradford_adapt(xyz: [f64; 3], from: [f64; 3], to: [f64; 3]) -> [f64; 3] {
    mat_vec(&bradford_matrix(from, to), xyz)
}

/// BT.601 luma Y' = 0.299 R' + 0.587 G' + 0.114 B' of sRGB-encoded values (0..=1), kept as a real
/// number (OpenCV would round it to 8 bits).
#[inline]
pub fn luma_bt601(rgb: [f64; 3]) -> f64 {
    LUMA_BT601[0] * rgb[0] + LUMA_BT601[1] * rgb[1] + LUMA_BT601[2] * rgb[2]
}

/// CIE xy chromaticity of `xyz` (D65 white for a black input).
pub fn xyz_to_xy(xyz: [f64; 3]) -> [f64; 2] {
    let s = xyz[0] + xyz[1] + xyz[2];
    if s <= 0.0 {
        return [0.3127, 0.3290];
    }
    [xyz[0] / s, xyz[1] / s]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::ciede2000::delta_e00;

    fn xyz_of_xy(x: f64, y: f64) -> [f64; 3] {
        [x / y, 1.0, (1.0 - x - y) / y]
    }

    /// The matrix is re-derived here from the published sRGB primaries and white (the normalised
    /// primary matrix: columns are the primaries' XYZ scaled so that R = G = B = 1 gives the white).
    #[test]
    fn matrix_derives_from_primaries_and_white() {
        let p = [xyz_of_xy(0.64, 0.33), xyz_of_xy(0.30, 0.60), xyz_of_xy(0.15, 0.06)];
        let pm: [[f64; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| p[c][r]));
        let s = mat_vec(&mat_inverse(&pm), D65);
        for r in 0..3 {
            for c in 0..3 {
                assert!((pm[r][c] * s[c] - SRGB_TO_XYZ[r][c]).abs() < 1e-11, "[{r}][{c}]");
            }
        }
        // The IEC 61966-2-1 matrix is this one to 4 decimals.
        let iec = [
            [0.4124, 0.3576, 0.1805],
            [0.2126, 0.7152, 0.0722],
            [0.0193, 0.1192, 0.9505],
        ];
        for r in 0..3 {
            for c in 0..3 {
                assert!((iec[r][c] - SRGB_TO_XYZ[r][c]).abs() <= 0.00005 + 1e-12, "[{r}][{c}]");
            }
        }
        let id = mat_mul(&SRGB_TO_XYZ, &XYZ_TO_SRGB);
        for (r, row) in id.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                assert!((v - if r == c { 1.0 } else { 0.0 }).abs() < 1e-11);
            }
        }
    }

    #[test]
    fn white_and_greys_are_neutral() {
        let w = srgb_to_lab([1.0; 3]);
        assert!(
            (w[0] - 100.0).abs() < 1e-9 && w[1].abs() < 1e-9 && w[2].abs() < 1e-9,
            "{w:?}"
        );
        assert_eq!(srgb_to_lab([0.0; 3]), [0.0, 0.0, 0.0]);
        for v in [0.01, 0.2, 0.5, 0.9] {
            let g = srgb_to_lab([v; 3]);
            assert!(g[1].abs() < 1e-9 && g[2].abs() < 1e-9, "{v}: {g:?}");
        }
        // sRGB mid grey 0.5 encoded is 21.404 % linear: L* = 116 · 0.214041^(1/3) − 16 = 53.389.
        assert!((srgb_to_lab([0.5; 3])[0] - 53.3890).abs() < 1e-3);
    }

    /// Published values of the sRGB curve: 0.5 encoded is 0.214041 linear (IEC 61966-2-1); the
    /// two pieces meet at 0.04045 ↔ 0.0031308.
    #[test]
    fn transfer_curve_known_values_and_inverse() {
        assert!((srgb_to_linear(0.5) - 0.214041).abs() < 1e-6);
        assert!((srgb_to_linear(0.04045) - 0.0031308).abs() < 1e-7);
        assert_eq!(srgb_to_linear(1.0), 1.0);
        for i in 0..=1000 {
            let c = i as f64 / 1000.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-12);
        }
    }

    /// Primaries of sRGB at full scale have the Lab values every reference lists (e.g. Lindbloom's
    /// calculator with sRGB / D65): red (53.24, 80.09, 67.20), green (87.73, −86.18, 83.18), blue
    /// (32.30, 79.19, −107.86).
    #[test]
    fn primaries_lab() {
        let cases = [
            ([1.0, 0.0, 0.0], [53.24, 80.09, 67.20]),
            ([0.0, 1.0, 0.0], [87.73, -86.18, 83.18]),
            ([0.0, 0.0, 1.0], [32.30, 79.19, -107.86]),
        ];
        for (rgb, lab) in cases {
            let got = srgb_to_lab(rgb);
            for k in 0..3 {
                assert!((got[k] - lab[k]).abs() < 0.02, "{rgb:?}: {got:?} vs {lab:?}");
            }
        }
    }

    #[test]
    fn lab_round_trip() {
        for rgb in [[0.1, 0.5, 0.9], [0.9, 0.2, 0.05], [0.0, 0.0, 0.001], [0.5, 0.5, 0.5]] {
            let back = lab_to_srgb(srgb_to_lab(rgb));
            for k in 0..3 {
                assert!((back[k] - rgb[k]).abs() < 1e-9, "{rgb:?} -> {back:?}");
            }
        }
    }

    #[test]
    fn bradford_maps_white_to_white() {
        let w = bradford_adapt(D65, D65, D50);
        for k in 0..3 {
            assert!((w[k] - D50[k]).abs() < 1e-12);
        }
        // The Bradford D65 → D50 matrix as published by Lindbloom (4 decimals shown there).
        let m = bradford_matrix(D65, D50);
        let lindbloom = [
            [1.0478112, 0.0228866, -0.0501270],
            [0.0295424, 0.9904844, -0.0170491],
            [-0.0092345, 0.0150436, 0.7521316],
        ];
        for r in 0..3 {
            for c in 0..3 {
                // Lindbloom uses D65 = (0.95047, 1, 1.08883) and D50 = (0.96422, 1, 0.82521); ours
                // come from the xy chromaticities, a difference below 3e-4.
                assert!((m[r][c] - lindbloom[r][c]).abs() < 3e-4, "[{r}][{c}] {}", m[r][c]);
            }
        }
    }

    /// The shared ColorChecker table: 8-bit sRGB (D65) and the chart's published Lab under D50.
    /// sRGB → XYZ (D65) → Bradford → Lab (D50) must land on the published Lab within the 8-bit
    /// quantisation of the sRGB values (≤ 0.5 ΔE00 for a step of 1/255 on dark neutrals), except patch
    /// 18 "cyan", which lies outside the sRGB gamut (its red was clipped to 0).
    #[test]
    fn colorchecker_srgb_matches_published_lab_d50() {
        let csv = std::path::Path::new("/work/shared/data/colorchecker/colorchecker24_srgb.csv");
        let Ok(text) = std::fs::read_to_string(csv) else {
            crate::test_skips::skip(&format!("note: {} not present; skipping", csv.display()));
            return;
        };
        let mut sum = 0.0;
        let mut n = 0;
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let idx: usize = f[0].parse().unwrap();
            let rgb = [f[2], f[3], f[4]].map(|s| s.parse::<f64>().unwrap() / 255.0);
            let lab_ref = [f[5], f[6], f[7]].map(|s| s.parse::<f64>().unwrap());
            let xyz50 = bradford_adapt(linear_srgb_to_xyz(rgb.map(srgb_to_linear)), D65, D50);
            let lab = xyz_to_lab(xyz50, D50);
            let de = delta_e00(lab, lab_ref);
            // The published xyY (under D50) agrees too.
            let xy = xyz_to_xy(xyz50);
            let xy_ref = [f[8].parse::<f64>().unwrap(), f[9].parse::<f64>().unwrap()];
            if idx == 18 {
                assert!(de > 1.0, "cyan is out of gamut, so the 8-bit sRGB cannot match: {de}");
                continue;
            }
            assert!(de < 0.5, "patch {idx}: Lab {lab:?} vs {lab_ref:?}: ΔE00 {de}");
            assert!(
                (xy[0] - xy_ref[0]).abs() < 0.003 && (xy[1] - xy_ref[1]).abs() < 0.003,
                "patch {idx}"
            );
            assert!(
                (xyz50[1] - f[10].parse::<f64>().unwrap()).abs() < 0.003,
                "patch {idx} Y"
            );
            sum += de;
            n += 1;
        }
        assert_eq!(n, 23);
        assert!(sum / n as f64 <= 0.25, "mean ΔE00 {}", sum / n as f64);
    }

    #[test]
    fn cube_root_is_exact_to_an_ulp() {
        let mut x = LAB_EPSILON;
        while x < 1e6 {
            let (got, want) = (cbrt_positive(x), x.cbrt());
            assert!((got - want).abs() <= 2.0 * f64::EPSILON * want, "{x}: {got} vs {want}");
            x *= 1.000_37;
        }
        assert_eq!(cbrt_positive(1.0), 1.0);
        assert_eq!(cbrt_positive(8.0), 2.0);
    }

    #[test]
    fn lut_matches_the_curve() {
        for k in 0..=255u32 {
            let v = k as f32 / 255.0;
            assert!((srgb_to_linear_lut(v) - srgb_to_linear(v as f64)).abs() < 1e-12, "{k}");
        }
        for i in 0..=100_000u32 {
            let v = i as f32 / 100_000.0;
            assert!((srgb_to_linear_lut(v) - srgb_to_linear(v as f64)).abs() < 1e-8, "{v}");
        }
        assert_eq!(srgb_to_linear_lut(1.0), 1.0);
        assert_eq!(srgb_to_linear_lut(-0.5), srgb_to_linear(-0.5));
    }

    #[test]
    fn luma_weights_sum_to_one() {
        assert!((luma_bt601([1.0; 3]) - 1.0).abs() < 1e-15);
        assert!((luma_bt601([0.0, 1.0, 0.0]) - 0.587).abs() < 1e-15);
    }
}
