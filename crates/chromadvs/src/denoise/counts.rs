//! Per-pixel event counts over a stream: what hot-pixel detection and `--auto-thresholds` learn in
//! a first pass over a file (memory: two counters per pixel).

use crate::event::EventBatch;

/// ON and OFF event counts per pixel, and the time span they were counted over.
#[derive(Clone, Debug)]
pub struct PixelCounts {
    width: usize,
    /// ON events per pixel, row-major.
    pub on: Vec<u32>,
    /// OFF events per pixel.
    pub off: Vec<u32>,
    /// Times of the first and last event counted, µs.
    pub span_us: Option<(i64, i64)>,
}

impl PixelCounts {
    /// Zero counts for a `width × height` sensor.
    pub fn new(width: usize, height: usize) -> PixelCounts {
        PixelCounts {
            width,
            on: vec![0; width * height],
            off: vec![0; width * height],
            span_us: None,
        }
    }

    /// Counts the events of `batch` with `after_us < t ≤ until_us` (the events a reconstruction
    /// between those frame times uses).
    pub fn add(&mut self, batch: &EventBatch, after_us: i64, until_us: i64) {
        let w = self.width;
        for i in 0..batch.len() {
            let t = batch.t[i];
            if t <= after_us || t > until_us {
                continue;
            }
            let k = batch.y[i] as usize * w + batch.x[i] as usize;
            if let (Some(on), Some(off)) = (self.on.get_mut(k), self.off.get_mut(k)) {
                if batch.p[i] {
                    *on = on.saturating_add(1);
                } else {
                    *off = off.saturating_add(1);
                }
                self.span_us = Some(match self.span_us {
                    None => (t, t),
                    Some((a, b)) => (a.min(t), b.max(t)),
                });
            }
        }
    }

    /// Events of pixel `k`.
    pub fn total(&self, k: usize) -> u32 {
        self.on[k].saturating_add(self.off[k])
    }

    /// Length of the counted span, s (0 before any event).
    pub fn span_s(&self) -> f64 {
        self.span_us.map_or(0.0, |(a, b)| (b - a) as f64 * 1e-6)
    }
}
