//! The background-activity filter (spatio-temporal correlation; Delbruck 2008, jAER's
//! `BackgroundActivityFilter` and `SpatioTemporalCorrelationFilter`, dv-processing's
//! `BackgroundActivityNoiseFilter`): a scene's edges make neighbouring pixels fire within a short
//! time of each other, while shot noise, leak events and hot pixels fire alone. An event is kept
//! when `support` of its neighbours ([`super::neighbours`]: by default those of its own CFA
//! channel) had an event within `window` before it; the pixel's own earlier events do not count.
//! Every event the filter sees updates its pixel's time, kept or not (as in jAER), so the first
//! event of an edge is lost and the rest pass.
//!
//! With `same_polarity` (the default) only a neighbour's event of the same polarity counts: an
//! edge makes events of one sign along it, while noise has either sign, so half of the chance
//! coincidences that let noise through are gone. On the moving ColorChecker mixed with a static
//! scene's noise (QUALITY.md) this raises the noise removed from 77.6 % to 86.8 % at a 2 ms window
//! and keeps 98.9 % of the signal instead of 99.1 %.
//!
//! State: the time of each pixel's last event (4 bytes per pixel, per polarity with
//! `same_polarity`: µs since an origin that is moved on when the stream gets 2^30 µs away from it,
//! so any time stamp works), laid out with a border of never-fired pixels so that the neighbour
//! reads need no bounds checks. Four bytes, not eight, because the neighbour reads are the filter's
//! cost: at 346 × 260 the state of both polarities (720 KB) then stays in the cache.

use super::bands::{Band, Bands};
use super::neighbours::{Neighbourhood, Offsets};
use crate::event::EventBatch;
use crate::sensor::Cfa;

/// Default window, µs.
pub const DEFAULT_WINDOW_US: i64 = 5_000;
/// Default number of neighbours that must have fired within the window.
pub const DEFAULT_SUPPORT: usize = 1;
/// Default: only a neighbour's event of the same polarity supports an event.
pub const DEFAULT_SAME_POLARITY: bool = true;

/// Longest window, µs: times are kept as i32 µs, so a window must stay far inside their range.
pub const MAX_WINDOW_US: i64 = 60_000_000;

/// A pixel that has not fired (within 2^30 µs, about 18 minutes, of the current time).
const NEVER: i32 = -(1 << 30);
/// Stored times are rebased when an event lies this far (µs) from their origin.
const REBASE_AT: i64 = 1 << 30;

/// Keeps events with a recent event among their neighbours.
pub struct Activity {
    bands: Bands<ActivityBand>,
}

struct ActivityBand {
    /// Rows decided for.
    y0: usize,
    y1: usize,
    /// Rows whose state is kept (the band plus the halo).
    s0: usize,
    s1: usize,
    width: usize,
    /// Border columns and rows around the state.
    pad: (usize, usize),
    stride: usize,
    window_us: i64,
    tile: (usize, usize),
    /// Per tile position, the neighbours' offsets in the padded state.
    offsets: Vec<Vec<isize>>,
    /// Neighbours that must have fired within the window.
    support: usize,
    /// The time of each pixel's last event, µs since `base` ([`NEVER`]: long ago): one plane, or
    /// per polarity (OFF, ON) with [`ActivitySettings::same_polarity`] (the second plane is empty
    /// otherwise).
    last: [Vec<i32>; 2],
    /// Origin of the times in `last`, µs.
    base: i64,
}

/// Moves the origin `base` of the stored times to `t`; times more than [`REBASE_AT`] before it
/// become [`NEVER`] (they are far outside any window).
fn rebase(planes: &mut [Vec<i32>; 2], base: &mut i64, t: i64) {
    let shift = t - *base;
    for plane in planes {
        for v in plane.iter_mut() {
            *v = (*v as i64 - shift).clamp(NEVER as i64, REBASE_AT - 1) as i32;
        }
    }
    *base = t;
}

impl Band for ActivityBand {
    fn run(&mut self, batch: &EventBatch, keep: &[bool], removed: &mut Vec<u32>) {
        let (w, (px, py), stride, win) = (self.width, self.pad, self.stride, self.window_us);
        let (s0, s1, y0, y1) = (self.s0, self.s1, self.y0, self.y1);
        let (tw, th) = self.tile;
        // Tile phases by bit mask where the tile is a power of two (every preset), else by `%`.
        let (mx, my) = (tw.is_power_of_two(), th.is_power_of_two());
        let need = self.support;
        let by_polarity = !self.last[1].is_empty();
        let win = win as i32;
        let (planes, mut base) = (&mut self.last, self.base);
        let events = batch.t.iter().zip(&batch.x).zip(&batch.y).zip(&batch.p);
        for (i, ((((&t, &x), &y), &on), &k)) in events.zip(keep).enumerate() {
            let (x, y) = (x as usize, y as usize);
            if !k || y < s0 || y >= s1 || x >= w {
                continue;
            }
            if (t - base).abs() >= REBASE_AT {
                rebase(planes, &mut base, t);
            }
            // In (NEVER, REBASE_AT): differences with stored times fit an i32.
            let t = (t - base) as i32;
            let j = (y - s0 + py) * stride + x + px;
            let last = &mut planes[(by_polarity && on) as usize];
            if y >= y0 && y < y1 {
                let fx = if mx { x & (tw - 1) } else { x % tw };
                let fy = if my { y & (th - 1) } else { y % th };
                let offs = &self.offsets[fy * tw + fx];
                let recent = |o: &isize| t - last[j.wrapping_add_signed(*o)] <= win;
                let supported = if need == 1 {
                    offs.iter().any(recent)
                } else {
                    offs.iter().filter(|o| recent(o)).take(need).count() == need
                };
                if !supported {
                    removed.push(i as u32);
                }
            }
            last[j] = t;
        }
        self.base = base;
    }
}

/// The background-activity filter's settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActivitySettings {
    /// Which pixels are neighbours.
    pub neighbourhood: Neighbourhood,
    /// The window, µs (> 0).
    pub window_us: i64,
    /// How many neighbours must have fired within the window (≥ 1; jAER's
    /// `numMustBeCorrelated`).
    pub support: usize,
    /// Only a neighbour's event of the same polarity supports an event.
    pub same_polarity: bool,
}

impl Activity {
    /// A filter for a `width × height` sensor with `cfa`.
    pub fn new(width: usize, height: usize, cfa: &Cfa, settings: ActivitySettings) -> Activity {
        let ActivitySettings {
            neighbourhood: n,
            window_us,
            support,
            same_polarity,
        } = settings;
        let offsets = Offsets::new(n, cfa);
        let (rx, ry) = offsets.reach;
        let stride = width + 2 * rx;
        let linear: Vec<Vec<isize>> = offsets
            .by_phase
            .iter()
            .map(|v| v.iter().map(|&(dx, dy)| dy * stride as isize + dx).collect())
            .collect();
        Activity {
            bands: Bands::new(height, |y0, y1| {
                let (s0, s1) = (y0.saturating_sub(ry), (y1 + ry).min(height));
                ActivityBand {
                    y0,
                    y1,
                    s0,
                    s1,
                    width,
                    pad: (rx, ry),
                    stride,
                    window_us,
                    tile: offsets.tile,
                    offsets: linear.clone(),
                    support: support.max(1),
                    last: {
                        let plane = || vec![NEVER; (s1 - s0 + 2 * ry) * stride];
                        [plane(), if same_polarity { plane() } else { Vec::new() }]
                    },
                    base: 0,
                }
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

    fn settings(neighbourhood: Neighbourhood, window_us: i64) -> ActivitySettings {
        ActivitySettings {
            neighbourhood,
            window_us,
            support: 1,
            same_polarity: false,
        }
    }

    fn ev(t: i64, x: u16, y: u16) -> Event {
        Event {
            t,
            x,
            y,
            p: Polarity::On,
        }
    }

    #[test]
    fn an_event_needs_a_recent_neighbour_of_its_channel() {
        let cfa = Cfa::parse("RG/GB").unwrap();
        let mut f = Activity::new(10, 10, &cfa, settings(Neighbourhood::SameChannel, 1000));
        let b: EventBatch = [
            ev(0, 4, 4),    // R, nothing before: removed
            ev(100, 5, 4),  // G beside it (another channel): removed
            ev(200, 6, 4),  // R two pixels right of the first: kept
            ev(300, 6, 4),  // its own pixel again; the R at (4, 4) fired 300 µs ago: kept
            ev(5000, 4, 4), // R, its neighbour (6, 4) fired 4.7 ms ago: removed
            ev(5500, 5, 5), // B: removed
            ev(5600, 4, 4), // R: (6, 4) still 5.3 ms ago, its own earlier event does not count
        ]
        .into_iter()
        .collect();
        let mut keep = vec![true; b.len()];
        f.run(&b, &mut keep);
        assert_eq!(keep, [false, false, true, true, false, false, false]);
        // The adjacent neighbourhood counts pixels of every channel: the G beside the first R, and
        // the B diagonal to (4, 4) supports it and is supported by it.
        let mut f = Activity::new(10, 10, &cfa, settings(Neighbourhood::Adjacent, 1000));
        let mut keep = vec![true; b.len()];
        f.run(&b, &mut keep);
        assert_eq!(keep, [false, true, true, true, false, true, true]);
    }

    /// `support` neighbours must have fired; with `same_polarity` only events of the event's own
    /// polarity count, and each pixel keeps one time per polarity.
    #[test]
    fn support_and_polarity() {
        let cfa = Cfa::mono();
        let at = |t: i64, x: u16, on: bool| Event {
            t,
            x,
            y: 2,
            p: if on { Polarity::On } else { Polarity::Off },
        };
        let b: EventBatch = [
            at(0, 1, true),
            at(10, 2, true),  // one ON neighbour (1)
            at(20, 3, true),  // one ON neighbour (2)
            at(30, 2, false), // neighbours (1) and (3) fired ON, none OFF
            at(40, 1, false), // neighbour (2) fired OFF
        ]
        .into_iter()
        .collect();
        let decide = |support: usize, same_polarity: bool| {
            let s = ActivitySettings {
                neighbourhood: Neighbourhood::SameChannel,
                window_us: 1000,
                support,
                same_polarity,
            };
            let mut keep = vec![true; b.len()];
            Activity::new(6, 5, &cfa, s).run(&b, &mut keep);
            keep
        };
        assert_eq!(decide(1, false), [false, true, true, true, true]);
        assert_eq!(decide(2, false), [false, false, false, true, false]);
        assert_eq!(decide(1, true), [false, true, true, false, true]);
        assert_eq!(decide(2, true), [false, false, false, false, false]);
    }

    #[test]
    fn removed_events_of_earlier_filters_are_not_seen() {
        let cfa = Cfa::mono();
        let mut f = Activity::new(4, 4, &cfa, settings(Neighbourhood::SameChannel, 1000));
        let b: EventBatch = [ev(0, 1, 1), ev(10, 2, 1)].into_iter().collect();
        let mut keep = vec![false, true];
        f.run(&b, &mut keep);
        assert_eq!(keep, [false, false]);
    }

    /// The i32 times give the decisions of the definition written plainly with i64 times, also
    /// for absolute time stamps (µs since 1970) and gaps that move the times' origin.
    #[test]
    fn decisions_match_the_definition_across_rebases() {
        let cfa = Cfa::parse("RG/GB").unwrap();
        let (w, h) = (16usize, 12usize);
        let mut s = 3u64;
        let mut rand = |m: u64| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 33) % m
        };
        let mut t = 1_766_400_000_000_000i64;
        let b: EventBatch = (0..30_000)
            .map(|i| {
                t += if i % 7_000 == 6_999 {
                    3 * REBASE_AT / 2
                } else {
                    rand(400) as i64
                };
                Event {
                    t,
                    x: rand(w as u64) as u16,
                    y: rand(h as u64) as u16,
                    p: if rand(2) == 1 { Polarity::On } else { Polarity::Off },
                }
            })
            .collect();
        for same_polarity in [false, true] {
            let set = ActivitySettings {
                neighbourhood: Neighbourhood::SameChannel,
                window_us: 1500,
                support: 2,
                same_polarity,
            };
            let mut keep = vec![true; b.len()];
            Activity::new(w, h, &cfa, set).run(&b, &mut keep);
            let offsets = Offsets::new(set.neighbourhood, &cfa);
            let mut last = vec![[i64::MIN; 2]; w * h];
            let want: Vec<bool> = b
                .iter()
                .map(|e| {
                    let (x, y, p) = (e.x as isize, e.y as isize, (same_polarity && e.p.is_on()) as usize);
                    let phase = (e.y as usize % 2) * 2 + e.x as usize % 2;
                    let n = offsets.by_phase[phase]
                        .iter()
                        .map(|&(dx, dy)| (x + dx, y + dy))
                        .filter(|&(nx, ny)| nx >= 0 && ny >= 0 && nx < w as isize && ny < h as isize)
                        .filter(|&(nx, ny)| {
                            let l = last[ny as usize * w + nx as usize][p];
                            l != i64::MIN && e.t - l <= 1500
                        })
                        .count();
                    last[e.y as usize * w + e.x as usize][p] = e.t;
                    n >= 2
                })
                .collect();
            assert!(want.iter().any(|&k| k) && want.iter().any(|&k| !k));
            assert_eq!(keep, want, "same polarity {same_polarity}");
        }
    }

    /// The band split must not change any decision: compare one band with as many as the pool
    /// makes, on random events over a sensor whose bands meet inside the neighbourhoods.
    #[test]
    fn any_number_of_bands_gives_the_same_decisions() {
        let cfa = Cfa::parse("RG/GB").unwrap();
        let (w, h) = (40u16, 64u16);
        let mut s = 7u64;
        let mut rand = |m: u64| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 33) % m
        };
        let b: EventBatch = (0..20_000)
            .map(|i| ev(i * 3, rand(w as u64) as u16, rand(h as u64) as u16))
            .collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut f = Activity::new(w as usize, h as usize, &cfa, settings(Neighbourhood::SameChannel, 2000));
                let mut keep = vec![true; b.len()];
                f.run(&b, &mut keep);
                keep
            })
        };
        let one = run(1);
        assert!(one.iter().any(|&k| k) && one.iter().any(|&k| !k));
        for t in [2, 3, 5] {
            assert_eq!(run(t), one, "{t} threads");
        }
    }
}
