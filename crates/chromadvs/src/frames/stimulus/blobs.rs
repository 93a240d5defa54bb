//! `stimulus:blobs` (paper Fig. 2A, right): three colour blobs (red, green, blue) with Gaussian
//! edges, circling the frame centre over a dark grey background.
//!
//! Geometry is in units of the frame's shorter side `s = min(width, height)` so blobs stay round
//! in any aspect ratio.

use std::f64::consts::PI;

/// Background grey level (fraction of full scale, all three channels).
pub const BACKGROUND: f64 = 0.25;
/// Blob colours, in drawing order (later blobs are drawn over earlier ones).
pub const COLOURS: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
/// Radius of each blob's solid core, in units of the shorter frame side.
pub const CORE_RADIUS: f64 = 0.12;
/// Standard deviation of the Gaussian edge outside the core, in units of the shorter side.
pub const EDGE_SIGMA: f64 = 0.04;
/// Radius of the circular trajectory of the blob centres, in units of the shorter side.
pub const ORBIT_RADIUS: f64 = 0.25;
/// Revolutions per second of the trajectory (counter-clockwise on screen).
pub const ORBIT_HZ: f64 = 1.0;

/// Centre of blob `k` (0 = red, 1 = green, 2 = blue) at time `t_s`, in pixels (x, y) for a
/// `width` × `height` frame. The three blobs are 120° apart on the same circle.
pub fn centre(k: usize, width: usize, height: usize, t_s: f64) -> (f64, f64) {
    let s = width.min(height) as f64;
    let phase = 2.0 * PI * (ORBIT_HZ * t_s + k as f64 / 3.0);
    (
        width as f64 / 2.0 + ORBIT_RADIUS * s * phase.cos(),
        height as f64 / 2.0 - ORBIT_RADIUS * s * phase.sin(),
    )
}

/// Opacity (0..=1) of a blob at distance `d` (in units of the shorter side) from its centre: 1 in
/// the core, then a Gaussian fall-off.
pub fn opacity(d: f64) -> f64 {
    if d <= CORE_RADIUS {
        1.0
    } else {
        let e = (d - CORE_RADIUS) / EDGE_SIGMA;
        (-0.5 * e * e).exp()
    }
}

/// Edge width, in σ, beyond which [`render`] takes a blob as fully transparent: its opacity there
/// is below e^(−6.5²/2) ≈ 6.8·10⁻¹⁰.
pub const CUT_SIGMAS: f64 = 6.5;

/// Bound on |[`render`] − the definition| (the mean of [`SUPERSAMPLE`]² point samples of
/// [`rgb`], evaluated in f64 with `exp`). `render` works in f32: the squared distance (relative
/// error 1.2·10⁻⁷, so at most 1.5·10⁻⁷ in opacity where the edge is steepest, e^(−1/2) per σ), the
/// vectorised exp (2 ulp, 1.2·10⁻⁷), three compositing steps (3 ulp) and the cut (6.8·10⁻¹⁰) give
/// under 6·10⁻⁷ per sample and per blob; the test measures at most about 3·10⁻⁷. Either is far
/// below half a step of the 16-bit PNG the frames are saved as (7.6·10⁻⁶) and, in the simulator's
/// log brightness, four orders of magnitude below any contrast threshold.
///
/// [`SUPERSAMPLE`]: super::SUPERSAMPLE
pub const RENDER_TOLERANCE: f64 = 2e-6;

/// The blobs at one instant: their centres, computed once for a whole frame.
#[derive(Clone, Copy, Debug)]
pub struct BlobFrame {
    centres: [(f64, f64); 3],
    /// The shorter frame side, pixels.
    side: f64,
}

impl BlobFrame {
    /// The blobs of a `width` × `height` frame at `t_s`.
    pub fn at(width: usize, height: usize, t_s: f64) -> BlobFrame {
        BlobFrame {
            centres: std::array::from_fn(|k| centre(k, width, height, t_s)),
            side: width.min(height) as f64,
        }
    }

    /// RGB at pixel position (`px`, `py`): see [`rgb`].
    #[inline]
    pub fn rgb(&self, px: f64, py: f64) -> [f64; 3] {
        let mut out = [BACKGROUND; 3];
        for (colour, &(cx, cy)) in COLOURS.iter().zip(&self.centres) {
            let d = ((px - cx) * (px - cx) + (py - cy) * (py - cy)).sqrt() / self.side;
            let a = opacity(d);
            for c in 0..3 {
                out[c] = out[c] * (1.0 - a) + colour[c] * a;
            }
        }
        out
    }
}

/// RGB in 0..=1 at pixel position (`px`, `py`) (in pixels, continuous) of a `width` × `height`
/// frame at time `t_s`: the background with the three blobs composited over it in order.
pub fn rgb(px: f64, py: f64, width: usize, height: usize, t_s: f64) -> [f64; 3] {
    BlobFrame::at(width, height, t_s).rgb(px, py)
}

/// The frame at `t_s` as interleaved RGB f32, each pixel the mean of the [`SUPERSAMPLE`]² point
/// samples of [`rgb`] that [`super::Stimulus::pixel`] averages, within [`RENDER_TOLERANCE`] of it.
///
/// Samples are evaluated a row of them at a time: each blob's horizontal offsets of the sample
/// columns are computed once per frame, its vertical offset once per sample row, and only the
/// columns within [`CUT_SIGMAS`] of its edge are visited; the opacity is a branch-free f32
/// expression that the compiler vectorises (`exp` per sample in f64 made the blobs 30 times slower
/// to render than a PNG is to read).
///
/// [`SUPERSAMPLE`]: super::SUPERSAMPLE
pub fn render(width: usize, height: usize, t_s: f64) -> Vec<f32> {
    use rayon::prelude::*;
    const N: usize = super::SUPERSAMPLE;
    let b = BlobFrame::at(width, height, t_s);
    let s = b.side;
    // Sample column i lies at x = i / N + ((i % N) + 0.5) / N, as in `supersample`.
    let sample = |i: usize| (i / N) as f64 + ((i % N) as f64 + 0.5) / N as f64;
    let dx: [Vec<f32>; 3] = std::array::from_fn(|k| {
        (0..width * N)
            .map(|i| ((sample(i) - b.centres[k].0) / s) as f32)
            .collect()
    });
    let reach = CORE_RADIUS + CUT_SIGMAS * EDGE_SIGMA;
    let (core, inv_sigma) = (CORE_RADIUS as f32, (1.0 / EDGE_SIGMA) as f32);
    let colours = COLOURS.map(|c| c.map(|v| (v - BACKGROUND) as f32));
    let mut out = vec![0f32; width * height * 3];
    out.par_chunks_mut(width * 3).enumerate().for_each(|(y, row)| {
        let sw = width * N;
        // Per channel and sample column, the sum over the pixel row's N sample rows of the
        // samples' difference from the background, δ = value − BACKGROUND (compositing a blob of
        // opacity a is δ ← δ·(1 − a) + (colour − BACKGROUND)·a; only the columns near a blob
        // are visited).
        let mut acc = [vec![0f64; sw], vec![0f64; sw], vec![0f64; sw]];
        let mut delta = [vec![0f32; sw], vec![0f32; sw], vec![0f32; sw]];
        for j in 0..N {
            let sy = sample(y * N + j);
            // Each blob's sample columns within `reach` of its centre (dx increases with i).
            let spans: [(usize, usize, f32); 3] = std::array::from_fn(|k| {
                let dy = (sy - b.centres[k].1) / s;
                if dy.abs() >= reach {
                    return (0, 0, 0.0);
                }
                let half = ((reach * reach - dy * dy).sqrt()) as f32;
                let i0 = dx[k].partition_point(|&d| d <= -half);
                let i1 = dx[k].partition_point(|&d| d < half);
                (i0, i1.max(i0), (dy * dy) as f32)
            });
            let lo = spans.iter().filter(|s| s.0 < s.1).map(|s| s.0).min().unwrap_or(0);
            let hi = spans.iter().filter(|s| s.0 < s.1).map(|s| s.1).max().unwrap_or(0);
            for d in &mut delta {
                d[lo..hi.max(lo)].fill(0.0);
            }
            for (k, &(i0, i1, dy2)) in spans.iter().enumerate() {
                let [dr, dg, db] = &mut delta;
                let c = colours[k];
                for (((&d, r), g), bl) in dx[k][i0..i1]
                    .iter()
                    .zip(&mut dr[i0..i1])
                    .zip(&mut dg[i0..i1])
                    .zip(&mut db[i0..i1])
                {
                    let e = (((d * d + dy2).sqrt() - core) * inv_sigma).max(0.0);
                    let a = crate::simulate::fastmath::exp(-0.5 * e * e);
                    let keep = 1.0 - a;
                    *r = *r * keep + c[0] * a;
                    *g = *g * keep + c[1] * a;
                    *bl = *bl * keep + c[2] * a;
                }
            }
            if lo < hi {
                for (acc, d) in acc.iter_mut().zip(&delta) {
                    for (a, &d) in acc[lo..hi].iter_mut().zip(&d[lo..hi]) {
                        *a += d as f64;
                    }
                }
            }
        }
        for (ch, acc) in acc.iter().enumerate() {
            for (x, q) in acc.chunks_exact(N).enumerate() {
                row[3 * x + ch] = (BACKGROUND + q.iter().sum::<f64>() / (N * N) as f64) as f32;
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cores_show_pure_colours() {
        for (k, colour) in COLOURS.iter().enumerate() {
            let (cx, cy) = centre(k, 64, 48, 0.3);
            let v = rgb(cx, cy, 64, 48, 0.3);
            for (a, b) in v.iter().zip(colour) {
                assert!((a - b).abs() < 1e-6, "blob {k}: {v:?}");
            }
        }
        // Frame corner is background.
        let v = rgb(0.5, 0.5, 64, 48, 0.0);
        assert!(v.iter().all(|&c| (c - BACKGROUND).abs() < 1e-3), "{v:?}");
    }

    /// The fast renderer against a direct per-pixel evaluation of the definition (16 point
    /// samples of [`rgb`] in f64 with `exp`), at every pixel of frames of several sizes and times:
    /// within [`RENDER_TOLERANCE`], and the worst difference is printed.
    #[test]
    fn render_follows_the_definition() {
        let mut worst: f64 = 0.0;
        for (w, h) in [(37usize, 23usize), (64, 64), (256, 192)] {
            for t in [0.0, 0.013, 0.37, 0.9] {
                let frame = render(w, h, t);
                let b = BlobFrame::at(w, h, t);
                for y in (0..h).step_by(1 + h / 64) {
                    for x in 0..w {
                        let mut acc = [0f64; 3];
                        for j in 0..4 {
                            for i in 0..4 {
                                let v = b.rgb(x as f64 + (i as f64 + 0.5) / 4.0, y as f64 + (j as f64 + 0.5) / 4.0);
                                for c in 0..3 {
                                    acc[c] += v[c] / 16.0;
                                }
                            }
                        }
                        for c in 0..3 {
                            let d = (frame[(y * w + x) * 3 + c] as f64 - acc[c]).abs();
                            worst = worst.max(d);
                            assert!(
                                d <= RENDER_TOLERANCE,
                                "{w}x{h} t={t} ({x}, {y}) channel {c}: off by {d}"
                            );
                        }
                    }
                }
            }
        }
        eprintln!("blobs: render within {worst:.2e} of the definition");
        assert!(opacity(CORE_RADIUS + CUT_SIGMAS * EDGE_SIGMA) < 7e-10);
    }
}
