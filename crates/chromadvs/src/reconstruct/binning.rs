//! Step 1 of the paper's naive method (Sec. III.A): events cut into bins, one output frame per bin.
//!
//! Frame times ([`TimeGrid`]): a regular grid of bins of t_b (`--bin-ms`), frame k at
//! T_k = round(T_0 + k · t_b) µs, each time rounded on its own so that a bin that is not a whole
//! number of µs (33.3666… ms for 29.97 frames/s) does not drift; or the times of a list
//! (`--frame-times FILE`, e.g. a truth `timestamps.txt`). Frame 0 is the initial frame and frame
//! k ≥ 1 holds every event with T_{k−1} < t ≤ T_k: the frame at T_k includes every event stamped
//! up to and including T_k, as a ground-truth frame at T_k does. Events at or before T_0 precede
//! the initial frame and are dropped. A regular grid without `--start` is aligned to absolute
//! multiples of t_b (frame 0 at the last multiple before the first event), so frames line up with
//! the ground-truth frames of a simulation whenever those lie on the grid (e.g. 2 ms bins and a
//! 1000 fps stimulus starting at 0 s).
//!
//! The [`Binner`] walks batches in time order and calls an [`EventConsumer`] with runs of events that
//! lie in one bin and at each bin end, so consumers keep only per-pixel state: memory does not grow
//! with the recording's length (a list of frame times is held whole: 8 bytes per frame).

use crate::error::{Error, Result};
use crate::event::EventBatch;
use std::ops::Range;
use std::sync::Arc;

/// Most frames a single gap between two consecutive events may produce before the run is refused
/// (a corrupt time stamp would otherwise write millions of identical frames).
pub const MAX_GAP_FRAMES: i64 = 10_000_000;

/// Frame times, µs.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeGrid {
    kind: Grid,
}

#[derive(Clone, Debug, PartialEq)]
enum Grid {
    /// T_k = offset_us + round((k0 + k) · bin_us).
    Regular { offset_us: i64, k0: i64, bin_us: f64 },
    /// Listed times, strictly increasing.
    List(Arc<[i64]>),
}

fn check_bin(bin_us: f64) -> Result<()> {
    if !(bin_us.is_finite() && bin_us >= 1.0) {
        return Err(Error::param(
            "--bin-ms",
            format!("{} ms (must be at least the 1 µs time resolution)", bin_us / 1000.0),
        ));
    }
    Ok(())
}

impl TimeGrid {
    /// A regular grid with frame 0 at `origin_us` and bins of `bin_us` (≥ 1 µs, need not be whole).
    pub fn new(origin_us: i64, bin_us: f64) -> Result<TimeGrid> {
        check_bin(bin_us)?;
        Ok(TimeGrid {
            kind: Grid::Regular {
                offset_us: origin_us,
                k0: 0,
                bin_us,
            },
        })
    }

    /// The regular grid of absolute multiples of `bin_us` (frame times round(j · t_b)) whose frame 0
    /// is the last multiple strictly before `t_us`, so that an event at `t_us` falls in frame 1. A
    /// simulation's frames (at multiples of its frame period from t = 0) then fall on the grid.
    pub fn aligned(t_us: i64, bin_us: f64) -> Result<TimeGrid> {
        check_bin(bin_us)?;
        let at = |j: i64| (j as f64 * bin_us).round() as i64;
        let mut k0 = (t_us as f64 / bin_us).ceil() as i64 - 1;
        while at(k0 + 1) < t_us {
            k0 += 1;
        }
        while at(k0) >= t_us {
            k0 -= 1;
        }
        Ok(TimeGrid {
            kind: Grid::Regular {
                offset_us: 0,
                k0,
                bin_us,
            },
        })
    }

    /// Frames at the given times, µs (at least one, strictly increasing): `--frame-times`.
    pub fn from_times(times_us: Vec<i64>, what: &str) -> Result<TimeGrid> {
        if times_us.is_empty() {
            return Err(Error::param(what, "lists no frame time"));
        }
        if let Some(w) = times_us.windows(2).find(|w| w[1] <= w[0]) {
            return Err(Error::param(
                what,
                format!(
                    "frame times {} s and {} s are not 1 µs apart or more (times must increase)",
                    w[0] as f64 * 1e-6,
                    w[1] as f64 * 1e-6
                ),
            ));
        }
        Ok(TimeGrid {
            kind: Grid::List(times_us.into()),
        })
    }

    /// Time of frame `k`, µs; `None` past the end of a list.
    pub fn time_us(&self, k: u64) -> Option<i64> {
        match &self.kind {
            Grid::Regular { offset_us, k0, bin_us } => {
                Some(offset_us + ((k0 + k as i64) as f64 * bin_us).round() as i64)
            }
            Grid::List(t) => t.get(k as usize).copied(),
        }
    }

    /// Time of frame 0 (the initial frame), µs.
    pub fn origin_us(&self) -> i64 {
        self.time_us(0).unwrap_or_default()
    }

    /// Time of frame `k`, s (past the end of a list: the last listed time).
    pub fn time_s(&self, k: u64) -> f64 {
        let t = match (&self.kind, self.time_us(k)) {
            (_, Some(t)) => t,
            (Grid::List(t), None) => t[t.len() - 1],
            (Grid::Regular { .. }, None) => unreachable!("a regular grid has every frame"),
        };
        t as f64 * 1e-6
    }

    /// The bin length, µs (of a list: the mean interval, 0 for a single time).
    pub fn bin_us(&self) -> f64 {
        match &self.kind {
            Grid::Regular { bin_us, .. } => *bin_us,
            Grid::List(t) if t.len() > 1 => (t[t.len() - 1] - t[0]) as f64 / (t.len() - 1) as f64,
            Grid::List(_) => 0.0,
        }
    }

    /// True for a list of frame times.
    pub fn is_list(&self) -> bool {
        matches!(self.kind, Grid::List(_))
    }
}

/// Receives the events of one bin at a time, then the end of the bin.
pub trait EventConsumer {
    /// Events `range` of `batch`, all in the current bin, in time order.
    fn events(&mut self, batch: &EventBatch, range: Range<usize>) -> Result<()>;

    /// Frame `index` at `t_us` is complete: every event with t ≤ `t_us` has been given.
    fn frame(&mut self, index: u64, t_us: i64) -> Result<()>;
}

/// Splits a time-ordered event stream at the bin boundaries of a [`TimeGrid`].
#[derive(Clone, Debug)]
pub struct Binner {
    grid: TimeGrid,
    /// Time of frame 0, µs.
    origin_us: i64,
    /// Index of the next frame to complete.
    next: u64,
    /// Its time (end of the current bin, inclusive), µs; `None` past the end of a list.
    end_us: Option<i64>,
    /// Stop after this time (inclusive), µs.
    stop_us: i64,
    /// Events given to the consumer.
    used: u64,
    /// Events dropped at or before the origin, after the stop time or after the last listed frame.
    dropped: u64,
    /// Events with a time before the previous event's (given to the current bin).
    out_of_order: u64,
    last_t: i64,
    started: bool,
    /// The current bin has received events.
    pending: bool,
}

impl Binner {
    /// A binner over `grid` that ignores events after `stop_us` (`i64::MAX`: never).
    pub fn new(grid: TimeGrid, stop_us: i64) -> Binner {
        Binner {
            origin_us: grid.origin_us(),
            end_us: grid.time_us(1),
            grid,
            next: 1,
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
    pub fn grid(&self) -> &TimeGrid {
        &self.grid
    }

    /// Emits frame 0 (the initial frame). Call once before the first batch.
    pub fn start(&mut self, consumer: &mut dyn EventConsumer) -> Result<()> {
        if !self.started {
            self.started = true;
            consumer.frame(0, self.origin_us)?;
        }
        Ok(())
    }

    /// Feeds one batch; completes every frame whose bin ends before the batch's last event.
    pub fn push(&mut self, batch: &EventBatch, consumer: &mut dyn EventConsumer) -> Result<()> {
        self.start(consumer)?;
        let t = &batch.t;
        let n = t.len();
        let mut i = 0;
        // Drop events at or before the origin (the initial frame already holds them).
        while i < n && t[i] <= self.origin_us {
            i += 1;
        }
        self.dropped += i as u64;
        while i < n {
            let end = match self.end_us {
                Some(e) if t[i] <= self.stop_us => e,
                _ => {
                    self.dropped += (n - i) as u64;
                    break;
                }
            };
            // End of the run of events in the current bin. An out-of-order event (t below the bin)
            // stays in the current bin rather than being lost.
            let rest = &t[i..n];
            let j = i + rest.partition_point(|&x| x <= end.min(self.stop_us));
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
            // t[i] > end of bin: complete frames up to the bin that holds t[i].
            let bin = self.grid.bin_us();
            if !self.grid.is_list() && (t[i] - end) as f64 / bin > MAX_GAP_FRAMES as f64 {
                return Err(Error::param(
                    "event times",
                    format!(
                        "a gap from {} s to {} s between events would make {:.0} empty frames; \
                         pass --start/--end to reconstruct a window, or a longer --bin-ms",
                        end as f64 * 1e-6,
                        t[i] as f64 * 1e-6,
                        (t[i] - end) as f64 / bin
                    ),
                ));
            }
            while self.end_us.is_some_and(|e| e < t[i]) {
                self.complete(consumer)?;
            }
        }
        Ok(())
    }

    fn complete(&mut self, consumer: &mut dyn EventConsumer) -> Result<()> {
        if let Some(end) = self.end_us {
            consumer.frame(self.next, end)?;
            self.pending = false;
            self.next += 1;
            self.end_us = self.grid.time_us(self.next);
        }
        Ok(())
    }

    /// Completes the bin holding the last event (if it had events) and every frame at or before
    /// `until_us` (`None`: no more), or of a list every frame left.
    pub fn finish(&mut self, until_us: Option<i64>, consumer: &mut dyn EventConsumer) -> Result<()> {
        self.start(consumer)?;
        if self.pending {
            self.complete(consumer)?;
        }
        let until = if self.grid.is_list() { Some(i64::MAX) } else { until_us };
        if let Some(u) = until {
            while self.end_us.is_some_and(|e| e <= u) {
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

    /// Events dropped (at or before the initial frame, after the stop time or the last listed
    /// frame).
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
                assert!(self.unordered || t <= t_us, "event {t} given before frame at {t_us}");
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
    fn frame_k_holds_every_event_up_to_and_including_its_time() {
        // First event at 2500: frame 0 at 2000, the last multiple of the bin before it.
        let g = TimeGrid::aligned(2500, 2000.0).unwrap();
        assert_eq!(g.origin_us(), 2000);
        let mut b = Binner::new(g, i64::MAX);
        let mut log = Log::default();
        // 1999 and 2000 precede or coincide with the initial frame; 4000 is exactly T_1 and
        // belongs to frame 1, as the ground-truth frame at T_1 already includes it.
        b.push(&batch(&[1999, 2000, 2001, 3999]), &mut log).unwrap();
        b.push(&batch(&[4000, 4001, 8000, 9000]), &mut log).unwrap();
        b.finish(None, &mut log).unwrap();
        let want: Vec<(u64, i64, Vec<i64>)> = vec![
            (0, 2000, vec![]),
            (1, 4000, vec![2001, 3999, 4000]),
            (2, 6000, vec![4001]),
            (3, 8000, vec![8000]),
            (4, 10000, vec![9000]),
        ];
        assert_eq!(log.frames, want);
        assert_eq!(b.events_dropped(), 2);
        assert_eq!(b.events_used(), 6);
    }

    #[test]
    fn an_event_on_a_grid_time_starts_the_grid_before_it() {
        // A first event exactly on a multiple of the bin belongs to frame 1 at that time.
        let g = TimeGrid::aligned(4000, 2000.0).unwrap();
        assert_eq!(g.origin_us(), 2000);
        let mut b = Binner::new(g, i64::MAX);
        let mut log = Log::default();
        b.push(&batch(&[4000]), &mut log).unwrap();
        b.finish(None, &mut log).unwrap();
        assert_eq!(log.frames, vec![(0, 2000, vec![]), (1, 4000, vec![4000])]);
    }

    #[test]
    fn the_last_event_on_a_frame_time_makes_no_extra_frame() {
        // Events end exactly at T_2: the last frame is frame 2, not an empty frame 3 after it.
        let mut b = Binner::new(TimeGrid::new(0, 10.0).unwrap(), i64::MAX);
        let mut log = Log::default();
        b.push(&batch(&[5, 10, 20]), &mut log).unwrap();
        b.finish(None, &mut log).unwrap();
        let times: Vec<i64> = log.frames.iter().map(|f| f.1).collect();
        assert_eq!(times, [0, 10, 20]);
    }

    #[test]
    fn fractional_bins_do_not_drift() {
        // 29.97 frames/s: 33 366.67 µs bins. Each frame time is rounded on its own, so after 100 s
        // the grid is still within 0.5 µs of k · 1001/30 ms (rounding the bin to 33 367 µs would
        // have drifted by 1 ms).
        let bin = 1e6 * 1001.0 / 30000.0;
        let g = TimeGrid::new(0, bin).unwrap();
        for k in [1u64, 2, 3, 1000, 2997, 100_000] {
            let exact = k as f64 * 1001.0 / 30.0 * 1e3;
            assert!((g.time_us(k).unwrap() as f64 - exact).abs() <= 0.5, "frame {k}");
        }
        let a = TimeGrid::aligned(5_000_000, bin).unwrap();
        let k = a.origin_us();
        assert!(k < 5_000_000 && a.time_us(1).unwrap() >= 5_000_000, "{k}");
        // The aligned grid lies on the absolute multiples round(j · t_b).
        let j = (k as f64 / bin).round();
        assert_eq!(k, (j * bin).round() as i64);
    }

    #[test]
    fn listed_frame_times_bin_the_events_between_them() {
        let g = TimeGrid::from_times(vec![100, 250, 400], "--frame-times").unwrap();
        let mut b = Binner::new(g, i64::MAX);
        let mut log = Log::default();
        b.push(&batch(&[50, 100, 101, 250, 251, 399, 400, 401, 900]), &mut log)
            .unwrap();
        b.finish(None, &mut log).unwrap();
        let want: Vec<(u64, i64, Vec<i64>)> = vec![
            (0, 100, vec![]),
            (1, 250, vec![101, 250]),
            (2, 400, vec![251, 399, 400]),
        ];
        assert_eq!(log.frames, want);
        // 50 and 100 before or at the first frame, 401 and 900 after the last.
        assert_eq!(b.events_dropped(), 4);
        // Every listed frame is written, even when the events stop early.
        let g = TimeGrid::from_times(vec![0, 10, 20, 30], "f").unwrap();
        let mut b = Binner::new(g, i64::MAX);
        let mut log = Log::default();
        b.push(&batch(&[5]), &mut log).unwrap();
        b.finish(None, &mut log).unwrap();
        assert_eq!(log.frames.len(), 4);
        assert!(TimeGrid::from_times(vec![], "f").is_err());
        assert!(TimeGrid::from_times(vec![5, 5], "f").is_err());
    }

    #[test]
    fn finish_extends_to_the_end_time_and_stop_drops() {
        let mut b = Binner::new(TimeGrid::new(0, 10.0).unwrap(), 25);
        let mut log = Log::default();
        b.push(&batch(&[5, 24, 25, 26, 30]), &mut log).unwrap();
        b.finish(Some(40), &mut log).unwrap();
        let times: Vec<i64> = log.frames.iter().map(|f| f.1).collect();
        assert_eq!(times, [0, 10, 20, 30, 40]);
        // --end is inclusive: 25 is used, 26 and 30 are dropped.
        assert_eq!(b.events_dropped(), 2);
    }

    #[test]
    fn huge_gaps_are_refused() {
        let mut b = Binner::new(TimeGrid::new(0, 1.0).unwrap(), i64::MAX);
        let mut log = Log::default();
        let e = b.push(&batch(&[0, 1 << 40]), &mut log).unwrap_err().to_string();
        assert!(e.contains("--start"), "{e}");
    }

    #[test]
    fn out_of_order_events_are_kept_and_counted() {
        let mut b = Binner::new(TimeGrid::new(0, 10.0).unwrap(), i64::MAX);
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
        assert!(TimeGrid::new(0, 0.0).is_err());
        assert!(TimeGrid::new(0, 0.5).is_err());
        assert!(TimeGrid::aligned(0, f64::NAN).is_err());
    }
}
