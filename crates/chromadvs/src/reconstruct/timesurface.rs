//! The event time surface (each pixel's last event time) and the spatio-temporal support test the
//! computational method uses to tell scene events from noise.
//!
//! A moving edge or a change of light makes neighbouring pixels fire within a short time of each
//! other; shot noise, leak events and hot pixels fire alone. An event is *supported* when one of the
//! pixel's eight neighbours (any channel) has an event within `window` of it, before or after: the
//! background-activity filter of Delbruck (2008), made symmetric in time so that the first pixel an
//! edge reaches is not penalised. An event without support yet is held as *pending*; a neighbour's
//! event within the window releases it, otherwise it is discarded once the window has passed.
//!
//! The filter integrates supported steps into a log image of its own, so its memory is five numbers
//! per pixel. It counts every event it keeps and discards; events still pending when the stream
//! ends never found support and count as discarded ([`SupportFilter::counts`]).

use super::thresholds::Thresholds;
use crate::event::EventBatch;
use std::ops::Range;

/// Per-pixel event times and the integration of supported events.
#[derive(Clone, Debug)]
pub struct SupportFilter {
    width: usize,
    height: usize,
    window_us: i64,
    /// Time of each pixel's last event, µs (`i64::MIN / 2`: none yet).
    last: Vec<i64>,
    /// Sum of the steps of the pixel's unsupported events still inside the window.
    pending: Vec<f32>,
    /// Time of the pixel's latest pending event, µs.
    pending_t: Vec<i64>,
    /// Number of the pixel's pending events.
    pending_n: Vec<u32>,
    /// Events kept, and events discarded as unsupported.
    kept: u64,
    discarded: u64,
}

const NEVER: i64 = i64::MIN / 2;

impl SupportFilter {
    /// A filter for a `width × height` sensor with support window `window_us` (> 0).
    pub fn new(width: usize, height: usize, window_us: i64) -> SupportFilter {
        let n = width * height;
        SupportFilter {
            width,
            height,
            window_us: window_us.max(1),
            last: vec![NEVER; n],
            pending: vec![0.0; n],
            pending_t: vec![NEVER; n],
            pending_n: vec![0; n],
            kept: 0,
            discarded: 0,
        }
    }

    /// The window, µs.
    pub fn window_us(&self) -> i64 {
        self.window_us
    }

    /// The time surface: each pixel's last event time, µs (a very negative value where none).
    pub fn time_surface(&self) -> &[i64] {
        &self.last
    }

    /// Events kept, and events discarded or still pending (those have found no support yet; at the
    /// end of the stream they never will).
    pub fn counts(&self) -> (u64, u64) {
        let pending: u64 = self.pending_n.iter().map(|&n| n as u64).sum();
        (self.kept, self.discarded + pending)
    }

    /// Processes events `range` of `batch`, adding the steps of supported events to `log`.
    pub fn events(&mut self, batch: &EventBatch, range: Range<usize>, th: &Thresholds, log: &mut [f32]) {
        let (w, h) = (self.width, self.height);
        let win = self.window_us;
        for i in range {
            let (x, y, t) = (batch.x[i] as usize, batch.y[i] as usize, batch.t[i]);
            if x >= w || y >= h {
                continue;
            }
            let k = y * w + x;
            let step = if batch.p[i] { th.on[k] } else { -th.off[k] };
            // An old pending step at this pixel never found support: discard it.
            if self.pending_n[k] > 0 && t - self.pending_t[k] > win {
                self.discarded += self.pending_n[k] as u64;
                self.pending[k] = 0.0;
                self.pending_n[k] = 0;
            }
            let (x0, x1) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let (y0, y1) = (y.saturating_sub(1), (y + 1).min(h - 1));
            let mut supported = false;
            for yy in y0..=y1 {
                for xx in x0..=x1 {
                    let q = yy * w + xx;
                    if q == k {
                        continue;
                    }
                    if t - self.last[q] <= win {
                        supported = true;
                    }
                    // This event supports a neighbour's pending events.
                    if self.pending_n[q] > 0 && t - self.pending_t[q] <= win {
                        log[q] += self.pending[q];
                        self.kept += self.pending_n[q] as u64;
                        self.pending[q] = 0.0;
                        self.pending_n[q] = 0;
                    }
                }
            }
            if supported {
                log[k] += step + self.pending[k];
                self.kept += 1 + self.pending_n[k] as u64;
                self.pending[k] = 0.0;
                self.pending_n[k] = 0;
            } else {
                self.pending[k] += step;
                self.pending_t[k] = t;
                self.pending_n[k] += 1;
            }
            self.last[k] = t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, Polarity};

    fn th(n: usize) -> Thresholds {
        Thresholds {
            on: vec![0.25; n],
            off: vec![0.2; n],
        }
    }

    fn ev(t: i64, x: u16, y: u16, on: bool) -> Event {
        Event {
            t,
            x,
            y,
            p: Polarity::from_bit(on),
        }
    }

    #[test]
    fn isolated_events_are_held_then_dropped_and_neighbours_support_each_other() {
        let mut f = SupportFilter::new(5, 5, 1000);
        let t = th(25);
        let mut log = vec![0.0f32; 25];
        // A lone event at (0, 0), then far away in time an event at (4, 4): neither is supported.
        let b: EventBatch = [ev(0, 0, 0, true), ev(5000, 4, 4, true)].into_iter().collect();
        f.events(&b, 0..2, &t, &mut log);
        assert!(log.iter().all(|&v| v == 0.0));
        // A neighbour of (4, 4) fires 500 µs later: both count (the first retroactively).
        let b: EventBatch = [ev(5500, 3, 4, false)].into_iter().collect();
        f.events(&b, 0..1, &t, &mut log);
        assert!((log[24] - 0.25).abs() < 1e-7);
        assert!((log[23] + 0.2).abs() < 1e-7);
        // (0, 0) fires again much later: its old pending step is discarded, the new one held.
        let b: EventBatch = [ev(9000, 0, 0, true)].into_iter().collect();
        f.events(&b, 0..1, &t, &mut log);
        assert_eq!(log[0], 0.0);
        // Kept: (4, 4) and (3, 4); discarded: the first (0, 0); the second is still pending and
        // counts as discarded too.
        assert_eq!(f.counts(), (2, 2));
        assert_eq!(f.time_surface()[0], 9000);
    }

    /// Every event is counted once, as kept or discarded, even when a pixel's pending events sum
    /// to zero (an ON and an OFF of equal thresholds) or several are released at once.
    #[test]
    fn every_event_is_counted_kept_or_discarded() {
        let mut f = SupportFilter::new(4, 1, 100);
        let t = Thresholds {
            on: vec![0.2; 4],
            off: vec![0.2; 4],
        };
        let mut log = vec![0.0f32; 4];
        let b: EventBatch = [
            ev(0, 0, 0, true),
            ev(10, 0, 0, false),
            ev(20, 0, 0, true),
            ev(50, 1, 0, true),
            ev(1000, 3, 0, true),
        ]
        .into_iter()
        .collect();
        f.events(&b, 0..5, &t, &mut log);
        // (1, 0) supports all three pending events of (0, 0) and itself; (3, 0) stays alone.
        let (kept, discarded) = f.counts();
        assert_eq!((kept, discarded), (4, 1));
        assert!((log[0] - 0.2).abs() < 1e-6 && (log[1] - 0.2).abs() < 1e-6);
    }
}
