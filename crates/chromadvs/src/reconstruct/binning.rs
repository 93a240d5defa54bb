//! Step 1 of the paper's naive method (Sec. III.A): events cut into bins of regular duration t_b, one
//! output frame per bin.
//!
//! Time grid: frame k is at T_k = origin + k · t_b (µs); frame 0 is the initial frame and frame k ≥ 1
//! holds every event with T_{k−1} ≤ t < T_k (half-open bins, so frame 0 is exactly the initial frame
//! and an event stamped exactly T_k belongs to frame k + 1). Events before the origin precede the
//! initial frame and are dropped. Because the grid has a fixed origin, frames line up with the
//! ground-truth frames of a simulation whenever those lie on the grid (e.g. 2 ms bins and a 1000 fps
//! stimulus starting at 0 s).
//!
//! The [`Binner`] walks batches in time order and calls an [`EventConsumer`] with runs of events that
//! lie in one bin and at each bin end, so consumers keep only per-pixel state: memory does not grow
//! with the recording's length.

use crate::error::{Error, Result};
use crate::event::EventBatch;
use std::ops::Range;

/// Most frames a single gap between two consecutive events may produce before the run is refused
/// (a corrupt time stamp would otherwise write millions of identical frames).
pub const MAX_GAP_FRAMES: i64 = 10_000_000;

/// Frame times: frame k at `origin_us + k · bin_us`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TimeGrid {
    /// Time of frame 0 (the initial frame), µs.
    pub origin_us: i64,
    /// Bin length t_b, µs (> 0).
    pub bin_us: i64,
}

impl TimeGrid {
    /// A grid; `bin_us` must be positive.
    pub fn new(origin_us: i64, bin_us: i64) -> Result<TimeGrid> {
        if bin_us <= 0 {
            return Err(Error::param(
                "--bin-ms",
                format!("{} ms (must be > 0)", bin_us as f64 / 1000.0),
            ));
        }
        Ok(TimeGrid { origin_us, bin_us })
    }

    /// The grid aligned to absolute multiples of the bin length whose first frame is at or before
    /// `t_us`: frame 0 at floor(t / t_b) · t_b. A simulation's frames (at multiples of its frame
    /// period from t = 0) then fall on the grid.
    pub fn aligned(t_us: i64, bin_us: i64) -> Result<TimeGrid> {
        let g = TimeGrid::new(0, bin_us)?;
        Ok(TimeGrid {
            origin_us: t_us.div_euclid(bin_us) * bin_us,
            ..g
        })
    }

    /// Time of frame `k`, µs.
    pub fn time_us(&self, k: u64) -> i64 {
        self.origin_us + k as i64 * self.bin_us
    }

    /// Time of frame `k`, s.
    pub fn time_s(&self, k: u64) -> f64 {
        self.time_us(k) as f64 * 1e-6
    }
}

/// Receives the events of one bin at a time, then the end of the bin.
pub trait EventConsumer {
    /// Events `range` of `batch`, all in the current bin, in time order.
    fn events(&mut self, batch: &EventBatch, range: Range<usize>) -> Result<()>;

    /// Frame `index` at `t_us` is complete: every event with t < `t_us` has been given.
    fn frame(&mut self, index: u64, t_us: i64) -> Result<()>;
}

/// Splits a time-ordered event stream at the bin boundaries of a [`TimeGrid`].
#[derive(Clone, Debug)]
pub struct Binner {
    grid: TimeGrid,
    /// Index of the next frame to complete.
    next: u64,
    /// Its time (end of the current bin), µs.
    end_us: i64,
    /// Stop at this time (exclusive), µs.
    stop_us: i64,
    /// Events given to the consumer.
    used: u64,
    /// Events dropped before the origin or at/after the stop time.
    dropped: u64,
    /// Events with a time before the previous event's (given to the current bin).
    out_of_order: u64,
    last_t: i64,
    started: bool,
    /// The current bin has received events.
    pending: bool,
}

impl Binner {
    /// A binner over `grid` that ignores events at or after `stop_us` (`i64::MAX`: never).
    pub fn new(grid: TimeGrid, stop_us: i64) -> Binner {
        Binner {
            grid,
            next: 1,
            end_us: grid.time_us(1),
            stop_us,
            used: 0,
            dropped: 0,
            out_of_order: 0,
            last_t: i64::MIN,
            started: false,
            pending: false,
        }
    }

    /// The grid.
    pub fn grid(&self) -> TimeGrid {
        self.grid
    }

    /// Emits frame 0 (the initial frame). Call once before the first batch.
    pub fn start(&mut self, consumer: &mut dyn EventConsumer) -> Result<()> {
        if !self.started {
            self.started = true;
            consumer.frame(0, self.grid.origin_us)?;
        }
        Ok(())
    }

    /// Feeds one batch; completes every frame whose bin ends at or before the batch's last event.
    pub fn push(&mut self, batch: &EventBatch, consumer: &mut dyn EventConsumer) -> Result<()> {
        self.start(consumer)?;
        let t = &batch.t;
        let n = t.len();
        let mut i = 0;
        // Drop events before the origin (they precede the initial frame).
        while i < n && t[i] < self.grid.origin_us {
            i += 1;
        }
        self.dropped += i as u64;
        while i < n {
            if t[i] >= self.stop_us {
                self.dropped += (n - i) as u64;
                break;
            }
            // End of the run of events in the current bin. An out-of-order event (t below the bin)
            // stays in the current bin rather than being lost.
            let rest = &t[i..n];
            let j = i + rest.partition_point(|&x| x < self.end_us.min(self.stop_us));
            if j > i {
                let mut prev = self.last_t;
                for &x in &t[i..j] {
                    self.out_of_order += (x < prev) as u64;
                    prev = x;
                }
                consumer.events(batch, i..j)?;
                self.pending = true;
                self.used += (j - i) as u64;
                self.last_t = t[j - 1];
                i = j;
                continue;
            }
            // t[i] ≥ end of bin: complete frames up to the bin that holds t[i].
            let gap = (t[i] - self.end_us) / self.grid.bin_us;
            if gap > MAX_GAP_FRAMES {
                return Err(Error::param(
                    "event times",
                    format!(
                        "a gap from {} s to {} s between events would make {gap} empty frames; \
                         pass --start/--end to reconstruct a window, or a longer --bin-ms",
                        self.end_us as f64 * 1e-6,
                        t[i] as f64 * 1e-6
                    ),
                ));
            }
            while self.end_us <= t[i] {
                self.complete(consumer)?;
            }
        }
        Ok(())
    }

    fn complete(&mut self, consumer: &mut dyn EventConsumer) -> Result<()> {
        consumer.frame(self.next, self.end_us)?;
        self.pending = false;
        self.next += 1;
        self.end_us = self.grid.time_us(self.next);
        Ok(())
    }

    /// Completes the bin holding the last event (if it had events) and every bin up to `until_us`
    /// (exclusive of bins ending after it; `None`: no more).
    pub fn finish(&mut self, until_us: Option<i64>, consumer: &mut dyn EventConsumer) -> Result<()> {
        self.start(consumer)?;
        if self.pending {
            self.complete(consumer)?;
        }
        if let Some(u) = until_us {
            while self.end_us <= u {
                self.complete(consumer)?;
            }
        }
        Ok(())
    }

    /// Frames completed so far (including frame 0).
    pub fn frames(&self) -> u64 {
        self.next
    }

    /// Events given to the consumer.
    pub fn events_used(&self) -> u64 {
        self.used
    }

    /// Events dropped (before the initial frame or after the stop time).
    pub fn events_dropped(&self) -> u64 {
        self.dropped
    }

    /// Events whose time went backwards (kept in the bin being filled).
    pub fn events_out_of_order(&self) -> u64 {
        self.out_of_order
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, Polarity};

    #[derive(Default)]
    struct Log {
        frames: Vec<(u64, i64, Vec<i64>)>,
        pending: Vec<i64>,
        /// Out-of-order input makes no ordering promise: skip the check.
        unordered: bool,
    }

    impl EventConsumer for Log {
        fn events(&mut self, b: &EventBatch, r: Range<usize>) -> Result<()> {
            self.pending.extend_from_slice(&b.t[r]);
            Ok(())
        }
        fn frame(&mut self, index: u64, t_us: i64) -> Result<()> {
            for &t in &self.pending {
                assert!(self.unordered || t < t_us, "event {t} given before frame at {t_us}");
            }
            self.frames.push((index, t_us, std::mem::take(&mut self.pending)));
            Ok(())
        }
    }

    fn batch(ts: &[i64]) -> EventBatch {
        ts.iter()
            .map(|&t| Event {
                t,
                x: 0,
                y: 0,
                p: Polarity::On,
            })
            .collect()
    }

    #[test]
    fn half_open_bins_on_a_fixed_grid() {
        let g = TimeGrid::aligned(2500, 2000).unwrap();
        assert_eq!(g.origin_us, 2000);
        let mut b = Binner::new(g, i64::MAX);
        let mut log = Log::default();
        // 1999 precedes the initial frame; 4000 is exactly T_1 and belongs to frame 2.
        b.push(&batch(&[1999, 2000, 3999]), &mut log).unwrap();
        b.push(&batch(&[4000, 9000]), &mut log).unwrap();
        b.finish(None, &mut log).unwrap();
        let want: Vec<(u64, i64, Vec<i64>)> = vec![
            (0, 2000, vec![]),
            (1, 4000, vec![2000, 3999]),
            (2, 6000, vec![4000]),
            (3, 8000, vec![]),
            (4, 10000, vec![9000]),
        ];
        assert_eq!(log.frames, want);
        assert_eq!(b.events_dropped(), 1);
        assert_eq!(b.events_used(), 4);
    }

    #[test]
    fn finish_extends_to_the_end_time_and_stop_drops() {
        let mut b = Binner::new(TimeGrid::new(0, 10).unwrap(), 25);
        let mut log = Log::default();
        b.push(&batch(&[5, 24, 25, 30]), &mut log).unwrap();
        b.finish(Some(40), &mut log).unwrap();
        let times: Vec<i64> = log.frames.iter().map(|f| f.1).collect();
        assert_eq!(times, [0, 10, 20, 30, 40]);
        assert_eq!(b.events_dropped(), 2);
    }

    #[test]
    fn huge_gaps_are_refused() {
        let mut b = Binner::new(TimeGrid::new(0, 1).unwrap(), i64::MAX);
        let mut log = Log::default();
        let e = b.push(&batch(&[0, 1 << 40]), &mut log).unwrap_err().to_string();
        assert!(e.contains("--start"), "{e}");
    }

    #[test]
    fn out_of_order_events_are_kept_and_counted() {
        let mut b = Binner::new(TimeGrid::new(0, 10).unwrap(), i64::MAX);
        let mut log = Log {
            unordered: true,
            ..Log::default()
        };
        b.push(&batch(&[12, 3, 14]), &mut log).unwrap();
        b.finish(None, &mut log).unwrap();
        assert_eq!(b.events_used(), 3);
        assert_eq!(b.events_out_of_order(), 1);
    }

    #[test]
    fn zero_bin_is_a_parameter_error() {
        assert!(TimeGrid::new(0, 0).is_err());
    }
}
