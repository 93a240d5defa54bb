//! Gradient-corrected demosaicking for 2 × 2 CFAs with four different channels, such as SDAVIS192's
//! `RG/BW`: the Malvar–He–Cutler idea carried over to a tile where every channel (W included) lies
//! on its own rectangular sub-lattice.
//!
//! At a pixel of channel d, a missing channel c is first interpolated bilinearly from its nearest
//! samples (left/right, above/below or the four diagonals, depending on where c sits in the tile),
//! then corrected by the discrete Laplacian of the pixel's own channel,
//! Δ_d = d(p) − ¼ Σ d(p ± 2 e), scaled by Malvar, He and Cutler's gains (½ when c is a horizontal or
//! vertical neighbour, ¾ when it is diagonal). Neighbouring channels' fine detail is strongly
//! correlated, so the measured sample restores the sharpness bilinear interpolation loses; at W
//! pixels this uses the unfiltered W sample, the sensor's most sensitive and least noisy one, to
//! guide R, G and B. The correction vanishes on planes linear in x and y, so those stay exact.
//!
//! Borders mirror about the edge pixel, which keeps the CFA phase.

use super::{Planes, PAD};
use crate::reconstruct::simd::multiversion;
use crate::sensor::{Cfa, Channel};
use rayon::prelude::*;

/// Gain of the Laplacian correction for a channel that is a horizontal or vertical neighbour.
pub const GAIN_AXIAL: f32 = 0.5;
/// Gain of the Laplacian correction for a channel that is a diagonal neighbour.
pub const GAIN_DIAGONAL: f32 = 0.75;

/// True when `cfa` is a 2 × 2 tile of four different channels (R, G, B and W).
pub fn suits(cfa: &Cfa) -> bool {
    cfa.tile_width() == 2 && cfa.tile_height() == 2 && cfa.channels().len() == 4
}

multiversion! {
    /// The four candidate values of every pixel of a row (its own sample, and the gradient-corrected
    /// horizontal, vertical and diagonal interpolations), from the five padded rows around it.
    fn candidates_row(rows: [&[f32]; 5], here: &mut [f32], horiz: &mut [f32], vert: &mut [f32], diag: &mut [f32]) {
        let [m2, m1, r0, p1, p2] = rows;
        let it = here.iter_mut().zip(horiz.iter_mut()).zip(vert.iter_mut()).zip(diag.iter_mut());
        for (x, (((c0, ch), cv), cd)) in it.enumerate() {
            let j = x + PAD;
            let c = r0[j];
            let cross2 = r0[j - 2] + r0[j + 2] + m2[j] + p2[j];
            let lap = c - 0.25 * cross2;
            *c0 = c;
            *ch = 0.5 * (r0[j - 1] + r0[j + 1]) + GAIN_AXIAL * lap;
            *cv = 0.5 * (m1[j] + p1[j]) + GAIN_AXIAL * lap;
            *cd = 0.25 * (m1[j - 1] + m1[j + 1] + p1[j - 1] + p1[j + 1]) + GAIN_DIAGONAL * lap;
        }
    }
}

/// Demosaics the `pad2`-padded mosaic `padded` (a CFA for which [`suits`] holds) of a
/// `w × h` sensor into every plane of `out`.
pub fn run(cfa: &Cfa, padded: &[f32], w: usize, h: usize, out: &mut Planes) {
    // For each tile position of the pixel, and each channel: where that channel sits relative to
    // the pixel: 0 = here, 1 = left/right, 2 = above/below, 3 = diagonal.
    let pos: [[u8; 4]; 4] = std::array::from_fn(|t| {
        let (px, py) = (t % 2, t / 2);
        std::array::from_fn(|c| {
            let ch = Channel::ALL[c];
            let mut at = 0;
            for y in 0..2 {
                for x in 0..2 {
                    if cfa.channel_at(x, y) == ch {
                        at = match ((x + 2 - px) % 2, (y + 2 - py) % 2) {
                            (0, 0) => 0,
                            (1, 0) => 1,
                            (0, 1) => 2,
                            _ => 3,
                        };
                    }
                }
            }
            at
        })
    });
    let pw = w + 2 * PAD;
    debug_assert_eq!(padded.len(), pw * (h + 2 * PAD));
    let [r_out, g_out, b_out, w_out] = &mut out.planes;
    r_out
        .par_chunks_mut(w)
        .zip(g_out.par_chunks_mut(w))
        .zip(b_out.par_chunks_mut(w))
        .zip(w_out.par_chunks_mut(w))
        .enumerate()
        .for_each_init(
            || [vec![0.0f32; w], vec![0.0f32; w], vec![0.0f32; w], vec![0.0f32; w]],
            |cand, (y, (((ro, go), bo), wo))| {
                let row = |dy: usize| &padded[(y + dy) * pw..(y + dy + 1) * pw];
                let [here, horiz, vert, diag] = cand;
                candidates_row([row(0), row(1), row(2), row(3), row(4)], here, horiz, vert, diag);
                let ty = (y % 2) * 2;
                for (k, o) in [ro, go, bo, wo].into_iter().enumerate() {
                    let (even, odd) = (pos[ty][k] as usize, pos[ty + 1][k] as usize);
                    for (x, v) in o.iter_mut().enumerate() {
                        *v = cand[if x % 2 == 0 { even } else { odd }][x];
                    }
                }
            },
        );
}
