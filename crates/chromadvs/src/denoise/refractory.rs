//! The refractory filter: after an event a pixel is blind for a period; events it reports within
//! `period` of its last kept event are removed (the bursts a real pixel emits for one edge, and the
//! fast trains of hot pixels). Per-pixel state only; the same on every channel.

use super::bands::{Band, Bands};
use crate::event::EventBatch;

/// Default period, µs.
pub const DEFAULT_PERIOD_US: i64 = 1_000;

const NEVER: i64 = i64::MIN / 2;

/// Removes events within the refractory period of the same pixel's last kept event.
pub struct Refractory {
    bands: Bands<RefractoryBand>,
}

struct RefractoryBand {
    y0: usize,
    y1: usize,
    width: usize,
    period_us: i64,
    /// Time of each of the band's pixels' last kept event, µs.
    last: Vec<i64>,
}

impl Band for RefractoryBand {
    fn run(&mut self, batch: &EventBatch, keep: &[bool], removed: &mut Vec<u32>) {
        let (w, p, y0, y1) = (self.width, self.period_us, self.y0, self.y1);
        let events = batch.t.iter().zip(&batch.x).zip(&batch.y);
        for (i, (((&t, &x), &y), &k)) in events.zip(keep).enumerate() {
            let (x, y) = (x as usize, y as usize);
            if !k || y < y0 || y >= y1 || x >= w {
                continue;
            }
            let last = &mut self.last[(y - y0) * w + x];
            if t - *last < p {
                removed.push(i as u32);
            } else {
                *last = t;
            }
        }
    }
}

impl Refractory {
    /// A filter for a `width × height` sensor with a period of `period_us` (> 0).
    pub fn new(width: usize, height: usize, period_us: i64) -> Refractory {
        Refractory {
            bands: Bands::new(height, |y0, y1| RefractoryBand {
                y0,
                y1,
                width,
                period_us,
                last: vec![NEVER; (y1 - y0) * width],
            }),
        }
    }

    /// Clears `keep` for the events of `batch` it removes; returns how many.
    pub fn run(&mut self, batch: &EventBatch, keep: &mut [bool]) -> u64 {
        self.bands.run(batch, keep)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, Polarity};

    #[test]
    fn events_inside_the_period_of_the_last_kept_one_are_removed() {
        let mut f = Refractory::new(4, 2, 100);
        let b: EventBatch = [(0, 0), (50, 0), (99, 0), (100, 0), (150, 1), (199, 0), (250, 0)]
            .iter()
            .map(|&(t, x)| Event {
                t,
                x,
                y: 1,
                p: Polarity::On,
            })
            .collect();
        let mut keep = vec![true; 7];
        assert_eq!(f.run(&b, &mut keep), 3);
        // 50 and 99 fall within 100 µs of 0; 100 is kept, so 199 falls within its period; 250 is
        // 150 after 100; (1, 1) is another pixel.
        assert_eq!(keep, [true, false, false, true, true, false, true]);
    }
}
