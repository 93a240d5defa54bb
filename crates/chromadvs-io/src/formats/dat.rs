//! Prophesee DAT (`.dat`, decoded CD events), version 2: reader and writer.
//!
//! After the `%` header ([`super::prophesee`]) come two bytes, the event type and the event size, then
//! 8-byte little-endian records: a `u32` time in µs, then a `u32` with x in bits 0–13, y in bits 14–27
//! and the polarity in bits 28–31 (any non-zero value is ON, as faery reads it).
//!
//! Event types read: `0x00` (Event2d, e.g. N-CARS) and `0x0C` (EventCD, what Metavision and faery
//! write, and what we write), both CD events of size 8; `0x0E` (external triggers) files give no events
//! and count their records in [`Extras::triggers`]. Other types and sizes, and versions other than 2 (a
//! missing `% Version` line means 2), are errors.
//!
//! The 32-bit time wraps every 2^32 µs ≈ 71.6 min; each record's time is unwrapped by `unwrap_step`
//! against the previous one (a step back of more than 2^31 µs is a wrap; a smaller one is kept). So the
//! writer stores any stream whose consecutive events are less than 2^31 µs (35.8 min) apart, and fails
//! with a clear error otherwise. A first time of 2^32 µs or more is stored as `% T0` (see
//! [`super::prophesee`]).

use super::evt2::bad_event;
use super::prophesee::{check_sensor_side, dat_header, read_header, writer_t0, DataReader};
use super::{off_sensor, EventSink, EventSource, Extras, Input, SinkOptions, SourceOptions, StreamInfo};
use crate::bytes::le_u32;
use crate::error::{Error, Result, ResultExt};
use crate::event::EventBatch;
use crate::io::buffered::{SinkFile, WRITE_CHUNK};
use std::io::Read;
use std::path::Path;

/// Largest sensor side DAT version 2 can address (14-bit coordinates).
pub const MAX_SIDE: usize = 16_384;
/// Most events one `read_batch` call returns.
const MAX_PER_CALL: usize = 1 << 17;
/// The event type we write (EventCD).
const TYPE_CD: u8 = 0x0C;

/// Opens a reader.
pub fn open(mut input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let header = read_header(&mut input, &opts.limits)?;
    if header.encoding(&input.path)?.is_some() {
        return Err(Error::format(
            &input.path,
            "header",
            "this is a Prophesee RAW (EVT) header, not DAT (drop --format or pass evt2 / evt3)",
        ));
    }
    match header.get("Version") {
        None | Some("2") => {}
        Some(v) => {
            return Err(Error::unsupported(
                &input.path,
                "header",
                format!("DAT version '{v}' is not supported (only version 2)"),
            ))
        }
    }
    let t0 = header.t0(&input.path)?;
    let at = header.data_offset;
    // The type and size bytes; a header-only file (faery writes one for an empty stream) has none.
    let mut ts = [0u8; 2];
    let left = input.len.saturating_sub(at);
    let kind = match left {
        0 => None,
        1 => {
            return Err(Error::truncated(
                &input.path,
                format!("byte {at}"),
                "the file ends inside the two event type/size bytes",
            ))
        }
        _ => {
            input.reader.read_exact(&mut ts).at(&input.path)?;
            if ts[1] != 8 {
                return Err(Error::format(
                    &input.path,
                    format!("byte {}", at + 1),
                    format!("event size {} (DAT CD events are 8 bytes)", ts[1]),
                ));
            }
            match ts[0] {
                0x00 | 0x0C => Some(Kind::Cd),
                0x0E => Some(Kind::Trigger),
                t => {
                    return Err(Error::unsupported(
                        &input.path,
                        format!("byte {at}"),
                        format!("event type 0x{t:02X} is not supported (0x00 and 0x0C are CD events, 0x0E triggers)"),
                    ))
                }
            }
        }
    };
    let info = match (kind, header.stream_info(&input.path, opts)) {
        (_, Ok(i)) => i,
        // Trigger files hold no pixel events: no sensor size is needed.
        (Some(Kind::Trigger), Err(_)) => StreamInfo::mono(1, 1),
        (_, Err(e)) => return Err(e),
    };
    let data = DataReader::new(&input, at + 2, 8, &opts.limits)?;
    Ok(Box::new(DatSource {
        input,
        info,
        data,
        kind,
        t0,
        abs: 0,
        prev: None,
        triggers: 0,
    }))
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Cd,
    Trigger,
}

/// Decodes DAT records.
pub struct DatSource {
    input: Input,
    info: StreamInfo,
    data: DataReader,
    kind: Option<Kind>,
    t0: i64,
    /// Unwrapped time of the last record, before t0.
    abs: i64,
    /// The last record's 32-bit time.
    prev: Option<u32>,
    triggers: u64,
}

impl EventSource for DatSource {
    fn format(&self) -> crate::formats::Format {
        crate::formats::Format::Dat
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
            match self.kind {
                None => return Ok(0),
                Some(Kind::Trigger) => {
                    while self.data.fill(&mut self.input)? {
                        let n = self.data.available().len();
                        self.triggers += n as u64 / 8;
                        self.data.consume(n);
                    }
                    return Ok(0);
                }
                Some(Kind::Cd) => {}
            }
            if !self.data.fill(&mut self.input)? {
                break;
            }
            let bytes = self.data.available();
            if self.prev.is_none() {
                let raw = le_u32(bytes, 0);
                self.prev = Some(raw);
                self.abs = raw as i64;
            }
            let room = (cap - k).min(bytes.len() / 8);
            let n0 = start + k;
            out.t.resize(n0 + room, 0);
            out.x.resize(n0 + room, 0);
            out.y.resize(n0 + room, 0);
            out.p.resize(n0 + room, false);
            let mut prev = self.prev.unwrap_or(0);
            let mut abs = self.abs;
            let mut bad = None;
            let mut j = 0;
            for ((((c, t), x), y), p) in bytes[..room * 8]
                .chunks_exact(8)
                .zip(&mut out.t[n0..])
                .zip(&mut out.x[n0..])
                .zip(&mut out.y[n0..])
                .zip(&mut out.p[n0..])
            {
                let raw = le_u32(c, 0);
                let d = le_u32(c, 4);
                let (ex, ey) = (d & 0x3FFF, (d >> 14) & 0x3FFF);
                if ex >= w || ey >= h {
                    bad = Some((ex, ey));
                    break;
                }
                // The step modulo 2^32, read as a signed 32-bit value: `unwrap_step` for 32 bits.
                abs += raw.wrapping_sub(prev) as i32 as i64;
                prev = raw;
                *t = abs + self.t0;
                *x = ex as u16;
                *y = ey as u16;
                *p = d >> 28 != 0;
                j += 1;
            }
            self.prev = Some(prev);
            self.abs = abs;
            k += j;
            out.t.truncate(start + k);
            out.x.truncate(start + k);
            out.y.truncate(start + k);
            out.p.truncate(start + k);
            let at = self.data.offset() + j as u64 * 8;
            self.data.consume(j * 8);
            if let Some((x, y)) = bad {
                return Err(off_sensor(
                    &self.input.path,
                    format!("byte {at}"),
                    x as u64,
                    y as u64,
                    &self.info,
                ));
            }
        }
        Ok(k)
    }

    fn extras(&self) -> Extras {
        Extras {
            triggers: self.triggers,
            ..Extras::default()
        }
    }
}

/// Creates a writer.
pub fn create(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    check_sensor_side(info, MAX_SIDE, "DAT")?;
    Ok(Box::new(DatSink {
        out: SinkFile::create(path, &opts.outputs, WRITE_CHUNK)?,
        info: info.clone(),
        started: false,
        t0: 0,
        prev: 0,
    }))
}

/// Writes DAT version 2.
pub struct DatSink {
    out: SinkFile,
    info: StreamInfo,
    started: bool,
    t0: i64,
    /// Encoded time `t − t0` of the last event.
    prev: i64,
}

impl DatSink {
    fn start(&mut self, first_t: i64) {
        self.t0 = writer_t0(first_t.max(0), 1 << 32);
        self.out.buf.extend_from_slice(&dat_header(&self.info, self.t0));
        self.out.buf.extend_from_slice(&[TYPE_CD, 8]);
        self.prev = first_t.max(0) - self.t0;
        self.started = true;
    }
}

impl EventSink for DatSink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        if batch.is_empty() {
            return Ok(());
        }
        if !self.started {
            self.start(batch.t[0]);
        }
        let (w, h) = (self.info.width, self.info.height);
        let buf = &mut self.out.buf;
        buf.reserve(batch.len() * 8);
        let mut prev = self.prev;
        for (((&t, &x), &y), &p) in batch.t.iter().zip(&batch.x).zip(&batch.y).zip(&batch.p) {
            if t < 0 || (x as usize) >= w || (y as usize) >= h {
                return Err(bad_event(self.out.path(), t, x, y, &self.info));
            }
            let e = t - self.t0;
            let d = e - prev;
            if !(-(1i64 << 31)..(1i64 << 31)).contains(&d) {
                return Err(Error::param(
                    "event times",
                    format!(
                        "{}: t = {t} µs is {d} µs from the event before; DAT's 32-bit times can only hold steps \
                         of less than 2^31 µs (35.8 min) between consecutive events",
                        self.out.path().display()
                    ),
                ));
            }
            prev = e;
            let word = (e as u32 as u64) | (((x as u64) | ((y as u64) << 14) | ((p as u64) << 28)) << 32);
            buf.extend_from_slice(&word.to_le_bytes());
        }
        self.prev = prev;
        self.out.flush_if_full()
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        if !self.started {
            self.start(0);
        }
        self.out.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::prophesee::test_support::*;
    use crate::formats::{open_input, read_all};
    use crate::sensor::Cfa;
    use proptest::prelude::*;

    fn rec(t: u32, x: u32, y: u32, p: u32) -> [u8; 8] {
        ((t as u64) | (((x | (y << 14) | (p << 28)) as u64) << 32)).to_le_bytes()
    }

    fn file(header: &str, ts: [u8; 2], recs: &[[u8; 8]]) -> Vec<u8> {
        let mut b = header.as_bytes().to_vec();
        b.extend_from_slice(&ts);
        for r in recs {
            b.extend_from_slice(r);
        }
        b
    }

    fn decode(bytes: Vec<u8>) -> Result<(EventBatch, Extras, StreamInfo)> {
        let mut s = open(Input::from_bytes("t.dat", bytes), &SourceOptions::default())?;
        let b = read_all(s.as_mut())?;
        Ok((b, s.extras(), s.info().clone()))
    }

    const HDR: &str = "% Data file containing CD events.\n% Version 2\n% Width 640\n% Height 480\n";

    #[test]
    fn hand_built_records_decode_per_spec() {
        let recs = [
            rec(5, 3, 4, 1),
            rec(0xFFFF_FFF0, 639, 479, 0), // a forward step of 2^32 − 21 µs is read back (nearest): see below
            rec(0x10, 0, 0, 1),            // wrap: 2^32 + 16 relative to the record before
            rec(0x08, 1, 1, 2),            // a small step back, kept; polarity 2 is ON
        ];
        let (b, _, info) = decode(file(HDR, [0x0C, 8], &recs)).unwrap();
        assert_eq!((info.width, info.height), (640, 480));
        // 5 → 0xFFFFFFF0 is a step of −21 (nearest modulo 2^32), then +32, then −8.
        assert_eq!(b.t, vec![5, -16, 16, 8]);
        assert_eq!(b.x, vec![3, 639, 0, 1]);
        assert_eq!(b.y, vec![4, 479, 0, 1]);
        assert_eq!(b.p, vec![true, false, true, true]);
        // A genuine wrap after a long forward run.
        let recs = [
            rec(0x7000_0000, 1, 1, 1),
            rec(0xE000_0000, 1, 1, 1),
            rec(0x2000_0000, 1, 1, 1),
        ];
        let (b, ..) = decode(file(&format!("{HDR}% T0 7\n"), [0x00, 8], &recs)).unwrap();
        assert_eq!(b.t, vec![7 + 0x7000_0000, 7 + 0xE000_0000, 7 + (1 << 32) + 0x2000_0000]);
        // A step of exactly 2^31 is read backwards (the rule's range is [−2^31, 2^31)).
        let recs = [rec(0x7000_0000, 1, 1, 1), rec(0xF000_0000, 1, 1, 1)];
        let (b, ..) = decode(file(HDR, [0x00, 8], &recs)).unwrap();
        assert_eq!(b.t, vec![0x7000_0000, 0x7000_0000 - (1 << 31)]);
    }

    #[test]
    fn bad_inputs_fail_cleanly() {
        use crate::error::ErrorKind::{Malformed, Truncated, Unsupported};
        // The kind of failure, and the place the message names.
        let fails = |bytes: Vec<u8>| {
            let e = decode(bytes).unwrap_err();
            (e.kind(), e.to_string())
        };
        let at = HDR.len();
        let (k, e) = fails(file(HDR, [0x05, 8], &[]));
        assert!(
            k == Unsupported && e.contains("0x05") && e.contains(&format!("byte {at}")),
            "{k:?}: {e}"
        );
        let (k, e) = fails(file(HDR, [0x0C, 4], &[]));
        assert!(k == Malformed && e.contains("size 4"), "{k:?}: {e}");
        let (k, e) = fails(file("% Version 1\n% Width 4\n% Height 4\n", [0, 8], &[]));
        assert!(k == Unsupported && e.contains("version '1'"), "{k:?}: {e}");
        let mut f = file(HDR, [0x0C, 8], &[rec(1, 1, 1, 1)]);
        f.extend_from_slice(&[1, 2, 3]);
        let (k, e) = fails(f);
        assert!(k == Truncated && e.contains(&format!("byte {}", at + 10)), "{k:?}: {e}");
        let (k, e) = fails(file(HDR, [0x0C, 8], &[rec(1, 1, 1, 1), rec(2, 640, 0, 1)]));
        assert!(
            k == Malformed && e.contains("x=640") && e.contains(&format!("byte {}", at + 10)),
            "{k:?}: {e}"
        );
        let mut f = HDR.as_bytes().to_vec();
        f.push(0x0C);
        assert_eq!(fails(f).0, Truncated);
        // Header only: an empty stream.
        let (b, ..) = decode(HDR.as_bytes().to_vec()).unwrap();
        assert!(b.is_empty());
        // Triggers: no events, counted.
        let (b, x, _) = decode(file("% Version 2\n", [0x0E, 8], &[rec(1, 0, 0, 1), rec(2, 0, 0, 0)])).unwrap();
        assert_eq!((b.len(), x.triggers), (0, 2));
        // No size and no known sensor.
        let e = decode(file("% Version 2\n", [0x0C, 8], &[])).unwrap_err().to_string();
        assert!(e.contains("--sensor-size"), "{e}");
    }

    #[test]
    fn real_ncars_sample_matches_readme() {
        let Some(bytes) = real_sample("ncars_sample.dat") else {
            return;
        };
        let mut s = open_input(Input::from_bytes("ncars_sample.dat", bytes), &SourceOptions::default()).unwrap();
        assert_eq!(s.format(), "dat");
        assert_eq!((s.info().width, s.info().height), (304, 240));
        let b = read_all(s.as_mut()).unwrap();
        assert_eq!(b.len(), 2009);
        assert_eq!(b.p.iter().filter(|&&p| p).count(), 1350);
        assert_eq!((*b.t.iter().min().unwrap(), *b.t.iter().max().unwrap()), (0, 99_952));
        assert_eq!((*b.x.iter().max().unwrap(), *b.y.iter().max().unwrap()), (77, 41));
    }

    #[test]
    fn writer_output_is_spec_records() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.dat");
        let info = StreamInfo::new(640, 480, Cfa::mono());
        let mut s = create(&path, &info, &SinkOptions::default()).unwrap();
        s.write_batch(&batch(&[(5, 3, 4, true), (9, 639, 479, false)])).unwrap();
        assert!(!path.exists());
        s.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert!(bytes.starts_with(HDR.as_bytes()));
        let h = crate::formats::prophesee::parse_header(&bytes);
        let at = h.data_offset as usize;
        assert_eq!(&bytes[at..at + 2], &[0x0C, 8]);
        assert_eq!(&bytes[at + 2..at + 10], &rec(5, 3, 4, 1));
        assert_eq!(&bytes[at + 10..], &rec(9, 639, 479, 0));
    }

    #[test]
    fn writer_rejects_what_it_cannot_store() {
        let dir = tempfile::tempdir().unwrap();
        let info = StreamInfo::new(16, 16, Cfa::mono());
        for (ev, what) in [
            (vec![(-1, 0, 0, true)], "≥ 0"),
            (vec![(0, 16, 0, true)], "outside"),
            (vec![(0, 0, 0, true), (1 << 31, 0, 0, true)], "2^31"),
        ] {
            let path = dir.path().join("bad.dat");
            let mut s = create(&path, &info, &SinkOptions::default()).unwrap();
            let e = s.write_batch(&batch(&ev)).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
            drop(s);
            assert!(!path.exists());
        }
        assert!(create(
            &dir.path().join("big.dat"),
            &StreamInfo::mono(16_385, 1),
            &SinkOptions::default()
        )
        .is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn round_trip_is_exact(start in start_time(), steps in steps((1 << 31) - 1, 200), w in 1usize..=16_384, h in 1usize..=16_384) {
            let b = stream(start, &steps, w, h);
            let info = rich_info(w, h);
            let (back, info2) = round_trip(create, "dat", &b, &info);
            prop_assert_eq!(back, b);
            prop_assert_eq!(info2, info);
        }
    }
}
