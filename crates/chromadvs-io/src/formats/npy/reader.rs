//! Reading events: the record [`Decoder`] (fields of any [`Layout`] gathered column by column into an
//! [`EventBatch`], with its checks on coordinates, times and polarities) and [`NpySource`], which
//! reads the records of an `.npy` file, or of the event member of an `.npz`, in chunks, after a
//! geometry scan when the options give no sensor size; [`open_npy`] opens an `.npy` file.

use super::dtype::{check_events_header, is_short, Field, Kind, Layout, RECORD, TONIC_LAYOUT};
use super::header::{read_header, PlainFill};
use super::unzip::Member;
use crate::bytes::{le_i16, le_i64};
use crate::error::{Error, ErrorKind, Result, ResultExt};
use crate::event::EventBatch;
use crate::formats::{apply_overrides, off_sensor, EventSource, Format, Input, ReadSeek, SourceOptions, StreamInfo};
use crate::limits::Reservation;
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;

/// Bytes of records read at a time.
const CHUNK_BYTES: usize = 1 << 21;

/// Gathers the field at `off` of every `stride`-byte record in `raw` as `$t`, converted by `$conv`.
macro_rules! gather {
    ($raw:expr, $stride:expr, $off:expr, $out:expr, $t:ty, $big:expr, $conv:expr) => {{
        const N: usize = std::mem::size_of::<$t>();
        let off = $off;
        if $big {
            for rec in $raw.chunks_exact($stride) {
                let b: [u8; N] = rec[off..off + N].try_into().expect("field inside the record");
                $out.push($conv(<$t>::from_be_bytes(b)));
            }
        } else {
            for rec in $raw.chunks_exact($stride) {
                let b: [u8; N] = rec[off..off + N].try_into().expect("field inside the record");
                $out.push($conv(<$t>::from_le_bytes(b)));
            }
        }
    }};
}

/// An integer (or bool) field of every record as i64; `Err(i)` when record `i` holds a u64 above i64::MAX.
pub(super) fn gather_ints(raw: &[u8], stride: usize, f: Field, out: &mut Vec<i64>) -> std::result::Result<(), usize> {
    out.clear();
    let (o, b) = (f.offset, f.big_endian);
    match f.kind {
        Kind::Bool => gather!(raw, stride, o, out, u8, b, |v: u8| (v != 0) as i64),
        Kind::I8 => gather!(raw, stride, o, out, i8, b, |v: i8| v as i64),
        Kind::I16 => gather!(raw, stride, o, out, i16, b, |v: i16| v as i64),
        Kind::I32 => gather!(raw, stride, o, out, i32, b, |v: i32| v as i64),
        Kind::I64 => gather!(raw, stride, o, out, i64, b, |v: i64| v),
        Kind::U8 => gather!(raw, stride, o, out, u8, b, |v: u8| v as i64),
        Kind::U16 => gather!(raw, stride, o, out, u16, b, |v: u16| v as i64),
        Kind::U32 => gather!(raw, stride, o, out, u32, b, |v: u32| v as i64),
        Kind::U64 => {
            for (k, rec) in raw.chunks_exact(stride).enumerate() {
                let bytes: [u8; 8] = rec[o..o + 8].try_into().expect("field inside the record");
                let v = if b {
                    u64::from_be_bytes(bytes)
                } else {
                    u64::from_le_bytes(bytes)
                };
                out.push(i64::try_from(v).map_err(|_| k)?);
            }
        }
        Kind::F32 | Kind::F64 => unreachable!("floats go through gather_floats"),
    }
    Ok(())
}

/// A float field of every record as f64.
pub(super) fn gather_floats(raw: &[u8], stride: usize, f: Field, out: &mut Vec<f64>) {
    out.clear();
    let (o, b) = (f.offset, f.big_endian);
    match f.kind {
        Kind::F32 => gather!(raw, stride, o, out, f32, b, |v: f32| v as f64),
        Kind::F64 => gather!(raw, stride, o, out, f64, b, |v: f64| v),
        _ => unreachable!("integers go through gather_ints"),
    }
}

/// Record decoder with its scratch columns.
pub(super) struct Decoder {
    pub(super) layout: Layout,
    pub(super) ints: Vec<i64>,
    pub(super) floats: Vec<f64>,
}

/// A decoding problem at record `.0` of the chunk.
type RecordError = (usize, String);

impl Decoder {
    fn coords(&mut self, raw: &[u8], f: Field, name: &str, out: &mut Vec<u16>) -> std::result::Result<(), RecordError> {
        let stride = self.layout.itemsize;
        if f.kind.is_float() {
            gather_floats(raw, stride, f, &mut self.floats);
            for (i, &v) in self.floats.iter().enumerate() {
                if !((0.0..=65535.0).contains(&v) && v.fract() == 0.0) {
                    return Err((i, format!("{name} = {v} is not a pixel coordinate")));
                }
                out.push(v as u16);
            }
        } else {
            gather_ints(raw, stride, f, &mut self.ints).map_err(|i| (i, format!("{name} is larger than 65535")))?;
            for (i, &v) in self.ints.iter().enumerate() {
                if v as u64 > u16::MAX as u64 {
                    return Err((i, format!("{name} = {v} is not a pixel coordinate (0 to 65535)")));
                }
                out.push(v as u16);
            }
        }
        Ok(())
    }

    pub(super) fn times(&mut self, raw: &[u8], out: &mut Vec<i64>) -> std::result::Result<(), RecordError> {
        let l = self.layout;
        if l.t.kind.is_float() {
            gather_floats(raw, l.itemsize, l.t, &mut self.floats);
            let scale = l.t_mul as f64 / l.t_div as f64;
            for (i, &v) in self.floats.iter().enumerate() {
                let us = (v * scale).round();
                // i64::MAX as f64 is 2^63, the first value out of range; NaN is in no range.
                let limit = i64::MAX as f64;
                if !(-limit..limit).contains(&us) {
                    return Err((i, format!("t = {v} is not a time in range")));
                }
                out.push(us as i64);
            }
        } else {
            gather_ints(raw, l.itemsize, l.t, &mut self.ints).map_err(|i| (i, "t is larger than 2^63".to_string()))?;
            if (l.t_mul, l.t_div) == (1, 1) {
                out.extend_from_slice(&self.ints);
            } else {
                for (i, &v) in self.ints.iter().enumerate() {
                    let us = if l.t_div == 1 {
                        v.checked_mul(l.t_mul)
                    } else {
                        // Nearest µs, ties away from zero.
                        let (q, r) = (v / l.t_div, v % l.t_div);
                        Some(if 2 * r.abs() >= l.t_div { q + r.signum() } else { q })
                    };
                    out.push(us.ok_or_else(|| (i, format!("t = {v} overflows 2^63 µs")))?);
                }
            }
        }
        Ok(())
    }

    fn polarities(&mut self, raw: &[u8], out: &mut Vec<bool>) -> std::result::Result<(), RecordError> {
        let l = self.layout;
        const BAD: &str = "is not a polarity (1 or true = ON, 0, -1 or false = OFF)";
        if l.p.kind.is_float() {
            gather_floats(raw, l.itemsize, l.p, &mut self.floats);
            for (i, &v) in self.floats.iter().enumerate() {
                out.push(match v {
                    1.0 => true,
                    0.0 | -1.0 => false,
                    _ => return Err((i, format!("p = {v} {BAD}"))),
                });
            }
        } else {
            gather_ints(raw, l.itemsize, l.p, &mut self.ints).map_err(|i| (i, format!("p {BAD}")))?;
            if l.p.kind == Kind::Bool {
                out.extend(self.ints.iter().map(|&v| v != 0));
            } else {
                for (i, &v) in self.ints.iter().enumerate() {
                    out.push(match v {
                        1 => true,
                        0 | -1 => false,
                        _ => return Err((i, format!("p = {v} {BAD}"))),
                    });
                }
            }
        }
        Ok(())
    }

    /// Appends the records in `raw` to `out`, in one fused pass when the layout is tonic's (what we write)
    /// and every record is plainly valid with x < `w`, y < `h`; false otherwise, with `out` unchanged.
    fn decode_tonic(&self, raw: &[u8], out: &mut EventBatch, w: u32, h: u32) -> bool {
        if self.layout != TONIC_LAYOUT {
            return false;
        }
        let n = raw.len() / RECORD;
        let base = out.len();
        out.t.resize(base + n, 0);
        out.x.resize(base + n, 0);
        out.y.resize(base + n, 0);
        out.p.resize(base + n, false);
        let mut ok = true;
        let cols = out.t[base..]
            .iter_mut()
            .zip(&mut out.x[base..])
            .zip(&mut out.y[base..])
            .zip(&mut out.p[base..]);
        for (rec, (((t, x), y), p)) in raw.chunks_exact(RECORD).zip(cols) {
            let xv = le_i16(rec, 0);
            let yv = le_i16(rec, 2);
            // A negative i16 becomes a huge u32, so one comparison checks both ends.
            ok &= ((xv as i32 as u32) < w) & ((yv as i32 as u32) < h) & (rec[12] <= 1);
            *x = xv as u16;
            *y = yv as u16;
            *t = le_i64(rec, 4);
            *p = rec[12] != 0;
        }
        if !ok {
            out.t.truncate(base);
            out.x.truncate(base);
            out.y.truncate(base);
            out.p.truncate(base);
        }
        ok
    }

    /// Appends the records in `raw` to `out`, column by column, for any layout.
    fn decode(&mut self, raw: &[u8], out: &mut EventBatch) -> std::result::Result<(), RecordError> {
        let (x, y) = (self.layout.x, self.layout.y);
        self.coords(raw, x, "x", &mut out.x)?;
        self.coords(raw, y, "y", &mut out.y)?;
        self.times(raw, &mut out.t)?;
        self.polarities(raw, &mut out.p)
    }
}

// ---------------------------------------------------------------------------------------------------------
// Sources

/// Where the records come from.
pub(super) enum Body {
    /// An `.npy` file.
    Plain(Box<dyn ReadSeek>),
    /// A member of an `.npz`.
    Member(Member),
}

/// A `.npy` event array, or the event array of an `.npz`, being read.
pub struct NpySource {
    pub(super) format: crate::formats::Format,
    pub(super) path: PathBuf,
    pub(super) info: StreamInfo,
    pub(super) body: Body,
    pub(super) decoder: Decoder,
    /// Records in the array, decoded so far, and read from the file so far.
    pub(super) count: u64,
    pub(super) read: u64,
    pub(super) fetched: u64,
    /// Offset of the first record: in the file (`.npy`) or in the member (`.npz`).
    pub(super) data_start: u64,
    /// `""` for `.npy`, `"events.npy "` for an `.npz` member, for error places.
    pub(super) place: String,
    /// Records read but not yet decoded: `raw[raw_pos..]`.
    pub(super) raw: Vec<u8>,
    /// `raw`'s memory (its size set by the file's record size), held against the run's budget.
    pub(super) held: Reservation,
    pub(super) raw_pos: usize,
    pub(super) check: bool,
}

impl NpySource {
    fn record_place(&self, record: u64) -> String {
        format!(
            "{}byte {}",
            self.place,
            self.data_start + record * self.decoder.layout.itemsize as u64
        )
    }

    /// Reads the next chunk of records (about [`CHUNK_BYTES`], independent of the batch size, so reads are
    /// large) into `raw`.
    fn refill(&mut self) -> Result<()> {
        let size = self.decoder.layout.itemsize;
        let n = (self.count - self.fetched).min((CHUNK_BYTES / size).max(1) as u64) as usize;
        let (path, at) = (&self.path, self.data_start + self.fetched * size as u64);
        self.held.grow_to((n * size) as u64, || {
            format!("{}: byte {at}: {n} records of {size} bytes", path.display())
        })?;
        self.raw.resize(n * size, 0);
        self.raw_pos = 0;
        match &mut self.body {
            Body::Plain(r) => r.read_exact(&mut self.raw).map_err(|e| match e.kind() {
                std::io::ErrorKind::UnexpectedEof => Error::truncated(
                    &self.path,
                    format!("byte {}", self.data_start + self.fetched * size as u64),
                    "file ends inside the event records (truncated)",
                ),
                _ => Error::io(&self.path, e),
            })?,
            Body::Member(m) => m.fill(&mut self.raw)?,
        }
        self.fetched += n as u64;
        Ok(())
    }

    pub(super) fn next(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        if self.read == self.count {
            return Ok(0);
        }
        if self.raw_pos == self.raw.len() {
            self.refill()?;
        }
        let size = self.decoder.layout.itemsize;
        let n = ((self.raw.len() - self.raw_pos) / size).min(max.max(1));
        let raw = &self.raw[self.raw_pos..self.raw_pos + n * size];
        let before = out.len();
        let (w, h) = if self.check {
            (self.info.width as u32, self.info.height as u32)
        } else {
            (1 << 16, 1 << 16)
        };
        if self.decoder.decode_tonic(raw, out, w, h) {
            self.raw_pos += n * size;
            self.read += n as u64;
            return Ok(n);
        }
        let result = self.decoder.decode(raw, out).map_err(|(i, p)| (i as u64, p));
        let result = result.and_then(|()| {
            if !self.check {
                return Ok(());
            }
            let (w, h) = (self.info.width, self.info.height);
            match (before..out.len()).find(|&i| out.x[i] as usize >= w || out.y[i] as usize >= h) {
                Some(i) => Err(((i - before) as u64, String::new())),
                None => Ok(()),
            }
        });
        if let Err((i, problem)) = result {
            let place = self.record_place(self.read + i);
            let err = if problem.is_empty() {
                let k = before + i as usize;
                off_sensor(&self.path, place, out.x[k] as u64, out.y[k] as u64, &self.info)
            } else {
                Error::format(&self.path, place, problem)
            };
            out.t.truncate(before);
            out.x.truncate(before);
            out.y.truncate(before);
            out.p.truncate(before);
            return Err(err);
        }
        self.raw_pos += n * size;
        self.read += n as u64;
        Ok(n)
    }

    /// Back to the first record.
    pub(super) fn rewind(&mut self) -> Result<()> {
        match &mut self.body {
            Body::Plain(r) => {
                r.seek(SeekFrom::Start(self.data_start)).at(&self.path)?;
            }
            Body::Member(m) => {
                m.rewind()?;
                let _skip_held = self.held.limits().hold(
                    self.data_start,
                    format!(
                        "{}: {}the {}-byte header",
                        self.path.display(),
                        self.place,
                        self.data_start
                    ),
                )?;
                let mut skip = vec![0u8; self.data_start as usize];
                m.fill(&mut skip)?;
            }
        }
        self.read = 0;
        self.fetched = 0;
        self.raw.clear();
        self.raw_pos = 0;
        Ok(())
    }

    /// Width and height from the largest x and y (1×1 without events), then back to the first record.
    pub(super) fn scan_geometry(&mut self) -> Result<(usize, usize)> {
        self.check = false;
        let mut batch = EventBatch::with_capacity(1 << 16);
        let (mut mx, mut my, mut any) = (0u16, 0u16, false);
        loop {
            batch.clear();
            if self.next(&mut batch, 1 << 16)? == 0 {
                break;
            }
            any = true;
            mx = mx.max(batch.x.iter().copied().max().unwrap_or(0));
            my = my.max(batch.y.iter().copied().max().unwrap_or(0));
        }
        self.rewind()?;
        self.check = true;
        // Without events there is no largest pixel: the smallest sensor, 1×1.
        Ok(if any {
            (mx as usize + 1, my as usize + 1)
        } else {
            (1, 1)
        })
    }
}

impl EventSource for NpySource {
    fn format(&self) -> crate::formats::Format {
        self.format
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        self.next(out, max)
    }
}

/// Opens an `.npy` structured event array over `input`.
pub fn open_npy(mut input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let path = input.path.clone();
    input.reader.seek(SeekFrom::Start(0)).at(&path)?;
    let mut fill = PlainFill {
        r: &mut input.reader,
        path: &path,
    };
    let header = read_header(&mut fill, input.len, &path, &|o| format!("byte {o}"))?;
    let (layout, count) = check_events_header(&header, input.len - header.data_start).map_err(|p| {
        let kind = if is_short(&header, input.len - header.data_start) {
            ErrorKind::Truncated
        } else {
            ErrorKind::Malformed
        };
        Error::format_of(kind, &path, "byte 0", p)
    })?;
    let mut src = NpySource {
        format: Format::Npy,
        path,
        info: StreamInfo::mono(0, 0),
        body: Body::Plain(input.reader),
        decoder: Decoder {
            layout,
            ints: Vec::new(),
            floats: Vec::new(),
        },
        count,
        read: 0,
        fetched: 0,
        data_start: header.data_start,
        place: String::new(),
        raw: Vec::new(),
        held: Reservation::empty(&opts.limits),
        raw_pos: 0,
        check: true,
    };
    let (w, h) = match opts.sensor_size {
        Some(s) => s,
        None => src.scan_geometry()?,
    };
    let mut info = StreamInfo::mono(w, h);
    info.tool = String::new();
    src.info = apply_overrides(info, opts, false);
    Ok(Box::new(src))
}
