//! Events and batches of events: the currency between the simulator, formats and reconstruction; and
//! [`ApsFrame`], the intensity frames some formats carry beside the events.
//!
//! Time is in microseconds (`i64`) everywhere in memory. Coordinates have their origin at the top-left
//! pixel, x to the right, y down.

/// Polarity of a DVS event: ON (brightness went up by a threshold) or OFF (down).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Polarity {
    /// Brightness fell by a threshold (stored as 0).
    Off = 0,
    /// Brightness rose by a threshold (stored as 1).
    On = 1,
}

impl Polarity {
    /// From the file convention 1 = ON, 0 = OFF.
    pub fn from_bit(bit: bool) -> Self {
        if bit {
            Polarity::On
        } else {
            Polarity::Off
        }
    }

    /// True for ON.
    pub fn is_on(self) -> bool {
        self == Polarity::On
    }
}

/// One event: time (µs), pixel (x, y) and polarity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Event {
    /// Time in microseconds.
    pub t: i64,
    /// Column, 0 at the left.
    pub x: u16,
    /// Row, 0 at the top.
    pub y: u16,
    /// ON or OFF.
    pub p: Polarity,
}

/// A time-ordered run of events stored as a struct of arrays, so stages work over slices.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct EventBatch {
    /// Times in microseconds, non-decreasing within a batch and across consecutive batches.
    pub t: Vec<i64>,
    /// Columns.
    pub x: Vec<u16>,
    /// Rows.
    pub y: Vec<u16>,
    /// Polarities: `true` = ON.
    pub p: Vec<bool>,
}

impl EventBatch {
    /// An empty batch with room for `n` events.
    pub fn with_capacity(n: usize) -> Self {
        EventBatch {
            t: Vec::with_capacity(n),
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            p: Vec::with_capacity(n),
        }
    }

    /// Number of events.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when the batch holds no event.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Appends one event.
    pub fn push(&mut self, e: Event) {
        self.t.push(e.t);
        self.x.push(e.x);
        self.y.push(e.y);
        self.p.push(e.p.is_on());
    }

    /// Removes all events, keeping the allocation.
    pub fn clear(&mut self) {
        self.t.clear();
        self.x.clear();
        self.y.clear();
        self.p.clear();
    }

    /// Events `range` of this batch, as a new batch.
    pub fn slice(&self, range: std::ops::Range<usize>) -> EventBatch {
        let mut b = EventBatch::with_capacity(range.len());
        b.extend_from(self, range);
        b
    }

    /// Appends events `range` of `other`.
    pub fn extend_from(&mut self, other: &EventBatch, range: std::ops::Range<usize>) {
        self.t.extend_from_slice(&other.t[range.clone()]);
        self.x.extend_from_slice(&other.x[range.clone()]);
        self.y.extend_from_slice(&other.y[range.clone()]);
        self.p.extend_from_slice(&other.p[range]);
    }

    /// Appends the events of `other` whose `keep` entry is true, in order.
    pub fn extend_kept(&mut self, other: &EventBatch, keep: &[bool]) {
        // Branchless compaction: every event is written at the next free place, which advances
        // only past a kept one.
        fn pick<T: Copy + Default>(out: &mut Vec<T>, src: &[T], keep: &[bool]) {
            let start = out.len();
            out.resize(start + src.len().min(keep.len()), T::default());
            let mut j = start;
            for (&v, &k) in src.iter().zip(keep) {
                out[j] = v;
                j += k as usize;
            }
            out.truncate(j);
        }
        pick(&mut self.t, &other.t, keep);
        pick(&mut self.x, &other.x, keep);
        pick(&mut self.y, &other.y, keep);
        pick(&mut self.p, &other.p, keep);
    }

    /// The `i`-th event.
    pub fn get(&self, i: usize) -> Event {
        Event {
            t: self.t[i],
            x: self.x[i],
            y: self.y[i],
            p: Polarity::from_bit(self.p[i]),
        }
    }

    /// Iterates over the events in order.
    pub fn iter(&self) -> impl Iterator<Item = Event> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }
}

impl FromIterator<Event> for EventBatch {
    fn from_iter<I: IntoIterator<Item = Event>>(iter: I) -> Self {
        let mut b = EventBatch::default();
        for e in iter {
            b.push(e);
        }
        b
    }
}

/// One APS frame: raw mosaic values (one per pixel, the pixel's own CFA channel), row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct ApsFrame {
    /// Exposure start, µs.
    pub t_start_us: i64,
    /// Exposure end, µs.
    pub t_end_us: i64,
    /// Frame number, from 0.
    pub index: u64,
    /// ADC bits of the values.
    pub bits: u32,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Digital numbers, 0..2^bits − 1.
    pub values: Vec<u16>,
}

/// A batch of `(t µs, x, y, polarity)` events, for unit tests (here and in `chromadvs`).
#[doc(hidden)]
pub fn batch_of(ev: &[(i64, u16, u16, bool)]) -> EventBatch {
    let mut b = EventBatch::default();
    for &(t, x, y, p) in ev {
        b.t.push(t);
        b.x.push(x);
        b.y.push(y);
        b.p.push(p);
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_round_trips_events() {
        let events = vec![
            Event {
                t: 1,
                x: 2,
                y: 3,
                p: Polarity::On,
            },
            Event {
                t: 5,
                x: 0,
                y: 9,
                p: Polarity::Off,
            },
        ];
        let b: EventBatch = events.iter().copied().collect();
        assert_eq!(b.len(), 2);
        assert_eq!(b.iter().collect::<Vec<_>>(), events);
        let mut c = EventBatch::default();
        c.extend_from(&b, 1..2);
        c.extend_kept(&b, &[true, false]);
        assert_eq!(c.iter().collect::<Vec<_>>(), [events[1], events[0]]);
        assert_eq!(b.slice(1..2).iter().collect::<Vec<_>>(), [events[1]]);
        assert_eq!(b.slice(0..2), b);
        assert!(b.slice(2..2).is_empty());
    }
}
