//! Malvar–He–Cutler demosaicking for Bayer CFAs (H. S. Malvar, L. He, R. Cutler, "High-quality
//! linear interpolation for demosaicing of Bayer-patterned color images", ICASSP 2004): bilinear
//! interpolation corrected by the Laplacian of the channel measured at the pixel, with the paper's
//! gains (α = 1/2, β = 5/8, γ = 3/4), i.e. its eight 5 × 5 filters with coefficients in eighths.
//!
//! Borders are handled by mirroring about the edge pixel (x = −1 reads x = 1, x = −2 reads x = 2),
//! which keeps the Bayer phase, so the filters see a consistent mosaic everywhere.

use super::{Planes, PAD};
use crate::reconstruct::simd::multiversion;
use crate::sensor::{Cfa, Channel};
use rayon::prelude::*;

/// Position of R in the 2 × 2 Bayer tile: (column, row) of R; B is diagonally opposite, G on the
/// other diagonal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BayerPhase {
    /// Column of R in the tile (0 or 1).
    pub rx: usize,
    /// Row of R in the tile (0 or 1).
    pub ry: usize,
}

/// The Bayer phase of `cfa`, or `None` when it is not a 2 × 2 Bayer tile (R, B diagonal, two G).
pub fn bayer_phase(cfa: &Cfa) -> Option<BayerPhase> {
    if cfa.tile_width() != 2 || cfa.tile_height() != 2 {
        return None;
    }
    for ry in 0..2 {
        for rx in 0..2 {
            let ok = cfa.channel_at(rx, ry) == Channel::R
                && cfa.channel_at(1 - rx, 1 - ry) == Channel::B
                && cfa.channel_at(1 - rx, ry) == Channel::G
                && cfa.channel_at(rx, 1 - ry) == Channel::G;
            if ok {
                return Some(BayerPhase { rx, ry });
            }
        }
    }
    None
}

/// The five filter outputs of one row, for every pixel (each row of a 2 × 2 tile uses two of them
/// per pixel; computing all five over the whole row keeps the loop branch-free and vectorised).
pub(crate) struct RowFilters {
    /// G at an R or B pixel: (4c + 2·cross₁ − cross₂) / 8.
    pub g_at_rb: Vec<f32>,
    /// The diagonal colour at an R or B pixel: (6c + 2·diag₁ − 3/2·cross₂) / 8.
    pub diag: Vec<f32>,
    /// At a G pixel, the colour left and right: (5c + 4·h₁ − diag₁ − h₂ + v₂/2) / 8.
    pub along_row: Vec<f32>,
    /// At a G pixel, the colour above and below: the transposed filter.
    pub along_col: Vec<f32>,
}

impl RowFilters {
    pub(crate) fn new(w: usize) -> RowFilters {
        RowFilters {
            g_at_rb: vec![0.0; w],
            diag: vec![0.0; w],
            along_row: vec![0.0; w],
            along_col: vec![0.0; w],
        }
    }

    /// Fills the filters for output row `y` from the padded mosaic `p` (rows of `w + 4`).
    #[inline]
    pub(crate) fn compute(&mut self, p: &[f32], w: usize, y: usize) {
        let pw = w + 2 * PAD;
        let row = |dy: usize| &p[(y + dy) * pw..(y + dy + 1) * pw];
        filters_row(
            [row(0), row(1), row(2), row(3), row(4)],
            &mut self.g_at_rb,
            &mut self.diag,
            &mut self.along_row,
            &mut self.along_col,
        );
    }
}

multiversion! {
    /// The four Malvar–He–Cutler filters over one row, from the five padded rows around it.
    fn filters_row(rows: [&[f32]; 5], g_at_rb: &mut [f32], diag: &mut [f32], along_row: &mut [f32], along_col: &mut [f32]) {
        let [m2, m1, r0, p1, p2] = rows;
        let out = g_at_rb.iter_mut().zip(diag.iter_mut()).zip(along_row.iter_mut()).zip(along_col.iter_mut());
        for (x, (((g, d), ar), ac)) in out.enumerate() {
            let j = x + PAD;
            let c = r0[j];
            let h1 = r0[j - 1] + r0[j + 1];
            let v1 = m1[j] + p1[j];
            let h2 = r0[j - 2] + r0[j + 2];
            let v2 = m2[j] + p2[j];
            let d1 = m1[j - 1] + m1[j + 1] + p1[j - 1] + p1[j + 1];
            *g = (4.0 * c + 2.0 * (h1 + v1) - (h2 + v2)) * 0.125;
            *d = (6.0 * c + 2.0 * d1 - 1.5 * (h2 + v2)) * 0.125;
            *ar = (5.0 * c + 4.0 * h1 - d1 - h2 + 0.5 * v2) * 0.125;
            *ac = (5.0 * c + 4.0 * v1 - d1 - v2 + 0.5 * h2) * 0.125;
        }
    }
}

/// Demosaics the `pad2`-padded Bayer mosaic `padded` (with `phase`) of a `w × h` sensor into the
/// R, G, B planes of `out`.
pub fn run(padded: &[f32], w: usize, h: usize, phase: BayerPhase, out: &mut Planes) {
    let [r_out, g_out, b_out, _] = &mut out.planes;
    let pw = w + 2 * PAD;
    debug_assert_eq!(padded.len(), pw * (h + 2 * PAD));
    r_out
        .par_chunks_mut(w)
        .zip(g_out.par_chunks_mut(w))
        .zip(b_out.par_chunks_mut(w))
        .enumerate()
        .for_each_init(
            || RowFilters::new(w),
            |f, (y, ((ro, go), bo))| demosaic_row(f, padded, w, y, phase, ro, go, bo),
        );
}

/// As [`run`], and then `emit(y, row_out, [r, g, b])` on each row just demosaicked, with `row_out` the
/// `row_len` items of row `y` of `emit_out`: one parallel pass instead of two, while the row is in cache.
#[allow(clippy::too_many_arguments)]
pub fn run_and_emit<T: Send>(
    padded: &[f32],
    w: usize,
    h: usize,
    phase: BayerPhase,
    out: &mut Planes,
    emit_out: &mut [T],
    row_len: usize,
    emit: impl Fn(&mut [T], [&[f32]; 3]) + Sync + Send,
) {
    let [r_out, g_out, b_out, _] = &mut out.planes;
    debug_assert_eq!(padded.len(), (w + 2 * PAD) * (h + 2 * PAD));
    debug_assert_eq!(emit_out.len(), row_len * h);
    r_out
        .par_chunks_mut(w)
        .zip(g_out.par_chunks_mut(w))
        .zip(b_out.par_chunks_mut(w))
        .zip(emit_out.par_chunks_mut(row_len))
        .enumerate()
        .for_each_init(
            || RowFilters::new(w),
            |f, (y, (((ro, go), bo), eo))| {
                demosaic_row(f, padded, w, y, phase, ro, go, bo);
                emit(eo, [ro, go, bo]);
            },
        );
}

/// Row `y` of the demosaicked planes.
#[allow(clippy::too_many_arguments)]
#[inline]
fn demosaic_row(
    f: &mut RowFilters,
    padded: &[f32],
    w: usize,
    y: usize,
    phase: BayerPhase,
    ro: &mut [f32],
    go: &mut [f32],
    bo: &mut [f32],
) {
    let pw = w + 2 * PAD;
    f.compute(padded, w, y);
    let centre = &padded[(y + PAD) * pw + PAD..(y + PAD) * pw + PAD + w];
    let r_row = (y % 2) == phase.ry;
    // The role of even and odd columns in this row: which filter gives R, G and B.
    // 0 = the sample itself, 1 = G at R/B, 2 = diagonal, 3 = along the row, 4 = along
    // the column.
    let role = |x: usize| -> [u8; 3] {
        match (r_row, (x % 2) == phase.rx) {
            (true, true) => [0, 1, 2],   // R pixel
            (false, false) => [2, 1, 0], // B pixel
            (true, false) => [3, 0, 4],  // G in an R row: R left/right
            (false, true) => [4, 0, 3],  // G in a B row: B left/right
        }
    };
    let src: [&[f32]; 5] = [centre, &f.g_at_rb, &f.diag, &f.along_row, &f.along_col];
    let (even, odd) = (role(0), role(1));
    for (c, o) in [ro, go, bo].into_iter().enumerate() {
        interleave(o, src[even[c] as usize], src[odd[c] as usize]);
    }
}

/// `out[x] = even[x]` at even x and `odd[x]` at odd x (pairs at a time, so the loop has no stride-2
/// indexing and no bounds checks).
#[inline]
fn interleave(out: &mut [f32], even: &[f32], odd: &[f32]) {
    let n = out.len();
    for ((o, e), d) in out
        .chunks_exact_mut(2)
        .zip(even.chunks_exact(2))
        .zip(odd.chunks_exact(2))
    {
        o[0] = e[0];
        o[1] = d[1];
    }
    if n % 2 == 1 {
        out[n - 1] = even[n - 1];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_are_recognised() {
        assert_eq!(
            bayer_phase(&Cfa::parse("RG/GB").unwrap()),
            Some(BayerPhase { rx: 0, ry: 0 })
        );
        assert_eq!(
            bayer_phase(&Cfa::parse("GR/BG").unwrap()),
            Some(BayerPhase { rx: 1, ry: 0 })
        );
        assert_eq!(
            bayer_phase(&Cfa::parse("BG/GR").unwrap()),
            Some(BayerPhase { rx: 1, ry: 1 })
        );
        assert_eq!(
            bayer_phase(&Cfa::parse("GB/RG").unwrap()),
            Some(BayerPhase { rx: 0, ry: 1 })
        );
        assert_eq!(bayer_phase(&Cfa::parse("RG/BW").unwrap()), None);
        assert_eq!(bayer_phase(&Cfa::parse("RGGB").unwrap()), None);
    }

    #[test]
    fn filters_match_the_published_coefficients_on_an_impulse() {
        // An impulse at an R pixel: G at its horizontal neighbour... rather, check the G-at-R filter
        // directly: impulses of the G samples around an R pixel reproduce the published taps.
        let (w, h) = (9, 9);
        let phase = BayerPhase { rx: 0, ry: 0 };
        // The centre (4, 4) is an R pixel. A unit impulse at (4, 4) seen by G at (4, 4): 4/8.
        let mut m = vec![0.0f32; w * h];
        m[4 * w + 4] = 1.0;
        let mut out = Planes {
            width: w,
            height: h,
            planes: [vec![0.0; w * h], vec![0.0; w * h], vec![0.0; w * h], Vec::new()],
        };
        let mut padded = Vec::new();
        super::super::pad2(&m, w, h, &mut padded);
        run(&padded, w, h, phase, &mut out);
        let g = &out.planes[1];
        assert!((g[4 * w + 4] - 0.5).abs() < 1e-6);
        // The R impulse seen by G at the R pixel two to the right (6, 4): −1/8.
        assert!((g[4 * w + 6] + 0.125).abs() < 1e-6);
        // Seen as R at the G pixel (5, 4) in the R row: 4/8; at the G pixel (4, 5) in the B row
        // (R above and below): 4/8 from the transposed filter.
        let r = &out.planes[0];
        assert!((r[4 * w + 5] - 0.5).abs() < 1e-6);
        assert!((r[5 * w + 4] - 0.5).abs() < 1e-6);
        // Seen as R at the B pixel (5, 5), diagonal: 2/8.
        assert!((r[5 * w + 5] - 0.25).abs() < 1e-6);
        // Seen as B at the B pixel (6, 6)? No: B at B is the sample itself (0). B at the R pixel
        // (4, 4) is 6/8 of its own value.
        let b = &out.planes[2];
        assert!((b[4 * w + 4] - 0.75).abs() < 1e-6);
    }
}
