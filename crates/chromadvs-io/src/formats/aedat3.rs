//! AEDAT 3.1 (cAER / libcaer ≥ 2, `#!AER-DAT3.1`): reader and writer.
//!
//! # Layout
//! Header lines (CRLF; LF accepted on read) from `#!AER-DAT3.1` to `#!END-HEADER`: `#Format: RAW`,
//! `#Source <id>: <device>` (e.g. `DVS128`, `DAVIS346B`), `#Start-Time: …`. Then event packets, all
//! little-endian: a 28-byte header `i16 eventType, i16 eventSource, i32 eventSize, i32 eventTSOffset,
//! i32 eventTSOverflow, i32 eventCapacity, i32 eventNumber, i32 eventValid`, then `eventCapacity × eventSize`
//! bytes of which the first `eventNumber` events are used. A polarity event (type 1, 8 bytes) is
//! `u32 data, i32 timestamp`: data bit 0 = valid, bit 1 = polarity (1 = ON), bits 2–16 = y, bits 17–31 = x,
//! origin top-left (libcaer ≥ 2). Its 64-bit time is `eventTSOverflow << 31 | timestamp` (µs).
//!
//! # Reading
//! Polarity events with the valid bit become [`EventBatch`] entries (invalid ones are counted as skipped);
//! frame (2), IMU (3, 4) and special (0) packets are counted in [`Extras`] — special events of the
//! external-input kinds (libcaer types 2–4 and 6–13) as triggers — and every other packet type is skipped
//! and counted. When the header lists several sources, only polarity packets of the first are decoded.
//! Geometry comes from our `chromadvs-width/height` lines, else the `#Source` device name (DVS128, DAVIS128,
//! DAVIS208, DAVIS240A/B/C, DAVIS346A/B/Cbsi, DAVIS640), else `--sensor-size`, else it is an error.
//! AEDAT 3.0 (different bit layout, no end line) is refused with a clear message.
//!
//! # Writing
//! Polarity packets of at most 8192 events (64 KiB), one overflow counter per packet (a new packet starts
//! whenever `t >> 31` changes), so any time within ±2^62 µs round-trips exactly. The header names a
//! libcaer device when the size matches one (346×260 → `DAVIS346B`, 240×180 → `DAVIS240C`, 640×480 →
//! `DAVIS640`, 128×128 → `DVS128`, 208×192 → `DAVIS208`), else `chromadvs WxH`, and carries our
//! `#chromadvs-…` metadata lines (sensor, CFA, size, thresholds, parameters, tool).

use super::aedat2::{check_size, meta_lines, ByteStream, Meta, RUN};
use super::StreamInfo;
use super::{apply_overrides, off_sensor, EventSink, EventSource, Extras, Input, SinkOptions, SourceOptions};
use crate::bytes::{le_i16, le_i32, le_u32};
use crate::error::{Error, ErrorKind, Result};
use crate::event::EventBatch;
use crate::io::buffered::{SinkFile, WRITE_CHUNK};
use std::path::Path;

/// Bytes in a packet header.
const PACKET_HEADER: usize = 28;
/// Polarity packet type and event size.
const POLARITY: i16 = 1;
const POLARITY_SIZE: i32 = 8;
/// Events per packet the writer emits.
const MAX_PACKET_EVENTS: usize = 8192;
/// Source id the writer uses (cAER numbered its first device module 1).
const SOURCE_ID: i16 = 1;

/// Geometry of a libcaer device name (`#Source` description), first word, case-insensitive.
fn device_size(description: &str) -> Option<(usize, usize)> {
    let word = description.split_whitespace().next().unwrap_or("").to_ascii_uppercase();
    Some(match word.as_str() {
        "DVS128" | "DAVIS128" => (128, 128),
        "DAVIS208" => (208, 192),
        "DAVIS240" | "DAVIS240A" | "DAVIS240B" | "DAVIS240C" => (240, 180),
        "DAVIS346" | "DAVIS346A" | "DAVIS346B" | "DAVIS346C" | "DAVIS346CBSI" => (346, 260),
        "DAVIS640" => (640, 480),
        _ => return None,
    })
}

/// The `#Source` description the writer uses for a sensor size.
fn device_for(w: usize, h: usize) -> String {
    match (w, h) {
        (346, 260) => "DAVIS346B".into(),
        (240, 180) => "DAVIS240C".into(),
        (640, 480) => "DAVIS640".into(),
        (128, 128) => "DVS128".into(),
        (208, 192) => "DAVIS208".into(),
        (w, h) => format!("chromadvs {w}x{h}"),
    }
}

/// What the reader is in the middle of.
enum Pending {
    /// Between packets.
    None,
    /// A polarity packet: events still to decode, then padding bytes (`capacity − number` events) to skip.
    Polarity {
        events: u64,
        pad: u64,
        base: i64,
        decode: bool,
    },
    /// A special-event packet: events still to count, then padding.
    Special { events: u64, pad: u64 },
}

/// Streaming AEDAT 3.1 reader.
struct Aedat3Source {
    s: ByteStream,
    info: StreamInfo,
    w: u32,
    h: u32,
    /// Only polarity packets of this source are decoded (set when the header lists several sources).
    source: Option<i16>,
    pending: Pending,
    frames: u64,
    imu: u64,
    triggers: u64,
    skipped: Extras,
}

/// Opens an AEDAT 3.1 reader: parses the header up to `#!END-HEADER`.
pub fn open(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let mut s = ByteStream::new(input, &opts.limits)?;
    let path = s.path.clone();
    let mut meta = Meta::default();
    let mut sources: Vec<(i16, String)> = Vec::new();
    let mut first = true;
    let mut ended = false;
    while let Some(line) = s.header_line()? {
        let text = &line.text;
        if first {
            let version = String::from_utf8_lossy(&text[..text.len().min(40)]).trim().to_string();
            if version.starts_with("!AER-DAT3.0") {
                return Err(Error::unsupported(
                    &path,
                    "byte 0",
                    "AEDAT 3.0 is not supported (only 3.1; its bit layout and header differ): convert it with DV",
                ));
            }
            if version != "!AER-DAT3.1" {
                return Err(Error::format(
                    &path,
                    "byte 0",
                    format!("not an AEDAT 3.1 file (first line is '#{version}', expected '#!AER-DAT3.1')"),
                ));
            }
            first = false;
            continue;
        }
        if text.as_slice() == b"!END-HEADER" {
            ended = true;
            break;
        }
        if meta.take(&path, &line)? {
            s.hold_meta(meta.bytes(), line.offset)?;
            continue;
        }
        if let Some(rest) = text.strip_prefix(b"Source ") {
            let rest = String::from_utf8_lossy(rest);
            let (id, desc) = rest.split_once(':').unwrap_or((&rest, ""));
            // A line without a numeric id names no source packets could refer to: ignore it.
            if let Ok(id) = id.trim().parse::<i16>() {
                sources.push((id, desc.trim().to_string()));
            }
        }
    }
    if first {
        return Err(Error::format(
            &path,
            "byte 0",
            "not an AEDAT 3.1 file (no '#!AER-DAT3.1' line)",
        ));
    }
    if !ended {
        return Err(Error::format(
            &path,
            format!("byte {}", s.offset()),
            "the header has no '#!END-HEADER' line",
        ));
    }
    let mut info = StreamInfo::mono(0, 0);
    info.tool = String::new();
    if let Some((_, desc)) = sources.first() {
        info.sensor_name = desc.clone();
        if let Some((w, h)) = device_size(desc) {
            info.width = w;
            info.height = h;
        }
    }
    let has_cfa = meta.apply(&mut info);
    let info = apply_overrides(info, opts, has_cfa);
    if info.width == 0 || info.height == 0 {
        let why = match sources.first() {
            Some((_, d)) => format!("the source '{d}' is not a device this reader knows"),
            None => "the header has no '#Source' line".to_string(),
        };
        return Err(Error::format(
            &path,
            "header",
            format!("unknown sensor size: {why} and no chromadvs size lines; pass --sensor-size WxH"),
        ));
    }
    check_size(&path, info.width, info.height)?;
    let source = if sources.len() > 1 { Some(sources[0].0) } else { None };
    Ok(Box::new(Aedat3Source {
        s,
        w: info.width as u32,
        h: info.height as u32,
        info,
        source,
        pending: Pending::None,
        frames: 0,
        imu: 0,
        triggers: 0,
        skipped: Extras::default(),
    }))
}

/// Decodes polarity events from `data` (whole events only) until `want` are appended. Returns (events used,
/// appended, invalid skipped) or the index and pixel of an event off the sensor.
fn decode_polarity(
    data: &[u8],
    base: i64,
    w: u32,
    h: u32,
    out: &mut EventBatch,
    want: usize,
) -> std::result::Result<(usize, usize, u64), (usize, u32, u32)> {
    let (mut used, mut made, mut invalid) = (0usize, 0usize, 0u64);
    for e in data.chunks_exact(8) {
        if made == want {
            break;
        }
        let d = le_u32(e, 0);
        let ts = le_u32(e, 4);
        used += 1;
        if d & 1 == 0 {
            invalid += 1;
            continue;
        }
        let x = d >> 17;
        let y = (d >> 2) & 0x7FFF;
        if x >= w || y >= h {
            return Err((used - 1, x, y));
        }
        // Timestamps are 31-bit; the overflow counter holds the rest.
        out.t.push(base.wrapping_add((ts & 0x7FFF_FFFF) as i64));
        out.x.push(x as u16);
        out.y.push(y as u16);
        out.p.push(d & 2 != 0);
        made += 1;
    }
    Ok((used, made, invalid))
}

/// The common case, in two passes: if every event of `data` is valid and on the sensor, appends them all and
/// returns true; otherwise appends nothing and returns false (the caller decodes event by event).
fn decode_plain(data: &[u8], base: i64, w: u32, h: u32, out: &mut EventBatch) -> bool {
    let bad = data.chunks_exact(8).fold(false, |bad, e| {
        let d = le_u32(e, 0);
        bad | (d & 1 == 0) | (d >> 17 >= w) | ((d >> 2) & 0x7FFF >= h)
    });
    if bad {
        return false;
    }
    out.t.extend(
        data.chunks_exact(8)
            .map(|e| base.wrapping_add((le_u32(e, 4) & 0x7FFF_FFFF) as i64)),
    );
    out.x.extend(data.chunks_exact(8).map(|e| (le_u32(e, 0) >> 17) as u16));
    out.y
        .extend(data.chunks_exact(8).map(|e| ((le_u32(e, 0) >> 2) & 0x7FFF) as u16));
    out.p.extend(data.chunks_exact(8).map(|e| e[0] & 2 != 0));
    true
}

impl Aedat3Source {
    /// Reads and checks the next packet header; false at a clean end of the file.
    fn next_packet(&mut self) -> Result<bool> {
        let at = self.s.offset();
        if !self.s.ensure(PACKET_HEADER)? {
            let left = self.s.available().len();
            if left == 0 {
                return Ok(false);
            }
            return Err(Error::truncated(
                &self.s.path,
                format!("byte {at}"),
                format!("truncated packet header: {left} bytes left, a header is 28"),
            ));
        }
        let hd = &self.s.available()[..PACKET_HEADER];
        let (ty, source) = (le_i16(hd, 0), le_i16(hd, 2));
        let (size, ts_offset, overflow) = (le_i32(hd, 4), le_i32(hd, 8), le_i32(hd, 12));
        let (capacity, number, valid) = (le_i32(hd, 16), le_i32(hd, 20), le_i32(hd, 24));
        self.s.consume(PACKET_HEADER);
        let bad =
            |problem: String| Error::format(&self.s.path, format!("byte {at}"), format!("packet header: {problem}"));
        if size <= 0 || capacity < 0 || number < 0 || number > capacity || valid < 0 || valid > number {
            return Err(bad(format!(
                "inconsistent sizes (event size {size}, capacity {capacity}, number {number}, valid {valid})"
            )));
        }
        let payload = capacity as u64 * size as u64;
        if payload > self.s.remaining() {
            return Err(bad(format!(
                "{capacity} events of {size} bytes ({payload} bytes) run past the end of the file ({} bytes left)",
                self.s.remaining()
            ))
            .with_kind(ErrorKind::Truncated));
        }
        let pad = (capacity - number) as u64 * size as u64;
        match ty {
            POLARITY => {
                if size != POLARITY_SIZE || ts_offset != 4 {
                    return Err(bad(format!(
                        "polarity events must be 8 bytes with the timestamp at byte 4 (got size {size}, offset \
                         {ts_offset})"
                    )));
                }
                let decode = self.source.is_none_or(|s| s == source);
                if !decode {
                    self.skipped.skip("polarity events from other sources", valid as u64);
                }
                self.pending = Pending::Polarity {
                    events: number as u64,
                    pad,
                    base: (overflow as i64) << 31,
                    decode,
                };
            }
            0 if size == 8 => {
                self.pending = Pending::Special {
                    events: number as u64,
                    pad,
                };
            }
            _ => {
                match ty {
                    0 => self.skipped.skip("special events", valid as u64),
                    2 => self.frames += valid as u64,
                    3 | 4 => self.imu += valid as u64,
                    5 => self.skipped.skip("sample events", valid as u64),
                    6 => self.skipped.skip("ear events", valid as u64),
                    7 => self.skipped.skip("configuration events", valid as u64),
                    8..=11 => self.skipped.skip("point events", valid as u64),
                    12 => self.skipped.skip("spike events", valid as u64),
                    13 => self.skipped.skip("matrix events", valid as u64),
                    t => self.skipped.skip(&format!("type {t} events"), valid as u64),
                }
                self.s.skip(payload)?;
            }
        }
        Ok(true)
    }

    /// Counts the special events of a packet (a few bytes at a time, no allocation).
    fn count_special(&mut self, events: u64) -> Result<u64> {
        if !self.s.ensure(8)? {
            return Err(self.truncated());
        }
        let data = self.s.available();
        let n = ((data.len() / 8) as u64).min(events) as usize;
        for e in data[..n * 8].chunks_exact(8) {
            let d = le_u32(e, 0);
            if d & 1 == 0 {
                continue;
            }
            match (d >> 1) & 0x7F {
                2..=4 | 6..=13 => self.triggers += 1,
                _ => self.skipped.skip("special events", 1),
            }
        }
        self.s.consume(n * 8);
        Ok(events - n as u64)
    }

    fn truncated(&self) -> Error {
        Error::truncated(
            &self.s.path,
            format!("byte {}", self.s.offset()),
            "truncated packet: the file ends inside its events",
        )
    }
}

impl EventSource for Aedat3Source {
    fn format(&self) -> crate::formats::Format {
        crate::formats::Format::Aedat3
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let mut made = 0;
        while made < max {
            match self.pending {
                Pending::None => {
                    if !self.next_packet()? {
                        break;
                    }
                }
                Pending::Special { events, pad } => {
                    if events > 0 {
                        let left = self.count_special(events)?;
                        self.pending = Pending::Special { events: left, pad };
                    } else {
                        self.s.skip(pad)?;
                        self.pending = Pending::None;
                    }
                }
                Pending::Polarity {
                    events,
                    pad,
                    base,
                    decode,
                } => {
                    if events == 0 {
                        self.s.skip(pad)?;
                        self.pending = Pending::None;
                        continue;
                    }
                    if !decode {
                        self.s.skip(events * 8)?;
                        self.pending = Pending::Polarity {
                            events: 0,
                            pad,
                            base,
                            decode,
                        };
                        continue;
                    }
                    if !self.s.ensure(8)? {
                        return Err(self.truncated());
                    }
                    let data = self.s.available();
                    let whole = ((data.len() / 8) as u64).min(events) as usize;
                    let run = (max - made).min(whole).min(RUN);
                    if decode_plain(&data[..run * 8], base, self.w, self.h, out) {
                        self.s.consume(run * 8);
                        made += run;
                        self.pending = Pending::Polarity {
                            events: events - run as u64,
                            pad,
                            base,
                            decode,
                        };
                        continue;
                    }
                    match decode_polarity(&data[..run * 8], base, self.w, self.h, out, max - made) {
                        Ok((used, n, invalid)) => {
                            self.s.consume(used * 8);
                            made += n;
                            if invalid > 0 {
                                self.skipped.skip("invalid polarity events", invalid);
                            }
                            self.pending = Pending::Polarity {
                                events: events - used as u64,
                                pad,
                                base,
                                decode,
                            };
                        }
                        Err((i, x, y)) => {
                            let at = self.s.offset() + (i * 8) as u64;
                            return Err(off_sensor(
                                &self.s.path,
                                format!("byte {at}"),
                                x as u64,
                                y as u64,
                                &self.info,
                            ));
                        }
                    }
                }
            }
        }
        Ok(made)
    }

    fn extras(&self) -> Extras {
        Extras {
            frames: self.frames,
            imu: self.imu,
            triggers: self.triggers,
            skipped: self.skipped.skipped.clone(),
        }
    }
}

/// Streaming AEDAT 3.1 writer.
struct Aedat3Sink {
    out: SinkFile,
    w: u32,
    h: u32,
    /// Where the open packet's header sits in `buf`, its event count and overflow counter.
    packet: Option<(usize, u32, i32)>,
}

/// Creates an AEDAT 3.1 writer.
pub fn create(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    if info.width > 32_768 || info.height > 32_768 {
        return Err(Error::param(
            "sensor size",
            format!("{}x{} does not fit AEDAT 3.1's 15-bit x and y", info.width, info.height),
        ));
    }
    let mut head = String::from("#!AER-DAT3.1\r\n#Format: RAW\r\n");
    head.push_str(&format!(
        "#Source {SOURCE_ID}: {}\r\n",
        device_for(info.width, info.height)
    ));
    head.push_str(&format!("#Start-Time: {}\r\n", start_time_utc()));
    for l in meta_lines(info) {
        head.push('#');
        head.push_str(&l);
        head.push_str("\r\n");
    }
    head.push_str("#!END-HEADER\r\n");
    let mut out = SinkFile::create(path, &opts.outputs, WRITE_CHUNK + MAX_PACKET_EVENTS * 8 + PACKET_HEADER)?;
    out.buf.extend_from_slice(head.as_bytes());
    Ok(Box::new(Aedat3Sink {
        out,
        w: info.width as u32,
        h: info.height as u32,
        packet: None,
    }))
}

/// The current time as `%Y-%m-%d %H:%M:%S (TZ+0000)` in UTC, as the `#Start-Time` line wants it.
fn start_time_utc() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs() as i64);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + (month <= 2) as i64;
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} (TZ+0000)",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

impl Aedat3Sink {
    /// Writes the open packet's header in place.
    fn close_packet(&mut self) {
        if let Some((at, n, overflow)) = self.packet.take() {
            let mut h = [0u8; PACKET_HEADER];
            h[0..2].copy_from_slice(&POLARITY.to_le_bytes());
            h[2..4].copy_from_slice(&SOURCE_ID.to_le_bytes());
            h[4..8].copy_from_slice(&POLARITY_SIZE.to_le_bytes());
            h[8..12].copy_from_slice(&4i32.to_le_bytes());
            h[12..16].copy_from_slice(&overflow.to_le_bytes());
            for f in [16, 20, 24] {
                h[f..f + 4].copy_from_slice(&(n as i32).to_le_bytes());
            }
            self.out.buf[at..at + PACKET_HEADER].copy_from_slice(&h);
        }
    }
}

impl EventSink for Aedat3Sink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        let n = batch.len();
        let mut i = 0;
        while i < n {
            let (t, x, y) = (batch.t[i], batch.x[i] as u32, batch.y[i] as u32);
            if x >= self.w || y >= self.h {
                return Err(Error::param(
                    "event",
                    format!("x={x}, y={y} lies outside the {}x{} sensor", self.w, self.h),
                ));
            }
            let Ok(overflow) = i32::try_from(t >> 31) else {
                return Err(Error::param(
                    "events",
                    format!("t={t} µs is beyond AEDAT 3.1's 2^62 µs range"),
                ));
            };
            let count = match self.packet {
                Some((_, count, o)) if o == overflow && (count as usize) < MAX_PACKET_EVENTS => count,
                _ => {
                    self.close_packet();
                    self.out.flush_if_full()?;
                    self.packet = Some((self.out.buf.len(), 0, overflow));
                    self.out.buf.extend_from_slice(&[0u8; PACKET_HEADER]);
                    0
                }
            };
            // A run of events with this overflow counter, on the sensor, up to the packet's room; event i
            // qualifies, so the run is never empty.
            let end = n.min(i + (MAX_PACKET_EVENTS - count as usize));
            let old = self.out.buf.len();
            self.out.buf.resize(old + (end - i) * 8, 0);
            let (w, h) = (self.w, self.h);
            let mut done = 0;
            let events = batch.t[i..end]
                .iter()
                .zip(&batch.x[i..end])
                .zip(&batch.y[i..end])
                .zip(&batch.p[i..end]);
            for ((((&t, &x), &y), &p), o) in events.zip(self.out.buf[old..].chunks_exact_mut(8)) {
                let (x, y) = (x as u32, y as u32);
                if x >= w || y >= h || t >> 31 != overflow as i64 {
                    break;
                }
                // Data then timestamp, both little-endian: one 64-bit store.
                let data = (x << 17) | (y << 2) | ((p as u32) << 1) | 1;
                let record = (((t & 0x7FFF_FFFF) as u64) << 32) | u64::from(data);
                o.copy_from_slice(&record.to_le_bytes());
                done += 1;
            }
            self.out.buf.truncate(old + done * 8);
            if let Some((_, c, _)) = &mut self.packet {
                *c += done as u32;
            }
            i += done;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        self.close_packet();
        self.out.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::test_support::{read_in_batches, split_at, write_as};
    use crate::formats::Format;
    use crate::formats::{open_input, read_all};
    use crate::sensor::Cfa;
    use proptest::prelude::*;

    /// Opens bytes as aedat3 (forced, so files of the other version reach this reader too).
    fn src(bytes: Vec<u8>, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
        let opts = SourceOptions {
            format: Some("aedat3".parse().unwrap()),
            ..opts.clone()
        };
        open_input(Input::from_bytes("t.aedat", bytes), &opts)
    }

    fn header(source: &str) -> Vec<u8> {
        format!("#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: {source}\r\n#Start-Time: 2017-01-01 00:00:00 (TZ+0100)\r\n#!END-HEADER\r\n")
            .into_bytes()
    }

    #[allow(clippy::too_many_arguments)]
    fn packet(ty: i16, src: i16, size: i32, ovf: i32, cap: i32, num: i32, valid: i32, payload: &[u8]) -> Vec<u8> {
        let mut v = Vec::new();
        v.extend(ty.to_le_bytes());
        v.extend(src.to_le_bytes());
        v.extend(size.to_le_bytes());
        v.extend(4i32.to_le_bytes());
        v.extend(ovf.to_le_bytes());
        v.extend(cap.to_le_bytes());
        v.extend(num.to_le_bytes());
        v.extend(valid.to_le_bytes());
        v.extend_from_slice(payload);
        v
    }

    /// A polarity event per libcaer `polarity.h`.
    fn pol(x: u32, y: u32, on: bool, valid: bool, ts: i32) -> Vec<u8> {
        let d = (x << 17) | (y << 2) | ((on as u32) << 1) | valid as u32;
        let mut v = d.to_le_bytes().to_vec();
        v.extend(ts.to_le_bytes());
        v
    }

    #[test]
    fn hand_built_packets_decode_per_the_spec() {
        let mut b = header("DVS128");
        let mut p = pol(5, 7, true, true, 100);
        p.extend(pol(1, 1, false, false, 101)); // invalid: skipped
        p.extend(pol(127, 127, false, true, 0x7FFF_FFFF));
        p.extend([0xAAu8; 8]); // capacity 4, number 3: one unused slot
        b.extend(packet(1, 1, 8, 3, 4, 3, 2, &p));
        // A special packet: timestamp wrap (type 0) and an external rising edge (type 2).
        let mut sp = (1u32).to_le_bytes().to_vec();
        sp.extend(5i32.to_le_bytes());
        sp.extend(((2u32 << 1) | 1).to_le_bytes());
        sp.extend(6i32.to_le_bytes());
        b.extend(packet(0, 1, 8, 0, 2, 2, 2, &sp));
        b.extend(packet(2, 1, 40, 0, 1, 1, 1, &[0u8; 40])); // one frame (content not decoded)
        b.extend(packet(3, 1, 36, 0, 2, 2, 2, &[0u8; 72])); // two IMU6 samples
        b.extend(packet(1, 1, 8, 4, 1, 1, 1, &pol(0, 0, true, true, 3)));
        let mut s = src(b, &SourceOptions::default()).unwrap();
        assert_eq!(s.format(), "aedat3");
        assert_eq!((s.info().width, s.info().height), (128, 128));
        assert_eq!(s.info().sensor_name, "DVS128");
        let ev = read_all(s.as_mut()).unwrap();
        assert_eq!(ev.x, vec![5, 127, 0]);
        assert_eq!(ev.y, vec![7, 127, 0]);
        assert_eq!(ev.p, vec![true, false, true]);
        let o3 = 3i64 << 31;
        assert_eq!(ev.t, vec![o3 + 100, o3 + 0x7FFF_FFFF, (4i64 << 31) + 3]);
        let x = s.extras();
        assert_eq!((x.frames, x.imu, x.triggers), (1, 2, 1));
        assert_eq!(
            x.skipped,
            vec![
                ("invalid polarity events".to_string(), 1),
                ("special events".to_string(), 1)
            ]
        );
    }

    #[test]
    fn several_sources_decode_only_the_first() {
        let mut b = b"#!AER-DAT3.1\n#Format: RAW\n#Source 2: DAVIS240C\n#Source 5: DAVIS346B\n#!END-HEADER\n".to_vec();
        b.extend(packet(1, 5, 8, 0, 1, 1, 1, &pol(300, 200, true, true, 1)));
        b.extend(packet(1, 2, 8, 0, 1, 1, 1, &pol(239, 179, true, true, 2)));
        let mut s = src(b, &SourceOptions::default()).unwrap();
        assert_eq!((s.info().width, s.info().height), (240, 180));
        let ev = read_all(s.as_mut()).unwrap();
        assert_eq!((ev.x, ev.y, ev.t), (vec![239], vec![179], vec![2]));
        assert_eq!(
            s.extras().skipped,
            vec![("polarity events from other sources".to_string(), 1)]
        );
    }

    #[test]
    fn bad_input_gives_errors_naming_the_place() {
        let h = header("DAVIS346B");
        let hl = h.len();
        let err = |b: Vec<u8>| {
            read_all(src(b, &SourceOptions::default()).unwrap().as_mut())
                .unwrap_err()
                .to_string()
        };
        // Capacity 2^31 - 1 events: refused before anything is allocated.
        let mut b = h.clone();
        b.extend(packet(1, 1, 8, 0, i32::MAX, 1, 1, &pol(0, 0, true, true, 0)));
        let e = err(b);
        assert!(
            e.contains(&format!("byte {hl}")) && e.contains("run past the end"),
            "{e}"
        );
        let mut b = h.clone();
        b.extend(packet(1, 1, 8, 0, 1, 2, 1, &pol(0, 0, true, true, 0)));
        assert!(err(b).contains("inconsistent sizes"));
        let mut b = h.clone();
        b.extend(packet(1, 1, 8, 0, 1, 1, 1, &pol(0, 0, true, true, 0)));
        b.extend([1u8, 0, 0]);
        let e = err(b);
        assert!(
            e.contains(&format!("byte {}", hl + 36)) && e.contains("truncated packet header"),
            "{e}"
        );
        let mut b = h.clone();
        b.extend(packet(1, 1, 8, 0, 1, 1, 1, &pol(346, 0, true, true, 0)));
        assert!(err(b).contains("outside the 346x260 sensor"));
        let e = src(b"#!AER-DAT3.0\r\n#!END-HEADER\r\n".to_vec(), &SourceOptions::default())
            .err()
            .unwrap();
        assert_eq!(e.kind(), crate::error::ErrorKind::Unsupported, "{e}");
        assert!(e.to_string().contains("convert it with DV"), "{e}");
        let e = src(
            b"#!AER-DAT3.1\r\n#Source 1: DVS128\r\n".to_vec(),
            &SourceOptions::default(),
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("#!END-HEADER"), "{e}");
        let e = src(header("Mystery"), &SourceOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("--sensor-size") && e.contains("Mystery"), "{e}");
        let opts = SourceOptions {
            sensor_size: Some((10, 10)),
            ..Default::default()
        };
        assert_eq!(src(header("Mystery"), &opts).unwrap().info().width, 10);
    }

    #[test]
    fn writer_bytes_follow_the_spec() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.aedat");
        let info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
        let b = EventBatch {
            t: vec![5, (1 << 31) + 9],
            x: vec![345, 0],
            y: vec![259, 1],
            p: vec![true, false],
        };
        write_as(&path, Format::Aedat3, &info, &[b]).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.starts_with("#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: DAVIS346B\r\n#Start-Time: "));
        assert!(text.contains("\r\n#chromadvs-cfa: RG/GB\r\n"));
        let end = b"#!END-HEADER\r\n";
        let at = bytes.windows(end.len()).position(|w| w == end).unwrap() + end.len();
        let mut expect = packet(1, 1, 8, 0, 1, 1, 1, &pol(345, 259, true, true, 5));
        expect.extend(packet(1, 1, 8, 1, 1, 1, 1, &pol(0, 1, false, true, 9)));
        assert_eq!(&bytes[at..], &expect[..]);
    }

    #[test]
    fn start_time_is_well_formed() {
        let s = start_time_utc();
        assert_eq!(s.len(), "2026-01-02 03:04:05 (TZ+0000)".len(), "{s}");
        assert!(
            s.ends_with(" (TZ+0000)") && s.as_bytes()[4] == b'-' && s.as_bytes()[13] == b':',
            "{s}"
        );
    }

    #[test]
    fn corrupt_and_truncated_files_give_errors_not_panics() {
        use crate::formats::fuzzing::{checked_decode, Mutator};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.aedat");
        let info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
        let n = 300;
        let ev = EventBatch {
            t: (0..n).map(|i| (i as i64) << 26).collect(),
            x: (0..n).map(|i| (i % 346) as u16).collect(),
            y: (0..n).map(|i| (i % 260) as u16).collect(),
            p: (0..n).map(|i| i % 2 == 0).collect(),
        };
        write_as(&path, Format::Aedat3, &info, &[ev]).unwrap();
        let written = std::fs::read(&path).unwrap();
        // Every packet kind the reader handles.
        let mut mixed = header("DAVIS240C");
        for i in 0..20u32 {
            let mut p = pol(i % 240, i % 180, true, i % 5 != 0, i as i32);
            p.extend(pol(239, 179, false, true, i as i32 + 1));
            mixed.extend(packet(1, 1, 8, i as i32, 2, 2, 2, &p));
            let mut sp = ((i % 14) << 1 | 1).to_le_bytes().to_vec();
            sp.extend((i as i32).to_le_bytes());
            mixed.extend(packet(0, 1, 8, 0, 1, 1, 1, &sp));
            mixed.extend(packet(2, 1, 20, 0, 1, 1, 1, &[0u8; 20]));
            mixed.extend(packet(12, 1, 8, 0, 1, 1, 1, &[0u8; 8]));
        }
        // Forced, so that cut or mutated magic bytes still reach this decoder.
        let opts = SourceOptions {
            format: Some("aedat3".parse().unwrap()),
            ..Default::default()
        };
        for (k, bytes) in [written, mixed].into_iter().enumerate() {
            for cut in 0..bytes.len() {
                checked_decode("c.aedat", bytes[..cut].to_vec(), &opts).unwrap();
            }
            let mut m = Mutator::new(99 + k as u64);
            for _ in 0..if cfg!(debug_assertions) { 300 } else { 3000 } {
                checked_decode("c.aedat", m.mutate(&bytes), &opts).unwrap();
            }
        }
    }

    fn arb_stream() -> impl Strategy<Value = (StreamInfo, EventBatch, Vec<usize>)> {
        let sensor = prop_oneof![
            Just(StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap())),
            Just(StreamInfo::mono(128, 128)),
            Just(StreamInfo::new(188, 192, Cfa::parse("RG/BW").unwrap())),
            (1usize..=32_768, 1usize..=32_768).prop_map(|(w, h)| StreamInfo::mono(w, h)),
        ];
        (sensor, -(1i64 << 61)..(1i64 << 61), 0usize..400).prop_flat_map(|(info, t0, n)| {
            let (w, h) = (info.width as u16, info.height as u16);
            let steps = prop::collection::vec(
                prop_oneof![8 => 0i64..20, 1 => -5i64..0, 1 => -(1i64 << 40)..=(1i64 << 40)],
                n,
            );
            let xs = prop::collection::vec(prop_oneof![Just(0u16), Just(w - 1), 0..w], n);
            let ys = prop::collection::vec(prop_oneof![Just(0u16), Just(h - 1), 0..h], n);
            let ps = prop::collection::vec(any::<bool>(), n);
            let cuts = prop::collection::vec(0usize..=n, 0..4);
            (Just(info), Just(t0), steps, xs, ys, ps, cuts).prop_map(|(mut info, t0, steps, x, y, p, cuts)| {
                let mut now = t0;
                let t = steps
                    .into_iter()
                    .map(|s| {
                        now += s;
                        now
                    })
                    .collect();
                info.sensor_name = "prop\t\"sensor\"".into();
                info.theta_on = 0.3;
                info.params = vec![("k".into(), "v\r\n#!END-HEADER".into())];
                (info, EventBatch { t, x, y, p }, cuts)
            })
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(if cfg!(debug_assertions) { 48 } else { 256 }))]
        #[test]
        fn round_trip_is_exact((info, events, mut cuts) in arb_stream(), max in 1usize..50) {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("p.aedat");
            cuts.sort_unstable();
            write_as(&path, Format::Aedat3, &info, &split_at(&events, &cuts)).unwrap();
            let mut s = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
            let mut want = info.clone();
            want.sensor_name = info.sensor_name.clone();
            prop_assert_eq!(s.info(), &want);
            prop_assert_eq!(&read_in_batches(s.as_mut(), max), &events);
            prop_assert_eq!(s.extras(), Extras::default());
        }
    }
}
