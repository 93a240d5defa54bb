//! Prophesee EVT 3.0 (`.raw`): reader and writer.
//!
//! After the `%` header ([`super::prophesee`]) come 16-bit little-endian words, type in bits 15–12, read
//! with state (y, time, vector base):
//!
//! | type | word | effect |
//! |---|---|---|
//! | `0x0` | EVT_ADDR_Y | y = bits 10–0 (bit 11, master/slave, ignored) |
//! | `0x2` | EVT_ADDR_X | one event at x = bits 10–0, polarity bit 11, current y and t |
//! | `0x3` | VECT_BASE_X | vector base x = bits 10–0, vector polarity bit 11 |
//! | `0x4` | VECT_12 | an event at base + i for each set bit i of bits 11–0; base += 12 |
//! | `0x5` | VECT_8 | the same for bits 7–0; base += 8 |
//! | `0x6` | EVT_TIME_LOW | bits 11–0 of the 24-bit time |
//! | `0x8` | EVT_TIME_HIGH | bits 23–12 of the 24-bit time |
//! | `0xA` | EXT_TRIGGER | counted in [`Extras::triggers`] |
//! | `0x7`, `0xF` | CONTINUED_4 / _12, `0xD` IMU, `0xE` OTHERS, others | counted as skipped |
//!
//! t = TIME_HIGH << 12 | TIME_LOW: each word updates its own part (the spec: "updates the higher / lower
//! 12-bit portion of the time base"); faery instead zeroes the low part when TIME_HIGH changes, which only
//! differs for events between a TIME_HIGH and the next TIME_LOW — real streams (and ours) always send a
//! TIME_LOW right after a TIME_HIGH. The 24-bit time wraps every 2^24 µs ≈ 16.8 s. TIME_HIGH values are
//! unwrapped by [`unwrap_step`]: a step back of more than 2048 time-highs (8.4 s) is a wrap, a smaller one
//! is kept as a step back. TIME_LOW never signals a wrap: real streams step back a few µs in TIME_LOW
//! (`gen41_evt3.raw`: `TIME_LOW 811, TIME_LOW 800`), and those times are returned as encoded, not clamped.
//!
//! The writer emits TIME_HIGH 0 first (so the first data byte is never `%`), walks to each new time-high in
//! steps of at most 1024 and through 4095 → 0 at each wrap (so faery, which only counts a wrap for a drop
//! of more than 4094, reads it too), always follows a TIME_HIGH by a TIME_LOW, then EVT_ADDR_Y when y
//! changes. Consecutive events with the same time, y and polarity and increasing x less than 32 pixels
//! from the first become VECT_BASE_X + VECT_12 / VECT_8 words when that takes fewer words than one
//! EVT_ADDR_X each; the decoder returns them in the same order. A step back of up to 2048 time-highs is
//! encoded faithfully; a longer one is an error.

use super::evt2::bad_event;
use super::prophesee::{check_sensor_side, raw_header, read_header, unwrap_step, writer_t0, DataReader, Encoding};
use super::{off_sensor, EventSink, EventSource, Extras, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::io::atomic::AtomicFile;
use crate::io::background::BackgroundFile;
use std::mem::MaybeUninit;
use std::path::{Path, PathBuf};

/// Largest sensor side EVT 3.0 can address (11-bit coordinates).
pub const MAX_SIDE: usize = 2048;
/// Most events one `read_batch` call returns.
const MAX_PER_CALL: usize = 1 << 17;
/// Largest forward step the writer makes between time-high words.
const WALK_STEP: i64 = 1024;
/// Largest step back the reader's unwrap rule accepts between time-high words.
const MAX_BACK: i64 = 2048;

/// Opens a reader.
pub fn open(mut input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let header = read_header(&mut input, &opts.limits)?;
    if let Some(e) = header.encoding(&input.path)? {
        if e != Encoding::Evt3 {
            return Err(Error::format(
                &input.path,
                "header",
                format!("the header names {e:?}, not EVT 3.0 (drop --format or pass the right one)"),
            ));
        }
    }
    let info = header.stream_info(&input.path, opts)?;
    let t0 = header.t0(&input.path)?;
    let data = DataReader::new(&input, header.data_offset, 2, &opts.limits)?;
    Ok(Box::new(Evt3Source {
        input,
        st: State::new(t0, &info),
        info,
        data,
        pending: EventBatch::default(),
        served: 0,
        spare: EventBatch::default(),
        speculated: (0, 0),
        per_word: 0.5,
        // One thread: with the branch-free decoder the speculative two-thread split costs more in copies
        // than it saves (`cargo bench --bench formats_prophesee -- evt3_read`: 112 M events/s on one
        // thread against 94 with the split, on this project's 2-core machine). The split stays, tested,
        // for machines where it pays.
        two_threads: false,
    }))
}

/// Words decoded per refill of the event queue (256 KiB of data).
const PIECE_WORDS: usize = 1 << 17;
/// Pieces of at least this many words are decoded in two halves on two threads.
const PARALLEL_MIN_WORDS: usize = 1 << 15;

/// Decodes EVT 3.0 words.
///
/// The data is decoded a piece (up to 256 KiB) at a time into a queue that `read_batch` serves. A large
/// piece is split in two: the first half is decoded from the known state while a second thread decodes
/// the second half speculatively from its first point where y, time-low and time-high are all set again
/// (the words before that point are decoded afterwards, from the first half's end state). The speculative
/// times can only be off by a whole number of 2^24 µs periods (time-high steps are relative), which is
/// added once the true time-high there is known. A vector word met before any VECT_BASE_X in the second
/// half, or no such point, makes the second half fall back to one thread. The result is the same as
/// decoding on one thread, word for word (tested).
pub struct Evt3Source {
    input: Input,
    info: StreamInfo,
    data: DataReader,
    st: State,
    /// Decoded events not yet returned, from `served` on.
    pending: EventBatch,
    served: usize,
    /// The second half's events (kept to reuse its allocation).
    spare: EventBatch,
    /// Pieces whose second half was decoded speculatively / fell back to one thread (for tests).
    speculated: (u64, u64),
    /// Events per word in the last two-thread piece, to size its buffers.
    per_word: f64,
    /// Decode large pieces in two halves on two threads (off in production, see [`open`]; tests).
    two_threads: bool,
}

/// For the decoder's fast path, per word type: the bits of the word that become y and time-low (the
/// rest of each is kept), all ones for a type other than EVT_ADDR_X (whose x and y are then never off the
/// sensor), and the events the word adds.
const FAST: [[u32; 4]; 16] = {
    let mut f = [[0, 0, u32::MAX, 0]; 16];
    f[0x0] = [0x7FF, 0, u32::MAX, 0];
    f[0x2] = [0, 0, 0, 1];
    f[0x6] = [0, 0xFFF, u32::MAX, 0];
    f
};

/// The decoder state carried from word to word.
#[derive(Clone, Debug)]
struct State {
    t0: i64,
    width: u32,
    height: u32,
    y: u32,
    /// Unwrapped time-high.
    high: i64,
    prev_high: Option<u16>,
    low: i64,
    /// `high << 12 + t0`.
    high_t: i64,
    base_x: u32,
    vpol: bool,
    /// False while a speculative decoder has not seen a VECT_BASE_X.
    base_known: bool,
    triggers: u64,
    others: u64,
    continued: u64,
    imu: u64,
    reserved: u64,
}

/// Why decoding stopped early.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stop {
    /// An event at (x, y) off the sensor.
    OffSensor(u32, u32),
    /// A vector word while the vector base is unknown (speculative decoding only).
    UnknownBase,
}

impl State {
    fn new(t0: i64, info: &StreamInfo) -> State {
        State {
            t0,
            width: info.width as u32,
            height: info.height as u32,
            y: 0,
            high: 0,
            prev_high: None,
            low: 0,
            high_t: t0,
            base_x: 0,
            vpol: false,
            base_known: true,
            triggers: 0,
            others: 0,
            continued: 0,
            imu: 0,
            reserved: 0,
        }
    }

    #[cold]
    fn rare(&mut self, w: u16) {
        match w >> 12 {
            0x8 => {
                let v = w & 0xFFF;
                match self.prev_high {
                    None => self.high = v as i64,
                    Some(p) => self.high = self.high.wrapping_add(unwrap_step(p as u64, v as u64, 12)),
                }
                self.prev_high = Some(v);
                self.high_t = self.high.wrapping_mul(4096).wrapping_add(self.t0);
            }
            0xA => self.triggers += 1,
            0x7 | 0xF => self.continued += 1,
            0xE => self.others += 1,
            0xD => self.imu += 1,
            _ => self.reserved += 1,
        }
    }

    /// Decodes `words` (little-endian pairs) into the slices from index 0 until `room` events are
    /// written (the slices hold `room + 11`, since one word gives up to 12). Returns (words used, events
    /// written) and why it stopped early, if it did (the word it stopped at is not used). The first
    /// `events written` slots of each slice are initialised; slots after them may be written too.
    ///
    /// EVT_ADDR_Y, EVT_ADDR_X and EVT_TIME_LOW (nearly every word of a real stream) take one path without
    /// data-dependent branches: y and time-low are updated by selects, and the event is always written at
    /// the next slot, which only an EVT_ADDR_X keeps.
    #[inline(never)]
    fn decode(
        &mut self,
        words: &[u8],
        room: usize,
        ts: &mut [MaybeUninit<i64>],
        xs: &mut [MaybeUninit<u16>],
        ys: &mut [MaybeUninit<u16>],
        ps: &mut [MaybeUninit<bool>],
    ) -> (usize, usize, Option<Stop>) {
        let slots = room + 11;
        let (ts, xs, ys, ps) = (&mut ts[..slots], &mut xs[..slots], &mut ys[..slots], &mut ps[..slots]);
        let (w, h) = (self.width, self.height);
        let mut y = self.y;
        let mut low = self.low as u32;
        let mut high_t = self.high_t;
        // Opaque to the optimiser, so that it cannot turn the masks back into branches.
        let fast = std::hint::black_box(&FAST);
        let mut j = 0usize;
        let mut used = 0usize;
        let mut stop = None;
        for c in words.chunks_exact(2) {
            if j >= room {
                break;
            }
            let word = u16::from_le_bytes([c[0], c[1]]);
            let ty = word >> 12;
            // Types 0x0 (y), 0x2 (x) and 0x6 (time-low): bits 0, 2 and 6.
            if (0x45u32 >> ty) & 1 != 0 {
                // Masks from a table, not selects on the type (which become unpredictable branches).
                let [ym, lm, xm, inc] = fast[ty as usize];
                let v = (word & 0xFFF) as u32;
                let a = v & 0x7FF;
                y = (y & !ym) | (a & ym);
                low = (low & !lm) | (v & lm);
                // Never true unless the word is an EVT_ADDR_X (`xm` all ones; a and y are 11-bit).
                if (a >= (w | xm)) | (y >= (h | xm)) {
                    stop = Some(Stop::OffSensor(a, y));
                    break;
                }
                let k = j.min(slots - 1);
                ts[k].write(high_t + low as i64);
                xs[k].write(a as u16);
                ys[k].write(y as u16);
                ps[k].write(word & 0x800 != 0);
                j += inc as usize;
                used += 1;
                continue;
            }
            match ty {
                0x3 => {
                    self.base_x = (word & 0x7FF) as u32;
                    self.vpol = word & 0x800 != 0;
                    self.base_known = true;
                }
                0x4 | 0x5 => {
                    if !self.base_known {
                        stop = Some(Stop::UnknownBase);
                        break;
                    }
                    let (mut m, step) = if ty == 0x4 {
                        ((word & 0xFFF) as u32, 12)
                    } else {
                        ((word & 0xFF) as u32, 8)
                    };
                    if m != 0 {
                        let top = self.base_x + 31 - m.leading_zeros();
                        if top >= w || y >= h {
                            stop = Some(Stop::OffSensor(top, y));
                            break;
                        }
                        let t = high_t + low as i64;
                        while m != 0 {
                            ts[j].write(t);
                            xs[j].write((self.base_x + m.trailing_zeros()) as u16);
                            ys[j].write(y as u16);
                            ps[j].write(self.vpol);
                            j += 1;
                            m &= m - 1;
                        }
                    }
                    // Capped: any x past 2047 is off every sensor, and the cap keeps the sum from overflowing.
                    self.base_x = (self.base_x + step).min(1 << 20);
                }
                _ => {
                    self.rare(word);
                    high_t = self.high_t;
                }
            }
            used += 1;
        }
        self.y = y;
        self.low = low as i64;
        (used, j, stop)
    }

    /// Decodes all of `words`, appending to `out`, expecting about `per_word` events per word (the room
    /// reserved per round; a denser stream takes more rounds). On a stop, returns the index of the word it
    /// stopped at.
    fn decode_all(
        &mut self,
        words: &[u8],
        out: &mut EventBatch,
        per_word: f64,
    ) -> std::result::Result<(), (usize, Stop)> {
        let mut pos = 0usize;
        while pos < words.len() {
            let room = (((words.len() - pos) / 2) as f64 * per_word * 1.25) as usize + 256;
            let (used, _, stop) = self.decode_into(&words[pos..], room, out);
            pos += used * 2;
            if let Some(s) = stop {
                return Err((pos / 2, s));
            }
        }
        Ok(())
    }

    /// [`State::decode`] appending to `out`'s spare capacity (reserved, not zeroed).
    fn decode_into(&mut self, words: &[u8], room: usize, out: &mut EventBatch) -> (usize, usize, Option<Stop>) {
        let n0 = out.len();
        let slots = room + 11;
        // The columns all at `n0` (no-ops unless a caller left them uneven).
        out.x.resize(n0, 0);
        out.y.resize(n0, 0);
        out.p.resize(n0, false);
        out.t.reserve(slots);
        out.x.reserve(slots);
        out.y.reserve(slots);
        out.p.reserve(slots);
        let r = self.decode(
            words,
            room,
            out.t.spare_capacity_mut(),
            out.x.spare_capacity_mut(),
            out.y.spare_capacity_mut(),
            out.p.spare_capacity_mut(),
        );
        let j = r.1;
        // SAFETY: `decode` initialised the first `j` (≤ `slots`) spare slots of each column, and each column had
        // length `n0` and room for `slots` more.
        unsafe {
            out.t.set_len(n0 + j);
            out.x.set_len(n0 + j);
            out.y.set_len(n0 + j);
            out.p.set_len(n0 + j);
        }
        r
    }

    fn add_counts(&mut self, o: &State) {
        self.triggers += o.triggers;
        self.others += o.others;
        self.continued += o.continued;
        self.imu += o.imu;
        self.reserved += o.reserved;
    }
}

/// The speculative decode of a second half: events from word `sync` on, decoded from a state whose
/// time-high was taken as the raw value of the last TIME_HIGH word before `sync`.
struct Speculation {
    sync: usize,
    /// That raw value.
    assumed_high: i64,
    st: State,
    result: std::result::Result<(), (usize, Stop)>,
}

/// Finds the first word index after which y, time-low and time-high have all been set, and the state
/// there (time-high as the raw value of the last TIME_HIGH word, vector base if a VECT_BASE_X was seen);
/// then decodes the rest from that state into `out`, stopping with [`Stop::UnknownBase`] at a vector word
/// met before any VECT_BASE_X. None when there is no such point.
fn speculate(words: &[u8], template: &State, out: &mut EventBatch, per_word: f64) -> Option<Speculation> {
    let (mut y, mut low, mut high, mut base) = (None, None, None, None::<(u32, bool)>);
    let mut sync = None;
    for (i, c) in words.chunks_exact(2).enumerate() {
        if y.is_some() && low.is_some() && high.is_some() {
            sync = Some(i);
            break;
        }
        let w = u16::from_le_bytes([c[0], c[1]]);
        match w >> 12 {
            0x0 => y = Some((w & 0x7FF) as u32),
            0x6 => low = Some((w & 0xFFF) as i64),
            0x8 => high = Some(w & 0xFFF),
            0x3 => base = Some(((w & 0x7FF) as u32, w & 0x800 != 0)),
            // Before any VECT_BASE_X (the split fell inside a vector run) the base stays unknown: these
            // words are decoded with the first half's state anyway, being before the sync point.
            0x4 | 0x5 => {
                if let Some((b, _)) = &mut base {
                    *b = (*b + if w >> 12 == 0x4 { 12 } else { 8 }).min(1 << 20);
                }
            }
            _ => {}
        }
    }
    let (sync, y, low, high) = (sync?, y?, low?, high?);
    let mut st = State {
        y,
        low,
        high: high as i64,
        prev_high: Some(high),
        high_t: (high as i64).wrapping_mul(4096).wrapping_add(template.t0),
        base_x: base.map_or(0, |b| b.0),
        vpol: base.is_some_and(|b| b.1),
        base_known: base.is_some(),
        triggers: 0,
        others: 0,
        continued: 0,
        imu: 0,
        reserved: 0,
        ..template.clone()
    };
    out.clear();
    let result = st.decode_all(&words[sync * 2..], out, per_word);
    Some(Speculation {
        sync,
        assumed_high: high as i64,
        st,
        result,
    })
}

/// EVT 3.0 words decoded with the state carried from call to call: the decoder of [`Evt3Source`] for
/// words that come in pieces other than a file's (ROS `event_camera_msgs/EventPacket` packets with
/// encoding `evt3`, [`super::ros`]).
pub(crate) struct WordDecoder {
    st: State,
}

impl WordDecoder {
    /// A decoder for a `width` × `height` sensor (each at most [`MAX_SIDE`]), time starting at 0.
    pub(crate) fn new(width: usize, height: usize) -> WordDecoder {
        WordDecoder {
            st: State::new(0, &StreamInfo::mono(width, height)),
        }
    }

    /// Decodes `words` (an even number of bytes) and appends the events to `out`; on an event off the
    /// sensor returns the index of its word and its (x, y).
    pub(crate) fn decode(&mut self, words: &[u8], out: &mut EventBatch) -> std::result::Result<(), (usize, u32, u32)> {
        let words = &words[..words.len() / 2 * 2];
        self.st.decode_all(words, out, 0.5).map_err(|(i, s)| match s {
            Stop::OffSensor(x, y) => (i, x, y),
            Stop::UnknownBase => unreachable!("only speculative decoding stops for an unknown base"),
        })
    }

    /// EXT_TRIGGER words seen so far.
    pub(crate) fn triggers(&self) -> u64 {
        self.st.triggers
    }

    /// Words of the other rare types seen so far (IMU, others, continued, reserved).
    pub(crate) fn skipped_words(&self) -> u64 {
        self.st.imu + self.st.others + self.st.continued + self.st.reserved
    }
}

impl Evt3Source {
    /// The error for a decoder stop at word `index` of the data starting at file offset `base`.
    fn stop_error(&self, base: u64, index: usize, stop: Stop) -> Error {
        let place = format!("byte {}", base + index as u64 * 2);
        match stop {
            Stop::OffSensor(x, y) => off_sensor(&self.input.path, place, x as u64, y as u64, &self.info),
            Stop::UnknownBase => unreachable!("only speculative decoding stops for an unknown base"),
        }
    }

    /// Decodes the next piece of data (at least `2 * PARALLEL_MIN_WORDS` words) into `pending`, on two
    /// threads.
    fn refill_parallel(&mut self) -> Result<()> {
        let base = self.data.offset();
        let avail = self.data.available();
        let nwords = (avail.len() / 2).min(PIECE_WORDS);
        let words = &avail[..nwords * 2];
        self.pending.clear();
        self.served = 0;
        let per_word = self.per_word;
        let mid = nwords / 2;
        let (first, second) = words.split_at(mid * 2);
        let template = self.st.clone();
        let (st, pending, spare) = (&mut self.st, &mut self.pending, &mut self.spare);
        let (ra, spec) = rayon::join(
            || st.decode_all(first, pending, per_word),
            || speculate(second, &template, spare, per_word),
        );
        if let Err((i, s)) = ra {
            return Err(self.stop_error(base, i, s));
        }
        let mid_base = base + mid as u64 * 2;
        // A vector word before any VECT_BASE_X after the sync point: this half needs the first half's base.
        let spec = spec.filter(|s| !matches!(s.result, Err((_, Stop::UnknownBase))));
        match spec {
            Some(sp) => {
                // The words before the sync point, from the first half's end state.
                if let Err((i, s)) = self.st.decode_all(&second[..sp.sync * 2], &mut self.pending, per_word) {
                    return Err(self.stop_error(mid_base, i, s));
                }
                if let Err((i, s)) = sp.result {
                    return Err(self.stop_error(mid_base, sp.sync + i, s));
                }
                // Whole periods the speculative time-high was off by.
                let shift = self.st.high - sp.assumed_high;
                let dt = shift.wrapping_mul(4096);
                let n0 = self.pending.len();
                self.pending.t.extend_from_slice(&self.spare.t);
                if dt != 0 {
                    for t in &mut self.pending.t[n0..] {
                        *t = t.wrapping_add(dt);
                    }
                }
                self.pending.x.extend_from_slice(&self.spare.x);
                self.pending.y.extend_from_slice(&self.spare.y);
                self.pending.p.extend_from_slice(&self.spare.p);
                let mut end = sp.st;
                end.high = end.high.wrapping_add(shift);
                end.high_t = end.high.wrapping_mul(4096).wrapping_add(end.t0);
                if !end.base_known {
                    // No VECT_BASE_X (and so no vector) after the sync point: the base is the first half's.
                    (end.base_x, end.vpol, end.base_known) = (self.st.base_x, self.st.vpol, true);
                }
                end.add_counts(&self.st);
                self.st = end;
                self.speculated.0 += 1;
            }
            None => {
                self.speculated.1 += 1;
                if let Err((i, s)) = self.st.decode_all(second, &mut self.pending, per_word) {
                    return Err(self.stop_error(mid_base, i, s));
                }
            }
        }
        self.data.consume(nwords * 2);
        self.per_word = self.pending.len() as f64 / nwords as f64;
        Ok(())
    }

    /// Decodes up to `room` events straight into `out` on this thread; a vector word that overshoots
    /// leaves its last events in `pending`. Returns the events appended to `out`.
    fn decode_direct(&mut self, out: &mut EventBatch, room: usize) -> Result<usize> {
        let n0 = out.len();
        let at = self.data.offset();
        let (used, j, stop) = self.st.decode_into(self.data.available(), room, out);
        self.data.consume(used * 2);
        if j > room {
            let r = n0 + room..n0 + j;
            self.pending.clear();
            self.served = 0;
            self.pending.t.extend_from_slice(&out.t[r.clone()]);
            self.pending.x.extend_from_slice(&out.x[r.clone()]);
            self.pending.y.extend_from_slice(&out.y[r.clone()]);
            self.pending.p.extend_from_slice(&out.p[r]);
        }
        let k = j.min(room);
        out.t.truncate(n0 + k);
        out.x.truncate(n0 + k);
        out.y.truncate(n0 + k);
        out.p.truncate(n0 + k);
        match stop {
            Some(s) => Err(self.stop_error(at, used, s)),
            None => Ok(k),
        }
    }
}

impl EventSource for Evt3Source {
    fn format(&self) -> crate::formats::Format {
        crate::formats::Format::Evt3
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let cap = max.min(MAX_PER_CALL);
        let mut k = 0usize;
        while k < cap {
            if self.served == self.pending.len() {
                if !self.data.fill(&mut self.input)? {
                    break;
                }
                // A large piece: two threads into the queue, when enabled; the last few events of a call, or
                // a small piece, straight into `out` on this thread.
                let words = self.data.available().len() / 2;
                if self.two_threads && words >= 2 * PARALLEL_MIN_WORDS && cap - k >= 4096 {
                    self.refill_parallel()?;
                } else {
                    k += self.decode_direct(out, cap - k)?;
                }
                continue;
            }
            let n = (cap - k).min(self.pending.len() - self.served);
            let r = self.served..self.served + n;
            out.t.extend_from_slice(&self.pending.t[r.clone()]);
            out.x.extend_from_slice(&self.pending.x[r.clone()]);
            out.y.extend_from_slice(&self.pending.y[r.clone()]);
            out.p.extend_from_slice(&self.pending.p[r]);
            self.served += n;
            k += n;
        }
        Ok(k)
    }

    fn extras(&self) -> Extras {
        let st = &self.st;
        let mut e = Extras {
            triggers: st.triggers,
            ..Extras::default()
        };
        for (kind, n) in [
            ("evt3 imu words", st.imu),
            ("evt3 others words", st.others),
            ("evt3 continued words", st.continued),
            ("evt3 reserved words", st.reserved),
        ] {
            if n > 0 {
                e.skip(kind, n);
            }
        }
        e
    }
}

/// Creates a writer.
pub fn create(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    // One encoding thread, the file written by a second ([`BackgroundFile`]): on this project's 2-core
    // machine that beats splitting each batch over two encoders (`cargo bench --bench formats_prophesee --
    // evt3_write`: 110 M events/s against 103 with the split).
    create_with(path, info, opts, false)
}

/// Creates a writer that splits large batches over two encoding threads when `two_threads` (tests).
fn create_with(path: &Path, info: &StreamInfo, opts: &SinkOptions, two_threads: bool) -> Result<Box<dyn EventSink>> {
    check_sensor_side(info, MAX_SIDE, "EVT 3.0")?;
    Ok(Box::new(Evt3Sink {
        file: BackgroundFile::new(AtomicFile::create(path, &opts.outputs)?)?,
        path: path.to_path_buf(),
        info: info.clone(),
        buf: Vec::with_capacity(2 << 20),
        buf2: Vec::new(),
        started: false,
        enc: Enc {
            t0: 0,
            width: info.width,
            height: info.height,
            high: 0,
            low: NONE,
            y: NONE,
            g: Group::default(),
        },
        two_threads,
    }))
}

/// "Not sent yet" for the writer's low time and y.
const NONE: u16 = u16::MAX;
/// Batches at least this long are encoded in two halves on two threads.
const PARALLEL_MIN: usize = 16_384;

/// Writes EVT 3.0.
pub struct Evt3Sink {
    /// Written on a background thread while the next words are encoded.
    file: BackgroundFile,
    path: PathBuf,
    info: StreamInfo,
    buf: Vec<u8>,
    /// The second half's words when a batch is encoded on two threads.
    buf2: Vec<u8>,
    started: bool,
    enc: Enc,
    /// Encode large batches in two halves on two threads (off in production, see [`create`]; tests).
    two_threads: bool,
}

/// The encoder state: what the words written so far have told a decoder.
#[derive(Clone, Copy, Debug)]
struct Enc {
    t0: i64,
    width: usize,
    height: usize,
    /// Unwrapped time-high last sent, of the encoded time `t − t0`.
    high: i64,
    /// Time-low last sent.
    low: u16,
    /// y last sent.
    y: u16,
    g: Group,
}

/// Events waiting to be written: same time, y and polarity, increasing x within 32 of `base`.
#[derive(Clone, Copy, Debug, Default)]
struct Group {
    n: u32,
    base: u16,
    last: u16,
    p: bool,
    mask: u32,
}

#[inline(always)]
fn push16(buf: &mut Vec<u8>, w: u16) {
    buf.extend_from_slice(&w.to_le_bytes());
}

/// Vector words (VECT_12 / VECT_8) needed to cover bits 0..=top.
#[inline]
fn vector_words(top: u32) -> u32 {
    let (mut covered, mut n) = (0, 0);
    while covered <= top {
        covered += if top + 1 - covered <= 8 { 8 } else { 12 };
        n += 1;
    }
    n
}

impl Group {
    #[inline]
    fn flush(&mut self, buf: &mut Vec<u8>) {
        match self.n {
            0 => {}
            1 => push16(buf, 0x2000 | ((self.p as u16) << 11) | self.base),
            n => {
                let top = 31 - self.mask.leading_zeros();
                if 1 + vector_words(top) < n {
                    push16(buf, 0x3000 | ((self.p as u16) << 11) | self.base);
                    let mut covered = 0;
                    while covered <= top {
                        if top + 1 - covered <= 8 {
                            push16(buf, 0x5000 | ((self.mask >> covered) & 0xFF) as u16);
                            covered += 8;
                        } else {
                            push16(buf, 0x4000 | ((self.mask >> covered) & 0xFFF) as u16);
                            covered += 12;
                        }
                    }
                } else {
                    let mut m = self.mask;
                    while m != 0 {
                        let x = self.base + m.trailing_zeros() as u16;
                        push16(buf, 0x2000 | ((self.p as u16) << 11) | x);
                        m &= m - 1;
                    }
                }
            }
        }
        self.n = 0;
    }
}

impl Enc {
    /// Emits time-high words to move from the current time-high to `target`.
    #[cold]
    fn move_high(&mut self, target: i64, t: i64, buf: &mut Vec<u8>, path: &Path) -> Result<()> {
        if target < self.high && self.high - target > MAX_BACK {
            return Err(Error::param(
                "event times",
                format!(
                    "{}: t = {t} µs is {} µs earlier than the event before; EVT 3.0 can step back at most {} µs",
                    path.display(),
                    (self.high - target) * 4096,
                    MAX_BACK * 4096
                ),
            ));
        }
        while self.high != target {
            self.high = if target > self.high {
                let loop_end = self.high | 0xFFF;
                if self.high == loop_end {
                    self.high + 1
                } else {
                    target.min(self.high + WALK_STEP).min(loop_end)
                }
            } else {
                target
            };
            push16(buf, 0x8000 | (self.high & 0xFFF) as u16);
        }
        Ok(())
    }

    /// The state after sending an event at `t` on row `y` (with the group it ends flushed): what a second
    /// encoder starting at the next event, whose time differs, needs to continue exactly.
    fn after(&self, t: i64, y: u16) -> Enc {
        let e = t.wrapping_sub(self.t0);
        Enc {
            high: e >> 12,
            low: (e & 0xFFF) as u16,
            y,
            g: Group::default(),
            ..*self
        }
    }

    /// Appends the words for the events to `buf`; the last group stays pending.
    ///
    /// The state lives in locals during the loop and the words go straight into `buf`'s spare capacity
    /// (see [`Words`]); the common case (a new group after a single-event one) writes its 1–3 words
    /// unconditionally and advances over those it needs, without data-dependent branches.
    fn encode(&mut self, t: &[i64], xs: &[u16], ys: &[u16], ps: &[bool], buf: &mut Vec<u8>, path: &Path) -> Result<()> {
        let (w, h) = (self.width, self.height);
        let n = t.len().min(xs.len()).min(ys.len()).min(ps.len());
        let t0 = self.t0;
        let mut high = self.high;
        // The encoded time last sent, high · 4096 + low; i64::MIN (no event time is that) before any TIME_LOW.
        let mut cur = if self.low == NONE {
            i64::MIN
        } else {
            high.wrapping_mul(4096).wrapping_add(self.low as i64)
        };
        let mut y_sent = self.y;
        let Group {
            n: mut gn,
            base: mut gbase,
            last: mut glast,
            p: mut gp,
            mask: mut gmask,
        } = self.g;
        let mut out = Words::new(buf, n * 6 + 128);
        let mut result = Ok(());
        for i in 0..n {
            let (t, x, y, p) = (t[i], xs[i], ys[i], ps[i]);
            if (t < 0) | (x as usize >= w) | (y as usize >= h) {
                result = Err(bad_event(path, t, x, y, &StreamInfo::mono(w, h)));
                break;
            }
            let e = t.wrapping_sub(t0);
            let hi = e >> 12;
            let lo = (e & 0xFFF) as u16;
            let same_time = e == cur;
            // Zero when time, y and polarity are unchanged and glast < x ≤ gbase + 31 (the sign bit of the last
            // term): one test, since separate ones become unpredictable branches.
            let (xi, li, bi) = (x as i64, glast as i64, gbase as i64);
            let miss = (e ^ cur) | (y ^ y_sent) as i64 | (p ^ gp) as i64 | (((xi - li - 1) | (bi + 31 - xi)) >> 63);
            if miss == 0 && gn > 0 {
                // Joins the pending group.
                gmask |= 1 << (x - gbase);
                glast = x;
                gn += 1;
                continue;
            }
            // The pending group ends here (one event: a single EVT_ADDR_X, the common case).
            if gn > 1 {
                let mut g = Group {
                    n: gn,
                    base: gbase,
                    last: glast,
                    p: gp,
                    mask: gmask,
                };
                out.with_vec(6 * (n - i) + 128, |b| g.flush(b));
                gn = 0;
            }
            out.room(6 * (n - i) + 128);
            out.put_if(0x2000 | ((gp as u16) << 11) | gbase, gn == 1);
            (gn, gbase, glast, gp, gmask) = (1, x, x, p, 1);
            if hi != high {
                let mut r = Ok(());
                out.with_vec(6 * (n - i) + 128, |b| {
                    let mut enc = Enc { high, ..*self };
                    r = enc.move_high(hi, t, b, path);
                    high = enc.high;
                });
                if r.is_err() {
                    result = r;
                    break;
                }
            }
            out.put_if(0x6000 | lo, !same_time);
            cur = e;
            out.put_if(y, y != y_sent);
            y_sent = y;
        }
        out.finish();
        self.high = high;
        self.low = if cur == i64::MIN { NONE } else { (cur & 0xFFF) as u16 };
        self.y = y_sent;
        self.g = Group {
            n: gn,
            base: gbase,
            last: glast,
            p: gp,
            mask: gmask,
        };
        result
    }
}

/// Appends 16-bit words to a byte vector through a raw pointer into its spare capacity: no zeroing and no
/// capacity check per word. [`Words::room`] checks the capacity for the next three words.
struct Words<'a> {
    buf: &'a mut Vec<u8>,
    ptr: *mut u8,
    len: usize,
    cap: usize,
}

impl<'a> Words<'a> {
    /// Starts appending, with room for at least `extra` bytes.
    fn new(buf: &'a mut Vec<u8>, extra: usize) -> Words<'a> {
        buf.reserve(extra);
        Words {
            ptr: buf.as_mut_ptr(),
            len: buf.len(),
            cap: buf.capacity(),
            buf,
        }
    }

    /// Makes sure the next three [`Words::put_if`] calls fit, growing by at least `extra` bytes if not.
    #[inline(always)]
    fn room(&mut self, extra: usize) {
        if self.cap - self.len < 6 {
            self.with_vec(extra, |_| {});
        }
    }

    /// Writes `w` (little-endian) after the words kept so far, and keeps it if `keep`.
    #[inline(always)]
    fn put_if(&mut self, w: u16, keep: bool) {
        debug_assert!(self.len + 2 <= self.cap);
        // SAFETY: `room` checked that `len + 6 <= cap` before at most three calls, each of which moves `len` on
        // by at most 2, so the two bytes at `len` lie in the vector's allocation (`cap` is its capacity and
        // `ptr` its buffer, both re-read whenever the vector is touched). `[u8; 2]` has alignment 1.
        unsafe { self.ptr.add(self.len).cast::<[u8; 2]>().write(w.to_le_bytes()) };
        self.len += 2 * keep as usize;
    }

    /// Runs `f` on the vector holding the words kept so far, then reserves `extra` bytes more.
    #[cold]
    #[inline(never)]
    fn with_vec(&mut self, extra: usize, f: impl FnOnce(&mut Vec<u8>)) {
        self.finish();
        f(self.buf);
        self.buf.reserve(extra);
        self.ptr = self.buf.as_mut_ptr();
        self.len = self.buf.len();
        self.cap = self.buf.capacity();
    }

    /// Sets the vector's length to the words kept.
    fn finish(&mut self) {
        debug_assert!(self.len <= self.buf.capacity());
        // SAFETY: `len` starts at the vector's length and moves on only over bytes `put_if` wrote, all below
        // the capacity (see there); nothing else touched the vector since `ptr`, `len`, `cap` were read.
        unsafe { self.buf.set_len(self.len) };
    }
}

/// EVT 3.0 words encoded into memory, the state carried from call to call: the encoder of [`Evt3Sink`]
/// for ROS `EventPacket` packets with encoding `evt3` ([`super::ros`]). Times are written relative to
/// [`WordEncoder::t0`] (a multiple of 2^24 µs at or before the first event, as in a `.raw` file), which
/// the caller records.
pub(crate) struct WordEncoder {
    enc: Enc,
    started: bool,
}

impl WordEncoder {
    /// An encoder for a `width` × `height` sensor (each at most [`MAX_SIDE`]).
    pub(crate) fn new(width: usize, height: usize) -> WordEncoder {
        WordEncoder {
            enc: Enc {
                t0: 0,
                width,
                height,
                high: 0,
                low: NONE,
                y: NONE,
                g: Group::default(),
            },
            started: false,
        }
    }

    /// The time subtracted from every event (0 before the first).
    pub(crate) fn t0(&self) -> i64 {
        self.enc.t0
    }

    /// Appends the words of events `r` of `b` to `buf` (the last ones may wait in a vector group until
    /// [`WordEncoder::flush`]).
    pub(crate) fn encode(
        &mut self,
        b: &EventBatch,
        r: std::ops::Range<usize>,
        buf: &mut Vec<u8>,
        path: &Path,
    ) -> Result<()> {
        if r.is_empty() {
            return Ok(());
        }
        if !self.started {
            self.enc.t0 = writer_t0(b.t[r.start].max(0), 1 << 24);
            push16(buf, 0x8000);
            self.enc.high = 0;
            self.started = true;
        }
        self.enc
            .encode(&b.t[r.clone()], &b.x[r.clone()], &b.y[r.clone()], &b.p[r], buf, path)
    }

    /// Writes the pending vector group, so `buf` decodes to every event given so far.
    pub(crate) fn flush(&mut self, buf: &mut Vec<u8>) {
        self.enc.g.flush(buf);
    }
}

impl Evt3Sink {
    fn start(&mut self, first_t: i64) {
        self.enc.t0 = writer_t0(first_t.max(0), 1 << 24);
        let h = raw_header(Encoding::Evt3, &self.info, self.enc.t0);
        self.buf.extend_from_slice(&h);
        push16(&mut self.buf, 0x8000);
        self.enc.high = 0;
        self.started = true;
    }
}

impl EventSink for Evt3Sink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        let n = batch.len().min(batch.x.len()).min(batch.y.len()).min(batch.p.len());
        if n == 0 {
            return Ok(());
        }
        if !self.started {
            self.start(batch.t[0]);
        }
        let b = batch;
        // Two halves on two threads, split where the time changes: there the sequential encoder flushes its
        // group and starts from (time, y) of the event before, so the second half can start from that state
        // and the words are the same as one thread would write.
        let two = n >= PARALLEL_MIN && self.two_threads;
        let mut split = n / 2;
        while two && split < n && b.t[split] == b.t[split - 1] {
            split += 1;
        }
        if two && split < n {
            let mut second = self.enc.after(b.t[split - 1], b.y[split - 1]);
            let mut buf2 = std::mem::take(&mut self.buf2);
            buf2.clear();
            let (first, path) = (&mut self.enc, self.path.as_path());
            let buf = &mut self.buf;
            let (r1, r2) = rayon::join(
                || first.encode(&b.t[..split], &b.x[..split], &b.y[..split], &b.p[..split], buf, path),
                || {
                    second.encode(
                        &b.t[split..n],
                        &b.x[split..n],
                        &b.y[split..n],
                        &b.p[split..n],
                        &mut buf2,
                        path,
                    )
                },
            );
            r1?;
            r2?;
            self.enc.g.flush(&mut self.buf);
            self.buf.extend_from_slice(&buf2);
            self.enc = second;
            self.buf2 = buf2;
        } else {
            self.enc
                .encode(&b.t[..n], &b.x[..n], &b.y[..n], &b.p[..n], &mut self.buf, &self.path)?;
        }
        if self.buf.len() >= 1 << 20 {
            self.file.write(&mut self.buf)?;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        if !self.started {
            self.start(0);
        }
        self.enc.g.flush(&mut self.buf);
        self.file.write(&mut self.buf)?;
        self.file.finish()?.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::prophesee::test_support::*;
    use crate::formats::{open_input, read_all};
    use crate::sensor::Cfa;
    use proptest::prelude::*;

    fn file(header: &str, words: &[u16]) -> Vec<u8> {
        let mut b = header.as_bytes().to_vec();
        for w in words {
            b.extend_from_slice(&w.to_le_bytes());
        }
        b
    }

    fn decode(bytes: Vec<u8>, opts: &SourceOptions) -> Result<(EventBatch, Extras)> {
        let mut s = open(Input::from_bytes("t.raw", bytes), opts)?;
        let b = read_all(s.as_mut())?;
        Ok((b, s.extras()))
    }

    fn data_words(bytes: &[u8]) -> Vec<u16> {
        let h = crate::formats::prophesee::parse_header(bytes);
        bytes[h.data_offset as usize..]
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect()
    }

    const HDR: &str = "% evt 3.0\n% format EVT3;height=720;width=1280\n% end\n";

    #[test]
    fn hand_built_words_decode_per_spec() {
        let words = [
            0x8B2D, // TIME_HIGH 2861
            0x6000, // TIME_LOW 0 → t = 2861·4096 = 11718656
            0x00C8, // y 200
            0x236A, // x 874 OFF
            0x2B26, // x 806 ON (bit 11)
            0x632B, // TIME_LOW 811
            0x6320, // TIME_LOW 800: a step back, kept
            0x3C40, // VECT_BASE_X 1088 ON
            0x4805, // VECT_12 bits 0, 2, 11 → 1088, 1090, 1099; base 1100
            0x50C0, // VECT_8 bits 6, 7 → 1106, 1107; base 1108
            0xA101, // trigger
            0x7003, // continued
            0x02CF, // y 719
            0x2CFF, // x 1279 ON
        ];
        let (b, x) = decode(file(HDR, &words), &SourceOptions::default()).unwrap();
        let t0 = 2861 * 4096;
        assert_eq!(
            b.t,
            vec![t0, t0, t0 + 800, t0 + 800, t0 + 800, t0 + 800, t0 + 800, t0 + 800]
        );
        assert_eq!(b.x, vec![874, 806, 1088, 1090, 1099, 1106, 1107, 1279]);
        assert_eq!(b.y, vec![200, 200, 200, 200, 200, 200, 200, 719]);
        assert_eq!(b.p, vec![false, true, true, true, true, true, true, true]);
        assert_eq!(x.triggers, 1);
        assert_eq!(x.skipped, vec![("evt3 continued words".to_string(), 1)]);
    }

    #[test]
    fn time_high_wraps_only_on_a_large_drop() {
        let words = [
            0x8FFF, 0x6FFF, 0x0001, 0x2001, // t = 2^24 − 1
            0x8000, 0x6000, 0x2002, // wrap → 2^24
            0x8FFF, 0x6FF0, 0x2003, // a step back of one time-high → 2^24 − 16
            0x8000, 0x6001, 0x2004, // forward again → 2^24 + 1
            0x8400, 0x6000, 0x2005, // + 1024 time-highs
        ];
        let (b, _) = decode(file(HDR, &words), &SourceOptions::default()).unwrap();
        let p = 1i64 << 24;
        assert_eq!(b.t, vec![p - 1, p, p - 16, p + 1, p + 1024 * 4096]);
    }

    #[test]
    fn small_max_splits_vectors_exactly() {
        let words = [0x8000, 0x6005, 0x0003, 0x3000, 0x4FFF, 0x40FF, 0x2005];
        let (all, _) = decode(file(HDR, &words), &SourceOptions::default()).unwrap();
        assert_eq!(all.len(), 21);
        for max in 1..25 {
            let mut s = open(Input::from_bytes("t.raw", file(HDR, &words)), &SourceOptions::default()).unwrap();
            let b = crate::formats::test_support::read_in_batches(s.as_mut(), max);
            assert_eq!(b, all, "max {max}");
        }
    }

    #[test]
    fn bad_inputs_fail_cleanly() {
        let o = SourceOptions::default();
        // x off the sensor, at the byte of the word.
        let f = file(HDR, &[0x8000, 0x6000, 0x0000, 0x2500]);
        let e = decode(f, &o).unwrap_err().to_string();
        assert!(
            e.contains(&format!("byte {}", HDR.len() + 6)) && e.contains("x=1280"),
            "{e}"
        );
        // y off the sensor.
        let e = decode(file(HDR, &[0x02D0, 0x2000]), &o).unwrap_err().to_string();
        assert!(e.contains("y=720"), "{e}");
        // A vector running off the right edge.
        let e = decode(file(HDR, &[0x34FC, 0x4010]), &o).unwrap_err().to_string();
        assert!(e.contains("x=1280"), "{e}");
        // Odd length.
        let mut f = file(HDR, &[0x8000]);
        f.push(7);
        let e = decode(f, &o).unwrap_err().to_string();
        assert!(e.contains(&format!("byte {}", HDR.len() + 2)), "{e}");
        // No geometry, no known sensor.
        let e = decode(file("% evt 3.0\n", &[]), &o).unwrap_err().to_string();
        assert!(e.contains("--sensor-size"), "{e}");
        // Header naming another encoding.
        assert!(decode(file("% evt 2.0\n% geometry 4x4\n", &[]), &o).is_err());
    }

    #[test]
    fn real_gen41_sample_matches_readme() {
        let Some(bytes) = real_sample("gen41_evt3.raw") else {
            return;
        };
        let mut s = open_input(Input::from_bytes("gen41_evt3.raw", bytes), &SourceOptions::default()).unwrap();
        assert_eq!(s.format(), "evt3");
        assert_eq!((s.info().width, s.info().height), (1280, 720));
        let b = read_all(s.as_mut()).unwrap();
        assert_eq!(b.len(), 219_596);
        assert_eq!(b.p.iter().filter(|&&p| p).count(), 115_532);
        assert_eq!(b.t[0], 11_718_656);
        assert_eq!(*b.t.iter().min().unwrap(), 11_718_656);
        // Times as encoded. The TIME_LOW words step back (`TIME_HIGH 2861, TIME_LOW 811, TIME_LOW 800`), but
        // with no event between the two, so the events themselves are in time order and the last is at
        // 2863·4096 + 1889 = 11727457. (faery keeps the larger time base at each TIME_LOW and so ends 10 µs
        // later, at 11727467.)
        assert_eq!(*b.t.last().unwrap(), 11_727_457);
        assert!(b.t.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!((*b.x.iter().max().unwrap(), *b.y.iter().max().unwrap()), (1279, 719));
        assert_eq!(s.extras().triggers, 0);
    }

    #[test]
    fn writer_uses_vectors_and_spec_words() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.raw");
        let info = StreamInfo::new(1280, 720, Cfa::mono());
        let mut s = create(&path, &info, &SinkOptions::default()).unwrap();
        let t = 2861 * 4096 + 5;
        s.write_batch(&batch(&[
            (t, 100, 7, true),
            (t, 101, 7, true),
            (t, 105, 7, true),
            (t, 120, 7, true),
            (t, 121, 7, false),
            (t + 1, 3, 8, false),
        ]))
        .unwrap();
        s.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.starts_with(b"% evt 3.0\n% format EVT3;height=720;width=1280\n% geometry 1280x720\n"));
        assert_eq!(
            data_words(&bytes),
            vec![
                0x8000, 0x8400, 0x8800, 0x8B2D, // walk from 0 to 2861
                0x6005, 0x0007, // TIME_LOW 5, y 7
                0x3864, 0x4023, 0x4100, // base 100 ON: bits 0 1 5, then bit 20 = bit 8 of the second VECT_12
                0x2079, // x 121 OFF
                0x6006, 0x0008, 0x2003,
            ]
        );
    }

    #[test]
    fn writer_rejects_what_it_cannot_store() {
        let dir = tempfile::tempdir().unwrap();
        let info = StreamInfo::new(16, 16, Cfa::mono());
        for (ev, what) in [
            (vec![(-1, 0, 0, true)], "≥ 0"),
            (vec![(0, 0, 16, true)], "outside"),
            (vec![(20_000_000, 0, 0, true), (10_000_000, 0, 0, true)], "step back"),
        ] {
            let path = dir.path().join("bad.raw");
            let mut s = create(&path, &info, &SinkOptions::default()).unwrap();
            let e = s.write_batch(&batch(&ev)).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
            drop(s);
            assert!(!path.exists());
        }
        assert!(create(
            &dir.path().join("big.raw"),
            &StreamInfo::mono(10, 2049),
            &SinkOptions::default()
        )
        .is_err());
    }

    /// A random word stream of `n` words on a 2048×2048 sensor (every 11-bit x and y lies on it): all word
    /// types, time-high steps forward, back and through the wrap, vector runs after a VECT_BASE_X
    /// (`sensor_like`) or anywhere.
    fn soup(n: usize, seed: u64, sensor_like: bool, th_every: u64) -> Vec<u16> {
        let mut m = crate::formats::fuzzing::Mutator::new(seed);
        let mut w = Vec::with_capacity(n);
        let mut high = 0u16;
        let mut vec_left = 0;
        // Vector words since the last VECT_BASE_X: at most 3, so the base stays under 2000 + 36.
        let mut since_base = 3;
        while w.len() < n {
            let r = m.next_u64();
            if sensor_like && vec_left > 0 {
                vec_left -= 1;
                w.push(if r.is_multiple_of(2) {
                    0x4000 | (r >> 8) as u16 & 0xFFF
                } else {
                    0x5000 | (r >> 8) as u16 & 0xFF
                });
                continue;
            }
            w.push(match r % 100 {
                0..=29 => 0x2000 | (r >> 8) as u16 & 0xFFF,
                30..=49 => (r >> 8) as u16 & 0x7FF,
                50..=64 => 0x6000 | (r >> 8) as u16 & 0xFFF,
                65..=69 => {
                    vec_left = 1 + (r >> 40) % 3;
                    since_base = 0;
                    0x3000 | (r >> 8) as u16 & 0x800 | ((r >> 16) % 2000) as u16
                }
                70..=74 if !sensor_like && since_base < 3 => {
                    since_base += 1;
                    0x4000 | (r >> 8) as u16 & 0xFFF
                }
                75..=77 => [0xA101, 0x7003, 0xE000, 0xF000, 0xD000, 0x1000][(r >> 8) as usize % 6],
                _ if (r >> 20).is_multiple_of(th_every) => {
                    // Mostly forward by 0–3, sometimes back by 1–2, through 4095 → 0 naturally.
                    let step = [0i32, 1, 1, 2, 3, -1, -2][(r >> 30) as usize % 7];
                    high = (high as i32 + step).rem_euclid(4096) as u16;
                    0x8000 | high
                }
                _ => 0x2000 | (r >> 8) as u16 & 0xFFF,
            });
        }
        w
    }

    impl Evt3Source {
        /// A reader that always splits large pieces over two threads.
        fn open_for_test(bytes: Vec<u8>) -> Evt3Source {
            let mut input = Input::from_bytes("t.raw", bytes);
            let limits = crate::limits::Limits::with_max_bytes(64 << 20);
            let header = read_header(&mut input, &limits).unwrap();
            let info = header.stream_info(&input.path, &SourceOptions::default()).unwrap();
            let data = DataReader::new(&input, header.data_offset, 2, &limits).unwrap();
            Evt3Source {
                input,
                st: State::new(0, &info),
                info,
                data,
                pending: EventBatch::default(),
                served: 0,
                spare: EventBatch::default(),
                speculated: (0, 0),
                per_word: 0.5,
                two_threads: true,
            }
        }
    }

    /// Decodes `words` on one thread in one call (the reference for the two-thread reader).
    fn reference(words: &[u16], info: &StreamInfo) -> (EventBatch, std::result::Result<(), (usize, Stop)>, State) {
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        let mut st = State::new(0, info);
        let mut out = EventBatch::default();
        let r = st.decode_all(&bytes, &mut out, 0.5);
        (out, r, st)
    }

    #[test]
    fn two_thread_reader_matches_one_thread_decoding() {
        let hdr = "% evt 3.0\n% geometry 2048x2048\n% end\n";
        let info = StreamInfo::mono(2048, 2048);
        for (seed, sensor_like, th_every) in [
            (1, true, 1),
            (2, false, 1),
            (3, true, 50),
            (4, true, 100_000),
            (5, false, 7),
        ] {
            let words = soup(700_000, seed, sensor_like, th_every);
            let (want, r, st) = reference(&words, &info);
            assert!(r.is_ok());
            let mut s = Evt3Source::open_for_test(file(hdr, &words));
            let mut got = EventBatch::default();
            while s.read_batch(&mut got, 50_000).unwrap() > 0 {}
            eprintln!("seed {seed}: pieces speculated / fell back: {:?}", s.speculated);
            if sensor_like && th_every < 1000 {
                assert!(
                    s.speculated.0 >= 5 && s.speculated.1 == 0,
                    "seed {seed}: {:?}",
                    s.speculated
                );
            }
            if th_every >= 1000 {
                assert!(s.speculated.1 > 0, "seed {seed}: {:?}", s.speculated);
            }
            assert_eq!(got.len(), want.len(), "seed {seed}");
            assert!(got == want, "seed {seed}: the streams differ");
            let mut e = Extras {
                triggers: st.triggers,
                ..Extras::default()
            };
            for (kind, n) in [
                ("evt3 imu words", st.imu),
                ("evt3 others words", st.others),
                ("evt3 continued words", st.continued),
                ("evt3 reserved words", st.reserved),
            ] {
                if n > 0 {
                    e.skip(kind, n);
                }
            }
            assert_eq!(s.extras(), e, "seed {seed}");
        }
    }

    #[test]
    fn two_thread_reader_reports_the_first_error() {
        // A 1900-wide sensor: some x are off it; the first error must be the one a single thread meets.
        let hdr = "% evt 3.0\n% geometry 1900x2048\n% end\n";
        let info = StreamInfo::mono(1900, 2048);
        for seed in 10..16 {
            let mut words = soup(400_000, seed, true, 3);
            // Keep x on the sensor except at one place late in the file.
            for w in words.iter_mut() {
                if *w >> 12 == 0x2 && (*w & 0x7FF) >= 1800 {
                    *w &= !0x400;
                }
                if *w >> 12 == 0x3 {
                    *w = (*w & !0x7FF) | ((*w & 0x7FF) % 1800);
                }
            }
            let bad = 200_000 + (seed as usize * 7919) % 150_000;
            words[bad] = 0x2000 | 1950;
            let (_, r, _) = reference(&words, &info);
            let (i, stop) = r.unwrap_err();
            assert!(i <= bad && matches!(stop, Stop::OffSensor(..)));
            let mut s = Evt3Source::open_for_test(file(hdr, &words));
            let e = read_all(&mut s).unwrap_err().to_string();
            assert!(e.contains(&format!("byte {}", hdr.len() + 2 * i)), "seed {seed}: {e}");
        }
    }

    #[test]
    fn two_thread_writer_writes_the_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let info = rich_info(1280, 720);
        let steps: Vec<(i64, u32, u32, bool)> = (0..200_000u32)
            .map(|i| {
                let r = i.wrapping_mul(2_654_435_761);
                let dt = match r % 10 {
                    0..=3 => 0,
                    4 => 3_000_000,
                    5 => -3,
                    _ => (r >> 8) as i64 % 5,
                };
                (dt, r >> 4, (r >> 12) | 1, r % 3 == 0)
            })
            .collect();
        let ev = stream((1 << 24) - 100, &steps, 1280, 720);
        let mut files = Vec::new();
        for (name, chunk, two) in [("one.raw", ev.len(), true), ("many.raw", PARALLEL_MIN - 1, false)] {
            let path = dir.path().join(name);
            let mut s = create_with(&path, &info, &SinkOptions::default(), two).unwrap();
            for c in (0..ev.len()).step_by(chunk) {
                let r = c..(c + chunk).min(ev.len());
                s.write_batch(&ev.slice(r)).unwrap();
            }
            s.finish().unwrap();
            files.push(std::fs::read(&path).unwrap());
        }
        assert!(
            files[0] == files[1],
            "one batch on two threads and small batches on one give different bytes"
        );
        let (back, _) = round_trip(create, "evt3", &ev, &info);
        assert!(back == ev);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]
        #[test]
        fn round_trip_is_exact(start in start_time(), steps in steps(1 << 30, 300), w in 1usize..=2048, h in 1usize..=2048) {
            let b = stream(start, &steps, w, h);
            let info = rich_info(w, h);
            let (back, info2) = round_trip(create, "evt3", &b, &info);
            prop_assert_eq!(back, b);
            prop_assert_eq!(info2, info);
        }
    }
}
