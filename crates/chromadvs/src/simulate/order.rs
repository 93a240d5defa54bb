//! Ordering one interval's events: packing them into sortable keys, a parallel stable counting sort
//! by time that decodes straight into the output batch, and the hold-back of events at a frame
//! boundary so that equal times stay in (y, x) order across intervals.

use super::kernel::BandBuffers;
use crate::event::EventBatch;
use rayon::prelude::*;

/// Packs an event of one interval into a u64 whose order is (t, y, x, polarity, label):
/// time since the interval's base in the high bits, then y, x, the polarity bit and the event's
/// [`crate::io::labels::EventLabel`] in the two lowest bits (which never decide the order of two
/// different events: equal keys above them are the same event).
#[derive(Clone, Copy, Debug)]
pub(super) struct KeyCodec {
    xbits: u32,
    ybits: u32,
    /// Bits below the time field.
    pub shift: u32,
}

/// Bits of the label field.
const LABEL_BITS: u32 = 2;

impl KeyCodec {
    pub fn new(width: usize, height: usize) -> KeyCodec {
        let bits = |n: usize| 64 - (n.saturating_sub(1) as u64).leading_zeros();
        let (xbits, ybits) = (bits(width), bits(height));
        KeyCodec {
            xbits,
            ybits,
            shift: xbits + ybits + 1 + LABEL_BITS,
        }
    }

    /// A signal event's key.
    #[inline(always)]
    pub fn encode(&self, rel_us: u64, x: usize, y: usize, on: bool) -> u64 {
        self.encode_labelled(rel_us, x, y, on, 0)
    }

    /// The key of an event with `label` (an [`crate::io::labels::EventLabel`] value).
    #[inline(always)]
    pub fn encode_labelled(&self, rel_us: u64, x: usize, y: usize, on: bool, label: u8) -> u64 {
        (rel_us << self.shift)
            | ((y as u64) << (self.xbits + 1 + LABEL_BITS))
            | ((x as u64) << (1 + LABEL_BITS))
            | ((on as u64) << LABEL_BITS)
            | (label as u64 & 3)
    }

    #[inline(always)]
    pub fn time(&self, k: u64) -> u64 {
        k >> self.shift
    }

    /// The (y, x, polarity, label) part of a key, still in sort order.
    #[inline(always)]
    pub fn place(&self, k: u64) -> u64 {
        k & ((1u64 << self.shift) - 1)
    }

    /// The (y, x) part of a place: what orders events of the same µs.
    #[inline(always)]
    pub fn pixel_of(&self, place: u64) -> u64 {
        place >> (1 + LABEL_BITS)
    }

    /// The (y, x, polarity) part of a place, in sort order.
    #[inline(always)]
    pub fn unlabelled(&self, place: u64) -> u64 {
        place >> LABEL_BITS
    }

    #[inline(always)]
    pub fn unplace(&self, place: u64) -> (usize, usize, bool) {
        let on = (place >> LABEL_BITS) & 1 == 1;
        let x = ((place >> (1 + LABEL_BITS)) & ((1u64 << self.xbits) - 1)) as usize;
        let y = ((place >> (self.xbits + 1 + LABEL_BITS)) & ((1u64 << self.ybits) - 1)) as usize;
        (x, y, on)
    }

    /// The label of a place.
    #[inline(always)]
    pub fn label(&self, place: u64) -> u8 {
        (place & 3) as u8
    }
}

/// The labels of the events of an output batch from index `start` on: `v[i]` belongs to event
/// `start + i`.
pub(super) struct LabelsFrom<'a> {
    pub v: &'a mut Vec<u8>,
    pub start: usize,
}

/// Orders the events of each interval by time, reusing its buffers between intervals.
#[derive(Debug, Default)]
pub(super) struct Orderer {
    /// Per task: events per µs of the task's time range, then each µs's first output index.
    hist: Vec<Vec<u32>>,
}

impl Orderer {
    /// Orders the events of one interval, filed per band by coarse time slice (slice j holds
    /// relative times j·2^shift .. (j + 1)·2^shift − 1) with times relative to `base_us`, into
    /// `out[at..]` (which this sizes) by (t, y, x). The slices are shared out among the tasks in
    /// runs of about equal event counts; each task counts its events per µs and scatters them,
    /// decoded, into its own disjoint part of `out`, reading the bands in order, so events of the
    /// same µs keep their (y, x) order. The result is identical for any number of tasks. `labels`,
    /// when recorded, are written in step with the events.
    #[allow(clippy::too_many_arguments)]
    pub fn order_into(
        &mut self,
        bands: &[BandBuffers],
        key: KeyCodec,
        base_us: i64,
        shift: u32,
        out: &mut EventBatch,
        at: usize,
        mut labels: Option<LabelsFrom<'_>>,
    ) {
        let n_slices = bands.first().map_or(0, |b| b.slices.len());
        let per_slice: Vec<usize> = (0..n_slices)
            .map(|s| bands.iter().map(|b| b.slices[s].len()).sum())
            .collect();
        let n: usize = per_slice.iter().sum();
        let n_tasks = if n < 4096 {
            1
        } else {
            (4 * rayon::current_num_threads()).clamp(1, 32).min(n_slices)
        };
        // Runs of slices [first, end) with about n / n_tasks events each.
        let mut runs = Vec::with_capacity(n_tasks);
        let (mut first, mut acc) = (0, 0);
        for (s, &c) in per_slice.iter().enumerate() {
            acc += c;
            let done = runs.len() + 1;
            if done < n_tasks && acc * n_tasks >= done * n {
                runs.push((first, s + 1));
                first = s + 1;
            }
        }
        runs.push((first, n_slices));
        out.t.resize(at + n, 0);
        out.x.resize(at + n, 0);
        out.y.resize(at + n, 0);
        out.p.resize(at + n, false);
        // Split `out[at..]` (and its labels) into one disjoint part per run.
        let mut parts = Vec::with_capacity(runs.len());
        {
            let (mut t, mut x, mut y, mut p) = (&mut out.t[at..], &mut out.x[at..], &mut out.y[at..], &mut out.p[at..]);
            let mut l: Option<&mut [u8]> = labels.as_mut().map(|l| {
                l.v.resize(at + n - l.start, 0);
                &mut l.v[at - l.start..]
            });
            for &(a, b) in &runs {
                let m: usize = per_slice[a..b].iter().sum();
                let (t0, t1) = std::mem::take(&mut t).split_at_mut(m);
                let (x0, x1) = std::mem::take(&mut x).split_at_mut(m);
                let (y0, y1) = std::mem::take(&mut y).split_at_mut(m);
                let (p0, p1) = std::mem::take(&mut p).split_at_mut(m);
                let (l0, l1) = match l.take() {
                    Some(v) => {
                        let (a, b) = v.split_at_mut(m);
                        (Some(a), Some(b))
                    }
                    None => (None, None),
                };
                parts.push(((a, b), (t0, x0, y0, p0, l0)));
                (t, x, y, p, l) = (t1, x1, y1, p1, l1);
            }
        }
        self.hist.resize_with(runs.len(), Vec::new);
        parts
            .into_par_iter()
            .zip(self.hist.par_iter_mut())
            .for_each(|(((a, b), (t, x, y, p, mut l)), hist)| {
                let lo = (a as u64) << shift;
                hist.clear();
                hist.resize((b - a) << shift, 0);
                for_each_key(bands, a..b, |k| hist[(key.time(k) - lo) as usize] += 1);
                let mut sum = 0u32;
                for c in hist.iter_mut() {
                    let n = *c;
                    *c = sum;
                    sum += n;
                }
                for_each_key(bands, a..b, |k| {
                    let slot = &mut hist[(key.time(k) - lo) as usize];
                    let i = *slot as usize;
                    *slot += 1;
                    let (ex, ey, on) = key.unplace(key.place(k));
                    t[i] = base_us + key.time(k) as i64;
                    x[i] = ex as u16;
                    y[i] = ey as u16;
                    p[i] = on;
                    if let Some(l) = l.as_deref_mut() {
                        l[i] = key.label(k);
                    }
                });
            });
    }
}

/// Calls `f` with every key of the slices `range` of every band, band by band and slice by slice,
/// so that keys of the same µs come in (y, x) order.
#[inline(always)]
fn for_each_key(bands: &[BandBuffers], range: std::ops::Range<usize>, mut f: impl FnMut(u64)) {
    for band in bands {
        for slice in &band.slices[range.clone()] {
            for &k in slice {
                f(k);
            }
        }
    }
}

/// Events exactly at an interval's last microsecond may tie with the next interval's first ones.
/// They are held back and merged with the next interval's first events, so equal times are ordered
/// by (y, x) across frame boundaries.
#[derive(Debug)]
pub(super) struct BoundaryHold {
    /// Held-back events as (t, place).
    pending: Vec<(i64, u64)>,
    /// Rounded time of the last frame, µs.
    prev_end_us: i64,
}

impl BoundaryHold {
    pub fn new() -> BoundaryHold {
        BoundaryHold {
            pending: Vec::new(),
            prev_end_us: i64::MIN,
        }
    }

    /// Number of events held back.
    pub fn held(&self) -> usize {
        self.pending.len()
    }

    /// `out[start..start + held()]` is room left for the held events and `out[start + held()..]`
    /// holds this interval's ordered events, ending at `end_us`: merges the held events into the
    /// front, then holds back (and removes from `out`) the events at `end_us`. `labels`, when
    /// given, starts at `start` and is kept in step.
    pub fn settle(
        &mut self,
        out: &mut EventBatch,
        start: usize,
        end_us: i64,
        key: KeyCodec,
        mut labels: Option<LabelsFrom<'_>>,
    ) {
        let label = |l: &Option<LabelsFrom<'_>>, i: usize| l.as_ref().map_or(0, |l| l.v[i - l.start]);
        let place = |b: &EventBatch, l: &Option<LabelsFrom<'_>>, i: usize| {
            key.place(key.encode_labelled(0, b.x[i] as usize, b.y[i] as usize, b.p[i], label(l, i)))
        };
        let new = start + self.pending.len();
        let front = new + out.t[new..].partition_point(|&t| t <= self.prev_end_us);
        // Both runs are in (y, x) order with each pixel's events in time order: merge them, the
        // held-back (earlier) events first where a pixel has events in both.
        // Usually no new event ties with the held ones, and `fresh` is empty (no allocation).
        let fresh: Vec<(i64, u64)> = (new..front).map(|i| (out.t[i], place(out, &labels, i))).collect();
        write_merged(out, labels.as_mut(), start, &self.pending, &fresh, key);
        let cut = if end_us <= self.prev_end_us {
            start // an interval shorter than a microsecond: everything is still at the boundary
        } else {
            front + out.t[front..].partition_point(|&t| t < end_us)
        };
        self.pending.clear();
        self.pending
            .extend((cut..out.len()).map(|i| (out.t[i], place(out, &labels, i))));
        out.t.truncate(cut);
        out.x.truncate(cut);
        out.y.truncate(cut);
        out.p.truncate(cut);
        if let Some(l) = labels {
            l.v.truncate(cut - l.start);
        }
        self.prev_end_us = end_us;
    }

    /// Appends the held events to `out` (after the last frame), and their labels to `labels`.
    pub fn flush(&mut self, out: &mut EventBatch, labels: Option<&mut Vec<u8>>, key: KeyCodec) {
        let pending = std::mem::take(&mut self.pending);
        if let Some(l) = labels {
            l.extend(pending.iter().map(|&(_, place)| key.label(place)));
        }
        for (t, place) in pending {
            let (x, y, on) = key.unplace(place);
            out.t.push(t);
            out.x.push(x as u16);
            out.y.push(y as u16);
            out.p.push(on);
        }
    }
}

/// Overwrites `out` (and `labels`) from index `at` with the stable merge of two runs of
/// (t, place) events sorted by (t, y, x), `a`'s event first where two tie.
fn write_merged(
    out: &mut EventBatch,
    mut labels: Option<&mut LabelsFrom<'_>>,
    at: usize,
    a: &[(i64, u64)],
    b: &[(i64, u64)],
    key: KeyCodec,
) {
    let order = |e: &(i64, u64)| (e.0, key.pixel_of(e.1));
    let (mut i, mut j) = (0, 0);
    for slot in at..at + a.len() + b.len() {
        let from_b = j < b.len() && (i == a.len() || order(&b[j]) < order(&a[i]));
        let (t, place) = if from_b {
            j += 1;
            b[j - 1]
        } else {
            i += 1;
            a[i - 1]
        };
        let (x, y, on) = key.unplace(place);
        out.t[slot] = t;
        out.x[slot] = x as u16;
        out.y[slot] = y as u16;
        out.p[slot] = on;
        if let Some(l) = labels.as_deref_mut() {
            l.v[slot - l.start] = key.label(place);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{BoundaryHold, KeyCodec};
    use crate::event::EventBatch;

    fn push(out: &mut EventBatch, t: i64, x: u16, y: u16, on: bool) {
        out.t.push(t);
        out.x.push(x);
        out.y.push(y);
        out.p.push(on);
    }

    fn events(out: &EventBatch) -> Vec<(i64, u16, u16, bool)> {
        (0..out.len())
            .map(|i| (out.t[i], out.x[i], out.y[i], out.p[i]))
            .collect()
    }

    #[test]
    fn events_at_a_frame_boundary_merge_in_pixel_order_held_ones_first() {
        // The stream must be ordered by (t, y, x) across intervals; where one pixel has an event at
        // the boundary microsecond in both intervals, the earlier interval's comes first.
        let key = KeyCodec::new(8, 4);
        let mut hold = BoundaryHold::new();
        let mut out = EventBatch::default();
        // Interval 1 ends at 10 µs: its two events at 10 are held back.
        push(&mut out, 5, 3, 3, true);
        push(&mut out, 10, 2, 0, true);
        push(&mut out, 10, 5, 1, true);
        hold.settle(&mut out, 0, 10, key, None);
        assert_eq!(events(&out), vec![(5, 3, 3, true)]);
        assert_eq!(hold.held(), 2);
        // Interval 2: room for the held events, then its own ordered events.
        let start = out.len();
        push(&mut out, 0, 0, 0, false);
        push(&mut out, 0, 0, 0, false);
        push(&mut out, 10, 0, 1, true);
        push(&mut out, 10, 5, 1, false);
        push(&mut out, 12, 1, 1, true);
        hold.settle(&mut out, start, 20, key, None);
        hold.flush(&mut out, None, key);
        assert_eq!(
            events(&out),
            vec![
                (5, 3, 3, true),
                (10, 2, 0, true),
                (10, 0, 1, true),
                (10, 5, 1, true),
                (10, 5, 1, false),
                (12, 1, 1, true),
            ]
        );
    }
}
