//! Prophesee EVT 2.0 (`.raw`): reader and writer.
//!
//! After the `%` header ([`super::prophesee`]) come 32-bit little-endian words, type in bits 31–28:
//! `0000` CD_OFF / `0001` CD_ON (bits 27–22 the low 6 bits of t, 21–11 x, 10–0 y), `1000` EVT_TIME_HIGH
//! (bits 27–0 = t >> 6, so t has 34 bits and wraps every 2^34 µs ≈ 4.8 h), `1010` EXT_TRIGGER (counted in
//! [`Extras::triggers`]), `1101` IMU (counted in [`Extras::imu`]), `1110` OTHERS, `1111` CONTINUED and
//! reserved types (counted as skipped).
//!
//! Time-high values are unwrapped by [`unwrap_step`]: a step back of more than 2^27 (2.4 h) is a wrap, a
//! smaller one is kept as a step back. The writer starts with a time-high of 0 (so the first data byte is
//! never `%`), then walks to each new time-high in steps of at most 2^26 (as faery does), and encodes a
//! step back of up to 2^27 time-highs faithfully; a longer step back is an error. Times must be ≥ 0; a
//! first time of 2^34 µs or more is stored as `t0` (see [`super::prophesee`]).

use super::prophesee::{check_sensor_side, raw_header, read_header, unwrap_step, writer_t0, DataReader, Encoding};
use super::{off_sensor, EventSink, EventSource, Extras, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::bytes::le_u32;
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::io::buffered::{SinkFile, WRITE_CHUNK};
use std::path::Path;

/// Largest sensor side EVT 2.0 can address (11-bit coordinates).
pub const MAX_SIDE: usize = 2048;
/// Most events one `read_batch` call returns.
const MAX_PER_CALL: usize = 1 << 17;
/// Counter period: t wraps at 2^34 µs.
const PERIOD_BITS: u32 = 34;
/// Largest forward step the writer makes between time-high words (faery's).
const WALK_STEP: i64 = 1 << 26;
/// Largest step back the reader's unwrap rule accepts between time-high words.
const MAX_BACK: i64 = 1 << 27;

/// Opens a reader.
pub fn open(mut input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let header = read_header(&mut input, &opts.limits)?;
    if let Some(e) = header.encoding(&input.path)? {
        if e != Encoding::Evt2 {
            return Err(Error::format(
                &input.path,
                "header",
                format!("the header names {e:?}, not EVT 2.0 (drop --format or pass the right one)"),
            ));
        }
    }
    let info = header.stream_info(&input.path, opts)?;
    let t0 = header.t0(&input.path)?;
    let data = DataReader::new(&input, header.data_offset, 4, &opts.limits)?;
    Ok(Box::new(Evt2Source {
        input,
        info,
        data,
        st: State {
            t0,
            high: 0,
            prev_high: None,
            base_t: t0,
            triggers: 0,
            imu: 0,
            others: 0,
            continued: 0,
            reserved: 0,
        },
    }))
}

/// Decodes EVT 2.0 words.
pub struct Evt2Source {
    input: Input,
    info: StreamInfo,
    data: DataReader,
    st: State,
}

/// Decoder state besides the data.
struct State {
    t0: i64,
    /// Unwrapped time-high (t >> 6), before t0.
    high: i64,
    /// The last time-high word's 28-bit value.
    prev_high: Option<u64>,
    /// `high << 6 + t0`: the time of an event with low bits 0.
    base_t: i64,
    triggers: u64,
    imu: u64,
    others: u64,
    continued: u64,
    reserved: u64,
}

impl State {
    #[cold]
    fn other_word(&mut self, w: u32) {
        match w >> 28 {
            0x8 => {
                let v = (w & 0x0FFF_FFFF) as u64;
                match self.prev_high {
                    None => self.high = v as i64,
                    Some(p) => self.high = self.high.wrapping_add(unwrap_step(p, v, PERIOD_BITS - 6)),
                }
                self.prev_high = Some(v);
                self.base_t = self.high.wrapping_mul(64).wrapping_add(self.t0);
            }
            0xA => self.triggers += 1,
            0xD => self.imu += 1,
            0xE => self.others += 1,
            0xF => self.continued += 1,
            _ => self.reserved += 1,
        }
    }
}

impl EventSource for Evt2Source {
    fn format(&self) -> crate::formats::Format {
        crate::formats::Format::Evt2
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let cap = max.min(MAX_PER_CALL);
        let start = out.len();
        let (w, h) = (self.info.width as u32, self.info.height as u32);
        let mut k = 0usize;
        while k < cap {
            if !self.data.fill(&mut self.input)? {
                break;
            }
            let words = self.data.available().len() / 4;
            // Room for every word to be an event, but no more than asked.
            let room = (cap - k).min(words);
            let n0 = start + k;
            out.t.resize(n0 + room, 0);
            out.x.resize(n0 + room, 0);
            out.y.resize(n0 + room, 0);
            out.p.resize(n0 + room, false);
            let (ts, xs, ys, ps) = (&mut out.t[n0..], &mut out.x[n0..], &mut out.y[n0..], &mut out.p[n0..]);
            let mut j = 0usize;
            let mut used = 0usize;
            let pos = self.data.pos;
            let mut bad = None;
            {
                let st = &mut self.st;
                let bytes = &self.data.buf[pos..pos + words * 4];
                for c in bytes.chunks_exact(4) {
                    if j == room {
                        break;
                    }
                    let word = le_u32(c, 0);
                    if word < 0x2000_0000 {
                        let x = (word >> 11) & 0x7FF;
                        let y = word & 0x7FF;
                        if x >= w || y >= h {
                            bad = Some((x, y));
                            break;
                        }
                        ts[j] = st.base_t + ((word >> 22) & 63) as i64;
                        xs[j] = x as u16;
                        ys[j] = y as u16;
                        ps[j] = word >= 0x1000_0000;
                        j += 1;
                    } else {
                        st.other_word(word);
                    }
                    used += 1;
                }
            }
            k += j;
            out.t.truncate(start + k);
            out.x.truncate(start + k);
            out.y.truncate(start + k);
            out.p.truncate(start + k);
            if let Some((x, y)) = bad {
                let at = self.data.offset() + used as u64 * 4;
                return Err(off_sensor(
                    &self.input.path,
                    format!("byte {at}"),
                    x as u64,
                    y as u64,
                    &self.info,
                ));
            }
            self.data.consume(used * 4);
        }
        Ok(k)
    }

    fn extras(&self) -> Extras {
        let st = &self.st;
        let mut e = Extras {
            triggers: st.triggers,
            imu: st.imu,
            ..Extras::default()
        };
        for (kind, n) in [
            ("evt2 others words", st.others),
            ("evt2 continued words", st.continued),
            ("evt2 reserved words", st.reserved),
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
    check_sensor_side(info, MAX_SIDE, "EVT 2.0")?;
    Ok(Box::new(Evt2Sink {
        out: SinkFile::create(path, &opts.outputs, WRITE_CHUNK)?,
        info: info.clone(),
        started: false,
        t0: 0,
        high: 0,
    }))
}

/// Writes EVT 2.0.
pub struct Evt2Sink {
    out: SinkFile,
    info: StreamInfo,
    /// Header and first time-high written.
    started: bool,
    t0: i64,
    /// Current unwrapped time-high of the encoded time `t − t0`.
    high: i64,
}

#[inline(always)]
fn push32(buf: &mut Vec<u8>, w: u32) {
    buf.extend_from_slice(&w.to_le_bytes());
}

impl Evt2Sink {
    fn start(&mut self, first_t: i64) {
        self.t0 = writer_t0(first_t.max(0), 1 << PERIOD_BITS);
        let h = raw_header(Encoding::Evt2, &self.info, self.t0);
        self.out.buf.extend_from_slice(&h);
        push32(&mut self.out.buf, 0x8000_0000);
        self.high = 0;
        self.started = true;
    }

    /// Emits time-high words to move from the current time-high to `target`.
    #[cold]
    fn move_high(&mut self, target: i64, t: i64) -> Result<()> {
        if target < self.high && self.high - target > MAX_BACK {
            return Err(Error::param(
                "event times",
                format!(
                    "{}: t = {t} µs is {} µs earlier than the event before; EVT 2.0 can step back at most {} µs",
                    self.out.path().display(),
                    (self.high - target) * 64,
                    MAX_BACK * 64
                ),
            ));
        }
        while self.high != target {
            self.high = if target > self.high {
                target.min(self.high + WALK_STEP)
            } else {
                target
            };
            push32(&mut self.out.buf, 0x8000_0000 | (self.high as u32 & 0x0FFF_FFFF));
        }
        Ok(())
    }
}

impl EventSink for Evt2Sink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        if batch.is_empty() {
            return Ok(());
        }
        if !self.started {
            self.start(batch.t[0]);
        }
        let (w, h) = (self.info.width, self.info.height);
        self.out.buf.reserve(batch.len() * 4 + 64);
        for (((&t, &x), &y), &p) in batch.t.iter().zip(&batch.x).zip(&batch.y).zip(&batch.p) {
            let e = t.wrapping_sub(self.t0);
            if t < 0 || (x as usize) >= w || (y as usize) >= h {
                return Err(bad_event(self.out.path(), t, x, y, &self.info));
            }
            let hi = e >> 6;
            if hi != self.high {
                self.move_high(hi, t)?;
            }
            push32(
                &mut self.out.buf,
                ((p as u32) << 28) | (((e & 63) as u32) << 22) | ((x as u32) << 11) | y as u32,
            );
        }
        self.out.flush_if_full()
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        if !self.started {
            self.start(0);
        }
        self.out.finish()
    }
}

/// The error for an event a Prophesee writer cannot store.
pub(crate) fn bad_event(path: &Path, t: i64, x: u16, y: u16, info: &StreamInfo) -> Error {
    if t < 0 {
        Error::param(
            "event times",
            format!("{}: t = {t} µs; Prophesee files store times ≥ 0", path.display()),
        )
    } else {
        Error::param(
            "event",
            format!(
                "{}: x={x}, y={y} lies outside the {}x{} sensor",
                path.display(),
                info.width,
                info.height
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::prophesee::test_support::*;
    use crate::formats::{open_input, read_all, read_all_pipelined};
    use crate::sensor::Cfa;
    use proptest::prelude::*;

    fn cd(on: bool, t_low: u32, x: u32, y: u32) -> u32 {
        ((on as u32) << 28) | (t_low << 22) | (x << 11) | y
    }

    fn file(header: &str, words: &[u32]) -> Vec<u8> {
        let mut b = header.as_bytes().to_vec();
        for w in words {
            b.extend_from_slice(&w.to_le_bytes());
        }
        b
    }

    fn decode(bytes: Vec<u8>, opts: &SourceOptions) -> Result<(EventBatch, Extras, StreamInfo)> {
        let mut s = open(Input::from_bytes("t.raw", bytes), opts)?;
        let b = read_all(s.as_mut())?;
        Ok((b, s.extras(), s.info().clone()))
    }

    #[test]
    fn hand_built_words_decode_per_spec() {
        // t = (time_high << 6) | low6; the time-high 2^28 − 1 then 0 is a wrap (+2^34 µs).
        let words = [
            0x8000_000A,             // time-high 10 → t base 640
            cd(true, 5, 3, 4),       // t 645, ON
            cd(false, 63, 639, 479), // t 703, OFF, far corner
            0xA000_0101,             // trigger
            0xE000_0000,             // others
            0x8800_0000,             // time-high 2^27: the largest forward step is 2^27 − 1
            0x8FFF_FFFF,             // time-high 2^28-1
            cd(true, 0, 0, 0),       // t = (2^28-1)*64
            0x8000_0000,             // wrap
            cd(false, 1, 1, 1),      // t = 2^34 + 1
            0x8000_0000,             // same time-high again
            cd(true, 2, 2, 2),       // t = 2^34 + 2
        ];
        let (b, x, info) = decode(
            file("% evt 2.0\n% geometry 640x480\n% end\n", &words),
            &SourceOptions::default(),
        )
        .unwrap();
        assert_eq!((info.width, info.height), (640, 480));
        assert!(info.cfa.is_mono());
        assert_eq!(b.t, vec![645, 703, ((1 << 28) - 1) * 64, (1 << 34) + 1, (1 << 34) + 2]);
        assert_eq!(b.x, vec![3, 639, 0, 1, 2]);
        assert_eq!(b.y, vec![4, 479, 0, 1, 2]);
        assert_eq!(b.p, vec![true, false, true, false, true]);
        assert_eq!(x.triggers, 1);
        assert_eq!(x.skipped, vec![("evt2 others words".to_string(), 1)]);
    }

    #[test]
    fn small_step_back_of_time_high_is_kept_and_t0_is_added() {
        let words = [0x8000_0010, cd(true, 0, 1, 1), 0x8000_000F, cd(true, 0, 1, 1)];
        let (b, ..) = decode(
            file("% evt 2.0\n% geometry 4x4\n% t0 1000\n", &words),
            &SourceOptions::default(),
        )
        .unwrap();
        assert_eq!(b.t, vec![1000 + 16 * 64, 1000 + 15 * 64]);
    }

    #[test]
    fn off_sensor_truncated_and_geometryless_inputs_fail_cleanly() {
        let e = decode(
            file("% evt 2.0\n% geometry 4x4\n", &[cd(true, 0, 4, 0)]),
            &SourceOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("outside the 4x4 sensor") && e.contains("byte 25"), "{e}");
        let mut f = file("% evt 2.0\n% geometry 4x4\n", &[cd(true, 0, 1, 0)]);
        f.extend_from_slice(&[1, 2]);
        let e = decode(f.clone(), &SourceOptions::default()).unwrap_err();
        assert_eq!(e.kind(), crate::error::ErrorKind::Truncated, "{e}");
        assert!(e.to_string().contains("byte 29"), "{e}");
        // The two-thread reader hands the decoder's error back unchanged.
        let mut s = open(Input::from_bytes("t.raw", f), &SourceOptions::default()).unwrap();
        assert_eq!(read_all_pipelined(s.as_mut()).unwrap_err().to_string(), e.to_string());
        let e = decode(file("% evt 2.0\n", &[]), &SourceOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--sensor-size"), "{e}");
        let opts = SourceOptions {
            sensor_size: Some((8, 8)),
            ..Default::default()
        };
        let (b, _, info) = decode(file("% evt 2.0\n", &[cd(true, 0, 7, 7)]), &opts).unwrap();
        assert_eq!((b.len(), info.width), (1, 8));
    }

    #[test]
    fn real_gen3_sample_matches_readme_and_faery_digests() {
        let Some(bytes) = real_sample("gen3_evt2.raw") else {
            return;
        };
        let mut s = open_input(
            Input::from_bytes("gen3_evt2.raw", bytes.clone()),
            &SourceOptions::default(),
        )
        .unwrap();
        assert_eq!(s.format(), "evt2");
        assert_eq!((s.info().width, s.info().height), (640, 480));
        let b = read_all(s.as_mut()).unwrap();
        let mut again = open_input(Input::from_bytes("gen3_evt2.raw", bytes), &SourceOptions::default()).unwrap();
        assert_eq!(read_all_pipelined(again.as_mut()).unwrap(), (b.clone(), Vec::new()));
        assert_eq!(b.len(), 521_252);
        assert_eq!(b.p.iter().filter(|&&p| p).count(), 185_861);
        assert_eq!((b.t[0], *b.t.last().unwrap()), (913_716_224, 913_812_095));
        assert_eq!((*b.x.iter().max().unwrap(), *b.y.iter().max().unwrap()), (639, 479));
        let d = digests(&b);
        assert_eq!(d[0], "9855ba39c1baea316ae623b72466e420df60a7510248391856eb4eaf");
        assert_eq!(d[1], "93fc6cff19b483fd48ca53345c6c1cf05123681d7b7272a1717e9303");
        assert_eq!(d[2], "07cfaef58e5fa71ce9910ed5b88fb7e9fcf71e4a8654cc2c4666f1ae");
        assert_eq!(d[3], "d2b5e9c4047f4c431937b24cd46c8b504e055372b0ded1df77f0ffa1");
        // Small batches give the same stream.
        let mut s = open_input(
            Input::from_bytes("gen3_evt2.raw", real_sample("gen3_evt2.raw").unwrap()),
            &SourceOptions::default(),
        )
        .unwrap();
        let mut c = EventBatch::default();
        while s.read_batch(&mut c, 7).unwrap() > 0 {}
        assert_eq!(c, b);
    }

    #[test]
    fn writer_output_is_spec_words() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.raw");
        let info = StreamInfo::new(640, 480, Cfa::mono());
        let mut s = create(&path, &info, &SinkOptions::default()).unwrap();
        s.write_batch(&batch(&[(645, 3, 4, true), (703, 639, 479, false)]))
            .unwrap();
        assert!(!path.exists());
        s.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let h = crate::formats::prophesee::parse_header(&bytes);
        assert!(h.has_end);
        assert!(bytes.starts_with(b"% evt 2.0\n% format EVT2;height=480;width=640\n% geometry 640x480\n"));
        let words: Vec<u32> = bytes[h.data_offset as usize..]
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(
            words,
            vec![0x8000_0000, 0x8000_000A, cd(true, 5, 3, 4), cd(false, 63, 639, 479)]
        );
    }

    #[test]
    fn writer_rejects_what_it_cannot_store() {
        let dir = tempfile::tempdir().unwrap();
        let info = StreamInfo::new(16, 16, Cfa::mono());
        for (ev, what) in [
            (vec![(-1, 0, 0, true)], "≥ 0"),
            (vec![(0, 16, 0, true)], "outside"),
            (
                vec![(1 << 40, 0, 0, true), ((1 << 40) - (1 << 34), 0, 0, true)],
                "step back",
            ),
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
            &StreamInfo::mono(4096, 10),
            &SinkOptions::default()
        )
        .is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn round_trip_is_exact(start in start_time(), steps in steps(1 << 36, 200), w in 1usize..=2048, h in 1usize..=2048) {
            let b = stream(start, &steps, w, h);
            let info = rich_info(w, h);
            let (back, info2) = round_trip(create, "evt2", &b, &info);
            prop_assert_eq!(back, b);
            prop_assert_eq!(info2, info);
        }
    }
}
