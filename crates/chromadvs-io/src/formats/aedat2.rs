//! jAER AEDAT 2.0 (`.aedat`): reader and writer, plus the buffered byte stream and the `chromadvs-*` metadata
//! header lines that the AEDAT 3.1 module shares.
//!
//! # Layout
//! A header of ASCII lines, each starting with `#` and ending CRLF (LF alone is accepted on read), the first
//! being `#!AER-DAT2.0`; jAER (since 2016) ends it with `#End Of ASCII Header`, otherwise it ends at the first
//! line start that is not `#`. Then 8-byte records, big-endian: `u32 address, u32 timestamp` (µs).
//!
//! The address layout depends on the camera, named by the `# AEChip: <java class>` line:
//! * DAVIS family (DAVIS240 240×180, DAVIS346 346×260 incl. `Davis346B`/`red`/`BColor`/`redColor`, DAVIS640
//!   640×480; jAER `DavisChip`): bit 31 = 1 is an APS sample (bits 11–10 = 3 with bit 31: an IMU word, 7 per
//!   sample); otherwise bit 10 = 1 is an external-input (special) event, else a DVS event with y in bits 30–22,
//!   x in bits 21–12 and polarity in bit 11 (1 = ON).
//! * DVS128 (`DVS128`, `Tmpdiff128`): bit 15 = 1 is a sync/special event, else y in bits 14–8, x in bits 7–1
//!   and polarity in bit 0, where **raw 0 is ON** (jAER's `setFliptype(true)`, "the ON events have raw
//!   polarity 0"; iniVation's AEDAT 1.0 page says 1 = ON, but jAER wrote these files).
//!
//! In both, jAER keeps `x_jaer = W-1-raw_x`, `y_jaer = raw_y` with y up; in our top-left image coordinates
//! (x right, y down) that is `x = W-1-raw_x`, `y = H-1-raw_y`, exactly what tonic's `read_davis_346` and v2e's
//! writer do. Colour classes (`Davis346BColor`, `Davis346redColor`, `Davis640Color`) declare jAER's
//! `{G, B, G, R}` (lower-left, lower-right, upper-right, upper-left of each 2×2 cell, y up), which in image
//! coordinates is `RG/GB`: R at even x, even y.
//!
//! # Reading
//! DVS events become [`EventBatch`] entries; APS samples, IMU words and special events are skipped and counted in
//! [`Extras`] (frames are counted as APS reset reads of the pixel whose reset read came first, i.e. once per
//! full readout). Timestamps are 32-bit µs: every record's time is unwrapped against the previous one by the
//! nearest 32-bit step, so a big backwards jump (more than 2^31 µs) is a wrap and small backward jitter stays.
//! Geometry comes from our `chromadvs-width/height` lines, else the chip class, else `--sensor-size`; a file
//! with none of them is an error (coordinates cannot be flipped without the size).
//!
//! # Writing
//! `# AEChip:` names the camera: 346×260 with an `RG/GB` CFA → `Davis346BColor`, other 346×260 → `Davis346B`,
//! 240×180 → `DAVIS240C`, 640×480 → `Davis640Color` / `Davis640`, 128×128 → `DVS128` (DVS128 layout); any other
//! size uses the DAVIS layout under the non-jAER class name `chromadvs.DavisLayoutWxH` (up to 1024×512, the
//! address bits). Our metadata goes into `# chromadvs-…` lines that other readers ignore:
//! * `chromadvs-time-base-us`: the file holds the low 32 bits of each time (`t mod 2^32`); this line holds
//!   the multiple of 2^32 below the first event, so our reader restores absolute 64-bit times exactly.
//! * `chromadvs-filler-address`: records with this address are padding, not events (our reader drops them;
//!   jAER sees an external-input event). They are written in two rare cases: before the first event when its
//!   first byte would be `#` (0x23, raw y 140–143) — readers without the end-of-header line, such as tonic,
//!   would take it for a header line — and every 2^30 µs inside a gap of 2^31 µs or more, which 32-bit
//!   timestamps could not span. Gaps over 2^40 µs (12.7 days) are an error. tonic counts such fillers as events.

use super::{apply_overrides, off_sensor, EventSink, EventSource, Extras, Input, ReadSeek, SinkOptions};
use super::{SourceOptions, StreamInfo};
use crate::bytes::be_u32;
use crate::error::{Error, Result, ResultExt};
use crate::event::EventBatch;
use crate::io::buffered::{SinkFile, WRITE_CHUNK};
use crate::limits::{Limits, Reservation};
use crate::sensor::Cfa;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

// ---------------------------------------------------------------------------------------------------------
// Shared with AEDAT 3.1: a chunked byte stream and the chromadvs metadata lines.
// ---------------------------------------------------------------------------------------------------------

/// Size of the read buffer (2 MiB): every refill asks for at least 1 MiB, so it bypasses the input's own
/// 1 MiB `BufReader` instead of being copied through it, and decode loops work on long slices.
pub(super) const READ_BUFFER: usize = 2 << 20;

/// Records or events handled per fast-path run: small enough to stay in cache between the check and the
/// decode passes.
pub(super) const RUN: usize = 4096;

/// Longest header line kept, in bytes; longer lines (jAER's XML dumps never are) are cut.
const MAX_LINE_BYTES: usize = 1 << 20;

/// Most metadata bytes kept from a header, so a hostile header cannot fill memory.
const MAX_META_BYTES: usize = 16 << 20;

/// A forward byte stream over an [`Input`] with one fixed 1 MiB buffer, so decoders work on slices.
pub(super) struct ByteStream {
    /// File name for messages.
    pub path: PathBuf,
    reader: Box<dyn ReadSeek>,
    len: u64,
    buf: Vec<u8>,
    start: usize,
    end: usize,
    /// File offset of `buf[0]`.
    buf_off: u64,
    /// `buf`'s memory, held against the run's budget.
    _held: Reservation,
    /// The longest header line's text, held against the run's budget.
    line_held: Reservation,
    /// The `chromadvs-*` metadata kept from the header ([`ByteStream::hold_meta`]).
    meta_held: Reservation,
}

/// One header line: where it started and its text without the leading `#` and the line end.
pub(super) struct HeaderLine {
    /// Byte offset of the `#`.
    pub offset: u64,
    /// The text (cut at [`MAX_LINE_BYTES`]).
    pub text: Vec<u8>,
}

impl ByteStream {
    /// Wraps an input, its buffer reserved from `limits`; nothing is read yet.
    pub fn new(input: Input, limits: &Limits) -> Result<ByteStream> {
        let n = (READ_BUFFER as u64).min(input.len);
        let _held = limits.hold(n, format!("{}: a {n}-byte read buffer", input.path.display()))?;
        Ok(ByteStream {
            _held,
            line_held: Reservation::empty(limits),
            meta_held: Reservation::empty(limits),
            path: input.path,
            reader: input.reader,
            len: input.len,
            buf: vec![0u8; READ_BUFFER],
            start: 0,
            end: 0,
            buf_off: 0,
        })
    }

    /// Holds `bytes` of metadata kept from the header ([`Meta::bytes`]) against the run's budget.
    pub fn hold_meta(&mut self, bytes: usize, at: u64) -> Result<()> {
        let path = &self.path;
        self.meta_held.grow_to(bytes as u64, || {
            format!("{}: byte {at}: {bytes} bytes of chromadvs header lines", path.display())
        })
    }

    /// File offset of the next unread byte.
    pub fn offset(&self) -> u64 {
        self.buf_off + self.start as u64
    }

    /// Bytes after the next unread one, by the input's length.
    pub fn remaining(&self) -> u64 {
        self.len.saturating_sub(self.offset())
    }

    /// The buffered, unread bytes.
    pub fn available(&self) -> &[u8] {
        &self.buf[self.start..self.end]
    }

    /// Marks `n` buffered bytes as read (`n` at most `available().len()`).
    pub fn consume(&mut self, n: usize) {
        debug_assert!(n <= self.end - self.start);
        self.start += n;
    }

    /// Moves the unread bytes to the front and reads until the buffer is full or the input ends. Returns
    /// false when no byte was added (the end of the input).
    pub fn fill(&mut self) -> Result<bool> {
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.buf_off += self.start as u64;
            self.start = 0;
        }
        let before = self.end;
        while self.end < self.buf.len() {
            match self.reader.read(&mut self.buf[self.end..]) {
                Ok(0) => break,
                Ok(k) => self.end += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(Error::io(&self.path, e)),
            }
        }
        Ok(self.end > before)
    }

    /// Ensures at least `n` (at most [`READ_BUFFER`]) bytes are buffered; false when the input ends first.
    pub fn ensure(&mut self, n: usize) -> Result<bool> {
        while self.end - self.start < n {
            if !self.fill()? {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// Skips `n` bytes, seeking past what is buffered. The caller has checked `n <= remaining()`.
    pub fn skip(&mut self, n: u64) -> Result<()> {
        let avail = (self.end - self.start) as u64;
        if n <= avail {
            self.start += n as usize;
            return Ok(());
        }
        let target = self.offset() + n;
        self.reader.seek(SeekFrom::Start(target)).at(&self.path)?;
        self.buf_off = target;
        self.start = 0;
        self.end = 0;
        Ok(())
    }

    /// Reads the header line starting here if the next byte is `#` (LF or CRLF ending); None when it is not
    /// or the input has ended. A line without a line feed before the end of the input is an error.
    pub fn header_line(&mut self) -> Result<Option<HeaderLine>> {
        if !self.ensure(1)? || self.buf[self.start] != b'#' {
            return Ok(None);
        }
        let offset = self.offset();
        self.start += 1;
        let mut text = Vec::new();
        loop {
            let avail = &self.buf[self.start..self.end];
            let (chunk, found) = match avail.iter().position(|&b| b == b'\n') {
                Some(i) => (&avail[..i], true),
                None => (avail, false),
            };
            let keep = chunk.len().min(MAX_LINE_BYTES - text.len());
            let path = &self.path;
            self.line_held.grow_to((text.len() + keep) as u64, || {
                format!(
                    "{}: byte {offset}: a header line of {} bytes",
                    path.display(),
                    text.len() + keep
                )
            })?;
            text.extend_from_slice(&chunk[..keep]);
            self.start += chunk.len() + found as usize;
            if found {
                break;
            }
            if !self.fill()? {
                return Err(Error::truncated(
                    &self.path,
                    format!("byte {offset}"),
                    "header line does not end (no line feed before the end of the file)",
                ));
            }
        }
        if text.last() == Some(&b'\r') {
            text.pop();
        }
        Ok(Some(HeaderLine { offset, text }))
    }
}

/// The `chromadvs-*` header lines for `info` (without the leading `#`): tool, sensor name, size, CFA,
/// thresholds and every parameter. Free text is JSON-quoted so any character survives on one line.
pub(super) fn meta_lines(info: &StreamInfo) -> Vec<String> {
    let q = |s: &str| serde_json::to_string(s).expect("strings serialize");
    let mut v = vec![
        format!("chromadvs-tool: {}", q(&info.tool)),
        format!("chromadvs-sensor: {}", q(&info.sensor_name)),
        format!("chromadvs-width: {}", info.width),
        format!("chromadvs-height: {}", info.height),
        format!("chromadvs-cfa: {}", info.cfa),
        // `{}` on f64 prints the shortest text that parses back to the same value.
        format!("chromadvs-theta-on: {}", info.theta_on),
        format!("chromadvs-theta-off: {}", info.theta_off),
    ];
    for (k, val) in &info.params {
        v.push(format!(
            "chromadvs-param: {}",
            serde_json::to_string(&[k, val]).expect("strings serialize")
        ));
    }
    v
}

/// What the `chromadvs-*` lines of a header said.
#[derive(Clone, Debug, Default)]
pub(super) struct Meta {
    /// `chromadvs-tool`: the program that wrote the stream.
    pub tool: Option<String>,
    /// `chromadvs-sensor`: the sensor name.
    pub sensor: Option<String>,
    /// `chromadvs-width`, pixels.
    pub width: Option<usize>,
    /// `chromadvs-height`, pixels.
    pub height: Option<usize>,
    /// `chromadvs-cfa`, e.g. `RG/BW`.
    pub cfa: Option<Cfa>,
    /// `chromadvs-theta-on`, log units.
    pub theta_on: Option<f64>,
    /// `chromadvs-theta-off`, log units.
    pub theta_off: Option<f64>,
    /// `chromadvs-param` pairs, in order.
    pub params: Vec<(String, String)>,
    /// Format-specific keys (e.g. `time-base-us`), key without the `chromadvs-` prefix.
    pub other: Vec<(String, String)>,
    bytes: usize,
}

impl Meta {
    /// Bytes of `chromadvs-*` lines taken so far.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    /// Takes one header line (text after `#`). Returns false when it is not a `chromadvs-` line; a malformed
    /// one of ours is an error naming its offset.
    pub fn take(&mut self, path: &Path, line: &HeaderLine) -> Result<bool> {
        let trimmed = line.text.trim_ascii_start();
        let Some(rest) = trimmed.strip_prefix(b"chromadvs-") else {
            return Ok(false);
        };
        let place = format!("byte {}", line.offset);
        let bad = |what: &str| Error::format(path, place.clone(), format!("malformed chromadvs header line: {what}"));
        let rest = std::str::from_utf8(rest).map_err(|_| bad("not UTF-8"))?;
        let (key, value) = rest.split_once(':').ok_or_else(|| bad("no ':'"))?;
        let value = value.trim();
        self.bytes += rest.len();
        if self.bytes > MAX_META_BYTES {
            return Err(Error::format(
                path,
                place.clone(),
                "more than 16 MiB of chromadvs header lines",
            ));
        }
        let text =
            |v: &str| serde_json::from_str::<String>(v).map_err(|_| bad(&format!("{key} is not a quoted string")));
        let size = |v: &str| match v.parse::<usize>() {
            Ok(n) if (1..=crate::sensor::MAX_SENSOR_SIDE).contains(&n) => Ok(n),
            _ => Err(bad(&format!(
                "{key} '{v}' is not a size from 1 to {}",
                crate::sensor::MAX_SENSOR_SIDE
            ))),
        };
        let number = |v: &str| {
            v.parse::<f64>()
                .map_err(|_| bad(&format!("{key} '{v}' is not a number")))
        };
        match key {
            "tool" => self.tool = Some(text(value)?),
            "sensor" => self.sensor = Some(text(value)?),
            "width" => self.width = Some(size(value)?),
            "height" => self.height = Some(size(value)?),
            "cfa" => self.cfa = Some(Cfa::parse(value).map_err(|e| bad(&e.to_string()))?),
            "theta-on" => self.theta_on = Some(number(value)?),
            "theta-off" => self.theta_off = Some(number(value)?),
            "param" => {
                let kv: Vec<String> =
                    serde_json::from_str(value).map_err(|_| bad("param is not a JSON [key, value] pair"))?;
                match <[String; 2]>::try_from(kv) {
                    Ok([k, v]) => self.params.push((k, v)),
                    Err(_) => return Err(bad("param is not a JSON [key, value] pair")),
                }
            }
            other => self.other.push((other.to_string(), value.to_string())),
        }
        Ok(true)
    }

    /// The value of a format-specific key, if present (the last one wins).
    pub fn get(&self, key: &str) -> Option<&str> {
        self.other.iter().rev().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// Fills `info` with what the lines said; returns whether they named a CFA.
    pub fn apply(&self, info: &mut StreamInfo) -> bool {
        if let Some(t) = &self.tool {
            info.tool = t.clone();
        }
        if let Some(s) = &self.sensor {
            info.sensor_name = s.clone();
        }
        if let Some(w) = self.width {
            info.width = w;
        }
        if let Some(h) = self.height {
            info.height = h;
        }
        if let Some(v) = self.theta_on {
            info.theta_on = v;
        }
        if let Some(v) = self.theta_off {
            info.theta_off = v;
        }
        info.params.extend(self.params.iter().cloned());
        match &self.cfa {
            Some(c) => {
                info.cfa = c.clone();
                true
            }
            None => false,
        }
    }
}

/// True when `cfa` is the 2×2 Bayer `RG/GB` (R at even x, even y): jAER's colour DAVIS pattern.
pub(super) fn is_rggb(cfa: &Cfa) -> bool {
    use crate::sensor::cfa::Channel::{B, G, R};
    cfa.tile_width() == 2
        && cfa.tile_height() == 2
        && cfa.channel_at(0, 0) == R
        && cfa.channel_at(1, 0) == G
        && cfa.channel_at(0, 1) == G
        && cfa.channel_at(1, 1) == B
}

/// The sensor must be 1 to [`crate::sensor::MAX_SENSOR_SIDE`] pixels a side, as everywhere.
pub(super) fn check_size(path: &Path, w: usize, h: usize) -> Result<()> {
    super::check_side_of(path, w, h)
}

// ---------------------------------------------------------------------------------------------------------
// AEDAT 2.0
// ---------------------------------------------------------------------------------------------------------

/// Bytes per record.
const RECORD: usize = 8;

/// Address bit 31: APS sample or IMU word (DAVIS).
const DAVIS_APS: u32 = 0x8000_0000;
/// Address bits 11–10 with bit 31: IMU word (`ADDRESS_TYPE_IMU`).
const DAVIS_IMU: u32 = 0x8000_0C00;
/// Address bit 10 without bit 31: external-input (special) event.
const DAVIS_SPECIAL: u32 = 0x0000_0400;
/// Address bit 15: DVS128 sync/special event.
const DVS128_SPECIAL: u32 = 0x0000_8000;

/// Largest time step between records, µs (a signed 32-bit difference).
const MAX_STEP: i64 = (1 << 31) - 1;
/// Time step between filler records inside a long gap, µs.
const FILLER_STEP: i64 = 1 << 30;
/// Largest gap the writer fills, µs (2^40 ≈ 12.7 days, at most 1024 fillers).
const MAX_GAP: i64 = 1 << 40;

/// How addresses encode pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    /// jAER `DavisChip`: y bits 30–22, x bits 21–12, polarity bit 11.
    Davis,
    /// jAER `DVS128`: y bits 14–8, x bits 7–1, polarity bit 0 (0 = ON).
    Dvs128,
}

impl Layout {
    fn name(self) -> &'static str {
        match self {
            Layout::Davis => "davis",
            Layout::Dvs128 => "dvs128",
        }
    }

    fn filler(self) -> u32 {
        match self {
            Layout::Davis => DAVIS_SPECIAL,
            Layout::Dvs128 => DVS128_SPECIAL,
        }
    }
}

/// A jAER chip class this module knows: geometry, layout and whether it is a colour (`RG/GB`) DAVIS.
struct Chip {
    width: usize,
    height: usize,
    layout: Layout,
    rggb: bool,
}

/// The chip for a jAER class name (the part after the last `.`, case-insensitive).
fn chip_from_class(class: &str) -> Option<Chip> {
    let simple = class.rsplit('.').next().unwrap_or(class).trim().to_ascii_lowercase();
    let (width, height, layout, rggb) = match simple.as_str() {
        "dvs128" | "tmpdiff128" => (128, 128, Layout::Dvs128, false),
        "davis240a" | "davis240b" | "davis240c" | "davis240basecamera" | "dvs240" => (240, 180, Layout::Davis, false),
        "davis346a" | "davis346b" | "davis346red" | "davis346blue" | "davis346cbsi" | "davis346zynq"
        | "davis346basecamera" => (346, 260, Layout::Davis, false),
        "davis346bcolor" | "davis346redcolor" => (346, 260, Layout::Davis, true),
        "davis640" => (640, 480, Layout::Davis, false),
        "davis640color" => (640, 480, Layout::Davis, true),
        _ => return None,
    };
    Some(Chip {
        width,
        height,
        layout,
        rggb,
    })
}

/// The `# AEChip:` class and layout the writer uses for a sensor.
fn class_for(info: &StreamInfo) -> Result<(String, Layout)> {
    let jaer = |c: &str| format!("eu.seebetter.ini.chips.davis.{c}");
    Ok(match (info.width, info.height) {
        (346, 260) if is_rggb(&info.cfa) => (jaer("Davis346BColor"), Layout::Davis),
        (346, 260) => (jaer("Davis346B"), Layout::Davis),
        (240, 180) => (jaer("DAVIS240C"), Layout::Davis),
        (640, 480) if is_rggb(&info.cfa) => (jaer("Davis640Color"), Layout::Davis),
        (640, 480) => (jaer("Davis640"), Layout::Davis),
        (128, 128) => ("ch.unizh.ini.jaer.chip.retina.DVS128".to_string(), Layout::Dvs128),
        (w, h) if w <= 1024 && h <= 512 => (format!("chromadvs.DavisLayout{w}x{h}"), Layout::Davis),
        (w, h) => {
            return Err(Error::param(
                "sensor size",
                format!(
                    "{w}x{h} does not fit AEDAT 2.0's DAVIS address (x 10 bits, y 9 bits: at most 1024x512); \
                     use aedat3, aedat4 or evt3"
                ),
            ))
        }
    })
}

/// Decoder state kept between batches.
struct State {
    layout: Layout,
    /// Width − 1 and height − 1, for the flips.
    w1: u32,
    h1: u32,
    /// Time of the previous record (µs) and its raw 32-bit timestamp.
    t: i64,
    ts: u32,
    started: bool,
    base: i64,
    filler: Option<u32>,
    aps_samples: u64,
    imu_words: u64,
    imu: u64,
    frames: u64,
    triggers: u64,
    /// Pixel bits of the first APS reset read: a frame is counted at each reset read of it.
    frame_pixel: Option<u32>,
}

impl State {
    /// Counts a record that is not a DVS event (cold path).
    #[cold]
    fn other(&mut self, addr: u32) {
        if Some(addr) == self.filler {
            return;
        }
        match self.layout {
            Layout::Davis => {
                if addr & DAVIS_IMU == DAVIS_IMU {
                    self.imu_words += 1;
                    // IMU sample type code in bits 30–28; a sample starts with code 0 (accel x).
                    if (addr >> 28) & 7 == 0 {
                        self.imu += 1;
                    }
                } else if addr & DAVIS_APS != 0 {
                    self.aps_samples += 1;
                    if (addr >> 10) & 3 == 0 {
                        let pixel = addr & 0x7FFF_F000;
                        if *self.frame_pixel.get_or_insert(pixel) == pixel {
                            self.frames += 1;
                        }
                    }
                } else {
                    self.triggers += 1;
                }
            }
            Layout::Dvs128 => self.triggers += 1,
        }
    }
}

/// Decodes whole records from `data` into `out` until `want` events are appended or the records run out.
/// Returns (records used, events appended), or the index of a record whose pixel is off the sensor.
fn decode(
    data: &[u8],
    st: &mut State,
    out: &mut EventBatch,
    want: usize,
) -> std::result::Result<(usize, usize), (usize, u32, u32)> {
    let mut made = 0usize;
    let mut used = 0usize;
    let (w1, h1) = (st.w1, st.h1);
    let (mut t, mut ts) = (st.t, st.ts);
    let records = data.chunks_exact(RECORD);
    let result = match st.layout {
        Layout::Davis => {
            for r in records {
                if made == want {
                    break;
                }
                let addr = be_u32(r, 0);
                let raw = be_u32(r, 4);
                // Nearest 32-bit step: wraps forward and small backward jitter both decode.
                t = t.wrapping_add(raw.wrapping_sub(ts) as i32 as i64);
                ts = raw;
                used += 1;
                if addr & (DAVIS_APS | DAVIS_SPECIAL) == 0 {
                    let xr = (addr >> 12) & 0x3FF;
                    let yr = (addr >> 22) & 0x1FF;
                    if xr > w1 || yr > h1 {
                        st.t = t;
                        st.ts = ts;
                        return Err((used - 1, xr, yr));
                    }
                    out.t.push(t);
                    out.x.push((w1 - xr) as u16);
                    out.y.push((h1 - yr) as u16);
                    out.p.push(addr & 0x800 != 0);
                    made += 1;
                } else {
                    st.other(addr);
                }
            }
            Ok((used, made))
        }
        Layout::Dvs128 => {
            for r in records {
                if made == want {
                    break;
                }
                let addr = be_u32(r, 0);
                let raw = be_u32(r, 4);
                t = t.wrapping_add(raw.wrapping_sub(ts) as i32 as i64);
                ts = raw;
                used += 1;
                if addr & DVS128_SPECIAL == 0 {
                    let xr = (addr >> 1) & 0x7F;
                    let yr = (addr >> 8) & 0x7F;
                    if xr > w1 || yr > h1 {
                        st.t = t;
                        st.ts = ts;
                        return Err((used - 1, xr, yr));
                    }
                    out.t.push(t);
                    out.x.push((w1 - xr) as u16);
                    out.y.push((h1 - yr) as u16);
                    // jAER: raw polarity 0 is ON.
                    out.p.push(addr & 1 == 0);
                    made += 1;
                } else {
                    st.other(addr);
                }
            }
            Ok((used, made))
        }
    };
    st.t = t;
    st.ts = ts;
    result
}

/// Pixel of a DVS record in raw (file) coordinates, for a layout.
#[inline(always)]
fn raw_xy(layout: Layout, addr: u32) -> (u32, u32) {
    match layout {
        Layout::Davis => ((addr >> 12) & 0x3FF, (addr >> 22) & 0x1FF),
        Layout::Dvs128 => ((addr >> 1) & 0x7F, (addr >> 8) & 0x7F),
    }
}

/// The common case, in two passes: if every record of `data` is a DVS event on the sensor, appends them all
/// and returns true; otherwise appends nothing and returns false (the caller decodes record by record).
fn decode_plain(data: &[u8], st: &mut State, out: &mut EventBatch) -> bool {
    let (layout, w1, h1) = (st.layout, st.w1, st.h1);
    let special = match layout {
        Layout::Davis => DAVIS_APS | DAVIS_SPECIAL,
        Layout::Dvs128 => DVS128_SPECIAL,
    };
    let bad = data.chunks_exact(RECORD).fold(false, |bad, r| {
        let a = be_u32(r, 0);
        let (xr, yr) = raw_xy(layout, a);
        bad | (a & special != 0) | (xr > w1) | (yr > h1)
    });
    if bad {
        return false;
    }
    let (mut t, mut ts) = (st.t, st.ts);
    out.t.extend(data.chunks_exact(RECORD).map(|r| {
        let raw = be_u32(r, 4);
        // Nearest 32-bit step: wraps forward and small backward jitter both decode.
        t = t.wrapping_add(raw.wrapping_sub(ts) as i32 as i64);
        ts = raw;
        t
    }));
    st.t = t;
    st.ts = ts;
    out.x.extend(
        data.chunks_exact(RECORD)
            .map(|r| (w1 - raw_xy(layout, be_u32(r, 0)).0) as u16),
    );
    out.y.extend(
        data.chunks_exact(RECORD)
            .map(|r| (h1 - raw_xy(layout, be_u32(r, 0)).1) as u16),
    );
    match layout {
        Layout::Davis => out.p.extend(data.chunks_exact(RECORD).map(|r| r[2] & 0x08 != 0)),
        // jAER: raw polarity 0 is ON.
        Layout::Dvs128 => out.p.extend(data.chunks_exact(RECORD).map(|r| r[3] & 1 == 0)),
    }
    true
}

/// Streaming AEDAT 2.0 reader.
struct Aedat2Source {
    s: ByteStream,
    info: StreamInfo,
    st: State,
}

/// Opens an AEDAT 2.0 reader: parses the header and leaves the stream at the first record.
pub fn open(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let mut s = ByteStream::new(input, &opts.limits)?;
    let path = s.path.clone();
    let mut meta = Meta::default();
    let mut class: Option<String> = None;
    let mut saw_v2e = false;
    let mut first = true;
    while let Some(line) = s.header_line()? {
        if first {
            if !line.text.starts_with(b"!AER-DAT2.") {
                return Err(Error::format(
                    &path,
                    "byte 0",
                    format!(
                        "not an AEDAT 2.0 file (first line is '#{}', expected '#!AER-DAT2.0')",
                        String::from_utf8_lossy(&line.text[..line.text.len().min(40)])
                    ),
                ));
            }
            first = false;
            continue;
        }
        if line.text.trim_ascii().eq_ignore_ascii_case(b"End Of ASCII Header") {
            break;
        }
        if meta.take(&path, &line)? {
            s.hold_meta(meta.bytes(), line.offset)?;
            continue;
        }
        let text = line.text.trim_ascii_start();
        if let Some(rest) = text.strip_prefix(b"AEChip:") {
            class = Some(String::from_utf8_lossy(rest).trim().to_string());
        } else if text.windows(3).any(|w| w == b"v2e") {
            saw_v2e = true;
        }
    }
    if first {
        return Err(Error::format(
            &path,
            "byte 0",
            "not an AEDAT 2.0 file (no '#!AER-DAT2.0' line)",
        ));
    }
    let chip = class.as_deref().and_then(chip_from_class);
    let mut info = StreamInfo::mono(0, 0);
    info.tool = match (&class, saw_v2e) {
        (_, true) => "v2e".to_string(),
        (Some(_), false) => "jAER".to_string(),
        (None, false) => String::new(),
    };
    let mut has_cfa = false;
    if let Some(c) = &chip {
        info.width = c.width;
        info.height = c.height;
        if c.rggb {
            info.cfa = Cfa::parse("RG/GB").expect("valid CFA");
            has_cfa = true;
        }
    }
    if let Some(cl) = &class {
        info.sensor_name = cl.rsplit('.').next().unwrap_or(cl).to_string();
    }
    has_cfa |= meta.apply(&mut info);
    let info = apply_overrides(info, opts, has_cfa);
    if info.width == 0 || info.height == 0 {
        let why = match &class {
            Some(c) => format!("the AEChip class '{c}' is not one this reader knows"),
            None => "the header has no '# AEChip:' line".to_string(),
        };
        return Err(Error::format(
            &path,
            "header",
            format!(
                "unknown sensor size: {why} and no chromadvs size lines; pass --sensor-size WxH (e.g. 346x260, as \
                 v2e writes)"
            ),
        ));
    }
    check_size(&path, info.width, info.height)?;
    let layout = match meta.get("layout") {
        Some("davis") => Layout::Davis,
        Some("dvs128") => Layout::Dvs128,
        Some(other) => {
            return Err(Error::format(
                &path,
                "header",
                format!("unknown chromadvs-layout '{other}'"),
            ));
        }
        None => chip.as_ref().map_or(Layout::Davis, |c| c.layout),
    };
    let base = match meta.get("time-base-us") {
        Some(v) => v
            .parse::<i64>()
            .ok()
            .filter(|b| b.rem_euclid(1 << 32) == 0)
            .ok_or_else(|| Error::format(&path, "header", format!("bad chromadvs-time-base-us '{v}'")))?,
        None => 0,
    };
    let filler = match meta.get("filler-address") {
        Some(v) => Some(
            v.split_whitespace()
                .next()
                .and_then(|w| w.strip_prefix("0x"))
                .and_then(|h| u32::from_str_radix(h, 16).ok())
                .ok_or_else(|| Error::format(&path, "header", format!("bad chromadvs-filler-address '{v}'")))?,
        ),
        None => None,
    };
    let st = State {
        layout,
        w1: (info.width - 1) as u32,
        h1: (info.height - 1) as u32,
        t: 0,
        ts: 0,
        started: false,
        base,
        filler,
        aps_samples: 0,
        imu_words: 0,
        imu: 0,
        frames: 0,
        triggers: 0,
        frame_pixel: None,
    };
    Ok(Box::new(Aedat2Source { s, info, st }))
}

impl EventSource for Aedat2Source {
    fn format(&self) -> crate::formats::Format {
        crate::formats::Format::Aedat2
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let mut made = 0;
        while made < max {
            if self.s.available().len() < RECORD && !self.s.ensure(RECORD)? {
                let left = self.s.available().len();
                if left > 0 {
                    return Err(Error::truncated(
                        &self.s.path,
                        format!("byte {}", self.s.offset()),
                        format!("truncated record: {left} bytes left, a record is 8"),
                    ));
                }
                break;
            }
            let data = self.s.available();
            let whole = data.len() / RECORD * RECORD;
            if !self.st.started {
                // The first record sets the absolute time: base + its 32-bit timestamp.
                self.st.ts = be_u32(data, 4);
                self.st.t = self.st.base.wrapping_add(self.st.ts as i64);
                self.st.started = true;
            }
            let run = (max - made).min(whole / RECORD).min(RUN);
            if decode_plain(&data[..run * RECORD], &mut self.st, out) {
                self.s.consume(run * RECORD);
                made += run;
                continue;
            }
            match decode(&data[..run * RECORD], &mut self.st, out, max - made) {
                Ok((used, n)) => {
                    self.s.consume(used * RECORD);
                    made += n;
                }
                Err((i, xr, yr)) => {
                    let at = self.s.offset() + (i * RECORD) as u64;
                    return Err(off_sensor(
                        &self.s.path,
                        format!("byte {at}"),
                        xr as u64,
                        yr as u64,
                        &self.info,
                    ));
                }
            }
        }
        Ok(made)
    }

    fn extras(&self) -> Extras {
        let st = &self.st;
        let mut e = Extras {
            frames: st.frames,
            imu: st.imu,
            triggers: st.triggers,
            skipped: Vec::new(),
        };
        if st.aps_samples > 0 {
            e.skip("aps samples", st.aps_samples);
        }
        if st.imu_words > 0 {
            e.skip("imu words", st.imu_words);
        }
        e
    }
}

/// Encodes events into `out` (8 bytes each) while they lie on the sensor and each time step fits a signed
/// 32-bit difference; returns how many it encoded. `addr` builds an address from raw x, raw y and polarity.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn encode_run(
    t: &[i64],
    x: &[u16],
    y: &[u16],
    p: &[bool],
    w1: u32,
    h1: u32,
    t_prev: &mut i64,
    out: &mut [u8],
    addr: impl Fn(u32, u32, bool) -> u32,
) -> usize {
    let mut prev = *t_prev;
    let mut done = 0;
    for ((((&t, &x), &y), &p), o) in t.iter().zip(x).zip(y).zip(p).zip(out.chunks_exact_mut(RECORD)) {
        let (x, y) = (x as u32, y as u32);
        let step = t.wrapping_sub(prev);
        if x > w1 || y > h1 || !(-MAX_STEP - 1..=MAX_STEP).contains(&step) {
            break;
        }
        // Address then timestamp, both big-endian: one byte-swapped 64-bit store.
        let record = (u64::from(addr(w1 - x, h1 - y, p)) << 32) | u64::from(t as u32);
        o.copy_from_slice(&record.to_be_bytes());
        prev = t;
        done += 1;
    }
    *t_prev = prev;
    done
}

/// Streaming AEDAT 2.0 writer.
struct Aedat2Sink {
    out: SinkFile,
    info: StreamInfo,
    class: String,
    layout: Layout,
    w1: u32,
    h1: u32,
    header_written: bool,
    records: u64,
    t_prev: i64,
}

/// Creates an AEDAT 2.0 writer (see the module documentation for the chip class and metadata lines).
pub fn create(path: &Path, info: &StreamInfo, opts: &SinkOptions) -> Result<Box<dyn EventSink>> {
    let (class, layout) = class_for(info)?;
    Ok(Box::new(Aedat2Sink {
        out: SinkFile::create(path, &opts.outputs, WRITE_CHUNK + RUN * RECORD + 64)?,
        info: info.clone(),
        class,
        layout,
        w1: (info.width - 1) as u32,
        h1: (info.height - 1) as u32,
        header_written: false,
        records: 0,
        t_prev: 0,
    }))
}

impl Aedat2Sink {
    /// Writes the header; the time base is the multiple of 2^32 µs at or below the first event's time.
    fn write_header(&mut self, t0: i64) -> Result<()> {
        let base = t0.div_euclid(1 << 32) * (1 << 32);
        let mut lines = vec![
            "!AER-DAT2.0".to_string(),
            " This is a raw AE data file - do not edit".to_string(),
            " Data format is int32 address, int32 timestamp (8 bytes total), repeated for each event".to_string(),
            " Timestamps tick is 1 us".to_string(),
            format!(" AEChip: {}", self.class),
        ];
        lines.extend(meta_lines(&self.info).into_iter().map(|l| format!(" {l}")));
        lines.push(format!(" chromadvs-layout: {}", self.layout.name()));
        lines.push(format!(" chromadvs-time-base-us: {base}"));
        lines.push(format!(
            " chromadvs-filler-address: 0x{:08X} (records with this address are padding, not events)",
            self.layout.filler()
        ));
        lines.push("End Of ASCII Header".to_string());
        for l in lines {
            self.out.buf.push(b'#');
            self.out.buf.extend_from_slice(l.as_bytes());
            self.out.buf.extend_from_slice(b"\r\n");
        }
        self.header_written = true;
        self.t_prev = t0;
        Ok(())
    }

    fn push(&mut self, addr: u32, t: i64) {
        self.out.buf.extend_from_slice(&addr.to_be_bytes());
        self.out.buf.extend_from_slice(&(t as u32).to_be_bytes());
        self.records += 1;
    }

    /// Fillers every 2^30 µs from the previous time toward `t`, so each step fits a signed 32-bit difference.
    #[cold]
    fn bridge(&mut self, t: i64) -> Result<()> {
        let gap = t.wrapping_sub(self.t_prev);
        if gap.unsigned_abs() > MAX_GAP as u64 {
            return Err(Error::param(
                "events",
                format!(
                    "AEDAT 2.0 holds 32-bit timestamps: consecutive events at t={} and t={t} µs are more than 2^40 \
                     µs apart; use aedat3 or aedat4",
                    self.t_prev
                ),
            ));
        }
        let step = if gap > 0 { FILLER_STEP } else { -FILLER_STEP };
        let filler = self.layout.filler();
        while t.wrapping_sub(self.t_prev).abs() > MAX_STEP {
            let tf = self.t_prev.wrapping_add(step);
            self.push(filler, tf);
            self.t_prev = tf;
        }
        Ok(())
    }

    /// Writes event `k` with every check: on the sensor, fillers across a long gap, and a filler first when
    /// the file's first data byte would be `#`.
    #[cold]
    fn write_one(&mut self, batch: &EventBatch, k: usize) -> Result<()> {
        let (t, x, y) = (batch.t[k], batch.x[k] as u32, batch.y[k] as u32);
        if x > self.w1 || y > self.h1 {
            return Err(Error::param(
                "event",
                format!(
                    "x={x}, y={y} lies outside the {}x{} sensor",
                    self.info.width, self.info.height
                ),
            ));
        }
        let (xr, yr) = (self.w1 - x, self.h1 - y);
        let addr = match self.layout {
            Layout::Davis => (yr << 22) | (xr << 12) | ((batch.p[k] as u32) << 11),
            Layout::Dvs128 => (yr << 8) | (xr << 1) | (!batch.p[k] as u32),
        };
        let step = t.wrapping_sub(self.t_prev);
        if !(-MAX_STEP - 1..=MAX_STEP).contains(&step) {
            self.bridge(t)?;
        }
        if self.records == 0 && addr >> 24 == u32::from(b'#') {
            // A first data byte '#' would read as a header line to readers that ignore the end line.
            self.push(self.layout.filler(), t);
        }
        self.push(addr, t);
        self.t_prev = t;
        Ok(())
    }
}

impl EventSink for Aedat2Sink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        let n = batch.len();
        if n == 0 {
            return Ok(());
        }
        if !self.header_written {
            self.write_header(batch.t[0])?;
        }
        let mut i = 0;
        while i < n {
            if self.records > 0 {
                // Fast path: a run of events that need no filler.
                let end = n.min(i + RUN);
                let old = self.out.buf.len();
                self.out.buf.resize(old + (end - i) * RECORD, 0);
                let (w1, h1) = (self.w1, self.h1);
                let (t, x, y, p) = (&batch.t[i..end], &batch.x[i..end], &batch.y[i..end], &batch.p[i..end]);
                let out = &mut self.out.buf[old..];
                let done = match self.layout {
                    Layout::Davis => encode_run(t, x, y, p, w1, h1, &mut self.t_prev, out, |xr, yr, on| {
                        (yr << 22) | (xr << 12) | ((on as u32) << 11)
                    }),
                    Layout::Dvs128 => encode_run(t, x, y, p, w1, h1, &mut self.t_prev, out, |xr, yr, on| {
                        (yr << 8) | (xr << 1) | (!on as u32)
                    }),
                };
                self.out.buf.truncate(old + done * RECORD);
                self.records += done as u64;
                i += done;
                self.out.flush_if_full()?;
                if i == end {
                    continue;
                }
            }
            // The first record of the file, an event off the sensor or one after a long gap.
            self.write_one(batch, i)?;
            i += 1;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        if !self.header_written {
            self.write_header(0)?;
        }
        self.out.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::test_support::{batch, read_in_batches, split_at, write_as};
    use crate::formats::Format;
    use crate::formats::{open_input, read_all};
    use proptest::prelude::*;

    /// Opens bytes as aedat2 (forced, so files of the other version reach this reader too).
    fn src(bytes: Vec<u8>, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
        let opts = SourceOptions {
            format: Some("aedat2".parse().unwrap()),
            ..opts.clone()
        };
        open_input(Input::from_bytes("t.aedat", bytes), &opts)
    }

    fn rec(addr: u32, ts: u32) -> Vec<u8> {
        let mut v = addr.to_be_bytes().to_vec();
        v.extend_from_slice(&ts.to_be_bytes());
        v
    }

    /// A DAVIS DVS address from raw (file) coordinates, per jAER `DavisChip`.
    fn davis(xr: u32, yr: u32, on: bool) -> u32 {
        (yr << 22) | (xr << 12) | ((on as u32) << 11)
    }

    fn header(lines: &[&str], eol: &str) -> Vec<u8> {
        let mut h = format!("#!AER-DAT2.0{eol}");
        for l in lines {
            h.push_str(&format!("#{l}{eol}"));
        }
        h.into_bytes()
    }

    #[test]
    fn hand_built_davis346_color_records() {
        let mut b = header(
            &[
                " This is a raw AE data file - do not edit",
                " AEChip: eu.seebetter.ini.chips.davis.Davis346BColor",
            ],
            "\r\n",
        );
        b.extend(rec(davis(20, 10, true), 0xFFFF_FF00)); // x = 345-20, y = 259-10, ON
        b.extend(rec(0x8000_0000 | davis(3, 4, false), 0xFFFF_FF01)); // APS reset read: skipped
        b.extend(rec(0x0000_0400, 0xFFFF_FF02)); // external input event: a trigger
        for code in 0..7u32 {
            b.extend(rec(0x8000_0C00 | (code << 28), 0xFFFF_FF03)); // one IMU sample (7 words)
        }
        b.extend(rec(davis(345, 259, false), 0xFFFF_FFF0)); // corner, OFF
        b.extend(rec(davis(0, 0, true), 0x10)); // after a 32-bit wrap
        let mut s = src(b, &SourceOptions::default()).unwrap();
        assert_eq!(s.format(), "aedat2");
        assert_eq!((s.info().width, s.info().height), (346, 260));
        assert_eq!(s.info().cfa.to_string(), "RG/GB");
        assert_eq!(s.info().sensor_name, "Davis346BColor");
        assert_eq!(s.info().tool, "jAER");
        let ev = read_all(s.as_mut()).unwrap();
        assert_eq!(ev.x, vec![325, 0, 345]);
        assert_eq!(ev.y, vec![249, 0, 259]);
        assert_eq!(ev.p, vec![true, false, true]);
        assert_eq!(ev.t, vec![4_294_967_040, 4_294_967_280, 4_294_967_312]);
        let x = s.extras();
        assert_eq!((x.frames, x.imu, x.triggers), (1, 1, 1));
        assert_eq!(
            x.skipped,
            vec![("aps samples".to_string(), 1), ("imu words".to_string(), 7)]
        );
    }

    #[test]
    fn hand_built_dvs128_with_lf_lines_and_inverted_polarity() {
        let mut b = header(&[" AEChip: ch.unizh.ini.jaer.chip.retina.DVS128"], "\n");
        b.extend(rec((5 << 8) | (7 << 1), 10)); // raw polarity 0 = ON; x = 127-7, y = 127-5
        b.extend(rec((127 << 8) | (127 << 1) | 1, 11)); // OFF at raw (127,127) -> (0,0)
        b.extend(rec(0x8000, 12)); // sync event
        let mut s = src(b, &SourceOptions::default()).unwrap();
        assert_eq!((s.info().width, s.info().height), (128, 128));
        assert!(s.info().cfa.is_mono());
        let ev = read_all(s.as_mut()).unwrap();
        assert_eq!(
            (ev.x, ev.y, ev.p, ev.t),
            (vec![120, 0], vec![122, 0], vec![true, false], vec![10, 11])
        );
        assert_eq!(s.extras().triggers, 1);
    }

    #[test]
    fn tonic_sample_class_and_davis240_are_known() {
        for (class, w, h) in [
            ("eu.seebetter.ini.chips.davis.Davis346red", 346, 260),
            ("eu.seebetter.ini.chips.davis.DAVIS240C", 240, 180),
            ("eu.seebetter.ini.chips.davis.Davis640", 640, 480),
        ] {
            let mut b = header(&[&format!(" AEChip: {class}")], "\r\n");
            b.extend(rec(davis(1, 2, true), 7));
            let mut s = src(b, &SourceOptions::default()).unwrap();
            assert_eq!((s.info().width, s.info().height), (w, h), "{class}");
            assert!(s.info().cfa.is_mono());
            let ev = read_all(s.as_mut()).unwrap();
            assert_eq!((ev.x[0], ev.y[0]), (w as u16 - 2, h as u16 - 3));
        }
    }

    #[test]
    fn end_of_header_line_allows_a_first_data_byte_hash() {
        // jAER ends its header with '#End Of ASCII Header'; the next byte may then be '#' (raw y 140).
        let mut b = header(&[" AEChip: Davis346B", "End Of ASCII Header"], "\r\n");
        b.extend(rec(0x2300_0000, 5));
        let mut s = src(b, &SourceOptions::default()).unwrap();
        let ev = read_all(s.as_mut()).unwrap();
        assert_eq!((ev.x, ev.y, ev.p), (vec![345], vec![259 - 140], vec![false]));
    }

    #[test]
    fn size_comes_from_options_when_the_header_has_none() {
        let mut b = header(&[" This is a raw AE data file created by AEDat2Output in v2e"], "\r\n");
        b.extend(rec(davis(0, 0, true), 1));
        let e = src(b.clone(), &SourceOptions::default()).err().unwrap().to_string();
        assert!(e.contains("--sensor-size") && e.contains("no '# AEChip:'"), "{e}");
        let opts = SourceOptions {
            sensor_size: Some((346, 260)),
            ..Default::default()
        };
        let mut s = src(b, &opts).unwrap();
        assert_eq!(s.info().tool, "v2e");
        let ev = read_all(s.as_mut()).unwrap();
        assert_eq!((ev.x, ev.y), (vec![345], vec![259]));
    }

    #[test]
    fn bad_input_gives_errors_naming_the_place() {
        let mut b = header(&[" AEChip: Davis346B"], "\r\n");
        let hl = b.len();
        b.extend(rec(davis(1, 1, true), 1));
        b.extend(&[0u8, 1, 2, 3]);
        let mut s = src(b, &SourceOptions::default()).unwrap();
        let e = read_all(s.as_mut()).unwrap_err();
        assert_eq!(e.kind(), crate::error::ErrorKind::Truncated, "{e}");
        assert!(e.to_string().contains(&format!("byte {}", hl + 8)), "{e}");

        let mut b = header(&[" AEChip: Davis346B"], "\r\n");
        b.extend(rec(davis(400, 1, true), 1)); // raw x beyond 345
        let e = read_all(src(b, &SourceOptions::default()).unwrap().as_mut())
            .unwrap_err()
            .to_string();
        assert!(e.contains("outside the 346x260 sensor"), "{e}");

        let e = src(b"#!AER-DAT3.1\r\n".to_vec(), &SourceOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("not an AEDAT 2.0 file"), "{e}");
        let e = src(b"#!AER-DAT2.0\r\n# AEChip: DVS128".to_vec(), &SourceOptions::default())
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("does not end"), "{e}");
        let mut b = header(&[" AEChip: DVS128", " chromadvs-width: 0"], "\r\n");
        b.extend(rec(0, 0));
        let e = src(b, &SourceOptions::default()).err().unwrap().to_string();
        assert!(e.contains("chromadvs-width") || e.contains("width"), "{e}");
    }

    #[test]
    fn writer_matches_the_jaer_layout_byte_for_byte() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.aedat");
        let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
        info.sensor_name = "davis346-color".into();
        write_as(
            &path,
            Format::Aedat2,
            &info,
            &[batch(&[(7, 325, 249, true), (9, 0, 0, false)])],
        )
        .unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.starts_with("#!AER-DAT2.0\r\n"));
        assert!(text.contains("# AEChip: eu.seebetter.ini.chips.davis.Davis346BColor\r\n"));
        let end = b"#End Of ASCII Header\r\n";
        let at = bytes.windows(end.len()).position(|w| w == end).unwrap() + end.len();
        let mut expect = rec(davis(20, 10, true), 7);
        expect.extend(rec(davis(345, 259, false), 9));
        assert_eq!(&bytes[at..], &expect[..]);
    }

    #[test]
    fn first_record_never_starts_with_hash() {
        // y = 119 is raw y 140, whose address starts with 0x23 = '#'.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.aedat");
        let info = StreamInfo::mono(346, 260);
        let ev = batch(&[(3, 345, 119, false), (4, 1, 2, true)]);
        write_as(&path, Format::Aedat2, &info, std::slice::from_ref(&ev)).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        // A reader that stops at the first line start without '#' (tonic) must find records there.
        let mut at = 0;
        while bytes[at] == b'#' {
            at += bytes[at..].iter().position(|&b| b == b'\n').unwrap() + 1;
        }
        assert_eq!(bytes.len() - at, 3 * RECORD, "filler + 2 events");
        assert_eq!(&bytes[at..at + 4], &0x400u32.to_be_bytes());
        let back = read_all(src(bytes, &SourceOptions::default()).unwrap().as_mut()).unwrap();
        assert_eq!(back, ev);
    }

    #[test]
    fn sizes_beyond_the_address_bits_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let e = write_as(
            &dir.path().join("big.aedat"),
            Format::Aedat2,
            &StreamInfo::mono(1280, 720),
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("1024x512"), "{e}");
        assert!(!dir.path().join("big.aedat").exists());
    }

    #[test]
    fn corrupt_and_truncated_files_give_errors_not_panics() {
        use crate::formats::fuzzing::{checked_decode, Mutator};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.aedat");
        let info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
        let ev = batch(
            &(0..400)
                .map(|i| (i * 3, (i % 346) as u16, (i % 260) as u16, i % 3 == 0))
                .collect::<Vec<_>>(),
        );
        write_as(&path, Format::Aedat2, &info, std::slice::from_ref(&ev)).unwrap();
        let written = std::fs::read(&path).unwrap();
        // A jAER-like file with every record kind, and a DVS128 one.
        let mut jaer = header(&[" AEChip: eu.seebetter.ini.chips.davis.Davis346redColor"], "\r\n");
        for i in 0..200u32 {
            jaer.extend(rec(davis(i % 346, i % 260, i % 2 == 0), i * 5));
            jaer.extend(rec(0x8000_0000 | davis(i % 346, 7, false) | (i & 0x3FF), i * 5 + 1));
            jaer.extend(rec(0x8000_0C00 | ((i % 7) << 28), i * 5 + 2));
            jaer.extend(rec(0x400, i * 5 + 3));
        }
        let mut dvs = header(&[" AEChip: DVS128"], "\n");
        for i in 0..300u32 {
            dvs.extend(rec(((i % 128) << 8) | ((i * 7 % 128) << 1) | (i & 1) | (i & 0x8000), i));
        }
        // Forced, so that cut or mutated magic bytes still reach this decoder.
        let opts = SourceOptions {
            format: Some("aedat2".parse().unwrap()),
            ..Default::default()
        };
        for (k, bytes) in [written, jaer, dvs].into_iter().enumerate() {
            for cut in 0..bytes.len() {
                checked_decode("c.aedat", bytes[..cut].to_vec(), &opts).unwrap();
            }
            let mut m = Mutator::new(77 + k as u64);
            for _ in 0..if cfg!(debug_assertions) { 300 } else { 3000 } {
                checked_decode("c.aedat", m.mutate(&bytes), &opts).unwrap();
            }
        }
    }

    fn arb_sensor() -> impl Strategy<Value = StreamInfo> {
        prop_oneof![
            Just(StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap())),
            Just(StreamInfo::mono(346, 260)),
            Just(StreamInfo::mono(240, 180)),
            Just(StreamInfo::new(640, 480, Cfa::parse("RG/GB").unwrap())),
            Just(StreamInfo::mono(128, 128)),
            Just(StreamInfo::new(188, 192, Cfa::parse("RG/BW").unwrap())),
            (1usize..=1024, 1usize..=512).prop_map(|(w, h)| StreamInfo::mono(w, h)),
        ]
    }

    fn arb_stream() -> impl Strategy<Value = (StreamInfo, EventBatch, Vec<usize>)> {
        (arb_sensor(), -(1i64 << 50)..(1i64 << 50), 0usize..300).prop_flat_map(|(info, t0, n)| {
            let (w, h) = (info.width as u16, info.height as u16);
            let steps = prop::collection::vec(
                prop_oneof![
                    8 => 0i64..20,
                    1 => -5i64..0,
                    1 => -(1i64 << 40)..=(1i64 << 40),
                ],
                n,
            );
            // Coordinates biased to the edges (0 and W-1/H-1).
            let xs = prop::collection::vec(prop_oneof![Just(0u16), Just(w - 1), 0..w], n);
            let ys = prop::collection::vec(prop_oneof![Just(0u16), Just(h - 1), 0..h], n);
            let ps = prop::collection::vec(any::<bool>(), n);
            let cuts = prop::collection::vec(0usize..=n, 0..4);
            (Just(info), Just(t0), steps, xs, ys, ps, cuts).prop_map(|(mut info, t0, steps, x, y, p, cuts)| {
                let mut t = Vec::with_capacity(steps.len());
                let mut now = t0;
                for s in steps {
                    now += s;
                    t.push(now);
                }
                info.sensor_name = "prop sensor \"quoted\"\n".into();
                info.theta_on = 0.1 + 1e-9;
                info.theta_off = 1.0 / 3.0;
                info.params = vec![
                    ("seed".into(), "7".into()),
                    ("odd: key=".into(), "line\r\nbreak #".into()),
                ];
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
            write_as(&path, Format::Aedat2, &info, &split_at(&events, &cuts)).unwrap();
            let mut s = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
            prop_assert_eq!(s.info(), &info);
            prop_assert_eq!(&read_in_batches(s.as_mut(), max), &events);
            prop_assert_eq!(s.extras(), Extras::default());
        }
    }
}
