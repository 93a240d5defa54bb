//! What Prophesee RAW (EVT 2.0, EVT 3.0) and DAT files share: the `% key value` text header (parsing,
//! writing, format detection, sensor geometry, our metadata lines, the `% t0` offset), the chunked reader
//! of the binary data that follows it, and the rule that unwraps their wrapping time counters.
//!
//! # Header
//!
//! Lines `% key value\n` up to a `% end` line (Metavision ≥ 2.2) or, in older files, up to the first line
//! that does not start with `%`. A line starting with `%` that is not text (control bytes, or no newline
//! within 64 KiB) is taken as the start of the data, since old files without `% end` may have data whose
//! first byte is `%`. The header is at most 1 MiB.
//!
//! Keys read: `evt` (`2.0`, `3.0`), `format` (`EVT3;height=720;width=1280`, either order), `geometry`
//! (`1280x720`), DAT's `Version`, `Width`, `Height`, faery's `t0` / `T0` (an offset in µs added to every
//! time, as faery does), and ours (below). Everything else is kept as text in [`StreamInfo::params`].
//!
//! # Sensor size
//!
//! In order: `--sensor-size`; the header (`geometry`, then the `format` line, then `Width`/`Height`);
//! else inferred from the sensor the header names; else an error asking for `--sensor-size`. Inference:
//!
//! | header says | size |
//! |---|---|
//! | `generation 3.x` / `sensor_generation 3.x`, or `plugin_name` with `gen3` / `gen31` (e.g. `hal_plugin_gen3_fx3`) | 640×480 (Gen3 / Gen3.1 VGA) |
//! | `generation 4.x`, or `plugin_name` with `gen4`, `gen41` (e.g. `hal_plugin_gen41_evk3`) or `imx636` | 1280×720 (Gen4 / Gen4.1 / IMX636 HD) |
//! | `plugin_name` with `genx320` | 320×320 |
//! | a DAT header naming `Chronocam` (e.g. N-CARS: `% Data file containing N9Chronocam7Event2dE events.`) | 304×240 (ATIS) |
//!
//! (304×240 is the smallest sensor Chronocam shipped, so a wrong guess shows up as an off-sensor error
//! that names `--sensor-size`, not as silently wrong data.)
//!
//! # Format detection
//!
//! `evt`/`format` name the encoding; DAT is told by its `Version`/`Width`/`Height`/`Data file containing`
//! lines; a RAW header with neither names its encoding through the sensor (Gen3 / Gen3.1 stream EVT 2.0,
//! later sensors EVT 3.0); else the extension (`.dat`, `.raw` = EVT 3.0).
//!
//! # Our metadata
//!
//! Writers add `% chromadvs_sensor`, `% chromadvs_cfa`, `% chromadvs_theta_on`, `% chromadvs_theta_off`,
//! `% chromadvs_tool` and one `% chromadvs_param KEY=VALUE` per parameter. Keys other readers do not know
//! are ignored by them (Metavision, faery). Values are escaped: `\`, `=` (in keys), and control characters
//! become `\xHH`, so a value can never end the line or the header.
//!
//! # Time
//!
//! EVT 2.0 (34-bit µs), EVT 3.0 (24-bit µs) and DAT (32-bit µs) counters wrap. Each new counter value is
//! read as the one nearest the previous value: the change modulo the period P is a signed step in
//! [−P/2, P/2) ([`unwrap_step`]). So a large backwards jump is a wrap, and the small backwards steps real
//! EVT 3.0 streams contain are kept as they are (never clamped). Our writers make every step satisfy that
//! rule (inserting time-high words across gaps) or fail with a clear error. When the first event's time is
//! at or beyond P, writers store `t0` = that time rounded down to a multiple of P in a `% t0` (RAW) /
//! `% T0` (DAT) line — faery's own lines, so faery restores it too — and encode `t − t0`.

use super::{apply_overrides, Input, SourceOptions, StreamInfo};
use crate::error::{Error, Result, ResultExt};
use crate::limits::{Limits, Reservation};
use crate::sensor::Cfa;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Longest header accepted, bytes.
pub const MAX_HEADER_BYTES: usize = 1 << 20;
/// Longest header line accepted, bytes.
pub const MAX_LINE_BYTES: usize = 1 << 16;
/// Bytes of data read from the file at a time by [`DataReader`].
pub const CHUNK_BYTES: usize = 1 << 20;

/// The event encoding a RAW header names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// EVT 2.0, 32-bit words.
    Evt2,
    /// EVT 2.1, 64-bit words (recognised, not supported).
    Evt21,
    /// EVT 3.0, 16-bit words.
    Evt3,
}

/// A parsed `%` header.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    /// `(key, value)` per line, in file order; the value is the raw text after the key and one space.
    pub entries: Vec<(String, String)>,
    /// Offset of the first byte after the header.
    pub data_offset: u64,
    /// True when the header ended with a `% end` line.
    pub has_end: bool,
}

/// The result of scanning bytes for a header.
enum Scan {
    /// The header is complete.
    Done(Header),
    /// More bytes are needed to finish the header.
    NeedMore,
}

/// True when `line` (without its newline) can be a header line: text, no control bytes but tab and a
/// final carriage return.
fn is_text_line(line: &[u8]) -> bool {
    let body = line.strip_suffix(b"\r").unwrap_or(line);
    body.iter().all(|&b| b >= 0x20 || b == b'\t')
}

/// Splits a header line (without `%` and newline) into key and value.
fn split_entry(line: &str) -> (String, String) {
    let line = line.strip_suffix('\r').unwrap_or(line);
    let line = line.strip_prefix(' ').unwrap_or(line);
    match line.split_once(' ') {
        Some((k, v)) => (k.to_string(), v.to_string()),
        None => (line.to_string(), String::new()),
    }
}

/// Scans `bytes` (the start of a file) for a header. `at_eof` says whether `bytes` is the whole file.
fn scan(bytes: &[u8], at_eof: bool) -> Scan {
    let mut entries = Vec::new();
    let mut pos = 0usize;
    loop {
        let done = |entries, pos: usize, has_end| {
            Scan::Done(Header {
                entries,
                data_offset: pos as u64,
                has_end,
            })
        };
        if pos >= bytes.len() {
            return if at_eof {
                done(entries, pos, false)
            } else {
                Scan::NeedMore
            };
        }
        if bytes[pos] != b'%' {
            return done(entries, pos, false);
        }
        let window = &bytes[pos..bytes.len().min(pos + MAX_LINE_BYTES)];
        let Some(nl) = window.iter().position(|&b| b == b'\n') else {
            if !at_eof && window.len() < MAX_LINE_BYTES {
                return Scan::NeedMore;
            }
            // A '%' with no line after it: data that happens to start with '%'.
            return done(entries, pos, false);
        };
        let line = &window[1..nl];
        if !is_text_line(line) {
            return done(entries, pos, false);
        }
        let text = String::from_utf8_lossy(line);
        pos += nl + 1;
        let (k, v) = split_entry(&text);
        if k == "end" && v.trim().is_empty() {
            return done(entries, pos, true);
        }
        entries.push((k, v));
    }
}

/// Parses the header of a complete file held in `bytes` (tests, detection of small files).
pub fn parse_header(bytes: &[u8]) -> Header {
    match scan(bytes, true) {
        Scan::Done(h) => h,
        Scan::NeedMore => unreachable!("scan at end of file always finishes"),
    }
}

/// Reads the header of `input` (at most [`MAX_HEADER_BYTES`], reserved from `limits` as it is read)
/// and leaves the reader at the data.
pub fn read_header(input: &mut Input, limits: &Limits) -> Result<Header> {
    let path = input.path.clone();
    input.reader.seek(SeekFrom::Start(0)).at(&path)?;
    let mut bytes = Vec::new();
    let mut held = Reservation::empty(limits);
    let limit = (MAX_HEADER_BYTES as u64).min(input.len) as usize;
    loop {
        let want = (bytes.len() + (64 << 10)).min(limit);
        held.grow_to(want as u64, || {
            format!(
                "{}: byte 0: the '%' header (reading {want} bytes of it)",
                path.display()
            )
        })?;
        let n = want - bytes.len();
        let got = read_up_to(&mut input.reader, &mut bytes, n).at(&path)?;
        let at_eof = got == 0 || bytes.len() as u64 >= input.len;
        match scan(&bytes, at_eof) {
            Scan::Done(h) => {
                input.reader.seek(SeekFrom::Start(h.data_offset)).at(&path)?;
                return Ok(h);
            }
            Scan::NeedMore if bytes.len() >= MAX_HEADER_BYTES => {
                return Err(Error::format(
                    &path,
                    "byte 0",
                    format!("the '%' header is longer than {} bytes", MAX_HEADER_BYTES),
                ))
            }
            Scan::NeedMore => {}
        }
    }
}

/// Appends up to `n` bytes from `r` to `buf`; returns how many (0 at the end).
fn read_up_to(r: &mut dyn Read, buf: &mut Vec<u8>, n: usize) -> std::io::Result<usize> {
    let start = buf.len();
    r.take(n as u64).read_to_end(buf)?;
    Ok(buf.len() - start)
}

impl Header {
    /// The first value of `key`, trimmed.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| v.trim())
    }

    /// The line number (1-based) of the first `key` line, for messages.
    fn line_of(&self, key: &str) -> String {
        match self.entries.iter().position(|(k, _)| k == key) {
            Some(i) => format!("header line {}", i + 1),
            None => "header".to_string(),
        }
    }

    /// The encoding named by `% evt` or `% format`, with an error when they disagree or are unknown.
    pub fn encoding(&self, path: &Path) -> Result<Option<Encoding>> {
        let parse = |v: &str| -> Option<Encoding> {
            match v.to_ascii_uppercase().as_str() {
                "2" | "2.0" | "EVT2" | "EVT2.0" => Some(Encoding::Evt2),
                "2.1" | "EVT2.1" | "EVT21" => Some(Encoding::Evt21),
                "3" | "3.0" | "EVT3" | "EVT3.0" => Some(Encoding::Evt3),
                _ => None,
            }
        };
        let evt = match self.get("evt") {
            Some(v) => Some(parse(v).ok_or_else(|| {
                Error::format(path, self.line_of("evt"), format!("unknown event encoding 'evt {v}'"))
            })?),
            None => None,
        };
        let format = match self.get("format") {
            Some(v) => {
                let name = v.split(';').next().unwrap_or("").trim();
                Some(parse(name).ok_or_else(|| {
                    Error::format(
                        path,
                        self.line_of("format"),
                        format!("unknown event encoding 'format {v}'"),
                    )
                })?)
            }
            None => None,
        };
        match (evt, format) {
            (Some(a), Some(b)) if a != b => Err(Error::format(
                path,
                self.line_of("format"),
                format!(
                    "the header says both 'evt {}' and 'format {}'",
                    self.get("evt").unwrap_or(""),
                    self.get("format").unwrap_or("")
                ),
            )),
            (a, b) => Ok(a.or(b)),
        }
    }

    /// True when the header looks like a DAT header.
    pub fn looks_like_dat(&self) -> bool {
        self.entries.iter().any(|(k, v)| {
            k == "Version" || k == "Width" || k == "Height" || (k == "Data" && v.starts_with("file containing"))
        })
    }

    /// The sensor generation the header names, from `generation`, `sensor_generation` or `plugin_name`.
    fn sensor_family(&self) -> Option<Family> {
        for key in ["generation", "sensor_generation"] {
            if let Some(g) = self.get(key) {
                let major = g.split('.').next().unwrap_or("").trim();
                match major {
                    "3" => return Some(Family::Gen3),
                    "4" => return Some(Family::Gen4),
                    _ => {}
                }
            }
        }
        if let Some(p) = self.get("plugin_name") {
            let p = p.to_ascii_lowercase();
            if p.contains("genx320") {
                return Some(Family::GenX320);
            }
            if p.contains("gen41") || p.contains("gen4") || p.contains("imx636") {
                return Some(Family::Gen4);
            }
            if p.contains("gen31") || p.contains("gen3") {
                return Some(Family::Gen3);
            }
        }
        None
    }

    /// The encoding to assume for a RAW header that names none: Gen3 / Gen3.1 sensors stream EVT 2.0,
    /// later ones EVT 3.0.
    pub fn implied_encoding(&self) -> Option<Encoding> {
        match self.sensor_family()? {
            Family::Gen3 => Some(Encoding::Evt2),
            Family::Gen4 | Family::GenX320 => Some(Encoding::Evt3),
        }
    }

    /// The sensor size the header states (`geometry`, the `format` line, or `Width`/`Height`).
    pub fn geometry(&self, path: &Path) -> Result<Option<(usize, usize)>> {
        let bad = |key: &str, v: &str| {
            Error::format(
                path,
                self.line_of(key),
                format!(
                    "'{key} {v}' is not a sensor size (sides from 1 to {})",
                    crate::sensor::MAX_SENSOR_SIDE
                ),
            )
        };
        if let Some(v) = self.get("geometry") {
            let (w, h) = v.split_once('x').ok_or_else(|| bad("geometry", v))?;
            return Ok(Some((
                side(w).ok_or_else(|| bad("geometry", v))?,
                side(h).ok_or_else(|| bad("geometry", v))?,
            )));
        }
        if let Some(v) = self.get("format") {
            let (mut w, mut h) = (None, None);
            for part in v.split(';').skip(1) {
                match part.split_once('=') {
                    Some((k, val)) if k.trim() == "width" => w = Some(side(val).ok_or_else(|| bad("format", v))?),
                    Some((k, val)) if k.trim() == "height" => h = Some(side(val).ok_or_else(|| bad("format", v))?),
                    _ => {}
                }
            }
            if let (Some(w), Some(h)) = (w, h) {
                return Ok(Some((w, h)));
            }
        }
        if let (Some(w), Some(h)) = (self.get("Width"), self.get("Height")) {
            return Ok(Some((
                side(w).ok_or_else(|| bad("Width", w))?,
                side(h).ok_or_else(|| bad("Height", h))?,
            )));
        }
        Ok(None)
    }

    /// The sensor size inferred from the sensor the header names (see the module documentation).
    pub fn inferred_geometry(&self) -> Option<(usize, usize)> {
        if let Some(f) = self.sensor_family() {
            return Some(match f {
                Family::Gen3 => (640, 480),
                Family::Gen4 => (1280, 720),
                Family::GenX320 => (320, 320),
            });
        }
        if self
            .entries
            .iter()
            .any(|(k, v)| k.contains("Chronocam") || v.contains("Chronocam"))
        {
            return Some((304, 240));
        }
        None
    }

    /// The `% t0` / `% T0` offset in µs (0 when absent).
    pub fn t0(&self, path: &Path) -> Result<i64> {
        for key in ["t0", "T0"] {
            if let Some(v) = self.get(key) {
                return match v.parse::<i64>() {
                    Ok(t0) if t0.unsigned_abs() <= 1 << 62 => Ok(t0),
                    _ => Err(Error::format(
                        path,
                        self.line_of(key),
                        format!("'{key} {v}' is not a time in µs"),
                    )),
                };
            }
        }
        Ok(0)
    }

    /// The stream description: geometry (see the module documentation), our metadata lines, the other
    /// header lines as parameters, then `opts` applied over them.
    pub fn stream_info(&self, path: &Path, opts: &SourceOptions) -> Result<StreamInfo> {
        let (w, h) = match opts.sensor_size {
            Some(s) => s,
            None => match self.geometry(path)?.or_else(|| self.inferred_geometry()) {
                Some(s) => s,
                None => {
                    return Err(Error::format(
                        path,
                        "header",
                        "the header gives no sensor size and names no known sensor; pass --sensor-size WxH",
                    ))
                }
            },
        };
        let mut info = StreamInfo::mono(w, h);
        let ours = self.entries.iter().any(|(k, _)| k.starts_with("chromadvs_"));
        let mut has_cfa = false;
        info.tool = "unknown".to_string();
        if ours {
            info.params.clear();
            for (k, v) in &self.entries {
                let place = || self.line_of(k);
                match k.as_str() {
                    "chromadvs_sensor" => info.sensor_name = unescape(v),
                    "chromadvs_tool" => info.tool = unescape(v),
                    "chromadvs_cfa" => {
                        info.cfa = Cfa::parse(&unescape(v))
                            .map_err(|e| Error::format(path, place(), format!("bad CFA: {e}")))?;
                        has_cfa = true;
                    }
                    "chromadvs_theta_on" | "chromadvs_theta_off" => {
                        let x: f64 = v
                            .trim()
                            .parse()
                            .map_err(|_| Error::format(path, place(), format!("'{v}' is not a number")))?;
                        if k == "chromadvs_theta_on" {
                            info.theta_on = x;
                        } else {
                            info.theta_off = x;
                        }
                    }
                    "chromadvs_param" => {
                        let (pk, pv) = v
                            .split_once('=')
                            .ok_or_else(|| Error::format(path, place(), "a chromadvs_param line without '='"))?;
                        info.params.push((unescape(pk), unescape(pv)));
                    }
                    _ => {}
                }
            }
        } else {
            const STRUCTURAL: &[&str] = &["evt", "format", "geometry", "t0", "T0", "Version", "Width", "Height"];
            for (k, v) in &self.entries {
                if !STRUCTURAL.contains(&k.as_str()) {
                    info.params.push((k.clone(), v.trim().to_string()));
                }
            }
            if let Some(p) = self.get("plugin_name") {
                info.sensor_name = p.to_string();
            }
            if let Some(t) = self
                .get("camera_integrator_name")
                .or_else(|| self.get("integrator_name"))
            {
                info.tool = t.to_string();
            }
        }
        Ok(apply_overrides(info, opts, has_cfa))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Family {
    Gen3,
    Gen4,
    GenX320,
}

/// A sensor side in pixels (1 to 65535, [`crate::sensor::MAX_SENSOR_SIDE`]).
fn side(s: &str) -> Option<usize> {
    s.trim()
        .parse::<usize>()
        .ok()
        .filter(|&v| (1..=crate::sensor::MAX_SENSOR_SIDE).contains(&v))
}

/// Escapes `\`, control characters and (when `key`) `=` as `\xHH`.
pub fn escape(s: &str, key: bool) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        if c == '\\' || (c as u32) < 0x20 || c == '\x7f' || (key && c == '=') {
            o.push_str(&format!("\\x{:02x}", c as u32));
        } else {
            o.push(c);
        }
    }
    o
}

/// Undoes [`escape`] (malformed escapes are kept as they are).
pub fn unescape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find("\\x") {
        o.push_str(&rest[..i]);
        let hex = rest.get(i + 2..i + 4);
        match hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
            Some(b) => {
                o.push(b as char);
                rest = &rest[i + 4..];
            }
            None => {
                o.push_str("\\x");
                rest = &rest[i + 2..];
            }
        }
    }
    o.push_str(rest);
    o
}

/// Our metadata lines for `info` (each ends with a newline).
pub fn metadata_lines(info: &StreamInfo) -> String {
    let mut s = String::new();
    s.push_str(&format!("% chromadvs_sensor {}\n", escape(&info.sensor_name, false)));
    s.push_str(&format!("% chromadvs_cfa {}\n", info.cfa));
    s.push_str(&format!("% chromadvs_theta_on {}\n", info.theta_on));
    s.push_str(&format!("% chromadvs_theta_off {}\n", info.theta_off));
    s.push_str(&format!("% chromadvs_tool {}\n", escape(&info.tool, false)));
    for (k, v) in &info.params {
        s.push_str(&format!("% chromadvs_param {}={}\n", escape(k, true), escape(v, false)));
    }
    s
}

/// The full header our RAW writers put before EVT data: `% evt`, `% format`, `% geometry`, our lines,
/// `% t0` when not 0, `% end`.
pub fn raw_header(encoding: Encoding, info: &StreamInfo, t0: i64) -> Vec<u8> {
    let (evt, name) = match encoding {
        Encoding::Evt2 => ("2.0", "EVT2"),
        Encoding::Evt21 => ("2.1", "EVT21"),
        Encoding::Evt3 => ("3.0", "EVT3"),
    };
    let mut s = format!(
        "% evt {evt}\n% format {name};height={h};width={w}\n% geometry {w}x{h}\n",
        w = info.width,
        h = info.height
    );
    s.push_str(&metadata_lines(info));
    if t0 != 0 {
        s.push_str(&format!("% t0 {t0}\n"));
    }
    s.push_str("% end\n");
    s.into_bytes()
}

/// The header our DAT writer writes, without the two type/size bytes.
pub fn dat_header(info: &StreamInfo, t0: i64) -> Vec<u8> {
    let mut s = format!(
        "% Data file containing CD events.\n% Version 2\n% Width {}\n% Height {}\n",
        info.width, info.height
    );
    s.push_str(&metadata_lines(info));
    if t0 != 0 {
        s.push_str(&format!("% T0 {t0}\n"));
    }
    s.into_bytes()
}

/// The offset writers store so that encoded times `t − t0` start inside the first counter period:
/// `first_t` rounded down to a multiple of `period` (0 when `first_t < period`).
pub fn writer_t0(first_t: i64, period: i64) -> i64 {
    if first_t < period {
        0
    } else {
        first_t - first_t % period
    }
}

/// The signed step from counter value `prev` to `new` for a counter of `bits` bits: the change modulo
/// 2^bits read in [−2^(bits−1), 2^(bits−1)).
#[inline(always)]
pub fn unwrap_step(prev: u64, new: u64, bits: u32) -> i64 {
    let m = 1u64 << bits;
    let d = new.wrapping_sub(prev) & (m - 1);
    if d < m / 2 {
        d as i64
    } else {
        d as i64 - m as i64
    }
}

/// Which Prophesee format a file starting with `%` is (from its header, else its extension).
pub fn detect(path: &Path, head: &[u8], ext: Option<&str>) -> Result<super::Format> {
    // `head` may end inside the header: take what it holds.
    let h = parse_header(head);
    match h.encoding(path)? {
        Some(Encoding::Evt2) => return Ok(super::Format::Evt2),
        Some(Encoding::Evt3) => return Ok(super::Format::Evt3),
        Some(Encoding::Evt21) => {
            return Err(Error::unsupported(
                path,
                h.line_of("evt"),
                "EVT 2.1 is not supported (convert it to EVT 3.0 with Metavision's metavision_file_to_raw)",
            ))
        }
        None => {}
    }
    if h.looks_like_dat() || ext == Some("dat") {
        return Ok(super::Format::Dat);
    }
    if let Some(e) = h.implied_encoding() {
        return Ok(match e {
            Encoding::Evt2 => super::Format::Evt2,
            _ => super::Format::Evt3,
        });
    }
    match ext {
        Some("raw") => Ok(super::Format::Evt3),
        _ => Err(Error::format(
            path,
            "byte 0",
            "a '%' header that names no Prophesee format (pass --format evt2, evt3 or dat)",
        )),
    }
}

/// A parameter error unless both sides of `info`'s sensor are at most `max` pixels, which is what
/// `format`'s addresses can hold.
pub fn check_sensor_side(info: &StreamInfo, max: usize, format: &str) -> Result<()> {
    if info.width > max || info.height > max {
        return Err(Error::param(
            "sensor size",
            format!(
                "{}x{}: {format} addresses at most {max}x{max} pixels (use another format)",
                info.width, info.height
            ),
        ));
    }
    Ok(())
}

/// Reads the data after a header in chunks of whole `word`-byte units, tracking the file offset, and
/// reports a truncated final unit.
pub struct DataReader {
    /// The bytes of the current chunk.
    pub buf: Vec<u8>,
    /// The chunk's memory, held against the run's budget.
    _held: Reservation,
    /// Next unread byte in `buf`.
    pub pos: usize,
    /// File offset of `buf[0]`.
    pub base: u64,
    word: usize,
    remaining: u64,
}

impl DataReader {
    /// A reader for the `input` data from `offset` (where the reader already is) to the end, its chunk
    /// buffer reserved from `limits`.
    pub fn new(input: &Input, offset: u64, word: usize, limits: &Limits) -> Result<DataReader> {
        let chunk = (CHUNK_BYTES as u64 + word as u64).min(input.len.saturating_sub(offset) + word as u64);
        let _held = limits.hold(
            chunk,
            format!("{}: byte {offset}: a {chunk}-byte read buffer", input.path.display()),
        )?;
        Ok(DataReader {
            _held,
            buf: Vec::new(),
            pos: 0,
            base: offset,
            word,
            remaining: input.len.saturating_sub(offset),
        })
    }

    /// Unread whole units in the chunk, as bytes.
    #[inline]
    pub fn available(&self) -> &[u8] {
        let n = (self.buf.len() - self.pos) / self.word * self.word;
        &self.buf[self.pos..self.pos + n]
    }

    /// File offset of the next unread byte.
    #[inline]
    pub fn offset(&self) -> u64 {
        self.base + self.pos as u64
    }

    /// Makes at least one whole unit available; returns false at the end of the data. A partial unit at
    /// the end is an error naming its offset.
    pub fn fill(&mut self, input: &mut Input) -> Result<bool> {
        if self.buf.len() - self.pos >= self.word {
            return Ok(true);
        }
        self.base += self.pos as u64;
        self.buf.drain(..self.pos);
        self.pos = 0;
        let want = (CHUNK_BYTES as u64).min(self.remaining) as usize;
        if want > 0 {
            let got = read_up_to(&mut input.reader, &mut self.buf, want).at(&input.path)?;
            self.remaining -= got as u64;
            if got < want {
                // The file is shorter than its length said (it changed while being read).
                self.remaining = 0;
            }
        }
        if self.buf.len() >= self.word {
            return Ok(true);
        }
        let left = self.buf.len();
        if left > 0 {
            return Err(Error::truncated(
                &input.path,
                format!("byte {}", self.base),
                format!(
                    "the file ends inside a {}-byte record ({} byte{} left over)",
                    self.word,
                    left,
                    if left == 1 { "" } else { "s" }
                ),
            ));
        }
        Ok(false)
    }

    /// Marks `n` bytes as consumed.
    #[inline]
    pub fn consume(&mut self, n: usize) {
        self.pos += n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GEN3: &[u8] = b"% Date 2020-09-25 07:48:31\n% firmware_version 2.0.255\n% integrator_name Prophesee\n\
% plugin_name hal_plugin_gen3_fx3\n% serial_number 00000157\n% system_ID 21\n% evt 2.0\n\x80\x00";

    #[test]
    fn old_header_ends_at_first_data_byte() {
        let h = parse_header(GEN3);
        assert_eq!(h.data_offset as usize, GEN3.len() - 2);
        assert!(!h.has_end);
        assert_eq!(h.get("plugin_name"), Some("hal_plugin_gen3_fx3"));
        assert_eq!(h.encoding(Path::new("a")).unwrap(), Some(Encoding::Evt2));
        assert_eq!(h.geometry(Path::new("a")).unwrap(), None);
        assert_eq!(h.inferred_geometry(), Some((640, 480)));
        assert_eq!(h.get("Date"), Some("2020-09-25 07:48:31"));
    }

    #[test]
    fn modern_header_with_end_and_data_starting_with_percent() {
        let mut f = b"% camera_integrator_name Prophesee\n% evt 3.0\n% format EVT3;height=720;width=1280\n\
% generation 4.2\n% geometry 1280x720\n% plugin_name hal_plugin_imx636_evk4\n% end\n"
            .to_vec();
        let n = f.len();
        f.extend_from_slice(b"%\x80% x\n");
        let h = parse_header(&f);
        assert!(h.has_end);
        assert_eq!(h.data_offset as usize, n);
        assert_eq!(h.geometry(Path::new("a")).unwrap(), Some((1280, 720)));
        assert_eq!(h.encoding(Path::new("a")).unwrap(), Some(Encoding::Evt3));
    }

    #[test]
    fn binary_line_starting_with_percent_is_data() {
        let f = b"% evt 2.0\n%\x01\x02\x03\n";
        let h = parse_header(f);
        assert_eq!(h.data_offset, 10);
    }

    #[test]
    fn format_line_in_either_order_and_dat_keys() {
        let h = parse_header(b"% format EVT3;width=640;height=480\n");
        assert_eq!(h.geometry(Path::new("a")).unwrap(), Some((640, 480)));
        let h = parse_header(b"% Version 2\n% Width 304\n% Height 240\n\x00\x08");
        assert_eq!(h.geometry(Path::new("a")).unwrap(), Some((304, 240)));
        assert!(h.looks_like_dat());
        let h = parse_header(b"% geometry 12x\n");
        assert!(h.geometry(Path::new("a")).is_err());
    }

    #[test]
    fn inferred_sizes() {
        let h = parse_header(b"% plugin_name hal_plugin_gen41_evk3\n");
        assert_eq!(h.inferred_geometry(), Some((1280, 720)));
        assert_eq!(h.implied_encoding(), Some(Encoding::Evt3));
        let h = parse_header(b"% Data file containing N9Chronocam7Event2dE events.\n% Version 2\n");
        assert_eq!(h.inferred_geometry(), Some((304, 240)));
        let h = parse_header(b"% generation 3.1\n");
        assert_eq!(h.inferred_geometry(), Some((640, 480)));
        let h = parse_header(b"% evt 3.0\n");
        assert_eq!(h.inferred_geometry(), None);
        let e = h
            .stream_info(Path::new("x.raw"), &SourceOptions::default())
            .unwrap_err();
        assert!(e.to_string().contains("--sensor-size"), "{e}");
    }

    #[test]
    fn detects_formats() {
        let p = Path::new("f");
        assert_eq!(detect(p, b"% evt 2.0\n", None).unwrap(), "evt2");
        assert_eq!(
            detect(p, b"% format EVT3;height=1;width=1\n", Some("dat")).unwrap(),
            "evt3"
        );
        assert_eq!(detect(p, b"% Version 2\n% Width 3\n", None).unwrap(), "dat");
        assert_eq!(detect(p, b"% Date x\n", Some("dat")).unwrap(), "dat");
        assert_eq!(
            detect(p, b"% plugin_name hal_plugin_gen3_fx3\n", Some("raw")).unwrap(),
            "evt2"
        );
        assert_eq!(detect(p, b"% Date x\n", Some("raw")).unwrap(), "evt3");
        assert!(detect(p, b"% evt 2.1\n", Some("raw")).is_err());
        assert!(detect(p, b"% evt 9\n", Some("raw")).is_err());
        assert!(detect(p, b"% Date x\n", Some("bin")).is_err());
        assert!(detect(p, b"% evt 2.0\n% format EVT3\n", None).is_err());
    }

    #[test]
    fn escapes_round_trip() {
        for s in ["", "plain", "a=b\\c\nd\re\x01", " spaces at ends ", "ünï"] {
            assert_eq!(unescape(&escape(s, true)), s);
            assert_eq!(unescape(&escape(s, false)), s);
            assert!(!escape(s, false).contains('\n'));
            assert!(!escape(s, true).contains('='));
        }
        assert_eq!(unescape("\\xzz"), "\\xzz");
    }

    #[test]
    fn metadata_round_trips_through_header() {
        let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/GB").unwrap());
        info.sensor_name = "davis346 colour\nx".into();
        info.theta_on = 0.1 + 0.2;
        info.theta_off = -1e-300;
        info.params = vec![("k=1".into(), " v \\ ".into()), ("empty".into(), String::new())];
        let mut bytes = raw_header(Encoding::Evt3, &info, 1 << 24);
        bytes.extend_from_slice(b"\x00\x80");
        let h = parse_header(&bytes);
        assert!(h.has_end);
        assert_eq!(h.data_offset as usize, bytes.len() - 2);
        assert_eq!(h.t0(Path::new("a")).unwrap(), 1 << 24);
        assert_eq!(h.stream_info(Path::new("a"), &SourceOptions::default()).unwrap(), info);
        let d = dat_header(&info, 5);
        let h = parse_header(&d);
        assert_eq!(h.t0(Path::new("a")).unwrap(), 5);
        assert_eq!(h.stream_info(Path::new("a"), &SourceOptions::default()).unwrap(), info);
    }

    /// Every cut of the first 300 bytes and 300 more spread over the file, and 400 seeded mutations, of the
    /// real samples and of files our writers make: each decode gives an error or on-sensor events, no panic.
    #[test]
    fn truncated_and_corrupted_files_give_errors_not_panics() {
        use crate::formats::fuzzing::{checked_decode, Mutator, Outcome};
        let mut inputs: Vec<(String, Vec<u8>, SourceOptions)> = Vec::new();
        for (name, n) in [
            ("gen3_evt2.raw", 521_252u64),
            ("gen41_evt3.raw", 219_596),
            ("ncars_sample.dat", 2009),
        ] {
            if let Some(b) = test_support::real_sample(name) {
                let o = SourceOptions::default();
                assert_eq!(
                    checked_decode(name, b.clone(), &o).unwrap(),
                    Outcome::Events(n),
                    "{name}"
                );
                inputs.push((name.to_string(), b, o));
            }
        }
        let steps: Vec<(i64, u32, u32, bool)> = (0..3000u32)
            .map(|i| ((i % 7) as i64 - 1, i.wrapping_mul(2_654_435_761), i * 7919, i % 3 == 0))
            .collect();
        let ev = test_support::stream((1 << 24) - 5000, &steps, 346, 260);
        let info = test_support::rich_info(346, 260);
        let dir = tempfile::tempdir().unwrap();
        for (f, create) in [
            ("w.raw", crate::formats::evt2::create as test_support::Create),
            ("w3.raw", crate::formats::evt3::create),
            ("w.dat", crate::formats::dat::create),
        ] {
            let path = dir.path().join(f);
            let mut s = create(&path, &info, &Default::default()).unwrap();
            s.write_batch(&ev).unwrap();
            s.finish().unwrap();
            let o = SourceOptions {
                sensor_size: Some((346, 260)),
                ..Default::default()
            };
            let b = std::fs::read(&path).unwrap();
            assert_eq!(checked_decode(f, b.clone(), &o).unwrap(), Outcome::Events(3000), "{f}");
            inputs.push((f.to_string(), b, o));
        }
        for (seed, (name, bytes, o)) in inputs.iter().enumerate() {
            let check = |what: String, data: Vec<u8>| {
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| checked_decode(name, data, o)));
                match r {
                    Ok(Ok(_)) => {}
                    Ok(Err(v)) => panic!("{name}, {what}: {v}"),
                    Err(_) => panic!("{name}, {what}: the decoder panicked"),
                }
            };
            let len = bytes.len();
            let cuts = (0..len.min(300)).chain((0..300).map(|k| 300.min(len) + (len - 300.min(len)) * k / 300));
            for at in cuts {
                check(format!("cut at {at}"), bytes[..at].to_vec());
            }
            let mut m = Mutator::new(77 + seed as u64);
            for k in 0..400 {
                check(format!("mutation {k}"), m.mutate(bytes));
            }
        }
    }

    #[test]
    fn unwrap_rule() {
        assert_eq!(unwrap_step(4095, 0, 12), 1);
        assert_eq!(unwrap_step(10, 5, 12), -5);
        assert_eq!(unwrap_step(5, 10, 12), 5);
        assert_eq!(unwrap_step(0, 2047, 12), 2047);
        assert_eq!(unwrap_step(0, 2048, 12), -2048);
        assert_eq!(unwrap_step(3, 4090, 12), -9);
        assert_eq!(unwrap_step(u32::MAX as u64, 0, 32), 1);
        assert_eq!(writer_t0(5, 1 << 24), 0);
        assert_eq!(writer_t0((3 << 24) + 7, 1 << 24), 3 << 24);
    }
}

/// Helpers shared by the EVT 2.0, EVT 3.0 and DAT tests.
#[cfg(test)]
pub(crate) mod test_support {
    use crate::event::EventBatch;
    pub(crate) use crate::formats::test_support::*;
    use crate::formats::{open_input, read_all, Input, SinkOptions, SourceOptions, StreamInfo};
    use proptest::prelude::*;

    /// First event times: 0, small, near the EVT 3.0 wrap, Unix-epoch µs.
    pub fn start_time() -> impl Strategy<Value = i64> {
        prop_oneof![
            Just(0i64),
            0i64..5000,
            (1i64 << 24) - 3000..(1i64 << 24) + 3000,
            (1i64 << 34) - 3000..(1i64 << 34) + 3000,
            (1i64 << 32) - 3000..(1i64 << 32) + 3000,
            0i64..(1i64 << 52),
        ]
    }

    /// Up to `n` steps `(dt, x selector, y selector, on)`: mostly a few µs forward, some equal times, some
    /// small steps back (as in real EVT 3.0 streams), a few jumps of up to `max_jump` µs.
    pub fn steps(max_jump: i64, n: usize) -> impl Strategy<Value = Vec<(i64, u32, u32, bool)>> {
        let dt = prop_oneof![6 => 0i64..8, 3 => Just(0i64), 2 => -40i64..0, 1 => 0..max_jump];
        prop::collection::vec((dt, any::<u32>(), any::<u32>(), any::<bool>()), 0..n)
    }

    /// The stream the steps describe on a `w`×`h` sensor: one selector in 4 picks the last column / row,
    /// one in 4 the previous pixel's neighbour (so vectors form), times never below 0.
    pub fn stream(start: i64, steps: &[(i64, u32, u32, bool)], w: usize, h: usize) -> EventBatch {
        let mut b = EventBatch::default();
        let mut t = start;
        let (mut px, mut py) = (0usize, 0usize);
        for &(dt, xs, ys, p) in steps {
            t = (t + dt).max(0);
            let x = match xs % 4 {
                0 => w - 1,
                1 => (px + 1 + (xs as usize >> 8) % 3).min(w - 1),
                _ => (xs as usize >> 2) % w,
            };
            let y = match ys % 4 {
                0 => h - 1,
                1 => py,
                _ => (ys as usize >> 2) % h,
            };
            (px, py) = (x, y);
            b.t.push(t);
            b.x.push(x as u16);
            b.y.push(y as u16);
            b.p.push(p);
        }
        b
    }

    /// Writes `b` with `create` (in two batches) to a file `x.raw`/`x.dat`, reads it back with format
    /// detection and returns the events and metadata read.
    pub(crate) fn round_trip(
        create: Create,
        format: &str,
        b: &EventBatch,
        info: &StreamInfo,
    ) -> (EventBatch, StreamInfo) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(if format == "dat" { "x.dat" } else { "x.raw" });
        let mut s = create(&path, info, &SinkOptions::default()).unwrap();
        let half = b.len() / 2;
        s.write_batch(&b.slice(0..half)).unwrap();
        s.write_batch(&b.slice(half..b.len())).unwrap();
        s.finish().unwrap();
        let mut src = open_input(Input::open(&path).unwrap(), &SourceOptions::default()).unwrap();
        assert_eq!(src.format(), format);
        let back = read_all(src.as_mut()).unwrap();
        (back, src.info().clone())
    }
}
