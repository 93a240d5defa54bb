//! Hot pixels: found from per-pixel event counts ([`PixelCounts`], a first pass over the stream),
//! then every event of theirs removed.
//!
//! A hot pixel fires on its own, far more often than the pixels around it, whatever the scene does.
//! A pixel is hot when its count N is at least `factor` × (N₂ + 1), N₂ the second-largest count among
//! its neighbours of the same channel ([`super::neighbours`]), and at least `min_rate_hz` × the
//! counted span. The second-largest neighbour, not the median, so that a pixel on a thin line or an
//! edge (whose neighbours along it are as busy) is not taken for hot; the + 1 and the rate floor, so
//! that a few shot-noise events next to silent neighbours are not either. At the sensor's border a
//! missing neighbour is mirrored to the one opposite. (The end of a busy line that stops inside the
//! frame has only one busy neighbour and can be taken for hot; a hot pixel beside one busy pixel is
//! still found.) Its events are removed
//! and, in a reconstruction, its value is filled from its neighbours (reconstruct's robust statistics).

use super::counts::PixelCounts;
use super::neighbours::{Neighbourhood, Offsets};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::sensor::Cfa;

/// Default `factor`.
pub const DEFAULT_FACTOR: f64 = 5.0;
/// Default `min_rate_hz`, Hz.
pub const DEFAULT_MIN_RATE_HZ: f64 = 5.0;

/// Settings of the hot-pixel test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HotOptions {
    /// `--hot-factor`: how many times busier than its second-busiest neighbour (+ 1) a hot pixel is.
    pub factor: f64,
    /// `--hot-min-hz`: the lowest event rate of a hot pixel, Hz.
    pub min_rate_hz: f64,
}

impl Default for HotOptions {
    fn default() -> Self {
        HotOptions {
            factor: DEFAULT_FACTOR,
            min_rate_hz: DEFAULT_MIN_RATE_HZ,
        }
    }
}

impl HotOptions {
    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        if !(self.factor >= 1.0 && self.factor.is_finite()) {
            return Err(Error::param("--hot-factor", format!("{} (must be >= 1)", self.factor)));
        }
        if !(self.min_rate_hz >= 0.0 && self.min_rate_hz.is_finite()) {
            return Err(Error::param(
                "--hot-min-hz",
                format!("{} (must be >= 0)", self.min_rate_hz),
            ));
        }
        Ok(())
    }
}

/// The hot pixels of a `width × height` sensor with `cfa` given its event `counts`, as indices
/// y · width + x, increasing.
pub fn detect(counts: &PixelCounts, cfa: &Cfa, width: usize, height: usize, opts: &HotOptions) -> Vec<u32> {
    let offsets = Offsets::new(Neighbourhood::SameChannel, cfa);
    let floor = opts.min_rate_hz * counts.span_s();
    let mut hot = Vec::new();
    for y in 0..height {
        for x in 0..width {
            let n = counts.total(y * width + x) as f64;
            if n < floor.max(1.0) || n < opts.factor {
                continue;
            }
            // The two largest neighbour counts.
            let (mut first, mut second) = (0u32, 0u32);
            for &(dx, dy) in offsets.of(x, y) {
                // A neighbour outside the sensor is mirrored to the one opposite.
                let inside = |qx: isize, qy: isize| qx >= 0 && qy >= 0 && qx < width as isize && qy < height as isize;
                let (mut qx, mut qy) = (x as isize + dx, y as isize + dy);
                if !inside(qx, qy) {
                    (qx, qy) = (x as isize - dx, y as isize - dy);
                    if !inside(qx, qy) {
                        continue;
                    }
                }
                let c = counts.total(qy as usize * width + qx as usize);
                if c > first {
                    second = first;
                    first = c;
                } else if c > second {
                    second = c;
                }
            }
            if n >= opts.factor * (second as f64 + 1.0) {
                hot.push((y * width + x) as u32);
            }
        }
    }
    hot
}

/// Removes every event of the given pixels.
#[derive(Clone, Debug)]
pub struct HotPixelFilter {
    width: usize,
    hot: Vec<bool>,
    pixels: Vec<u32>,
}

impl HotPixelFilter {
    /// A filter removing `pixels` (indices y · width + x) on a `width × height` sensor.
    pub fn new(width: usize, height: usize, pixels: Vec<u32>) -> HotPixelFilter {
        let mut hot = vec![false; width * height];
        for &p in &pixels {
            if let Some(h) = hot.get_mut(p as usize) {
                *h = true;
            }
        }
        HotPixelFilter { width, hot, pixels }
    }

    /// The hot pixels, indices y · width + x.
    pub fn pixels(&self) -> &[u32] {
        &self.pixels
    }

    /// Clears `keep` for the events of hot pixels; returns how many it removed.
    pub fn run(&self, batch: &EventBatch, keep: &mut [bool]) -> u64 {
        if self.pixels.is_empty() {
            return 0;
        }
        let mut removed = 0;
        for ((k, &x), &y) in keep.iter_mut().zip(&batch.x).zip(&batch.y) {
            let p = y as usize * self.width + x as usize;
            if *k && self.hot.get(p).copied().unwrap_or(false) {
                *k = false;
                removed += 1;
            }
        }
        removed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, Polarity};

    fn counts_of(w: usize, h: usize, per_pixel: impl Fn(usize, usize) -> u32, span_s: f64) -> PixelCounts {
        let mut c = PixelCounts::new(w, h);
        for y in 0..h {
            for x in 0..w {
                c.on[y * w + x] = per_pixel(x, y);
            }
        }
        c.span_us = Some((0, (span_s * 1e6) as i64));
        c
    }

    #[test]
    fn an_isolated_busy_pixel_is_hot_but_a_line_and_shot_noise_are_not() {
        let cfa = Cfa::parse("RG/GB").unwrap();
        let (w, h) = (20, 16);
        // 1 s: background 1 event per pixel, a hot R pixel at (6, 6) with 50, a busy horizontal
        // line at y = 11 with 40 per pixel, and a pixel with 4 shot-noise events.
        let c = counts_of(
            w,
            h,
            |x, y| match (x, y) {
                (6, 6) => 50,
                (_, 11) => 40,
                (15, 3) => 4,
                _ => 1,
            },
            1.0,
        );
        let hot = detect(&c, &cfa, w, h, &HotOptions::default());
        assert_eq!(hot, vec![6 * 20 + 6]);
        // A hot pixel next to one busy neighbour is still found.
        let c = counts_of(
            w,
            h,
            |x, y| match (x, y) {
                (6, 6) => 50,
                (8, 6) => 45,
                _ => 1,
            },
            1.0,
        );
        assert!(detect(&c, &cfa, w, h, &HotOptions::default()).contains(&(6 * 20 + 6)));
        // Below the rate floor nothing is hot: 50 events over 100 s are 0.5 Hz.
        let c = counts_of(w, h, |x, y| if (x, y) == (6, 6) { 50 } else { 1 }, 100.0);
        assert!(detect(&c, &cfa, w, h, &HotOptions::default()).is_empty());
    }

    #[test]
    fn the_filter_removes_only_hot_pixels_events() {
        let f = HotPixelFilter::new(4, 4, vec![5]);
        let b: EventBatch = [(1u16, 1u16), (2, 1), (1, 1), (0, 0)]
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| Event {
                t: i as i64,
                x,
                y,
                p: Polarity::On,
            })
            .collect();
        let mut keep = vec![true, true, true, false];
        assert_eq!(f.run(&b, &mut keep), 2);
        assert_eq!(keep, [false, true, false, false]);
    }

    #[test]
    fn options_are_checked() {
        assert!(HotOptions::default().validate().is_ok());
        assert!(HotOptions {
            factor: 0.5,
            ..Default::default()
        }
        .validate()
        .is_err());
    }
}
