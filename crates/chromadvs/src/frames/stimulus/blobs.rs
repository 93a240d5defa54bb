//! `stimulus:blobs` (paper Fig. 2A, right): three colour blobs (red, green, blue) with soft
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
pub const CORE_RADIUS: f64 = 0.07;
/// Radius beyond which a blob is fully transparent, in units of the shorter side.
pub const EDGE_RADIUS: f64 = 0.225;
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
/// the core, 0 from [`EDGE_RADIUS`] on, and between them 1 − S(t), S(t) = 6t⁵ − 15t⁴ + 10t³ (a
/// twice continuously differentiable step) of t = (d² − core²) / (edge² − core²).
///
/// The edge reaches 50 % opacity at 0.167 and falls from 90 % to 10 % between 0.127 and 0.198,
/// as the Gaussian edge the blobs had before did (σ = 0.04 beyond a 0.12 core: 50 % at 0.167, 90 %
/// to 10 % between 0.138 and 0.206). Unlike it, this edge is a polynomial in d² and ends at a
/// finite radius, so a frame renders with neither square roots nor exponentials and touches only
/// the pixels within 0.225 of a blob (the Gaussian's tail had to be followed to 0.348).
pub fn opacity(d: f64) -> f64 {
    let (c2, e2) = (CORE_RADIUS * CORE_RADIUS, EDGE_RADIUS * EDGE_RADIUS);
    let t = ((d * d - c2) / (e2 - c2)).clamp(0.0, 1.0);
    1.0 - t * t * t * (t * (6.0 * t - 15.0) + 10.0)
}

/// Bound on |[`render`] − the definition| (the mean of [`SUPERSAMPLE`]² point samples of
/// [`rgb`], evaluated in f64). `render` works in f32: the squared distance (absolute error about
/// 10⁻⁸, so 2.2·10⁻⁷ in t and at most 4.1·10⁻⁷ in opacity, S′ ≤ 1.875), the polynomial (a few
/// ulp), three compositing steps (3 ulp) and the f32 sums of a sample column's 4 samples (3 ulp of
/// at most 3) give under 10⁻⁶; the test measures the worst case. Either is far below half a step of
/// the 16 bits that stimulus frames are given in (7.6·10⁻⁶) and, in the simulator's log
/// brightness, four orders of magnitude below any contrast threshold.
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
/// within [`EDGE_RADIUS`] of it are visited and those in its core are simply its colour; the
/// edge's opacity is a branch-free f32 polynomial that the compiler vectorises (`exp` per sample in
/// f64 made the blobs 30 times slower to render than a PNG is to read).
///
/// [`SUPERSAMPLE`]: super::SUPERSAMPLE
pub fn render(width: usize, height: usize, t_s: f64) -> Vec<f32> {
    render_as(width, height, t_s, |v| v)
}

/// [`render`] with every value passed through `convert` as it is written.
pub fn render_as<T>(width: usize, height: usize, t_s: f64, convert: impl Fn(f32) -> T + Send + Sync) -> Vec<T>
where
    T: Copy + Default + Send + Sync,
{
    use rayon::prelude::*;
    let frame = SampleGrid::new(width, height, t_s);
    let sw = width * N;
    let mut out = vec![T::default(); width * height * 3];
    // Per thread: per channel and sample column, the sum over the pixel row's N sample rows of the
    // samples' difference from the background, δ = value − BACKGROUND (compositing a blob of
    // opacity a is δ ← δ·(1 − a) + (colour − BACKGROUND)·a), and one sample row's δ. Only the
    // columns near a blob are visited; the others stay 0, the background. And per channel, one
    // pixel row's values.
    let scratch = || [sw, sw, width].map(|n| [vec![0f32; n], vec![0f32; n], vec![0f32; n]]);
    out.par_chunks_mut(width * 3)
        .enumerate()
        .for_each_init(scratch, |[acc, delta, means], (y, row)| {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                unsafe { frame.row_avx2(y, row, [acc, delta, means], &convert) };
                return;
            }
            frame.row(y, row, [acc, delta, means], &convert);
        });
    out
}

/// Sample points per pixel along each axis.
const N: usize = super::SUPERSAMPLE;

/// The blobs of one frame, set up for rendering it a pixel row at a time.
struct SampleGrid {
    blobs: BlobFrame,
    /// Per blob, (sample column x − centre x) / side for every sample column (increasing).
    dx: [Vec<f32>; 3],
    /// The blobs' colours minus the background.
    colours: [[f32; 3]; 3],
}

impl SampleGrid {
    fn new(width: usize, height: usize, t_s: f64) -> SampleGrid {
        let blobs = BlobFrame::at(width, height, t_s);
        let dx = std::array::from_fn(|k| {
            (0..width * N)
                .map(|i| ((sample(i) - blobs.centres[k].0) / blobs.side) as f32)
                .collect()
        });
        SampleGrid {
            blobs,
            dx,
            colours: COLOURS.map(|c| c.map(|v| (v - BACKGROUND) as f32)),
        }
    }

    /// [`SampleGrid::row`] compiled for AVX2 (the same operations in the same order, so the same
    /// values).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn row_avx2<T: Copy>(
        &self,
        y: usize,
        row: &mut [T],
        [acc, delta, means]: [&mut [Vec<f32>; 3]; 3],
        convert: &impl Fn(f32) -> T,
    ) {
        self.row(y, row, [acc, delta, means], convert)
    }

    /// Pixel row `y` into `row` (interleaved RGB, through `convert`), with the scratch rows `acc`
    /// (per channel and sample column, the sum of the N sample rows' δ, left all 0), `delta` (one
    /// sample row's δ) and `means` (per channel and pixel, its value).
    #[inline(always)]
    fn row<T: Copy>(
        &self,
        y: usize,
        row: &mut [T],
        [acc, delta, means]: [&mut [Vec<f32>; 3]; 3],
        convert: &impl Fn(f32) -> T,
    ) {
        let sw = self.dx[0].len();
        let (mut lo_row, mut hi_row) = (sw, 0);
        for j in 0..N {
            let spans = self.spans(sample(y * N + j));
            let lo = spans.iter().filter(|s| s.i0 < s.i1).map(|s| s.i0).min().unwrap_or(0);
            let hi = spans.iter().filter(|s| s.i0 < s.i1).map(|s| s.i1).max().unwrap_or(0);
            if lo >= hi {
                continue;
            }
            for d in delta.iter_mut() {
                d[lo..hi].fill(0.0);
            }
            for (span, dx) in spans.iter().zip(&self.dx) {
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
        // Pixels with no sample near a blob are the background; the others are the background
        // plus the mean δ of their N × N samples.
        let background = convert(BACKGROUND as f32);
        let (x0, x1) = if lo_row < hi_row {
            (lo_row / N, hi_row.div_ceil(N))
        } else {
            (0, 0)
        };
        row[..3 * x0].fill(background);
        row[3 * x1..].fill(background);
        // Per channel, the pixels' values from their sample columns' sums (a loop over pixels
        // that the compiler vectorises), then interleaved.
        let scale = 1.0 / (N * N) as f32;
        for (acc, m) in acc.iter_mut().zip(means.iter_mut()) {
            let sums = acc[x0 * N..x1 * N].chunks_exact(N);
            for (m, q) in m[x0..x1].iter_mut().zip(sums) {
                *m = BACKGROUND as f32 + q.iter().sum::<f32>() * scale;
            }
            acc[x0 * N..x1 * N].fill(0.0);
        }
        let [mr, mg, mb] = means;
        for (((px, &r), &g), &b) in row[3 * x0..3 * x1]
            .chunks_exact_mut(3)
            .zip(&mr[x0..x1])
            .zip(&mg[x0..x1])
            .zip(&mb[x0..x1])
        {
            px[0] = convert(r);
            px[1] = convert(g);
            px[2] = convert(b);
        }
    }

    /// Each blob's sample columns within [`EDGE_RADIUS`] of its centre on the sample row at
    /// `sy` (dx increases with the column), and those inside its core, where the opacity is 1.
    fn spans(&self, sy: f64) -> [Span; 3] {
        std::array::from_fn(|k| {
            let dy = (sy - self.blobs.centres[k].1) / self.blobs.side;
            if dy.abs() >= EDGE_RADIUS {
                return Span::default();
            }
            let dx = &self.dx[k];
            // The first column at or past offset `v` (in side units) from the centre, from where
            // the sample positions put it (column i sits at (i + 0.5) / N pixels).
            let guess = |v: f32| {
                let i = (N as f64 * (self.blobs.centres[k].0 + v as f64 * self.blobs.side) - 0.5).ceil();
                i.clamp(0.0, dx.len() as f64) as usize
            };
            let within = |r: f64| {
                let half = (r * r - dy * dy).max(0.0).sqrt() as f32;
                let i0 = partition_near(dx, |d| d <= -half, guess(-half));
                (i0, partition_near(dx, |d| d < half, guess(half)).max(i0))
            };
            let (i0, i1) = within(EDGE_RADIUS);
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
                colour: self.colours[k],
            }
        })
    }
}

/// `v.partition_point(pred)` (`pred` true on a prefix of `v`), found by walking from `guess`,
/// which is next to the answer: a binary search per span was a tenth of the render time.
fn partition_near(v: &[f32], pred: impl Fn(f32) -> bool, guess: usize) -> usize {
    let mut i = guess.min(v.len());
    while i > 0 && !pred(v[i - 1]) {
        i -= 1;
    }
    while i < v.len() && pred(v[i]) {
        i += 1;
    }
    i
}

/// Position of sample column (or row) `i` in pixels: i / N + ((i % N) + 0.5) / N, as in
/// `supersample`.
fn sample(i: usize) -> f64 {
    (i / N) as f64 + ((i % N) as f64 + 0.5) / N as f64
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

/// The blob's edge over samples at `dx` of one sample row (see [`Span::blend`]): compositing with
/// opacity a = 1 − S(t) is δ ← δ·S + c·(1 − S) = c + S·(δ − c).
#[inline(always)]
fn edge(dx: &[f32], dy2: f32, c: [f32; 3], [dr, dg, db]: [&mut [f32]; 3]) {
    let c2 = (CORE_RADIUS * CORE_RADIUS) as f32;
    let inv = (1.0 / (EDGE_RADIUS * EDGE_RADIUS - CORE_RADIUS * CORE_RADIUS)) as f32;
    for (((&d, r), g), b) in dx.iter().zip(dr).zip(dg).zip(db) {
        let t = ((d * d + dy2 - c2) * inv).clamp(0.0, 1.0);
        let keep = t * t * t * (t * (6.0 * t - 15.0) + 10.0);
        *r = c[0] + keep * (*r - c[0]);
        *g = c[1] + keep * (*g - c[1]);
        *b = c[2] + keep * (*b - c[2]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partition_near_is_partition_point_from_any_guess() {
        let v: Vec<f32> = (0..50).map(|i| (i as f32 - 20.0) * 0.25).collect();
        for cut in [-6.0f32, -5.0, -0.1, 0.0, 0.3, 7.25, 9.0] {
            for guess in [0, 1, 19, 20, 21, 49, 50, 80] {
                assert_eq!(
                    partition_near(&v, |d| d <= cut, guess),
                    v.partition_point(|&d| d <= cut)
                );
                assert_eq!(partition_near(&v, |d| d < cut, guess), v.partition_point(|&d| d < cut));
            }
        }
    }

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
        assert_eq!(opacity(CORE_RADIUS), 1.0);
        assert_eq!(opacity(EDGE_RADIUS), 0.0);
    }
}
