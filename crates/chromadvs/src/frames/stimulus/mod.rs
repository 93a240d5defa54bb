//! Built-in analytic stimuli from the paper (Fig. 2 and Fig. 4), defined as exact functions of
//! position and time so the ground truth is known at any instant:
//!
//! * `rainbow` — a horizontal hue rainbow whose intensity varies sinusoidally in time
//!   ([`rainbow`]);
//! * `blobs` — three soft-edged colour blobs (red, green, blue) circling over dark grey
//!   ([`blobs`]);
//! * `checker` — the 24-patch ColorChecker moving left and right in front of white
//!   ([`checker`]);
//! * `checker-wave` — the paper's Fig. 4 protocol: a pure white frame, into which the chart
//!   enters from the left and is then waved left and right ([`checker::Motion::Wave`]).
//!
//! Values are in 0..=1. The ColorChecker values are sRGB-encoded (the chart's published sRGB
//! values / 255); the rainbow and blobs are defined directly as pixel values.
//!
//! Rendered pixels are box-filtered (the mean of the stimulus over the pixel's area), so motion is
//! smooth at sub-pixel speeds: the checker, piecewise constant on rectangles, is integrated
//! exactly; the rainbow and blobs (smooth functions) average [`SUPERSAMPLE`]² point samples.
//! Whole frames render at least as fast as the same frames are read from 16-bit PNG
//! (`cargo bench --bench stimulus`; BENCHMARKS.md).

pub mod blobs;
pub mod checker;
pub mod rainbow;

pub use checker::checker_patch_rect;

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::frames::ahead::ReadAhead;
use crate::frames::{to_u16, Frame, FrameSource, Pixels};

/// Names accepted after `stimulus:`.
pub const STIMULUS_NAMES: &[&str] = &["rainbow", "blobs", "checker", "checker-wave"];

/// Point samples per pixel along each axis when rendering frames (4 × 4 = 16 per pixel).
pub const SUPERSAMPLE: usize = 4;

/// Which built-in stimulus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StimulusKind {
    /// See [`rainbow`].
    Rainbow,
    /// See [`blobs`].
    Blobs,
    /// See [`checker`].
    Checker,
    /// See [`checker::Motion::Wave`].
    CheckerWave,
}

impl StimulusKind {
    /// Parses a name from [`STIMULUS_NAMES`]; anything else is an [`Error::Parameter`] listing the
    /// valid names.
    pub fn from_name(name: &str) -> Result<StimulusKind> {
        match name {
            "rainbow" => Ok(StimulusKind::Rainbow),
            "blobs" => Ok(StimulusKind::Blobs),
            "checker" => Ok(StimulusKind::Checker),
            "checker-wave" => Ok(StimulusKind::CheckerWave),
            _ => Err(Error::param(
                "stimulus",
                format!(
                    "unknown stimulus '{name}'; valid names are {}",
                    STIMULUS_NAMES
                        .iter()
                        .map(|n| format!("stimulus:{n}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )),
        }
    }

    /// The stimulus's name as in [`STIMULUS_NAMES`].
    pub fn name(self) -> &'static str {
        match self {
            StimulusKind::Rainbow => "rainbow",
            StimulusKind::Blobs => "blobs",
            StimulusKind::Checker => "checker",
            StimulusKind::CheckerWave => "checker-wave",
        }
    }

    /// How the ColorChecker moves, for the two chart stimuli.
    pub fn chart_motion(self) -> Option<checker::Motion> {
        match self {
            StimulusKind::Checker => Some(checker::Motion::Oscillate),
            StimulusKind::CheckerWave => Some(checker::Motion::Wave),
            _ => None,
        }
    }
}

/// A stimulus laid out on a `width` × `height` frame (the size fixes the aspect ratio and the
/// geometry, e.g. round blobs and square chart patches).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stimulus {
    /// Which stimulus.
    pub kind: StimulusKind,
    /// Frame width in pixels.
    pub width: usize,
    /// Frame height in pixels.
    pub height: usize,
}

impl Stimulus {
    /// The stimulus `name` (one of [`STIMULUS_NAMES`]) on a `width` × `height` frame.
    pub fn new(name: &str, width: usize, height: usize) -> Result<Stimulus> {
        let kind = StimulusKind::from_name(name)?;
        if width == 0 || height == 0 {
            return Err(Error::param("--size", format!("{width}x{height} has a zero side")));
        }
        Ok(Stimulus { kind, width, height })
    }

    /// The exact RGB value (0..=1) at normalised position (`u`, `v`) (u = x / width,
    /// v = y / height, origin at the top-left corner of the frame, so the centre of pixel (x, y)
    /// is ((x + 0.5) / width, (y + 0.5) / height)) and time `t_s` seconds.
    pub fn rgb(&self, u: f64, v: f64, t_s: f64) -> [f32; 3] {
        let (px, py) = (u * self.width as f64, v * self.height as f64);
        match self.kind {
            StimulusKind::Rainbow => rainbow::rgb(u, t_s).map(|c| c as f32),
            StimulusKind::Blobs => blobs::rgb(px, py, self.width, self.height, t_s).map(|c| c as f32),
            StimulusKind::Checker | StimulusKind::CheckerWave => {
                let motion = self.kind.chart_motion().unwrap_or(checker::Motion::Oscillate);
                checker::rgb(px, py, self.width, self.height, motion, t_s)
            }
        }
    }

    /// The rendered value of pixel (`x`, `y`) at `t_s`: the mean of [`Stimulus::rgb`] over the
    /// pixel's area — exact for the checker ([`checker::pixel`]), otherwise the mean of
    /// [`SUPERSAMPLE`]² point samples on a regular grid inside the pixel (accumulated in f64).
    pub fn pixel(&self, x: usize, y: usize, t_s: f64) -> [f32; 3] {
        if let Some(motion) = self.kind.chart_motion() {
            return checker::pixel(x, y, self.width, self.height, motion, t_s);
        }
        match self.kind {
            StimulusKind::Blobs => {
                let b = blobs::BlobFrame::at(self.width, self.height, t_s);
                supersample(x, y, |sx, sy| b.rgb(sx, sy))
            }
            _ => rainbow::pixel(x, self.width, rainbow::intensity(t_s)),
        }
    }

    /// Renders the whole frame at `t_s` as interleaved RGB f32 (rows in parallel), with the values
    /// of [`Stimulus::pixel`]: the rainbow, which does not vary down the frame, renders one row
    /// and repeats it; the chart's coverage comes from per-column and per-row overlaps
    /// ([`checker::CoverageGrid`], the same values), and a row alike the one before is copied; the blobs are evaluated a row of samples at a
    /// time ([`blobs::render`], within [`blobs::RENDER_TOLERANCE`] of the definition).
    pub fn render(&self, t_s: f64) -> Vec<f32> {
        self.render_as(t_s, |v| v)
    }

    /// [`Stimulus::render`] with every value passed through `convert` as it is written (e.g. to
    /// 16 bits, [`Stimulus::frame`]), so no float frame is made first.
    pub fn render_as<T>(&self, t_s: f64, convert: impl Fn(f32) -> T + Copy + Send + Sync) -> Vec<T>
    where
        T: Copy + Default + Send + Sync,
    {
        let (w, h) = (self.width, self.height);
        match self.kind {
            StimulusKind::Rainbow => {
                let i = rainbow::intensity(t_s);
                let row: Vec<T> = (0..w).flat_map(|x| rainbow::pixel(x, w, i).map(convert)).collect();
                row.repeat(h)
            }
            StimulusKind::Blobs => blobs::render_as(w, h, t_s, convert),
            StimulusKind::Checker | StimulusKind::CheckerWave => {
                let motion = self.kind.chart_motion().unwrap_or(checker::Motion::Oscillate);
                let grid = checker::CoverageGrid::new(&checker::Layout::moving(w, h, motion, t_s), w, h);
                let background = [convert(checker::BACKGROUND as f32); 3];
                // A row with the same overlaps as the one before it is a copy of that row.
                let mut first = vec![0; h];
                for y in 1..h {
                    first[y] = if grid.rows_alike(y, y - 1) { first[y - 1] } else { y };
                }
                let mut out = vec![T::default(); w * h * 3];
                out.par_chunks_mut(w * 3).enumerate().for_each(|(y, row)| {
                    if first[y] != y {
                        return;
                    }
                    let touched = grid.row_touched(y);
                    for (x, px) in row.chunks_exact_mut(3).enumerate() {
                        // Outside the chart body a pixel is the background, exactly.
                        if touched && grid.column_touched(x) {
                            px.copy_from_slice(&grid.pixel(x, y).map(convert));
                        } else {
                            px.copy_from_slice(&background);
                        }
                    }
                });
                for (y, &f) in first.iter().enumerate() {
                    if f != y {
                        out.copy_within(f * w * 3..(f + 1) * w * 3, y * w * 3);
                    }
                }
                out
            }
        }
    }
}

impl Stimulus {
    /// The frame at `t_s` as [`StimulusSource`] gives it: [`Stimulus::render`] in 16 bits.
    pub fn frame(&self, t_s: f64) -> Frame {
        Frame {
            t_s,
            width: self.width,
            height: self.height,
            pixels: Pixels::Rgb16(self.render_as(t_s, to_u16)),
        }
    }
}

/// The mean of `f` (at pixel coordinates) over [`SUPERSAMPLE`]² points on a regular grid inside
/// pixel (`x`, `y`), accumulated in f64.
#[inline]
fn supersample(x: usize, y: usize, f: impl Fn(f64, f64) -> [f64; 3]) -> [f32; 3] {
    let n = SUPERSAMPLE;
    let mut acc = [0f64; 3];
    for j in 0..n {
        let sy = y as f64 + (j as f64 + 0.5) / n as f64;
        for i in 0..n {
            let c = f(x as f64 + (i as f64 + 0.5) / n as f64, sy);
            for k in 0..3 {
                acc[k] += c[k];
            }
        }
    }
    acc.map(|a| (a / (n * n) as f64) as f32)
}

/// A built-in stimulus as a frame source: frames at t = k / fps seconds for k = 0, 1, …,
/// floor(duration · fps) (so a 1 s stimulus at 100 fps has 101 frames, from 0 to 1 s inclusive).
///
/// Frames are [`Pixels::Rgb16`], [`Stimulus::render`] rounded to 16 bits ([`crate::frames::to_u16`]):
/// the frames a 16-bit PNG sequence of the stimulus holds, so `simulate --save-frames` saves
/// exactly the frames that were simulated, and the simulator decodes them by table (a float
/// frame's sRGB decode made a stimulus 2.5 times slower to simulate than its PNGs). Rounding moves a
/// value by at most 7.6·10⁻⁶ of full scale, four orders of magnitude below a contrast threshold in
/// log brightness. Frames are rendered ahead of the reader on the rayon pool, as a folder's are
/// decoded ahead, so rendering overlaps with simulation.
pub struct StimulusSource {
    stimulus: Stimulus,
    duration_s: f64,
    fps: f64,
    frames: usize,
    next: usize,
    ahead: ReadAhead,
}

impl StimulusSource {
    /// The stimulus `name` (see [`STIMULUS_NAMES`]) on a `width` × `height` frame lasting
    /// `duration_s` seconds (≥ 0) sampled at `fps` frames per second (> 0).
    pub fn new(name: &str, width: usize, height: usize, duration_s: f64, fps: f64) -> Result<StimulusSource> {
        let stimulus = Stimulus::new(name, width, height)?;
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(Error::param(
                "--duration",
                format!("must be a number of seconds ≥ 0, got {duration_s}"),
            ));
        }
        if !(fps.is_finite() && fps > 0.0) {
            return Err(Error::param("--fps", format!("must be a positive number, got {fps}")));
        }
        // Tolerate rounding in duration·fps (e.g. 0.3 · 10 = 2.9999999999999996).
        let last = (duration_s * fps * (1.0 + 1e-12) + 1e-9).floor();
        if last >= 1e9 {
            return Err(Error::param(
                "--duration",
                format!("{duration_s} s at {fps} fps is too many frames"),
            ));
        }
        Ok(StimulusSource {
            stimulus,
            duration_s,
            fps,
            frames: last as usize + 1,
            next: 0,
            ahead: ReadAhead::new(last as usize + 1),
        })
    }

    /// The analytic stimulus (for exact ground truth at any time).
    pub fn stimulus(&self) -> &Stimulus {
        &self.stimulus
    }

    /// Frame rate in frames per second.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Duration in seconds.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }
}

impl FrameSource for StimulusSource {
    fn size(&self) -> (usize, usize) {
        (self.stimulus.width, self.stimulus.height)
    }

    fn len_hint(&self) -> Option<usize> {
        Some(self.frames)
    }

    fn next_frame(&mut self) -> Result<Option<Frame>> {
        if self.next >= self.frames {
            return Ok(None);
        }
        let (stimulus, fps) = (self.stimulus, self.fps);
        let frame = self
            .ahead
            .next(self.next, |k| move || Ok(stimulus.frame(k as f64 / fps)));
        self.next += 1;
        frame.map(Some)
    }

    fn describe(&self) -> String {
        format!(
            "stimulus:{} {}x{}, {} s at {} fps",
            self.stimulus.kind.name(),
            self.stimulus.width,
            self.stimulus.height,
            self.duration_s,
            self.fps
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean(v: &[f32]) -> f64 {
        v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64
    }

    #[test]
    fn frame_times_count_and_description() {
        let mut s = StimulusSource::new("rainbow", 32, 32, 1.0, 100.0).unwrap();
        assert_eq!(s.describe(), "stimulus:rainbow 32x32, 1 s at 100 fps");
        assert_eq!(s.len_hint(), Some(101));
        let mut n = 0;
        while let Some(f) = s.next_frame().unwrap() {
            assert_eq!(f.t_s, n as f64 / 100.0);
            let exact = s.stimulus().render(f.t_s);
            assert_eq!(f.pixels, Pixels::Rgb16(exact.iter().map(|&v| to_u16(v)).collect()));
            n += 1;
        }
        assert_eq!(n, 101);
        assert_eq!(
            StimulusSource::new("blobs", 8, 8, 0.3, 10.0).unwrap().len_hint(),
            Some(4)
        );
        assert_eq!(
            StimulusSource::new("blobs", 8, 8, 0.0, 10.0).unwrap().len_hint(),
            Some(1)
        );
    }

    #[test]
    fn bad_parameters() {
        let e = StimulusSource::new("zebra", 32, 32, 1.0, 100.0)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("zebra")
                && e.contains("stimulus:rainbow, stimulus:blobs, stimulus:checker, stimulus:checker-wave"),
            "{e}"
        );
        assert!(StimulusSource::new("rainbow", 0, 32, 1.0, 100.0).is_err());
        assert!(StimulusSource::new("rainbow", 32, 32, -1.0, 100.0).is_err());
        assert!(StimulusSource::new("rainbow", 32, 32, 1.0, 0.0).is_err());
        assert!(StimulusSource::new("rainbow", 32, 32, f64::NAN, 10.0).is_err());
    }

    /// The fast whole-frame paths (the rainbow's one row, the chart's per-column and per-row
    /// overlaps) give exactly the values of the per-pixel definition, and the blobs' vectorised
    /// samples are within [`blobs::RENDER_TOLERANCE`] of it; at sizes down to a few pixels, where
    /// a pixel spans several patches.
    #[test]
    fn render_equals_the_per_pixel_definition() {
        for &name in STIMULUS_NAMES {
            for (w, h) in [(37, 23), (64, 48), (7, 5), (3, 3)] {
                let s = Stimulus::new(name, w, h).unwrap();
                for t in [0.0, 0.013, 0.2, 0.31, 0.37, 0.9] {
                    let frame = s.render(t);
                    for y in 0..h {
                        for x in 0..w {
                            let i = (y * w + x) * 3;
                            let want = s.pixel(x, y, t);
                            if name == "blobs" {
                                for c in 0..3 {
                                    let d = (frame[i + c] - want[c]).abs() as f64;
                                    assert!(d <= blobs::RENDER_TOLERANCE, "{name} ({x}, {y}) t={t}: {d}");
                                }
                            } else {
                                assert_eq!(&frame[i..i + 3], &want[..], "{name} {w}x{h} ({x}, {y}) t={t}");
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn values_in_range_and_deterministic() {
        for &name in STIMULUS_NAMES {
            let s = Stimulus::new(name, 40, 30).unwrap();
            for t in [0.0, 0.013, 0.37, 0.9] {
                let a = s.render(t);
                assert!(a.iter().all(|&v| (0.0..=1.0).contains(&v)), "{name} t={t}");
                assert_eq!(a, s.render(t), "{name} not deterministic");
            }
        }
    }

    #[test]
    fn rainbow_follows_sinusoid() {
        let s = Stimulus::new("rainbow", 32, 32).unwrap();
        let hi = mean(&s.render(0.125)); // sin = +1
        let lo = mean(&s.render(0.375)); // sin = -1
        let mid = mean(&s.render(0.0));
        assert!((hi / lo - 10.0).abs() < 1e-4, "{hi} / {lo}");
        assert!((mid / hi - 0.55).abs() < 1e-5);
        // Hue across x: left is red, a third of the way is green-ish.
        let left = s.pixel(0, 5, 0.125);
        assert!(left[0] > 0.9 && left[2] == 0.0, "{left:?}");
        // Constant down each column.
        assert_eq!(s.pixel(10, 0, 0.2), s.pixel(10, 31, 0.2));
    }

    #[test]
    fn checker_patches_have_exact_srgb_values() {
        for (w, h) in [(128usize, 96usize), (346, 260)] {
            let s = Stimulus::new("checker", w, h).unwrap();
            for t in [0.0, 0.1, 0.33, 0.8] {
                let frame = s.render(t);
                let rects = checker_patch_rect(w, h, t);
                for (i, &(x0, y0, x1, y1)) in rects.iter().enumerate() {
                    assert!(x1 > x0 + 2 && y1 > y0 + 2, "patch {i} at {w}x{h}: {:?}", rects[i]);
                    let want = checker::patch_rgb(i);
                    for y in y0..y1 {
                        for x in x0..x1 {
                            let p = (y * w + x) * 3;
                            assert_eq!(&frame[p..p + 3], &want, "patch {i} pixel ({x},{y}) t={t}");
                        }
                    }
                    // Centre of the patch, from the analytic function.
                    let (u, v) = ((x0 + x1) as f64 / 2.0 / w as f64, (y0 + y1) as f64 / 2.0 / h as f64);
                    assert_eq!(s.rgb(u, v, t), want);
                }
                // White background at the frame corners.
                assert_eq!(&frame[..3], &[1.0, 1.0, 1.0]);
                assert_eq!(&frame[frame.len() - 3..], &[1.0, 1.0, 1.0]);
            }
        }
        // At the paper's 32x32 the patches are tiny but the rectangles stay inside the frame.
        for r in checker_patch_rect(32, 32, 0.2) {
            assert!(r.0 <= r.2 && r.1 <= r.3 && r.2 <= 32 && r.3 <= 32);
        }
    }

    #[test]
    fn checker_moves_smoothly() {
        let s = Stimulus::new("checker", 64, 48).unwrap();
        let a = s.render(0.0);
        let b = s.render(0.001);
        let diff: Vec<f32> = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).collect();
        let max = diff.iter().cloned().fold(0.0, f32::max);
        // The chart moves ~0.06 px in 1 ms: edge pixels change by about 0.06 of the edge
        // contrast, nothing jumps.
        assert!(max > 0.0 && max < 0.07, "max change {max}");
        // Area integration agrees with dense point sampling.
        let t = 0.37;
        for (x, y) in [(20, 14), (33, 20), (10, 30), (45, 17)] {
            let exact = s.pixel(x, y, t);
            let n = 64;
            let mut acc = [0f64; 3];
            for j in 0..n {
                for i in 0..n {
                    let u = (x as f64 + (i as f64 + 0.5) / n as f64) / 64.0;
                    let v = (y as f64 + (j as f64 + 0.5) / n as f64) / 48.0;
                    let c = s.rgb(u, v, t);
                    for k in 0..3 {
                        acc[k] += c[k] as f64 / (n * n) as f64;
                    }
                }
            }
            for k in 0..3 {
                assert!(
                    (exact[k] as f64 - acc[k]).abs() < 0.02,
                    "({x},{y}): {exact:?} vs {acc:?}"
                );
            }
        }
        let r0 = checker_patch_rect(64, 48, 0.0);
        let r1 = checker_patch_rect(64, 48, 0.25);
        assert!(r1[0].0 > r0[0].0, "chart moves right first: {:?} {:?}", r0[0], r1[0]);
        assert_eq!(r1[0].1, r0[0].1, "no vertical motion");
    }

    #[test]
    fn blobs_move() {
        let s = Stimulus::new("blobs", 64, 64).unwrap();
        let centroid = |t: f64, c: usize| {
            let f = s.render(t);
            let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
            for y in 0..64 {
                for x in 0..64 {
                    let p = (y * 64 + x) * 3;
                    let others = (0..3).filter(|&k| k != c).map(|k| f[p + k] as f64).sum::<f64>() / 2.0;
                    let wgt = (f[p + c] as f64 - others).max(0.0);
                    sx += wgt * (x as f64 + 0.5);
                    sy += wgt * (y as f64 + 0.5);
                    sw += wgt;
                }
            }
            (sx / sw, sy / sw)
        };
        for c in 0..3 {
            let (x0, y0) = centroid(0.0, c);
            let (ex, ey) = blobs::centre(c, 64, 64, 0.0);
            assert!(
                (x0 - ex).abs() < 0.5 && (y0 - ey).abs() < 0.5,
                "blob {c}: ({x0},{y0}) vs ({ex},{ey})"
            );
            let (x1, y1) = centroid(0.25, c);
            let (fx, fy) = blobs::centre(c, 64, 64, 0.25);
            assert!((x1 - fx).abs() < 0.5 && (y1 - fy).abs() < 0.5);
            let moved = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
            // A quarter turn on a 16-px-radius circle: chord 16·√2 ≈ 22.6 px.
            assert!((moved - 16.0 * 2f64.sqrt()).abs() < 1.0, "blob {c} moved {moved}");
        }
        assert_ne!(s.render(0.0), s.render(0.001));
    }
}
