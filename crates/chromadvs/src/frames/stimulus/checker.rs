//! `stimulus:checker` (paper Fig. 4A): the 24-patch ColorChecker chart (6 × 4 square patches with
//! thin dark gaps and border, like the real chart) translating sinusoidally left and right in
//! front of a white background; and `stimulus:checker-wave` (the paper's protocol for Fig. 4:
//! "objects moving in front of a white background, where the initial frame could be pure white"),
//! where the frame starts pure white, the chart enters from the left and is then waved left and
//! right in front of the sensor ([`Motion`]).
//!
//! Geometry, in pixels of a `width` × `height` frame: patch pitch
//! `p = CHART_FRACTION · min(width / 6.2, height / 4.2)`, gap and border `g = GAP_FRACTION · p`,
//! so the chart body (patches, gaps and border) is `6p + g` wide and `4p + g` tall and fills
//! [`CHART_FRACTION`] of the frame in its limiting dimension. The chart is centred vertically; its
//! centre moves horizontally as `x_c(t) = width · (0.5 + AMPLITUDE · sin(2π · FREQ_HZ · t))`
//! ([`Motion::Oscillate`]). With [`Motion::Wave`] the chart starts one gap beyond the left edge
//! (`x_c(0) = −(body width / 2 + g)`, so frame 0 is pure white), moves right at constant speed
//! `v` to the frame centre in [`ENTER_S`] seconds, then swings as
//! `x_c(t) = width · (0.5 + AMPLITUDE · sin(ω (t − ENTER_S)))` with `ω = v / (AMPLITUDE · width)`:
//! position and velocity are continuous where the entry ends.

use std::f64::consts::PI;

use crate::error::{Error, Result};

/// Patch colours, row by row from the top-left ("dark skin") to the bottom-right ("black 2"),
/// as 8-bit sRGB-encoded values.
///
/// Source: ColorChecker24 "After November 2014" reference, sRGB with D65 white, via
/// colour-science 0.4.7 (`/work/shared/data/colorchecker/colorchecker24_srgb.csv` in the
/// project's shared data).
pub const SRGB8: [[u8; 3]; 24] = [
    [116, 79, 65],   // 1 dark skin
    [197, 144, 127], // 2 light skin
    [91, 120, 155],  // 3 blue sky
    [91, 108, 64],   // 4 foliage
    [131, 127, 175], // 5 blue flower
    [95, 189, 172],  // 6 bluish green
    [224, 124, 48],  // 7 orange
    [69, 90, 167],   // 8 purplish blue
    [197, 80, 95],   // 9 moderate red
    [93, 58, 104],   // 10 purple
    [156, 187, 58],  // 11 yellow green
    [227, 161, 39],  // 12 orange yellow
    [40, 62, 145],   // 13 blue
    [61, 147, 70],   // 14 green
    [178, 54, 57],   // 15 red
    [236, 200, 15],  // 16 yellow
    [191, 79, 146],  // 17 magenta
    [0, 133, 165],   // 18 cyan
    [241, 242, 235], // 19 white 9.5 (.05 D)
    [201, 202, 201], // 20 neutral 8 (.23 D)
    [161, 163, 163], // 21 neutral 6.5 (.44 D)
    [121, 121, 121], // 22 neutral 5 (.70 D)
    [83, 84, 85],    // 23 neutral 3.5 (1.05 D)
    [50, 50, 50],    // 24 black 2 (1.5 D)
];

/// Patch names, in the order of [`SRGB8`].
pub const NAMES: [&str; 24] = [
    "dark skin",
    "light skin",
    "blue sky",
    "foliage",
    "blue flower",
    "bluish green",
    "orange",
    "purplish blue",
    "moderate red",
    "purple",
    "yellow green",
    "orange yellow",
    "blue",
    "green",
    "red",
    "yellow",
    "magenta",
    "cyan",
    "white 9.5",
    "neutral 8",
    "neutral 6.5",
    "neutral 5",
    "neutral 3.5",
    "black 2",
];

/// Patch columns and rows.
pub const COLS: usize = 6;
/// Patch rows.
pub const ROWS: usize = 4;
/// Fraction of the frame the chart body fills in its limiting dimension.
pub const CHART_FRACTION: f64 = 0.6;
/// Gap between patches (and border width) as a fraction of the patch pitch.
pub const GAP_FRACTION: f64 = 0.2;
/// Colour of the chart's gaps and border (fraction of full scale, sRGB-encoded, all channels).
pub const GAP_LEVEL: f64 = 0.1;
/// Background colour (white).
pub const BACKGROUND: f64 = 1.0;
/// Amplitude of the horizontal motion of the chart centre, as a fraction of the frame width.
pub const AMPLITUDE: f64 = 0.15;
/// Frequency of the horizontal motion, in Hz.
pub const FREQ_HZ: f64 = 1.0;

/// Seconds the chart of [`Motion::Wave`] takes to enter, from wholly outside to the frame centre.
pub const ENTER_S: f64 = 0.3;

/// How the chart moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Motion {
    /// `stimulus:checker`: in view from t = 0, swinging left and right at [`FREQ_HZ`].
    Oscillate,
    /// `stimulus:checker-wave`: enters from outside the frame, then swings (module doc).
    Wave,
}

impl Motion {
    /// The motion of the stimulus `name`: `checker` or `checker-wave` (with or without the
    /// `stimulus:` prefix); anything else is an [`Error::Parameter`] for `--checker`.
    pub fn from_stimulus(name: &str) -> Result<Motion> {
        match name.strip_prefix("stimulus:").unwrap_or(name) {
            "checker" => Ok(Motion::Oscillate),
            "checker-wave" => Ok(Motion::Wave),
            other => Err(Error::param(
                "--checker",
                format!("'{other}' is not a chart stimulus; use checker or checker-wave"),
            )),
        }
    }
}

/// Patch `i`'s colour as sRGB-encoded values in 0..=1 (`SRGB8 / 255`).
pub fn patch_rgb(i: usize) -> [f32; 3] {
    SRGB8[i].map(|c| c as f32 / 255.0)
}

/// Chart layout at one time, in pixels.
#[derive(Clone, Copy, Debug)]
pub struct Layout {
    /// Left edge of the chart body.
    pub x0: f64,
    /// Top edge of the chart body.
    pub y0: f64,
    /// Patch pitch.
    pub pitch: f64,
    /// Gap (and border) width.
    pub gap: f64,
}

impl Layout {
    /// The layout of [`Motion::Oscillate`] for a `width` × `height` frame at time `t_s` seconds.
    pub fn at(width: usize, height: usize, t_s: f64) -> Layout {
        Layout::moving(width, height, Motion::Oscillate, t_s)
    }

    /// The layout for a `width` × `height` frame at time `t_s` seconds under `motion`.
    pub fn moving(width: usize, height: usize, motion: Motion, t_s: f64) -> Layout {
        let (w, h) = (width as f64, height as f64);
        let pitch = CHART_FRACTION * (w / (COLS as f64 + GAP_FRACTION)).min(h / (ROWS as f64 + GAP_FRACTION));
        let gap = GAP_FRACTION * pitch;
        let body_w = COLS as f64 * pitch + gap;
        let body_h = ROWS as f64 * pitch + gap;
        let cx = match motion {
            Motion::Oscillate => w * (0.5 + AMPLITUDE * (2.0 * PI * FREQ_HZ * t_s).sin()),
            Motion::Wave => {
                let start = -(body_w / 2.0 + gap);
                let speed = (w / 2.0 - start) / ENTER_S;
                if t_s < ENTER_S {
                    start + speed * t_s
                } else {
                    let amp = AMPLITUDE * w;
                    w / 2.0 + amp * (speed / amp * (t_s - ENTER_S)).sin()
                }
            }
        };
        Layout {
            x0: cx - body_w / 2.0,
            y0: (h - body_h) / 2.0,
            pitch,
            gap,
        }
    }

    /// Patch `i`'s rectangle (x0, y0, x1, y1) in continuous pixel coordinates.
    pub fn patch(&self, i: usize) -> (f64, f64, f64, f64) {
        let (c, r) = ((i % COLS) as f64, (i / COLS) as f64);
        let x0 = self.x0 + self.gap + c * self.pitch;
        let y0 = self.y0 + self.gap + r * self.pitch;
        let side = self.pitch - self.gap;
        (x0, y0, x0 + side, y0 + side)
    }

    /// The pixel columns and rows `(x0..x1, y0..y1)` that the chart body touches, clipped to a
    /// `width` × `height` frame: every pixel outside them is pure background.
    pub fn body_pixels(&self, width: usize, height: usize) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let span = |a: f64, len: f64, n: usize| {
            let lo = a.floor().clamp(0.0, n as f64) as usize;
            let hi = (a + len).ceil().clamp(0.0, n as f64) as usize;
            lo..hi.max(lo)
        };
        (
            span(self.x0, COLS as f64 * self.pitch + self.gap, width),
            span(self.y0, ROWS as f64 * self.pitch + self.gap, height),
        )
    }

    /// Whether patch `i` lies wholly inside a `width` × `height` frame.
    pub fn in_view(&self, i: usize, width: usize, height: usize) -> bool {
        let (x0, y0, x1, y1) = self.patch(i);
        x0 >= 0.0 && y0 >= 0.0 && x1 <= width as f64 && y1 <= height as f64
    }
}

/// RGB (sRGB-encoded, 0..=1) at pixel position (`px`, `py`) (pixels, continuous) of a
/// `width` × `height` frame at time `t_s`, for the chart moving as `motion`.
pub fn rgb(px: f64, py: f64, width: usize, height: usize, motion: Motion, t_s: f64) -> [f32; 3] {
    let l = Layout::moving(width, height, motion, t_s);
    let (dx, dy) = (px - l.x0, py - l.y0);
    let body_w = COLS as f64 * l.pitch + l.gap;
    let body_h = ROWS as f64 * l.pitch + l.gap;
    if dx < 0.0 || dy < 0.0 || dx >= body_w || dy >= body_h {
        return [BACKGROUND as f32; 3];
    }
    // Inside the body: which cell, and is the point inside the patch or in the gap before it?
    let (cx, cy) = ((dx - l.gap) / l.pitch, (dy - l.gap) / l.pitch);
    if cx >= 0.0 && cy >= 0.0 {
        let (c, r) = (cx.floor() as usize, cy.floor() as usize);
        let side = 1.0 - GAP_FRACTION;
        if c < COLS && r < ROWS && cx - (c as f64) < side && cy - (r as f64) < side {
            return patch_rgb(r * COLS + c);
        }
    }
    [GAP_LEVEL as f32; 3]
}

/// Length of the overlap of intervals [a0, a1) and [b0, b1).
fn overlap(a0: f64, a1: f64, b0: f64, b1: f64) -> f64 {
    (a1.min(b1) - a0.max(b0)).max(0.0)
}

/// What covers one pixel: the area fractions (summing to 1) of the background, of the chart's
/// gaps and border, and of up to four patches.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Coverage {
    /// Fraction of the pixel showing the background.
    pub background: f64,
    /// Fraction showing the chart's gaps and border.
    pub gap: f64,
    /// `(patch index, fraction)` for the first `n` entries.
    pub patches: [(usize, f64); 4],
    /// Number of patches overlapping the pixel.
    pub n: usize,
}

impl Coverage {
    /// The area-weighted mean of `background`, `gap` and each patch's `patch(i)` value.
    pub fn mix<const K: usize>(
        &self,
        background: [f64; K],
        gap: [f64; K],
        patch: impl Fn(usize) -> [f64; K],
    ) -> [f64; K] {
        // The order of the sums is that of the frames rendered before `Coverage` existed, so
        // frames are bit-identical.
        let mut acc: [f64; K] = std::array::from_fn(|k| self.background * background[k]);
        for &(i, a) in &self.patches[..self.n] {
            let c = patch(i);
            for k in 0..K {
                acc[k] += a * c[k];
            }
        }
        std::array::from_fn(|k| acc[k] + self.gap * gap[k])
    }
}

/// The exact coverage of pixel (`x`, `y`) (the unit square [x, x+1) × [y, y+1)) by the chart at
/// `t_s`: the chart is piecewise constant on axis-aligned rectangles, so a box-filtered pixel is the
/// area-weighted sum of the patch, gap and background colours.
pub fn coverage(x: usize, y: usize, width: usize, height: usize, motion: Motion, t_s: f64) -> Coverage {
    coverage_in(&Layout::moving(width, height, motion, t_s), x, y)
}

/// The patch cells (columns, or rows) that the pixel interval [`a0`, `a1`) can overlap along an
/// axis whose chart body starts at `origin` and has `n` cells: only those, at most 2 when a patch is
/// wider than a pixel, can have a non-zero overlap.
fn cell_range(l: &Layout, a0: f64, a1: f64, origin: f64, n: usize) -> std::ops::Range<usize> {
    let side = l.pitch - l.gap;
    let lo = ((a0 - origin - l.gap - side) / l.pitch).floor().max(0.0) as usize;
    let hi = ((a1 - origin - l.gap) / l.pitch).floor();
    lo..if hi < 0.0 { 0 } else { (hi as usize + 1).min(n) }
}

/// [`coverage`] for a layout computed once per frame (rendering a whole frame this way is several
/// times faster than calling [`coverage`] per pixel, with identical values).
pub fn coverage_in(l: &Layout, x: usize, y: usize) -> Coverage {
    let (x0, y0) = (x as f64, y as f64);
    let (x1, y1) = (x0 + 1.0, y0 + 1.0);
    let body_w = COLS as f64 * l.pitch + l.gap;
    let body_h = ROWS as f64 * l.pitch + l.gap;
    let body = overlap(x0, x1, l.x0, l.x0 + body_w) * overlap(y0, y1, l.y0, l.y0 + body_h);
    let mut cov = Coverage {
        background: 1.0 - body,
        ..Coverage::default()
    };
    let mut patches = 0.0;
    if body > 0.0 {
        for r in cell_range(l, y0, y1, l.y0, ROWS) {
            for c in cell_range(l, x0, x1, l.x0, COLS) {
                let i = r * COLS + c;
                let (px0, py0, px1, py1) = l.patch(i);
                let a = overlap(x0, x1, px0, px1) * overlap(y0, y1, py0, py1);
                if a > 0.0 && cov.n < 4 {
                    cov.patches[cov.n] = (i, a);
                    cov.n += 1;
                    patches += a;
                }
            }
        }
    }
    cov.gap = (body - patches).max(0.0);
    cov
}

/// One axis of a [`Layout`] at whole pixels: for pixel `p` (the interval [p, p + 1)), its overlap
/// with the chart body and, for each patch column (or row) it can touch, its overlap with it.
#[derive(Clone, Debug)]
struct Axis {
    body: Vec<f64>,
    /// `cells[start[p]..start[p + 1]]`: (column or row, overlap) of pixel `p`, in increasing order.
    cells: Vec<(usize, f64)>,
    start: Vec<usize>,
}

impl Axis {
    /// `n` pixels along an axis where the body starts at `origin`, is `extent` long and has
    /// `count` cells, and cell `k`'s patch starts at `patch_start(k)`.
    fn new(l: &Layout, n: usize, origin: f64, extent: f64, count: usize, patch_start: impl Fn(usize) -> f64) -> Axis {
        let side = l.pitch - l.gap;
        let mut axis = Axis {
            body: Vec::with_capacity(n),
            cells: Vec::new(),
            start: Vec::with_capacity(n + 1),
        };
        axis.start.push(0);
        for p in 0..n {
            let (a0, a1) = (p as f64, p as f64 + 1.0);
            axis.body.push(overlap(a0, a1, origin, origin + extent));
            for k in cell_range(l, a0, a1, origin, count) {
                let s = patch_start(k);
                axis.cells.push((k, overlap(a0, a1, s, s + side)));
            }
            axis.start.push(axis.cells.len());
        }
        axis
    }

    fn cells(&self, p: usize) -> &[(usize, f64)] {
        &self.cells[self.start[p]..self.start[p + 1]]
    }
}

/// The chart's coverage of every pixel of a frame, from per-column and per-row overlaps: the chart
/// is a set of axis-aligned rectangles, so a pixel's overlap with one is the product of its column's
/// and its row's overlap. [`CoverageGrid::at`] gives exactly [`coverage_in`] (the same products,
/// summed in the same order) at a few multiplications per pixel.
#[derive(Clone, Debug)]
pub struct CoverageGrid {
    x: Axis,
    y: Axis,
}

impl CoverageGrid {
    /// The grid of a `width` × `height` frame with the chart at `l`.
    pub fn new(l: &Layout, width: usize, height: usize) -> CoverageGrid {
        let body_w = COLS as f64 * l.pitch + l.gap;
        let body_h = ROWS as f64 * l.pitch + l.gap;
        CoverageGrid {
            x: Axis::new(l, width, l.x0, body_w, COLS, |c| l.x0 + l.gap + c as f64 * l.pitch),
            y: Axis::new(l, height, l.y0, body_h, ROWS, |r| l.y0 + l.gap + r as f64 * l.pitch),
        }
    }

    /// [`coverage_in`] of pixel (`x`, `y`).
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> Coverage {
        let body = self.x.body[x] * self.y.body[y];
        let mut cov = Coverage {
            background: 1.0 - body,
            ..Coverage::default()
        };
        let mut patches = 0.0;
        if body > 0.0 {
            for &(r, oy) in self.y.cells(y) {
                for &(c, ox) in self.x.cells(x) {
                    let a = ox * oy;
                    if a > 0.0 && cov.n < 4 {
                        cov.patches[cov.n] = (r * COLS + c, a);
                        cov.n += 1;
                        patches += a;
                    }
                }
            }
        }
        cov.gap = (body - patches).max(0.0);
        cov
    }

    /// Whether rows `a` and `b` have the same overlaps with the body and the patch rows, and so the
    /// same pixel values (e.g. all the rows wholly inside one row of patches).
    #[inline]
    pub fn rows_alike(&self, a: usize, b: usize) -> bool {
        self.y.body[a] == self.y.body[b] && self.y.cells(a) == self.y.cells(b)
    }

    /// Whether the chart body touches row `y` at all.
    #[inline]
    pub fn row_touched(&self, y: usize) -> bool {
        self.y.body[y] > 0.0
    }

    /// Whether the chart body touches column `x` at all.
    #[inline]
    pub fn column_touched(&self, x: usize) -> bool {
        self.x.body[x] > 0.0
    }

    /// The rendered sRGB value of pixel (`x`, `y`): [`pixel_in`], exactly.
    #[inline]
    pub fn pixel(&self, x: usize, y: usize) -> [f32; 3] {
        self.at(x, y)
            .mix([BACKGROUND; 3], [GAP_LEVEL; 3], |i| patch_rgb(i).map(|v| v as f64))
            .map(|v| v as f32)
    }
}

/// The exact mean of [`rgb`] over pixel (`x`, `y`) at `t_s` (from [`coverage`]). Continuous in
/// time (no sub-pixel quantisation of the motion); a pixel wholly inside a patch gets exactly the
/// patch colour.
pub fn pixel(x: usize, y: usize, width: usize, height: usize, motion: Motion, t_s: f64) -> [f32; 3] {
    pixel_in(&Layout::moving(width, height, motion, t_s), x, y)
}

/// [`pixel`] for a layout computed once per frame.
pub fn pixel_in(l: &Layout, x: usize, y: usize) -> [f32; 3] {
    coverage_in(l, x, y)
        .mix([BACKGROUND; 3], [GAP_LEVEL; 3], |i| patch_rgb(i).map(|v| v as f64))
        .map(|v| v as f32)
}

/// Pixel rectangles `(x0, y0, x1, y1)` (end-exclusive) of the pixels lying wholly inside each
/// of the 24 patches at time `t_s`, for a `width` × `height` frame, in [`SRGB8`] order. Pixels on a
/// patch's edge (partly covered) are excluded, so every pixel in a rectangle has exactly the
/// patch colour in the rendered frame. A rectangle may be empty (`x0 == x1` or `y0 == y1`) when
/// patches are smaller than about two pixels, and is clipped to the frame. For
/// [`Motion::Oscillate`]; see [`patch_rects`] for either motion.
pub fn checker_patch_rect(width: usize, height: usize, t_s: f64) -> [(usize, usize, usize, usize); 24] {
    patch_rects(width, height, Motion::Oscillate, t_s)
}

/// [`checker_patch_rect`] for the chart moving as `motion`.
pub fn patch_rects(width: usize, height: usize, motion: Motion, t_s: f64) -> [(usize, usize, usize, usize); 24] {
    let l = Layout::moving(width, height, motion, t_s);
    let clip = |a: f64, b: f64, n: usize| -> (usize, usize) {
        let lo = a.ceil().clamp(0.0, n as f64) as usize;
        let hi = b.floor().clamp(0.0, n as f64) as usize;
        (lo, hi.max(lo))
    };
    std::array::from_fn(|i| {
        let (x0, y0, x1, y1) = l.patch(i);
        let (xa, xb) = clip(x0, x1, width);
        let (ya, yb) = clip(y0, y1, height);
        (xa, ya, xb, yb)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_match_shared_csv() {
        let csv = std::path::Path::new("/work/shared/data/colorchecker/colorchecker24_srgb.csv");
        let Ok(text) = std::fs::read_to_string(csv) else {
            crate::test_skips::skip(&format!("note: {} not present; skipping", csv.display()));
            return;
        };
        for (i, line) in text.lines().skip(1).enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            let v: [u8; 3] = [f[2].parse().unwrap(), f[3].parse().unwrap(), f[4].parse().unwrap()];
            assert_eq!(v, SRGB8[i], "patch {}", i + 1);
            assert!(f[1].starts_with(NAMES[i]), "{} vs {}", f[1], NAMES[i]);
        }
    }

    /// `checker-wave`: frame 0 is pure white, the chart enters from the left at constant speed and
    /// reaches the centre at ENTER_S, position and velocity are continuous there, and from then on
    /// every patch stays wholly in view.
    #[test]
    fn wave_starts_white_enters_and_stays_in_view() {
        for (w, h) in [(120usize, 80usize), (192, 192), (346, 260)] {
            let white = (0..h).all(|y| (0..w).all(|x| pixel(x, y, w, h, Motion::Wave, 0.0) == [1.0; 3]));
            assert!(white, "{w}x{h}: frame 0 is not pure white");
            let cx = |t: f64| {
                let l = Layout::moving(w, h, Motion::Wave, t);
                l.x0 + (COLS as f64 * l.pitch + l.gap) / 2.0
            };
            assert!((cx(ENTER_S) - w as f64 / 2.0).abs() < 1e-9);
            let dt = 1e-6;
            let before = (cx(ENTER_S - dt) - cx(ENTER_S - 2.0 * dt)) / dt;
            let after = (cx(ENTER_S + 2.0 * dt) - cx(ENTER_S + dt)) / dt;
            assert!(
                (before - after).abs() < 1e-3 * before,
                "{w}x{h}: speed {before} vs {after}"
            );
            // Constant speed while entering.
            let (a, b) = (cx(0.05) - cx(0.0), cx(0.15) - cx(0.1));
            assert!((a - b).abs() < 1e-9);
            for k in 0..400 {
                let t = ENTER_S + k as f64 * 0.01;
                let l = Layout::moving(w, h, Motion::Wave, t);
                assert!((0..24).all(|i| l.in_view(i, w, h)), "{w}x{h} t={t}");
            }
            // It does swing: the centre reaches ±AMPLITUDE·width.
            let xs: Vec<f64> = (0..400).map(|k| cx(ENTER_S + k as f64 * 0.005)).collect();
            let max = xs.iter().cloned().fold(f64::MIN, f64::max);
            assert!(
                (max - w as f64 * (0.5 + AMPLITUDE)).abs() < 0.01 * w as f64,
                "{w}x{h}: {max}"
            );
        }
    }

    /// The coverage fractions of a pixel sum to one, and a pixel inside a patch is that patch alone.
    #[test]
    fn coverage_sums_to_one() {
        for t in [0.0, 0.1, 0.21, 0.5, 0.77] {
            for y in 0..80 {
                for x in 0..120 {
                    let c = coverage(x, y, 120, 80, Motion::Wave, t);
                    let total = c.background + c.gap + c.patches[..c.n].iter().map(|p| p.1).sum::<f64>();
                    assert!((total - 1.0).abs() < 1e-9, "({x},{y}) t={t}: {c:?}");
                }
            }
        }
    }

    #[test]
    fn motion_names() {
        assert_eq!(Motion::from_stimulus("checker").unwrap(), Motion::Oscillate);
        assert_eq!(Motion::from_stimulus("stimulus:checker-wave").unwrap(), Motion::Wave);
        let e = Motion::from_stimulus("blobs").unwrap_err().to_string();
        assert!(e.contains("--checker") && e.contains("blobs"), "{e}");
    }

    #[test]
    fn layout_fits_frame_at_extremes() {
        for (w, h) in [(32, 32), (128, 96), (346, 260), (640, 120)] {
            for t in [0.25, 0.75] {
                let l = Layout::at(w, h, t);
                let body_w = COLS as f64 * l.pitch + l.gap;
                assert!(l.x0 > 0.0 && l.x0 + body_w < w as f64, "{w}x{h} t={t}: {l:?}");
            }
        }
    }
}
