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
        let (mut lo, mut hi) = (i64::MAX, i64::MIN);
        let events = batch.t.iter().zip(&batch.x).zip(batch.y.iter().zip(&batch.p));
        for ((&t, &x), (&y, &on)) in events {
            let k = y as usize * w + x as usize;
            if t <= after_us || t > until_us || k >= self.on.len() {
                continue;
            }
            let c = if on { &mut self.on[k] } else { &mut self.off[k] };
            *c = c.saturating_add(1);
            lo = lo.min(t);
            hi = hi.max(t);
        }
        if lo <= hi {
            self.span_us = Some(match self.span_us {
                None => (lo, hi),
                Some((a, b)) => (a.min(lo), b.max(hi)),
            });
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
