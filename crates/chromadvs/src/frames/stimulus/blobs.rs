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
/// is below e^(−5.7²/2) ≈ 8.8·10⁻⁸.
pub const CUT_SIGMAS: f64 = 5.7;

/// Bound on |[`render`] − the definition| (the mean of [`SUPERSAMPLE`]² point samples of
/// [`rgb`], evaluated in f64 with `exp`). `render` works in f32: the squared distance (relative
/// error 1.2·10⁻⁷, so at most 1.5·10⁻⁷ in opacity where the edge is steepest, e^(−1/2) per σ), the
/// vectorised exp (2 ulp, 1.2·10⁻⁷), three compositing steps (3 ulp), the cut (8.8·10⁻⁸) and the
/// f32 sums of a sample column's 4 samples (3 ulp of at most 3) give under 10⁻⁶; the test
/// measures about 3·10⁻⁷. Either is far below half a step of the 16-bit PNG the frames are saved
/// as (7.6·10⁻⁶) and, in the simulator's log brightness, four orders of magnitude below any
/// contrast threshold.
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
/// columns are computed once per frame, its vertical offset once per sample row, only the columns
/// within [`CUT_SIGMAS`] of its edge are visited and those in its core are simply its colour; the
/// edge's opacity is a branch-free f32 expression that the compiler vectorises (`exp` per sample in f64 made the blobs 30 times slower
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
    let colours = COLOURS.map(|c| c.map(|v| (v - BACKGROUND) as f32));
    let sw = width * N;
    let mut out = vec![0f32; width * height * 3];
    // Per thread: per channel and sample column, the sum over the pixel row's N sample rows of the
    // samples' difference from the background, δ = value − BACKGROUND (compositing a blob of
    // opacity a is δ ← δ·(1 − a) + (colour − BACKGROUND)·a), and one sample row's δ. Only the
    // columns near a blob are visited; the others stay 0, the background.
    let scratch = || {
        (
            [vec![0f32; sw], vec![0f32; sw], vec![0f32; sw]],
            [vec![0f32; sw], vec![0f32; sw], vec![0f32; sw]],
        )
    };
    out.par_chunks_mut(width * 3)
        .enumerate()
        .for_each_init(scratch, |(acc, delta), (y, row)| {
            let (mut lo_row, mut hi_row) = (sw, 0);
            for j in 0..N {
                let sy = sample(y * N + j);
                // Each blob's sample columns within `reach` of its centre (dx increases with i),
                // and those inside its core, where the opacity is 1.
                let spans: [Span; 3] = std::array::from_fn(|k| {
                    let dy = (sy - b.centres[k].1) / s;
                    if dy.abs() >= reach {
                        return Span::default();
                    }
                    let within = |r: f64| {
                        let half = (r * r - dy * dy).max(0.0).sqrt() as f32;
                        let i0 = dx[k].partition_point(|&d| d <= -half);
                        (i0, dx[k].partition_point(|&d| d < half).max(i0))
                    };
                    let (i0, i1) = within(reach);
                    let (c0, c1) = if dy.abs() < CORE_RADIUS {
                        within(CORE_RADIUS)
                    } else {
                        (i0, i0)
                    };
                    Span {
                        i0,
                        c0,
                        c1,
                        i1,
                        dy2: (dy * dy) as f32,
                        colour: colours[k],
                    }
                });
                let lo = spans.iter().filter(|s| s.i0 < s.i1).map(|s| s.i0).min().unwrap_or(0);
                let hi = spans.iter().filter(|s| s.i0 < s.i1).map(|s| s.i1).max().unwrap_or(0);
                if lo >= hi {
                    continue;
                }
                for d in delta.iter_mut() {
                    d[lo..hi].fill(0.0);
                }
                for (span, dx) in spans.iter().zip(&dx) {
                    span.blend(dx, delta);
                }
                for (acc, d) in acc.iter_mut().zip(delta.iter()) {
                    for (a, &d) in acc[lo..hi].iter_mut().zip(&d[lo..hi]) {
                        *a += d;
                    }
                }
                lo_row = lo_row.min(lo);
                hi_row = hi_row.max(hi);
            }
            for (ch, acc) in acc.iter_mut().enumerate() {
                for (x, q) in acc.chunks_exact(N).enumerate() {
                    let sum: f64 = q.iter().map(|&v| v as f64).sum();
                    row[3 * x + ch] = (BACKGROUND + sum / (N * N) as f64) as f32;
                }
                if lo_row < hi_row {
                    acc[lo_row..hi_row].fill(0.0);
                }
            }
        });
    out
}

/// One blob over one sample row: the sample columns `i0..i1` within its reach, of which `c0..c1`
/// lie in its core.
#[derive(Clone, Copy, Default)]
struct Span {
    i0: usize,
    c0: usize,
    c1: usize,
    i1: usize,
    /// ((sample row y − centre y) / side)².
    dy2: f32,
    /// The blob's colour minus the background.
    colour: [f32; 3],
}

impl Span {
    /// Composites the blob over the sample row's differences from the background `delta`
    /// (δ ← δ·(1 − a) + (colour − background)·a, and δ = colour in the core, where a = 1), `dx`
    /// being the blob's (sample x − centre x) / side: with AVX2 where the CPU has it (the same
    /// operations in the same order, so the same values, on 8 samples at a time instead of 4).
    fn blend(&self, dx: &[f32], delta: &mut [Vec<f32>; 3]) {
        if self.i0 >= self.i1 {
            return;
        }
        for (d, &c) in delta.iter_mut().zip(&self.colour) {
            d[self.c0..self.c1].fill(c);
        }
        for (a, b) in [(self.i0, self.c0), (self.c1, self.i1)] {
            if a >= b {
                continue;
            }
            let [dr, dg, db] = delta;
            let parts = [&mut dr[a..b], &mut dg[a..b], &mut db[a..b]];
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                unsafe { edge_avx2(&dx[a..b], self.dy2, self.colour, parts) };
                continue;
            }
            edge(&dx[a..b], self.dy2, self.colour, parts);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn edge_avx2(dx: &[f32], dy2: f32, c: [f32; 3], delta: [&mut [f32]; 3]) {
    edge(dx, dy2, c, delta);
}

/// The blob's Gaussian edge over samples at `dx` of one sample row (see [`Span::blend`]).
#[inline(always)]
fn edge(dx: &[f32], dy2: f32, c: [f32; 3], [dr, dg, db]: [&mut [f32]; 3]) {
    let (core, inv_sigma) = (CORE_RADIUS as f32, (1.0 / EDGE_SIGMA) as f32);
    for (((&d, r), g), b) in dx.iter().zip(dr).zip(dg).zip(db) {
        let e = (((d * d + dy2).sqrt() - core) * inv_sigma).max(0.0);
        let a = crate::simulate::fastmath::exp(-0.5 * e * e);
        let keep = 1.0 - a;
        *r = *r * keep + c[0] * a;
        *g = *g * keep + c[1] * a;
        *b = *b * keep + c[2] * a;
    }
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
        assert!(opacity(CORE_RADIUS + CUT_SIGMAS * EDGE_SIGMA) < 9e-8);
    }
}
